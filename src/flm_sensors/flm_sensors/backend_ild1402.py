"""The `ild1402` backend: each laser read directly over its RS422/USB port in the sensor's
binary format (flm_sensors.ild1402), the trigger from a `serial` DAQ's digital input when
``serial.port`` names one. The lasers have no clock of their own: each one's device time is
its sample count times the period (the sensor's output rate must be set to ``rate_hz``); the
node's core checks the count against the arrivals (flm_sensors.stream_timing). Each port is its
own: a laser that fails is closed and reopened every ``reconnect_period_s`` while the other
laser and the trigger go on. A value that jumps further than ``ild1402.max_step_m`` from the
last good one (and from the sample before) is garbage: NaN, status STATUS_IMPLAUSIBLE.
Pure (pyserial)."""

from __future__ import annotations

import math
import time

import numpy as np
import serial

from flm_common.arrays import FloatArray
from flm_sensors.backend import LASERS, Backend, BackendError, HostClock, SampleBlock
from flm_sensors.backend_serial import SerialBackend
from flm_sensors.daq_settings import DaqSettings
from flm_sensors.ild1402 import CodeDecoder, Ild1402Range
from flm_sensors.serial_port import close_port, open_port, read_available, wait_readable
from flm_sensors.stream_timing import STATUS_IMPLAUSIBLE

__all__ = ["Ild1402Backend", "PlausibleSteps", "create"]


class PlausibleSteps:
    """A range is plausible within ``max_step`` of the last plausible one, or of the sample
    just before it (two agreeing samples are a real change, not garbage)."""

    def __init__(self, max_step: float) -> None:
        self.max_step = max_step
        self._good = math.nan
        self._previous = math.nan

    def filter(self, ranges: FloatArray) -> tuple[FloatArray, np.ndarray]:
        """The ranges with implausible ones NaN, and each sample's status."""
        out = ranges.astype(float, copy=True)
        status = np.zeros(len(out), dtype=np.uint8)
        for i, value in enumerate(ranges.tolist()):
            if math.isfinite(value):
                near_good = not math.isfinite(self._good) or \
                    abs(value - self._good) <= self.max_step
                near_previous = math.isfinite(self._previous) and \
                    abs(value - self._previous) <= self.max_step
                if near_good or near_previous:
                    self._good = value
                else:
                    out[i] = math.nan
                    status[i] = STATUS_IMPLAUSIBLE
            self._previous = value
        return out, status


class Ild1402Backend(Backend):
    """The two ILD1402 lasers on their own serial ports (and the trigger from a serial DAQ)."""

    name = "ild1402"

    def __init__(self, settings: DaqSettings, host_clock: HostClock) -> None:
        self.settings = settings
        self.host_clock = host_clock
        self._ports: dict[str, serial.Serial] = {}
        self._decoders = {laser: CodeDecoder() for laser in LASERS}
        self._counts = dict.fromkeys(LASERS, 0)
        self._restarted = dict.fromkeys(LASERS, True)
        self._steps = {laser: PlausibleSteps(settings.ild_max_step_m) for laser in LASERS}
        #: a laser that failed: why, and when to try its port again (host clock)
        self._lost: dict[str, tuple[str, float]] = {}
        self._reopens = dict.fromkeys(LASERS, 0)
        self._failures = dict.fromkeys(LASERS, 0)
        self._ranges = {laser: Ild1402Range(settings.scaling[laser].range_start_m,
                                            settings.scaling[laser].range_span_m)
                        for laser in LASERS}
        self.trigger = (SerialBackend(settings, host_clock, lasers=(), source="trigger")
                        if settings.serial_port else None)

    def open(self) -> None:
        """Open both lasers' ports (and the trigger DAQ's)."""
        try:
            for laser in LASERS:
                self._open_laser(laser)
            if self.trigger is not None:
                self.trigger.open()
        except BackendError:
            self.close()
            raise
        self._lost.clear()

    def _open_laser(self, laser: str) -> None:
        self._ports[laser] = open_port(self.settings.laser_port[laser], self.settings.ild_baud,
                                       f"{laser} laser")
        # the count starts again with the port: the core restarts this stream's stamps
        self._decoders[laser] = CodeDecoder()
        self._counts[laser] = 0
        self._restarted[laser] = True
        self._steps[laser] = PlausibleSteps(self.settings.ild_max_step_m)

    def close(self) -> None:
        """Close every port."""
        for port in self._ports.values():
            close_port(port)
        self._ports.clear()
        if self.trigger is not None:
            self.trigger.close()

    def counters(self) -> dict[str, int]:
        """Bytes skipped and samples lost, per laser."""
        out = {f"{laser}_skipped_bytes": d.skipped_bytes for laser, d in self._decoders.items()}
        out.update({f"{laser}_port_failures": n for laser, n in self._failures.items()})
        out.update({f"{laser}_reopens": n for laser, n in self._reopens.items()})
        if self.trigger is not None:
            out.update({f"trigger_{k}": v for k, v in self.trigger.counters().items()})
        return out

    def problems(self) -> list[str]:
        """What is wrong now, in words (a laser lost, reopening)."""
        return [f"{laser} laser lost ({why}); reopening every "
                f"{self.settings.reconnect_period_s:g} s" for laser, (why, _) in self._lost.items()]

    def _lose(self, laser: str, exc: BackendError) -> None:
        close_port(self._ports.pop(laser, None))
        self._failures[laser] += 1
        self._lost[laser] = (str(exc), self.host_clock() + self.settings.reconnect_period_s)

    def _retry_lost(self) -> None:
        now = self.host_clock()
        for laser, (_, retry_at) in list(self._lost.items()):
            if now < retry_at:
                continue
            try:
                self._open_laser(laser)
            except BackendError as exc:
                self._lost[laser] = (str(exc), now + self.settings.reconnect_period_s)
                continue
            del self._lost[laser]
            self._reopens[laser] += 1

    def read(self, timeout: float) -> list[SampleBlock]:
        """The blocks within ``timeout``. Raises only for the trigger's DAQ (its own device, as
        the serial backend's); a laser's failure is that laser's (see :meth:`problems`)."""
        self._retry_lost()
        blocks = []
        ports = list(self._ports.values())
        if self.trigger is not None and self.trigger.port is not None:
            ports.append(self.trigger.port)
        if not ports:
            time.sleep(timeout)
            return []
        ready = wait_readable(ports, timeout)
        for laser, port in list(self._ports.items()):
            if port not in ready:
                continue
            try:
                data = read_available(port, 0.0, f"{laser} laser")
            except BackendError as exc:
                self._lose(laser, exc)
                continue
            codes = self._decoders[laser].feed(data)
            if not codes:
                continue
            raw = np.array([self._ranges[laser].range_of(c) for c in codes])
            ranges, status = self._steps[laser].filter(raw)
            first = self._counts[laser]
            self._counts[laser] += len(codes)
            blocks.append(SampleBlock(laser, first * self.settings.period, self.settings.period,
                                      self.host_clock(), {laser: ranges}, None, status,
                                      counted=True, restarted=self._restarted[laser]))
            self._restarted[laser] = False
        if self.trigger is not None and self.trigger.port in ready:
            blocks += self.trigger.read(0.0)
        return blocks


def create(settings: DaqSettings, host_clock: HostClock) -> Ild1402Backend:
    """The ild1402 backend."""
    return Ild1402Backend(settings, host_clock)
