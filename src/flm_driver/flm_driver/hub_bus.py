"""The servo on its RS485 bus through ROBOTIS' dynamixel-sdk: open, identify, configure, and
one write + one read per control cycle. No rclpy.

The SDK's known traps (docs/sources.md, section 4) are handled here: its group API drops the
status's Alert bit (the Hardware Error Status is read in every cycle instead), its getData is
unsigned (values are decoded by the control table's signed items), an exception mid-transaction
leaves ``is_using`` set (cleared after every failure), its packet timeout assumes a 16 ms USB
latency (set from the adapter's real latency timer), and an unplugged adapter raises OSError/serial
errors from inside it (turned into :class:`BusUnplugged`)."""

from __future__ import annotations

import contextlib
import errno
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import serial
from dynamixel_sdk import (
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)
from dynamixel_sdk import port_handler as sdk_port_handler
from dynamixel_sdk import protocol2_packet_handler as sdk_p2

from flm_common.clock import SYSTEM_CLOCK, Clock
from flm_driver.control_table import (
    MODELS,
    PORT_DIGITAL_OUT,
    POSITION_MODE,
    TORQUE_PER_AMP,
    ControlTable,
    StreamLayout,
    hardware_error_text,
    stream_layout,
    table_for_model_number,
)
from flm_driver.errors import BusError, BusUnplugged

__all__ = ["SETUP_ATTEMPTS", "SETUP_PATIENCE_S", "BusError", "BusUnplugged", "HubBus", "HubState",
           "ServoLimits",
           "describe_hardware_error", "latency_warning", "usb_latency_timer_ms"]

BAUD_RATES = (57600, 115200, 1000000, 2000000, 3000000, 4000000)
#: tries of a set-up transaction (ping, configure, limits, health, reboot, the read before
#: torque on) at least, and as many more as fit in SETUP_PATIENCE_S of the SDK's timeouts
SETUP_ATTEMPTS = 3
#: how long a set-up transaction keeps trying [s], counted in the SDK's packet timeouts (no
#: clock read): on a pseudo-terminal a timeout is 4 ms, and three of them (12 ms) were once
#: all missed by an emulated servo starved on a busy CI machine. A servo that is not there
#: is reported that much later
SETUP_PATIENCE_S = 0.25
RETRY_RESULTS = (COMM_RX_TIMEOUT, COMM_RX_CORRUPT)
#: longest a single read of the port blocks [s]
READ_BLOCK_S = 0.0005


@dataclass(frozen=True)
class HubState:
    """The servo's state as one cycle read it, in SI units (rad, rad/s, A, N m)."""

    position: float  # rad, servo frame
    velocity: float  # rad/s
    current: float  # A
    effort: float  # N m, TORQUE_PER_AMP * current
    hardware_error: int


@dataclass(frozen=True)
class ServoLimits:
    """The servo's own position and velocity limits (rad, rad/s)."""

    min_position: float  # rad, servo frame
    max_position: float
    max_velocity: float  # rad/s (0: the servo sets none)


USB_SERIAL_SYSFS = Path("/sys/bus/usb-serial/devices")


def usb_latency_timer_ms(port: str, sysfs: Path = USB_SERIAL_SYSFS) -> int | None:
    """The FTDI adapter's latency timer behind ``port`` (symlinks followed), or None when the
    port is not a USB serial adapter (a pseudo-terminal, say)."""
    name = Path(os.path.realpath(port)).name
    path = sysfs / name / "latency_timer"
    try:
        return int(path.read_text().strip())
    except (OSError, ValueError):
        return None


def latency_warning(port: str, sysfs: Path = USB_SERIAL_SYSFS) -> str | None:
    """What to tell the user when the adapter's latency timer is above 1 ms, with the fix."""
    latency = usb_latency_timer_ms(port, sysfs)
    if latency is not None and latency > 1:
        name = Path(os.path.realpath(port)).name
        return (f"{port}: the USB adapter's latency_timer is {latency} ms, which caps the control "
                f"loop near {1000 // (2 * latency)} Hz and makes sync reads time out; fix: "
                f"echo 1 | sudo tee {sysfs}/{name}/latency_timer, or install "
                "config/99-flm-u2d2.rules (udev) and replug")
    return None


def _is_port_failure(exc: BaseException) -> bool:
    """EIO and friends: pyserial raises SerialException, termios.error or OSError for them."""
    if isinstance(exc, (OSError, serial.SerialException)):
        return True
    return bool(exc.args) and exc.args[0] in (errno.EIO, errno.ENXIO, errno.EBADF, errno.ENODEV)


class HubBus:
    """The H54 through dynamixel-sdk: open, identify, configure the indirect addresses, one sync
    write and one sync read a cycle, the items by name. BusError (BusUnplugged for a lost adapter)
    says what failed."""

    def __init__(self, port: str, baud: int, servo_id: int, model: str = "auto",
                 trigger_port: int = 1, clock: Clock = SYSTEM_CLOCK) -> None:
        if baud not in BAUD_RATES:
            raise ValueError(f"baud must be one of {BAUD_RATES}, got {baud}")
        if not 0 <= servo_id <= 252:
            raise ValueError(f"servo id must be 0-252, got {servo_id}")
        if model != "auto" and model not in MODELS:
            raise ValueError(f"model must be auto or one of {sorted(MODELS)}, got {model!r}")
        self.port_name = port
        self.baud = baud
        self.id = servo_id
        self.model = model
        self.trigger_port = trigger_port
        self.clock = clock
        self.table: ControlTable | None = None
        self.layout: StreamLayout | None = None
        self.model_number = 0
        self._port: PortHandler | None = None
        self._packets = PacketHandler(2.0)
        self._write: GroupSyncWrite | None = None
        self._read: GroupSyncRead | None = None
        #: clock time the last sync read's request went out: when the servo sampled
        self.request_t = math.nan

    # -- transactions ----------------------------------------------------------------------
    def _call(self, what: str, fn: object, *args: object) -> tuple[Any, ...]:
        if self._port is None:
            raise BusError(f"{what}: the port is not open")
        try:
            result = fn(*args)  # type: ignore[operator]
        except Exception as exc:  # the SDK lets through whatever the port raised
            self._port.is_using = False
            if _is_port_failure(exc):
                raise BusUnplugged(f"{what}: {self.port_name} failed ({exc}); is the adapter "
                                   "plugged in?") from exc
            raise BusError(f"{what}: {exc!r}") from exc
        return result if isinstance(result, tuple) else (result,)

    def _check(self, what: str, comm: int, error: int = 0) -> None:
        if comm != COMM_SUCCESS:
            self._port.is_using = False  # type: ignore[union-attr]
            raise BusError(f"{what}: {self._packets.getTxRxResult(comm)}")
        if error & 0x7F:
            raise BusError(f"{what}: {self._packets.getRxPacketError(error)}")

    def _transact(self, what: str, fn: object, *args: object) -> tuple[Any, ...]:
        """A set-up transaction (not the control cycle's): retried when its reply is lost or
        corrupt, since a pseudo-terminal or a busy PC can miss the SDK's few-ms timeout. The
        port is cleared before each try: a reply that came after an earlier transaction's
        timeout (the control loop's sync read, say) carries the same servo id and a good CRC,
        and the SDK would take its bytes for this one's (an input voltage of 356 V was read
        so)."""
        if self._port is None:
            raise BusError(f"{what}: the port is not open")
        attempts = self.setup_attempts
        for attempt in range(attempts):
            self._call(what, self._port.clearPort)
            result = self._call(what, fn, *args)
            comm = result[-2]  # the SDK's (..., result, error)
            if comm not in RETRY_RESULTS or attempt == attempts - 1:
                return result
        raise AssertionError("unreachable")

    @property
    def setup_attempts(self) -> int:
        """Tries of a set-up transaction: SETUP_PATIENCE_S of the SDK's packet timeouts, at
        least SETUP_ATTEMPTS (before the port is open: SETUP_ATTEMPTS)."""
        if not math.isfinite(self.read_timeout_ms):
            return SETUP_ATTEMPTS
        return max(SETUP_ATTEMPTS, math.ceil(1e3 * SETUP_PATIENCE_S / self.read_timeout_ms))

    def _read_tx_rx(self, port: Any, dxl_id: int, address: int, length: int
                    ) -> tuple[list[int], int, int]:
        """The SDK's readTxRx (docs/sources.md, section 3: Read is address16, length16), and
        its status held to the length asked for: the SDK takes the first ``length`` bytes of
        whatever status of this id comes next, so a reply that came after its own
        transaction's timeout (a sync read's, 12 bytes) passed for this one (a 0 V input
        voltage read under load). A status of another length is corrupt for this read, and
        :meth:`_transact` tries again."""
        tx = [0] * 14
        tx[sdk_p2.PKT_ID] = dxl_id
        tx[sdk_p2.PKT_LENGTH_L], tx[sdk_p2.PKT_LENGTH_H] = 7, 0
        tx[sdk_p2.PKT_INSTRUCTION] = sdk_p2.INST_READ
        tx[sdk_p2.PKT_PARAMETER0:sdk_p2.PKT_PARAMETER0 + 4] = [
            address & 0xFF, address >> 8, length & 0xFF, length >> 8]
        rx, comm, error = self._packets.txRxPacket(port, tx)
        if comm != COMM_SUCCESS:
            return [], comm, error
        carried = (rx[sdk_p2.PKT_LENGTH_L] | rx[sdk_p2.PKT_LENGTH_H] << 8) - 4
        if carried != length:
            return [], COMM_RX_CORRUPT, 0
        start = sdk_p2.PKT_PARAMETER0 + 1
        return list(rx[start:start + length]), comm, rx[sdk_p2.PKT_ERROR]

    def read_item(self, name: str) -> int:
        """The control-table item ``name``, read."""
        item = self.table[name]  # type: ignore[index]
        data, comm, error = self._transact(f"read {name}", self._read_tx_rx, self._port,
                                           self.id, item.address, item.size)
        self._check(f"read {name}", comm, error)
        return item.decode(bytes(data))

    def write_item(self, name: str, value: int) -> None:
        """Write ``value`` to the control-table item ``name``."""
        item = self.table[name]  # type: ignore[index]
        self._write_raw(name, item.address, item.encode(value))

    def _write_raw(self, what: str, address: int, data: bytes) -> None:
        comm, error = self._transact(f"write {what}", self._packets.writeTxRx, self._port,
                                     self.id, address, len(data), list(data))
        self._check(f"write {what}", comm, error)

    # -- lifecycle -------------------------------------------------------------------------
    read_timeout_ms = math.nan

    def open(self, latency_ms: int | None = None) -> None:
        """Open the port and identify the servo (ping, model number)."""
        # the SDK's packet timeout is 2 x LATENCY_TIMER + 2 ms; 16 ms is FTDI's default, not
        # what a configured adapter (or a pseudo-terminal) has
        latency = latency_ms if latency_ms is not None else usb_latency_timer_ms(self.port_name)
        sdk_port_handler.LATENCY_TIMER = latency if latency is not None else 1
        #: how long a sync read waits for its reply [ms]: the SDK's packet timeout (twice the
        #: adapter's latency timer, + 2 ms, + the bytes' own time, less than 0.1 ms here)
        self.read_timeout_ms = 2.0 * sdk_port_handler.LATENCY_TIMER + 2.0
        port = PortHandler(self.port_name)
        try:
            opened = port.openPort() and port.setBaudRate(self.baud)
        except (OSError, serial.SerialException) as exc:
            raise BusUnplugged(f"cannot open {self.port_name}: {exc}") from exc
        if not opened:
            raise BusError(f"cannot open {self.port_name} at {self.baud} baud")
        # the SDK opens pyserial non-blocking and spins until the reply is in, a core's worth
        # of CPU at a few hundred Hz; a short blocking read waits in select() instead, and the
        # SDK's own timeout still ends the wait
        port.ser.timeout = READ_BLOCK_S
        self._port = port
        number, comm, error = self._transact("ping", self._packets.ping, port, self.id)
        if comm != COMM_SUCCESS:
            self.close()
            raise BusError(f"no servo answers with id {self.id} on {self.port_name} at "
                           f"{self.baud} baud ({self._packets.getTxRxResult(comm)}); check "
                           "power, wiring, id and baud")
        self.model_number = int(number)
        detected = table_for_model_number(self.model_number)
        if self.model != "auto" and MODELS[self.model] is not detected:
            self.close()
            raise BusError(f"the servo reports model {self.model_number} ({detected.name}), "
                           f"but model is set to {self.model!r}")
        self.table = detected
        self.layout = stream_layout(detected, self.trigger_port)
        del error

    def configure(self) -> None:
        """Position mode, the trigger port as a digital output driven low, and the indirect
        mapping of one cycle's write and read blocks (EEPROM: torque off first)."""
        table, layout = self.table, self.layout
        assert table is not None and layout is not None
        self.write_item("torque_enable", 0)
        if self.read_item("operating_mode") != POSITION_MODE:
            self.write_item("operating_mode", POSITION_MODE)
        self._write_raw("trigger port mode", table.external_port_mode(self.trigger_port).address,
                        bytes([PORT_DIGITAL_OUT]))
        targets = layout.indirect_targets()
        if len(targets) > table.indirect_count:
            raise BusError("the stream layout needs more indirect entries than the servo has")
        base = table["indirect_address_1"].address
        data = b"".join(t.to_bytes(2, "little") for t in targets)
        self._write_raw("indirect addresses", base, data)
        back, comm, error = self._transact("read indirect addresses", self._read_tx_rx,
                                           self._port, self.id, base, len(data))
        self._check("read indirect addresses", comm, error)
        if bytes(back) != data:
            raise BusError("the indirect address entries did not read back as written; the "
                           f"control table of {table.name} does not match this servo")
        self._write = GroupSyncWrite(self._port, self._packets, layout.write_address,
                                     layout.write_size)
        self._read = GroupSyncRead(self._port, self._packets, layout.read_address,
                                   layout.read_size)
        self._read.addParam(self.id)
        self.set_trigger(False)

    def limits(self) -> ServoLimits:
        """The servo's own position and velocity limits, read."""
        table = self.table
        assert table is not None
        velocity = self.read_item("velocity_limit") * table.rad_s_per_velocity_unit
        return ServoLimits(self.read_item("min_position_limit") * table.rad_per_pulse,
                           self.read_item("max_position_limit") * table.rad_per_pulse, velocity)

    def set_torque(self, on: bool) -> None:
        """Write Torque Enable."""
        self.write_item("torque_enable", int(on))

    def torque_enabled(self) -> bool:
        """Torque Enable as the servo reports it."""
        return bool(self.read_item("torque_enable"))

    def set_trigger(self, high: bool) -> None:
        """Set the trigger port's level alone."""
        item = self.layout.item("trigger")  # type: ignore[union-attr]
        self._write_raw("trigger", item.address, item.encode(int(high)))

    def reboot(self) -> None:
        """Send a Reboot (it clears a hardware error)."""
        comm, error = self._transact("reboot", self._packets.reboot, self._port, self.id)
        self._check("reboot", comm, error)

    def close(self) -> None:
        """Close the port (idempotent)."""
        if self._port is not None:
            with contextlib.suppress(OSError, serial.SerialException, AttributeError):
                self._port.closePort()
        self._port = None
        self._write = self._read = None

    @property
    def is_open(self) -> bool:
        """Whether the port is open."""
        return self._port is not None

    # -- one control cycle -----------------------------------------------------------------
    def to_pulses(self, angle: float) -> int:
        """The position in pulses of a servo angle [rad]."""
        return round(angle / self.table.rad_per_pulse)  # type: ignore[union-attr]

    def send(self, goal: float, trigger: bool) -> None:
        """Goal position [rad, servo frame] and the trigger level in one sync write."""
        layout = self.layout
        assert layout is not None and self._write is not None
        data = layout.encode_write({"goal_position": self.to_pulses(goal),
                                    "trigger": int(trigger)})
        self._write.clearParam()
        self._write.addParam(self.id, list(data))
        (comm,) = self._call("sync write", self._write.txPacket)
        self._check("sync write", comm)

    def receive(self) -> HubState:
        """Position, velocity, current and hardware error status in one sync read."""
        layout, table, group = self.layout, self.table, self._read
        assert layout is not None and table is not None and group is not None
        # a reply that came after its timeout must not pass for this cycle's
        self._call("sync read", self._port.clearPort)  # type: ignore[union-attr]
        # txRxPacket's two halves, so that the request's time is taken when it went out
        (comm,) = self._call("sync read", group.txPacket)
        self.request_t = self.clock.monotonic()
        if comm == COMM_SUCCESS:
            (comm,) = self._call("sync read", group.rxPacket)
        self._check("sync read", comm)
        if not group.isAvailable(self.id, layout.read_address, layout.read_size):
            raise BusError("sync read: incomplete reply")
        if len(group.data_dict[self.id]) < layout.read_size:
            # a shorter status of this id: another request's reply, come after its timeout
            raise BusError("sync read: a reply to another request (late)")
        raw = bytes(group.data_dict[self.id][:layout.read_size])
        values = layout.decode_read(raw)
        current = values["present_current"] * table.current_unit_a
        return HubState(values["present_position"] * table.rad_per_pulse,
                        values["present_velocity"] * table.rad_s_per_velocity_unit, current,
                        TORQUE_PER_AMP * current, values["hardware_error_status"])

    def health(self) -> dict[str, float]:
        """Temperature, input voltage and the hardware error, read."""
        return {"temperature_c": float(self.read_item("present_temperature")),
                "input_voltage_v": 0.1 * self.read_item("present_input_voltage"),
                "hardware_error": float(self.read_item("hardware_error_status"))}


def describe_hardware_error(bits: int) -> str:
    """A hardware error in words: its bits and their names."""
    return f"hardware error 0x{bits:02x} ({hardware_error_text(bits)})"
