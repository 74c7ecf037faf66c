"""The daq node's core: sample blocks from any backend to stamped laser ranges and trigger
edges, plus the health figures of /diagnostics. No rclpy: the node publishes what this returns.

Stamps: each source's device clock is mapped to host (ROS) time by its own ClockSync; the
lasers' stamps are then moved back by their output lag (``lag_s``), so a range is stamped with
the time the sensor measured it. A trigger edge is stamped with the sample at which the line
has its new level (the DAQ samples the line directly: no lag).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from flm_common.arrays import FloatArray
from flm_sensors.backend import LASERS, SampleBlock
from flm_sensors.clock_sync import ClockSync
from flm_sensors.daq_settings import DaqSettings
from flm_sensors.stream_timing import STATUS_IMPLAUSIBLE, MonotonicStamps, StreamTiming

__all__ = ["Acquisition", "Health", "Output"]


@dataclass
class Output:
    """What one batch of blocks gives to publish, in time order per topic."""

    ranges: dict[str, tuple[npt.NDArray[np.int64], FloatArray]] = field(
        default_factory=dict)  # laser -> (stamps [ns], ranges [m])
    edges: list[tuple[int, bool]] = field(default_factory=list)  # (stamp [ns], rising)
    notes: list[str] = field(default_factory=list)  # what the timing did, for the log


@dataclass
class Health:
    """The acquisition's figures for /diagnostics."""

    samples: dict[str, int] = field(default_factory=lambda: dict.fromkeys(LASERS, 0))
    laser_errors: dict[str, int] = field(default_factory=lambda: dict.fromkeys(LASERS, 0))
    lost_samples: int = 0
    bad_status_samples: int = 0
    stalls: int = 0
    stalled: bool = False
    edges: int = 0
    stall_detected_after_s: float = 0.0  # of the last stall: silence when it was reported
    implausible_samples: int = 0  # values beyond what the sensor's rate allows: NaN
    stalled_sources: set[str] = field(default_factory=set)  # silent for stall_s, now


class Acquisition:
    """Sample blocks to stamped ranges and trigger edges, with the health figures (no rclpy)."""

    def __init__(self, settings: DaqSettings) -> None:
        self.settings = settings
        self.sync: dict[str, ClockSync] = {}
        #: the counted streams' (the ILD1402's) timing, and every stream's monotonic stamps
        self.timing: dict[str, StreamTiming] = {}
        self._monotonic: dict[str, MonotonicStamps] = {}
        self._last_by_source: dict[str, float] = {}
        self._level: dict[str, int] = {}
        self.health = Health()
        self._arrivals: deque[tuple[float, int]] = deque()  # (monotonic time, samples)

    def process(self, blocks: list[SampleBlock], now: float) -> Output:
        """``now``: the monotonic time at which the blocks were read."""
        out = Output()
        per_laser: dict[str, list[tuple[npt.NDArray[np.int64], FloatArray]]] = {}
        for block in blocks:
            n = len(block)
            if n == 0:
                continue
            channels, digital, status = block.channels, block.digital, block.status
            if status is not None:
                implausible = int(np.count_nonzero(status == STATUS_IMPLAUSIBLE))
                self.health.implausible_samples += implausible
                self.health.bad_status_samples += int(np.count_nonzero(status)) - implausible
            if block.counted:
                timing = self.timing.get(block.source)
                if timing is None:
                    timing = self.timing[block.source] = StreamTiming(block.source,
                                                                      block.period)
                host, keep, missing = timing.place(block.device_time, n, block.host_time,
                                                   block.restarted, status)
                self.sync[block.source] = timing.sync
                out.notes += timing.events.notes
                timing.events.notes.clear()
                self.health.lost_samples += missing
                if not keep.all():
                    channels = {k: v[keep] for k, v in channels.items()}
                    digital = digital[keep] if digital is not None else None
                    status = status[keep] if status is not None else None
                    n = len(host)
            else:
                sync = self.sync.setdefault(block.source, ClockSync())
                sync.observe(block.last_device_time, block.host_time)
                host = np.asarray(sync.map(block.device_time + block.period * np.arange(n)))
            self._last_by_source[block.source] = now
            self.health.lost_samples += block.lost_before
            for laser, values in channels.items():
                stamps = self._monotonic.setdefault(laser, MonotonicStamps())(
                    np.round((host - self.settings.lag_s) * 1e9).astype(np.int64))
                per_laser.setdefault(laser, []).append((stamps, values))
                self.health.samples[laser] += n
                self.health.laser_errors[laser] += int(np.count_nonzero(~np.isfinite(values)))
            if digital is not None:
                out.edges += self._edges(block.source, digital, host, block.period)
            self._arrivals.append((now, n))
        for laser, parts in per_laser.items():
            out.ranges[laser] = (np.concatenate([p[0] for p in parts]),
                                 np.concatenate([p[1] for p in parts]))
        if blocks:
            self.health.stalled_sources -= {b.source for b in blocks if len(b)}
            self.health.stalled = bool(self.health.stalled_sources)
        while self._arrivals and self._arrivals[0][0] < now - 1.0:
            self._arrivals.popleft()
        self.health.edges += len(out.edges)
        return out

    def _edges(self, source: str, digital: npt.NDArray[np.uint8],
               host: FloatArray, period: float) -> list[tuple[int, bool]]:
        """The trigger's edges, each stamped half a sample before the first sample at its new
        level: the edge came between that sample and the one before, and the midpoint is its
        unbiased estimate (within +-half a sample), where the first sample would be half a
        sample late on average (and a run's alignment with it, against the twin's exact
        edges)."""
        bit = self.settings.trigger_bit
        level = ((digital >> bit) & 1).astype(np.int8)
        previous = self._level.get(source)
        self._level[source] = int(level[-1])
        before = np.concatenate([[level[0] if previous is None else previous], level[:-1]])
        changed = np.flatnonzero(level != before)
        return [(round((host[i] - 0.5 * period) * 1e9), bool(level[i])) for i in changed]

    def check_stall(self, now: float) -> bool:
        """True once when a stream (any source: each laser, the DAQ) has sent nothing for
        ``stall_s`` while the others may go on: a new stall begins."""
        silent = {source for source, last in self._last_by_source.items()
                  if now - last >= self.settings.stall_s}
        new = silent - self.health.stalled_sources
        if not new:
            return False
        self.health.stall_detected_after_s = max(now - self._last_by_source[s] for s in new)
        self.health.stalled_sources |= new
        self.health.stalled = True
        self.health.stalls += len(new)
        return True

    def held_stamps(self) -> int:
        """Stamps held after their predecessor instead of stepping back, over every stream."""
        return sum(m.held for m in self._monotonic.values())

    def rate_hz(self, now: float) -> float:
        """Samples per second and source over the last second."""
        recent = sum(n for t, n in self._arrivals if t >= now - 1.0)
        return float(recent) / max(1, len(self.sync))

    def clock_figures(self) -> dict[str, float]:
        """Each source's clock estimate (offset, drift), for /diagnostics."""
        out = {}
        for source, sync in self.sync.items():
            out[f"{source}_clock_offset_ms"] = 1e3 * sync.estimate.offset_s
            out[f"{source}_clock_drift_ppm"] = sync.estimate.drift_ppm
            # restarted from data that came too early for it: stale data at start, stamps
            # stepped back once
            out[f"{source}_clock_restarts"] = float(sync.restarts)
        for source, timing in self.timing.items():
            events = timing.events
            out[f"{source}_gaps"] = float(events.gaps)
            out[f"{source}_gap_samples"] = float(events.gap_samples)
            out[f"{source}_byte_losses"] = float(events.losses)
            out[f"{source}_excess_samples"] = float(events.excess_samples)
            out[f"{source}_count_restarts"] = float(events.restarts)
        return out
