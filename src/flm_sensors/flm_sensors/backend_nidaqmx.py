"""The `nidaqmx` backend (optional): the two lasers' analog outputs as voltages across their
loads on ``ai0``/``ai1`` (``tip.adc_channel``/``mid.adc_channel``) and the trigger's digital
line sampled on the AI sample clock, hardware-timed at ``rate_hz``. NI's ``nidaqmx`` package is
imported when the backend opens, so flm installs and runs without it; without it (or without the
NI-DAQmx driver) configure fails saying what to install."""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np

from flm_sensors.backend import LASERS, Backend, BackendError, HostClock, SampleBlock
from flm_sensors.daq_settings import DaqSettings

__all__ = ["BLOCK", "INSTALL", "NidaqmxBackend", "create"]

INSTALL = ("the nidaqmx backend needs NI's Python package and driver: pip install nidaqmx, then "
           "python -m nidaqmx installdriver (or install NI-DAQmx from ni.com)")
BLOCK = 50  # samples per read: 50 ms at 1 kHz


class NidaqmxBackend(Backend):
    """An NI card through nidaqmx: two analog inputs and the trigger's line, on the card's clock."""

    name = "nidaqmx"

    def __init__(self, settings: DaqSettings, host_clock: HostClock) -> None:
        self.settings = settings
        self.host_clock = host_clock
        self._ai: Any = None
        self._di: Any = None
        self._count = 0

    def open(self) -> None:
        """Create and start the card's tasks (BackendError without nidaqmx or the card)."""
        try:
            import nidaqmx
            from nidaqmx.constants import AcquisitionType
        except ImportError as exc:
            raise BackendError(INSTALL) from exc
        s = self.settings
        dev = s.ni_device
        try:
            self._ai = nidaqmx.Task()
            for laser in LASERS:
                self._ai.ai_channels.add_ai_voltage_chan(f"{dev}/ai{s.adc_channel[laser]}",
                                                         min_val=0.0, max_val=s.adc.vref_v)
            self._ai.timing.cfg_samp_clk_timing(s.rate_hz,
                                                sample_mode=AcquisitionType.CONTINUOUS)
            self._di = nidaqmx.Task()
            self._di.di_channels.add_di_chan(f"{dev}/{s.ni_trigger_line}")
            self._di.timing.cfg_samp_clk_timing(s.rate_hz, source=f"/{dev}/ai/SampleClock",
                                                sample_mode=AcquisitionType.CONTINUOUS)
            self._di.start()
            self._ai.start()
        except Exception as exc:  # NI's DaqError, or a missing driver's OSError
            self.close()
            raise BackendError(f"nidaqmx: {exc}") from exc
        self._count = 0

    def close(self) -> None:
        """Stop and close the tasks."""
        for task in (self._ai, self._di):
            if task is not None:
                with contextlib.suppress(Exception):
                    task.close()
        self._ai = self._di = None

    def read(self, timeout: float) -> list[SampleBlock]:
        """The samples the card has, up to ``timeout`` [s]."""
        try:
            volts = np.asarray(self._ai.read(number_of_samples_per_channel=BLOCK,
                                             timeout=max(timeout, 0.1)))
            lines = np.asarray(self._di.read(number_of_samples_per_channel=BLOCK), dtype=bool)
        except Exception as exc:
            raise BackendError(f"nidaqmx read: {exc}") from exc
        s = self.settings
        channels = {}
        for i, laser in enumerate(LASERS):
            counts = volts[i] / s.adc.volts_per_count  # volts as the scaling's counts
            channels[laser] = s.scaling[laser].ranges(counts, s.adc)
        first = self._count
        self._count += volts.shape[1]
        digital = (lines.astype(np.uint8) << s.trigger_bit).astype(np.uint8)
        return [SampleBlock("daq", first * s.period, s.period, self.host_clock(), channels,
                            digital, np.zeros(volts.shape[1], dtype=np.uint8))]


def create(settings: DaqSettings, host_clock: HostClock) -> NidaqmxBackend:
    """The nidaqmx backend."""
    return NidaqmxBackend(settings, host_clock)
