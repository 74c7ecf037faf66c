"""The `serial` backend: a microcontroller DAQ streaming one frame per sample over a serial
port (flm_sensors.daq_frame, docs/daq-protocol.md). Pure (pyserial)."""

from __future__ import annotations

import numpy as np
import serial

from flm_sensors.backend import LASERS, Backend, HostClock, SampleBlock
from flm_sensors.daq_frame import Frame, FrameParser, TimeUnwrapper
from flm_sensors.daq_settings import DaqSettings
from flm_sensors.serial_port import close_port, open_port, read_available

__all__ = ["SerialBackend", "create"]


class SerialBackend(Backend):
    """The serial DAQ: framed samples of both lasers and the trigger (docs/daq-protocol.md)."""

    name = "serial"

    def __init__(self, settings: DaqSettings, host_clock: HostClock,
                 lasers: tuple[str, ...] = LASERS, source: str = "daq") -> None:
        self.settings = settings
        self.host_clock = host_clock
        self.lasers = lasers
        self.source = source
        self._ser: serial.Serial | None = None
        self.parser = FrameParser(settings.serial_channels)
        self._unwrap = TimeUnwrapper()
        self._last: tuple[int, float] | None = None  # sequence and device time of the last frame

    def open(self) -> None:
        """Open the DAQ's port."""
        self._ser = open_port(self.settings.serial_port, self.settings.serial_baud, "serial DAQ")
        # a reopened device starts a new stream: the sequence and device time may restart
        self.parser = FrameParser(self.settings.serial_channels)
        self._unwrap = TimeUnwrapper()
        self._last = None

    def close(self) -> None:
        """Close the port."""
        close_port(self._ser)
        self._ser = None

    @property
    def port(self) -> serial.Serial | None:
        """The open port, if any."""
        return self._ser

    def counters(self) -> dict[str, int]:
        """The frame parser's counters."""
        c = self.parser.counters
        return {"frames": c.frames, "lost_frames": c.lost_frames, "crc_errors": c.crc_errors,
                "skipped_bytes": c.skipped_bytes, "device_restarts": c.restarts}

    def read(self, timeout: float) -> list[SampleBlock]:
        """The whole frames that arrived within ``timeout`` [s], as sample blocks."""
        assert self._ser is not None
        data = read_available(self._ser, timeout, "serial DAQ")
        if not data:
            return []
        host = self.host_clock()
        frames = list(self.parser.feed(data))
        return self._blocks(frames, host)

    def _blocks(self, frames: list[Frame], host: float) -> list[SampleBlock]:
        """Runs of frames evenly spaced on the device clock become blocks; a sequence gap or a
        device time off its grid starts a new one."""
        period = self.settings.period
        runs: list[list[tuple[Frame, float, int]]] = []
        for frame in frames:
            t = self._unwrap(frame.device_time_us)
            lost = 0
            new_run = not runs
            if self._last is not None:
                seq, t_prev = self._last
                jump = (frame.sequence - seq) & 0xFFFFFFFF
                lost = jump - 1 if 0 < jump < 1 << 31 else 0
                if jump != 1 or abs(t - t_prev - period) > 0.5 * period:
                    new_run = True
            self._last = (frame.sequence, t)
            if new_run:
                runs.append([])
            runs[-1].append((frame, t, lost))
        blocks = []
        s = self.settings
        for run in runs:
            counts = np.array([f.counts for f, _, _ in run], dtype=np.int64)
            channels = {laser: s.scaling[laser].ranges(counts[:, s.adc_channel[laser]], s.adc)
                        for laser in self.lasers}
            blocks.append(SampleBlock(
                self.source, run[0][1], period, host, channels,
                np.array([f.digital for f, _, _ in run], dtype=np.uint8),
                np.array([f.status for f, _, _ in run], dtype=np.uint8), run[0][2]))
        return blocks


def create(settings: DaqSettings, host_clock: HostClock) -> SerialBackend:
    """The serial backend."""
    return SerialBackend(settings, host_clock)
