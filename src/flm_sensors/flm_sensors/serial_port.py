"""Opening and reading a serial port the way every flm_sensors backend needs it: errors that
mean "the device is gone" become BackendUnplugged, the rest BackendError. Pure (pyserial)."""

from __future__ import annotations

import contextlib
import os
import select
import time

import serial

from flm_sensors.backend import BackendUnplugged

__all__ = ["DRAIN_S", "close_port", "open_port", "read_available", "wait_readable"]

#: how long a freshly opened port is read and its data dropped [s]: a device's own buffer, filled
#: while nobody read the port, comes out at open
DRAIN_S = 0.2


def open_port(port: str, baud: int, what: str) -> serial.Serial:
    """The port opened, with what the device sent before it was open dropped: the host's buffer
    and the device's backlog (``DRAIN_S`` of reading). Stale samples arriving late would make
    the device clock's mapping start late, and stepping it back later leaves stamps out of
    order in the bag."""
    try:
        ser = serial.Serial(port, baud, timeout=0)
        ser.reset_input_buffer()
        end = time.monotonic() + DRAIN_S
        while (left := end - time.monotonic()) > 0:
            if select.select([ser.fileno()], [], [], left)[0] and not os.read(ser.fileno(),
                                                                              65536):
                raise OSError("the device disconnected")
        ser.reset_input_buffer()
        return ser
    except (OSError, ValueError, serial.SerialException) as exc:
        raise BackendUnplugged(f"cannot open {what} at {port}: {exc}") from exc


def read_available(ser: serial.Serial, timeout: float, what: str) -> bytes:
    """What has arrived, waiting up to ``timeout`` [s] for the first byte (select(), so the
    port's settings are never touched per read)."""
    try:
        ready, _, _ = select.select([ser.fileno()], [], [], timeout)
        if not ready:
            return b""
        data = os.read(ser.fileno(), 65536)
    except (OSError, ValueError, serial.SerialException) as exc:
        raise BackendUnplugged(f"{what} at {ser.port}: {exc}") from exc
    if not data:  # readable but empty: the other end hung up
        raise BackendUnplugged(f"{what} at {ser.port}: the device disconnected")
    return data


def wait_readable(ports: list[serial.Serial], timeout: float) -> list[serial.Serial]:
    """The ports with data waiting, after at most ``timeout`` [s]."""
    try:
        ready, _, _ = select.select([p.fileno() for p in ports], [], [], timeout)
    except (OSError, ValueError) as exc:
        raise BackendUnplugged(f"select on {[p.port for p in ports]}: {exc}") from exc
    return [p for p in ports if p.fileno() in ready]


def close_port(ser: serial.Serial | None) -> None:
    """Close a serial port (None, or already closed: nothing)."""
    if ser is not None:
        with contextlib.suppress(OSError, serial.SerialException):
            ser.close()
