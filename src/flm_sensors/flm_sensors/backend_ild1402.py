"""The `ild1402` backend: each laser read directly over its RS422/USB port in the sensor's
binary format (flm_sensors.ild1402), the trigger from a `serial` DAQ's digital input when
``serial.port`` names one. The lasers have no clock of their own: each one's device time is
its sample count times the period (the sensor's output rate must be set to ``rate_hz``), mapped
to host time by the node's clock sync like any device clock. Pure (pyserial)."""

from __future__ import annotations

import numpy as np
import serial

from flm_sensors.backend import LASERS, Backend, BackendError, HostClock, SampleBlock
from flm_sensors.backend_serial import SerialBackend
from flm_sensors.daq_settings import DaqSettings
from flm_sensors.ild1402 import CodeDecoder, Ild1402Range
from flm_sensors.serial_port import close_port, open_port, read_available, wait_readable

__all__ = ["Ild1402Backend", "create"]


class Ild1402Backend(Backend):
    name = "ild1402"

    def __init__(self, settings: DaqSettings, host_clock: HostClock) -> None:
        self.settings = settings
        self.host_clock = host_clock
        self._ports: dict[str, serial.Serial] = {}
        self._decoders = {laser: CodeDecoder() for laser in LASERS}
        self._counts = dict.fromkeys(LASERS, 0)
        self._ranges = {laser: Ild1402Range(settings.scaling[laser].range_start_m,
                                            settings.scaling[laser].range_span_m)
                        for laser in LASERS}
        self.trigger = (SerialBackend(settings, host_clock, lasers=(), source="trigger")
                        if settings.serial_port else None)

    def open(self) -> None:
        try:
            for laser in LASERS:
                self._ports[laser] = open_port(self.settings.laser_port[laser],
                                               self.settings.ild_baud, f"{laser} laser")
            if self.trigger is not None:
                self.trigger.open()
        except BackendError:
            self.close()
            raise
        self._decoders = {laser: CodeDecoder() for laser in LASERS}
        self._counts = dict.fromkeys(LASERS, 0)

    def close(self) -> None:
        for port in self._ports.values():
            close_port(port)
        self._ports.clear()
        if self.trigger is not None:
            self.trigger.close()

    def counters(self) -> dict[str, int]:
        out = {f"{laser}_skipped_bytes": d.skipped_bytes for laser, d in self._decoders.items()}
        if self.trigger is not None:
            out.update({f"trigger_{k}": v for k, v in self.trigger.counters().items()})
        return out

    def read(self, timeout: float) -> list[SampleBlock]:
        blocks = []
        ports = list(self._ports.values())
        if self.trigger is not None and self.trigger.port is not None:
            ports.append(self.trigger.port)
        ready = wait_readable(ports, timeout)
        for laser, port in self._ports.items():
            if port not in ready:
                continue
            codes = self._decoders[laser].feed(read_available(port, 0.0, f"{laser} laser"))
            if not codes:
                continue
            ranges = np.array([self._ranges[laser].range_of(c) for c in codes])
            first = self._counts[laser]
            self._counts[laser] += len(codes)
            blocks.append(SampleBlock(laser, first * self.settings.period, self.settings.period,
                                      self.host_clock(), {laser: ranges}, None,
                                      np.zeros(len(codes), dtype=np.uint8)))
        if self.trigger is not None and self.trigger.port in ready:
            blocks += self.trigger.read(0.0)
        return blocks


def create(settings: DaqSettings, host_clock: HostClock) -> Ild1402Backend:
    return Ild1402Backend(settings, host_clock)
