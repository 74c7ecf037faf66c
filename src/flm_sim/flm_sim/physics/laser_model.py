"""What the two opto-NCDT 1402 lasers and the DAQ make of the link's deflection.

The ILD1402-100 measures 50-150 mm; it sits on the rigid sensor arm at its mid-range from the
undeflected link (the contract's standoff), so range = standoff + deflection. It updates
internally at 1.5 kHz and its output lags the event by about 4 cycles (~2 ms); the DAQ samples
that output at 1 kHz. Every effect can be switched off for clean studies. Pure: no rclpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flm_common.arrays import FloatArray
from flm_common.contract import LASER_MAX_RANGE_M, LASER_MIN_RANGE_M, LASER_STANDOFF_M

__all__ = ["LaserModel"]


@dataclass(frozen=True)
class LaserModel:
    """An ILD1402 as the twin sees it: its range, update rate, noise and quantization."""

    standoff_m: float = LASER_STANDOFF_M
    min_range_m: float = LASER_MIN_RANGE_M
    max_range_m: float = LASER_MAX_RANGE_M
    #: internal measuring rate [Hz]; 0 samples the deflection at the DAQ's instants
    update_rate_hz: float = 1500.0
    #: output lag behind the measured event [s]
    lag_s: float = 0.002
    #: white noise, one standard deviation [m] (10 um with 64-value averaging; 12-50 unaveraged)
    noise_m: float = 12e-6
    #: output resolution [m]; 0 = continuous
    resolution_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("standoff_m", "min_range_m", "max_range_m"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0.0):
                raise ValueError(f"laser {name} must be finite and > 0")
        if not self.min_range_m < self.standoff_m < self.max_range_m:
            raise ValueError("laser standoff must lie inside the measuring range")
        for name in ("update_rate_hz", "lag_s", "noise_m", "resolution_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"laser {name} must be finite and >= 0, got {value}")

    def measurement_times(self, sample_times: FloatArray) -> FloatArray:
        """When the value the DAQ reads at each of ``sample_times`` was measured."""
        t = np.asarray(sample_times, dtype=float) - self.lag_s
        if self.update_rate_hz > 0.0:
            # the last internal update at or before t (a small guard for float rounding)
            t = np.floor(t * self.update_rate_hz + 1e-9) / self.update_rate_hz
        return t

    def ranges(self, deflection: FloatArray, rng: np.random.Generator | None) -> FloatArray:
        """Ranges [m] for deflections [m] at the measurement times, REP-117 outside the range:
        -inf too near, +inf too far."""
        r = self.standoff_m + np.asarray(deflection, dtype=float)
        if self.noise_m > 0.0 and rng is not None:
            r = r + rng.normal(0.0, self.noise_m, size=r.shape)
        if self.resolution_m > 0.0:
            r = np.round(r / self.resolution_m) * self.resolution_m
        return np.where(r < self.min_range_m, -np.inf, np.where(r > self.max_range_m, np.inf, r))
