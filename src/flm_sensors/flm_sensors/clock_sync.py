"""A device's sample clock mapped onto the host's (ROS) clock: robust offset and drift, no
jumps. Pure.

Each block of samples reaches the host some time after its device time: a fixed latency plus
USB and scheduling jitter, never less than the fixed part. So the lower envelope of
(host receipt time - device time) is the clock offset plus that fixed latency, free of the
jitter. Per second of device time the minimum is kept; a least-squares line through the last
``window_s`` seconds of minima gives offset and drift (the device clock's rate error). The
published mapping is continuous and piecewise linear: at each new estimate it keeps its present
value and changes only its slope, so that it meets the estimate ``converge_s`` later; the slope
correction is bounded by ``max_slew`` so a wild estimate cannot bend it. Stamps therefore do not
step, and follow the device clock's drift (hours-long runs do not wander). The fitted drift is
bounded by ``max_drift`` (300 ppm; a crystal is within 100 ppm): a host loaded in the first
seconds raises those seconds' minima, and a line through three or four of them once said the
device ran 0.56 % slow, bending the stamps' spacing that much for seconds.

One exception: a sample that reaches the host earlier than the mapping says it was taken
proves the mapping late. By less than ``restart_s`` that is the slow correction's to fix; by
more, the estimate was made from stale data (a device's buffer filled while nobody read the
port, delivered at open), so the estimate restarts from that sample, as at the start: the
stamps step back once, instead of being wrong by that much for ``(error / max_slew)`` seconds.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

__all__ = ["ClockEstimate", "ClockSync"]


@dataclass
class ClockEstimate:
    """The device clock against host time: offset, drift and the bins it rests on."""

    offset_s: float  # host - device at the last update, latency included
    drift_ppm: float  # the device clock's rate error as seen by the host
    bins: int  # seconds of minima behind the estimate


class ClockSync:
    """Device time to host time by a robust line through the least-delayed pair of each bin (a
    sample arrives late, never early)."""

    def __init__(self, bin_s: float = 1.0, window_s: float = 60.0, converge_s: float = 5.0,
                 max_slew: float = 500e-6, restart_s: float = 5e-3,
                 max_drift: float = 300e-6) -> None:
        self.bin_s = bin_s
        self.max_drift = max_drift
        self.restart_s = restart_s
        self.restarts = 0  # estimates restarted from a sample that came too early for them
        self.window = max(2, int(window_s / bin_s))
        self.converge_s = converge_s
        self.max_slew = max_slew
        self._bins: deque[tuple[float, float]] = deque(maxlen=self.window)
        self._bin_start: float | None = None
        self._bin_min = math.inf
        self._bin_time = 0.0
        # the published mapping: host = device + offset0 + slope * (device - t0)
        self._t0: float | None = None
        self._offset0 = 0.0
        self._slope = 0.0
        self._last_device: float | None = None
        self.estimate = ClockEstimate(0.0, 0.0, 0)

    @property
    def observed(self) -> bool:
        """Whether any pair has been observed (the mapping exists)."""
        return self._t0 is not None

    def observe(self, device_s: float, host_s: float) -> None:
        """One pair: the device time of the newest sample in a block, and when the host got it."""
        offset = host_s - device_s
        # how much earlier this arrived than the mapping allows (> 0: the mapping is late)
        early = self.map(device_s) - device_s - offset if self._t0 is not None else 0.0
        if early > self.restart_s:
            # arrived well before the mapping says it was taken: the estimate came from stale
            # data; start over from here
            self._bins.clear()
            self._t0 = None
            self._slope = 0.0
            self._bin_min = math.inf
            self.restarts += 1
        if self._t0 is None:
            self._t0, self._offset0 = device_s, offset
            self._bin_start = device_s
        elif early > 0.0 and len(self._bins) == 0 and self._t0 is not None:
            # before the first estimate the lower envelope only moves down: follow it at once
            self._offset0 = offset - self._slope * (device_s - self._t0)
        if offset < self._bin_min:
            self._bin_min, self._bin_time = offset, device_s
        assert self._bin_start is not None  # set with the first pair
        if device_s - self._bin_start >= self.bin_s:
            self._bins.append((self._bin_time, self._bin_min))
            self._bin_start = device_s
            self._bin_min = math.inf
            # continuous where the old mapping's last stamps end
            self._update(self._last_device if self._last_device is not None else device_s)
        self._last_device = device_s

    def _update(self, now: float) -> None:
        times = np.array([t for t, _ in self._bins])
        mins = np.array([m for _, m in self._bins])
        if len(times) >= 3:
            slope, intercept = np.polyfit(times - times[-1], mins, 1)
            if abs(slope) > self.max_drift:
                # no crystal drifts so: the line through these minima (at its centroid) with
                # the largest drift one could
                slope = math.copysign(self.max_drift, slope)
                centre = float((times - times[-1]).mean())
                intercept = float(mins.mean()) - slope * centre
        else:
            slope, intercept = 0.0, float(mins.min())
        target_now = intercept + slope * (now - times[-1])
        assert self._t0 is not None  # bins exist only once the first pair set it
        current_now = self._offset0 + self._slope * (now - self._t0)
        correction = (target_now - current_now) / self.converge_s
        correction = max(-self.max_slew, min(self.max_slew, correction))
        self._t0, self._offset0 = now, current_now
        self._slope = float(slope) + correction
        self.estimate = ClockEstimate(float(target_now), 1e6 * float(slope), len(times))

    def map(self, device_s: float | np.ndarray) -> float | np.ndarray:
        """Host time [s] of device time(s)."""
        if self._t0 is None:
            raise ValueError("no observation yet")
        return device_s + self._offset0 + self._slope * (device_s - self._t0)
