"""The 3-4-5 polynomial hub move of the paper (eq. 3-4), shared by hub_driver and the twin.

phi(t) = phi0 + d * (10 s^3 - 15 s^4 + 6 s^5), s = t / T, with zero rate and acceleration at both
ends. Before the move the hub holds phi0; after it, phi0 + d.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from flm_common.arrays import FloatArray

__all__ = ["PEAK_ACCEL_FACTOR", "PEAK_RATE_FACTOR", "Move345"]

#: Peak |rate| of the move in units of |d| / T, reached at s = 1/2.
PEAK_RATE_FACTOR = 1.875
#: Peak |acceleration| in units of |d| / T^2, reached at s = (3 -+ sqrt 3) / 6.
PEAK_ACCEL_FACTOR = 10.0 / math.sqrt(3.0)



@dataclass(frozen=True)
class Move345:
    """A 3-4-5 move from ``start`` by ``delta`` [rad] in ``duration`` [s], starting at t = 0."""

    start: float
    delta: float
    duration: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start) and math.isfinite(self.delta)):
            raise ValueError("move start and delta must be finite")
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise ValueError(f"move duration must be finite and > 0 s, got {self.duration}")

    @classmethod
    def to_target(cls, start: float, target: float, duration: float) -> Move345:
        """The move from ``start`` to ``target`` in ``duration``."""
        return cls(start=start, delta=target - start, duration=duration)

    @property
    def target(self) -> float:
        """The target angle [rad]."""
        return self.start + self.delta

    @property
    def peak_rate(self) -> float:
        """Largest |rate| during the move [rad/s]."""
        return PEAK_RATE_FACTOR * abs(self.delta) / self.duration

    @property
    def peak_accel(self) -> float:
        """Largest |acceleration| during the move [rad/s^2]."""
        return PEAK_ACCEL_FACTOR * abs(self.delta) / self.duration**2

    def sample(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Angle [rad], rate [rad/s] and acceleration [rad/s^2] at times ``t`` [s] (any shape)."""
        tt = np.asarray(t, dtype=float)
        s = np.clip(tt / self.duration, 0.0, 1.0)
        inside = (tt > 0.0) & (tt < self.duration)
        d, T = self.delta, self.duration
        pos = self.start + d * s**3 * (10.0 + s * (-15.0 + 6.0 * s))
        rate = np.where(inside, d / T * 30.0 * s**2 * (1.0 - s) ** 2, 0.0)
        acc = np.where(inside, d / T**2 * 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s), 0.0)
        return pos, rate, acc

    def at(self, t: float) -> tuple[float, float, float]:
        """Scalar form of :meth:`sample`, cheap enough for a control loop."""
        d, T = self.delta, self.duration
        if t <= 0.0:
            return self.start, 0.0, 0.0
        if t >= T:
            return self.start + d, 0.0, 0.0
        s = t / T
        return (self.start + d * s**3 * (10.0 + s * (-15.0 + 6.0 * s)),
                d / T * 30.0 * s**2 * (1.0 - s) ** 2,
                d / T**2 * 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s))
