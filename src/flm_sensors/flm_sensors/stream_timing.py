"""Stamps for a stream whose only clock is its sample count (the ILD1402: device time = count x
period), kept true through pauses, lost bytes, garbage and replugs. Pure.

A count is a clock only while every sample arrives exactly once. Each block's arrival says when
its newest sample was at the latest, so against the stream's clock mapping (flm_sensors.
clock_sync) a block tells how the count stands:

- **late** by more than ``gap_s``: samples were never sent or lost (a paused or unplugged
  laser): the count jumps by the missing samples, less ``margin_s`` for the block's own
  latency, so a gap in the stream is a gap in its stamps;
- a whole **bin** (``bin_s`` of arrivals) later than the mapping by more than
  ``min_loss`` periods, even at its fastest arrival: a few samples were lost (dropped bytes);
  the count jumps by them;
- **early** (its newest sample arrived before the mapping says it was taken): more samples
  than the time allows (garbage decoded as codes): the block's implausible samples (status
  STATUS_IMPLAUSIBLE) are taken out, up to the excess, and an excess beyond ``early_s`` that
  is left is taken off the count;
- early by more than ``restart_s`` (a count that started again), late by more than
  ``max_gap_s``, or a device reopened: the count cannot be trusted; the stream's mapping
  restarts from this block (and says so).

Whatever happens, each stream's stamps only increase (:class:`MonotonicStamps`, for every
stream): a stamp that would step back is held just after the last one (counted). The bound on
a stamp's error: ``margin_s`` plus the arrival jitter after a gap; up to the lost samples
(under ``min_loss`` periods, for at most one bin) after a byte loss; less than a period
otherwise.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from flm_common.arrays import FloatArray
from flm_sensors.clock_sync import ClockSync

__all__ = ["STATUS_IMPLAUSIBLE", "MonotonicStamps", "StreamEvents", "StreamTiming"]

#: SampleBlock.status of a sample whose value jumps beyond what the sensor's rate allows
STATUS_IMPLAUSIBLE = 2


@dataclass
class StreamEvents:
    """What one stream's timing did, counted for /diagnostics."""

    gaps: int = 0  # gaps found (a paused or unplugged device)
    gap_samples: int = 0  # samples missing in them, and in lost bytes
    losses: int = 0  # bins that showed lost samples (dropped bytes)
    excess_samples: int = 0  # implausible samples taken out: more than the time allowed
    restarts: int = 0  # the mapping started again (reopened, or a count beyond trust)
    notes: list[str] = field(default_factory=list)  # what to log, taken by the caller


class StreamTiming:
    """One counted stream's device-time correction and its clock mapping."""

    def __init__(self, name: str, period: float, gap_s: float = 0.050, margin_s: float = 0.001,
                 early_s: float = 0.0015,
                 bin_s: float = 0.25, min_loss: float = 0.75, restart_s: float = 0.5,
                 max_gap_s: float = 60.0) -> None:
        self.name = name
        self.period = period
        self.gap_s = gap_s
        self.margin_s = margin_s
        self.early_s = early_s
        self.bin_s = bin_s
        self.min_loss = min_loss
        self.restart_s = restart_s
        self.max_gap_s = max_gap_s
        self.sync = ClockSync()
        self.shift = 0.0  # [s] added to the device's times: the samples it never delivered
        self.events = StreamEvents()
        self._window: deque[tuple[float, int]] = deque()  # (late [s], samples) per block
        self._window_samples = 0

    def _restart(self, why: str) -> None:
        self.sync = ClockSync()
        self.shift = 0.0
        self._window.clear()
        self._window_samples = 0
        self.events.restarts += 1
        self.events.notes.append(f"{self.name}: stamps restarted ({why})")

    def place(self, device_time: float, n: int, host_time: float, restarted: bool,
              status: npt.NDArray[np.uint8] | None) -> tuple[FloatArray, npt.NDArray[np.bool_],
                                                             int]:
        """A block of ``n`` samples, the first at count time ``device_time``, the newest
        arrived at ``host_time``: each kept sample's host time, which samples are kept, and how
        many were missing before the block."""
        keep = np.ones(n, dtype=bool)
        missing = 0
        if restarted and self.sync.observed:
            self._restart("the device was reopened")
        if self.sync.observed:
            late = host_time - float(self.sync.map(device_time + self.shift +
                                                   (n - 1) * self.period))
            if late < -self.restart_s or late > self.max_gap_s:
                self._restart(f"the count was {late:+.3f} s off the arrivals")
            elif late > self.gap_s:
                missing = int((late - self.margin_s) / self.period)
                self.events.gaps += 1
            elif late < -0.5 * self.period:
                # more samples than the time allows: garbage among them; its implausible
                # samples go first, and what is still ahead is taken off the count (the
                # stamps then hold, never step back)
                excess = round(-late / self.period)
                if status is not None:
                    implausible = np.flatnonzero(status == STATUS_IMPLAUSIBLE)[:excess]
                    keep[implausible] = False
                    self.events.excess_samples += len(implausible)
                    excess -= len(implausible)
                    self.shift -= len(implausible) * self.period
                if excess * self.period > self.early_s:
                    self.shift -= excess * self.period
                    self.events.excess_samples += excess
            missing += self._bin_losses(late, n)
        if missing:
            self.shift += missing * self.period
            self.events.gap_samples += missing
        kept = int(np.count_nonzero(keep))
        if kept == 0:
            return np.zeros(0), keep, missing
        device = device_time + self.shift + self.period * np.arange(kept)
        self.sync.observe(float(device[-1]), host_time)
        return np.asarray(self.sync.map(device), dtype=float), keep, missing

    def _bin_losses(self, late: float, n: int) -> int:
        """Samples lost within the last ``bin_s`` of samples: even the fastest arrival among
        them came late by more than ``min_loss`` periods."""
        self._window.append((late, n))
        self._window_samples += n
        while self._window_samples - self._window[0][1] >= self.bin_s / self.period:
            self._window_samples -= self._window.popleft()[1]
        if self._window_samples < self.bin_s / self.period:
            return 0
        fastest = min(lag for lag, _ in self._window)
        if fastest <= self.min_loss * self.period:
            return 0
        self.events.losses += 1
        self._window.clear()
        self._window_samples = 0
        return round(fastest / self.period)


class MonotonicStamps:
    """One stream's stamps, each at least 1 ns after the one before (and after the stream's
    last): a stamp that would step back is held just after its predecessor, and counted."""

    def __init__(self) -> None:
        self.last_ns: int | None = None
        self.held = 0

    def __call__(self, stamps_ns: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """The stamps, never below the last one given (a clock estimate that moves back)."""
        n = len(stamps_ns)
        if n == 0:
            return stamps_ns
        steps = np.arange(n, dtype=np.int64)
        lifted = stamps_ns - steps
        if self.last_ns is not None:
            lifted[0] = max(int(lifted[0]), self.last_ns + 1)
        out = np.maximum.accumulate(lifted) + steps
        self.held += int(np.count_nonzero(out != stamps_ns))
        self.last_ns = int(out[-1])
        return out
