"""The vibration controller's own watchdogs: when it stops correcting and lets the hub fall
back to the plain move. Pure (no rclpy, no clock: times are given).

It stops (latched until the next move) when a laser reads NaN or out of range (REP-117's
specials), when a laser's samples stop coming for ``stall_s``, or when the correction it would
command passes ``max_correction_rad``. Then it streams nothing more: hub_driver (and the twin)
fall back after two periods without a setpoint, and blend the correction out
(flm_common.setpoint_stream). The reason is on the controller's /diagnostics and in the bag.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Watchdog", "WatchdogRules"]


@dataclass(frozen=True)
class WatchdogRules:
    """The watchdogs' thresholds."""

    max_correction_rad: float = math.radians(10.0)
    period_s: float = 0.002
    #: a laser without a new sample this long has stalled [s]
    stall_s: float = 0.05

    def __post_init__(self) -> None:
        for name in ("max_correction_rad", "period_s", "stall_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be > 0, got {value}")


class Watchdog:
    """One move's watchdog: :meth:`check` each cycle; the first reason latches."""

    def __init__(self, rules: WatchdogRules) -> None:
        self.rules = rules
        self.reason: str | None = None

    def reset(self) -> None:
        """A new move."""
        self.reason = None

    def check_lasers(self, now: float, tip_range: float, mid_range: float,
                     tip_age_s: float = 0.0, mid_age_s: float = 0.0) -> str | None:
        """The reason to stop at ``now`` (None: go on), from the lasers' last ranges [m] and
        how old they are [s]: before the step, which must not see them if they are bad."""
        return (self.check_laser(now, "laser/tip", tip_range, tip_age_s)
                or self.check_laser(now, "laser/mid", mid_range, mid_age_s))

    def check_laser(self, now: float, name: str, value: float, age_s: float = 0.0) -> str | None:
        """:meth:`check_lasers` for one laser (``name``) as its sample comes."""
        if self.reason is not None:
            return self.reason
        if math.isnan(value):
            self.reason = f"{name} reads NaN (sensor error) at {now:.3f} s"
        elif math.isinf(value):
            self.reason = (f"{name} reads {'below' if value < 0 else 'above'} its range at "
                           f"{now:.3f} s")
        elif age_s > self.rules.stall_s:
            self.reason = f"{name} stalled: no sample for {age_s * 1e3:.1f} ms at {now:.3f} s"
        return self.reason

    def check_correction(self, now: float, correction: float) -> str | None:
        """The reason to stop at ``now`` (None: go on), from the correction the step would
        command [rad]: after the step, before it is streamed."""
        if self.reason is not None:
            return self.reason
        if not math.isfinite(correction) or abs(correction) > self.rules.max_correction_rad:
            self.reason = (f"the correction {math.degrees(correction):.2f} deg passes its bound "
                           f"{math.degrees(self.rules.max_correction_rad):.2f} deg at "
                           f"{now:.3f} s")
        return self.reason
