"""What every DAQ backend gives the daq node: blocks of hardware-timed samples. Adding a
backend (LabJack, say) is one new module ``flm_sensors/backend_<name>.py`` with a
``create(settings, host_clock)`` that returns a :class:`Backend`; ``backend`` names it. Pure."""

from __future__ import annotations

import abc
import importlib
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

import flm_sensors
from flm_common.arrays import FloatArray
from flm_sensors.errors import BackendError, BackendUnplugged

__all__ = ["LASERS", "Backend", "BackendError", "BackendUnplugged", "HostClock", "SampleBlock",
           "available_backends", "create_backend"]

LASERS = ("tip", "mid")


@dataclass
class SampleBlock:
    """Consecutive samples of one source, evenly spaced on that source's clock."""

    source: str  # the clock the device times are on ("daq", "tip", "mid", ...)
    device_time: float  # [s] of the first sample, on the source's clock (unwrapped)
    period: float  # [s]
    host_time: float  # [s] host clock when the newest sample arrived
    channels: dict[str, FloatArray] = field(default_factory=dict)  # ranges [m]
    digital: npt.NDArray[np.uint8] | None = None  # input bits per sample
    status: npt.NDArray[np.uint8] | None = None  # per sample: 0 = good
    lost_before: int = 0  # samples lost between the previous block and this one
    #: the device has no clock: its time is a sample count (flm_sensors.stream_timing checks it
    #: against the arrivals)
    counted: bool = False
    #: the first block after the device was (re)opened: its count started again
    restarted: bool = False

    def __len__(self) -> int:
        if self.channels:
            return len(next(iter(self.channels.values())))
        return 0 if self.digital is None else len(self.digital)

    @property
    def last_device_time(self) -> float:
        """The device time of the block's last sample [s]."""
        return self.device_time + (len(self) - 1) * self.period


class Backend(abc.ABC):
    """Where the daq's samples come from: open, read blocks, close, with counters and problems for
    /diagnostics."""

    name = "backend"

    @abc.abstractmethod
    def open(self) -> None:
        """Open the device (BackendError says why not)."""

    @abc.abstractmethod
    def read(self, timeout: float) -> list[SampleBlock]:
        """The blocks that arrived within ``timeout`` [s] (none: an empty list)."""

    @abc.abstractmethod
    def close(self) -> None:
        """Close the device (idempotent)."""

    def counters(self) -> dict[str, int]:
        """Health counters for /diagnostics (lost frames, CRC errors, ...)."""
        return {}

    def problems(self) -> list[str]:
        """What is wrong now with a part of the device the backend keeps going without (one
        laser lost while the other streams): /diagnostics ERROR, one line each."""
        return []


HostClock = Callable[[], float]


def available_backends() -> list[str]:
    """The backends this install has (flm_sensors/backend_*.py)."""
    return sorted(m.name.removeprefix("backend_") for m in pkgutil.iter_modules(
        flm_sensors.__path__) if m.name.startswith("backend_"))


def create_backend(name: str, settings: object, host_clock: HostClock) -> Backend:
    """The backend ``name`` for these settings (BackendError for an unknown one)."""
    if name not in available_backends():
        raise BackendError(f"unknown backend {name!r}; available: {available_backends()}")
    module = importlib.import_module(f"flm_sensors.backend_{name}")
    backend: Backend = module.create(settings, host_clock)
    return backend
