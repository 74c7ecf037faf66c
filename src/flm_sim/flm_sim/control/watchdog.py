"""The vibration controller's own watchdogs: when it stops correcting and lets the hub fall
back to the plain move. Pure (no rclpy, no clock: times are given).

It stops (latched until the next move) when the correction it would command passes
``max_correction_rad``, and when a laser reads NaN or out of range (REP-117's specials) or its
samples stop coming for ``stall_s``, unless the gains can do without that laser
(``one_laser``: the observer of the other laser and the hub, flm_sim.control.lqg_step). Then
the laser is ``lost`` and the control goes on without it, until a good sample of it comes
back; only both lost stop it. Stopped, it streams nothing more: hub_driver (and the twin) fall
back after two periods without a setpoint, and blend the correction out
(flm_common.setpoint_stream). The reason, and each laser lost or back, is on the controller's
/diagnostics and in the bag.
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
    #: go on with one laser lost (the gains have the other's observer); else a lost laser stops
    one_laser: bool = False

    def __post_init__(self) -> None:
        for name in ("max_correction_rad", "period_s", "stall_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be > 0, got {value}")


class Watchdog:
    """One move's watchdog: check each sample and correction; the first reason to stop
    latches, a lost laser is ``lost`` until it reads well again."""

    def __init__(self, rules: WatchdogRules) -> None:
        self.rules = rules
        self.reason: str | None = None
        #: the lasers lost now, with why
        self.lost: dict[str, str] = {}
        #: the losses and returns since the caller last took them (its log's lines)
        self.events: list[str] = []

    def reset(self) -> None:
        """A new move."""
        self.reason = None
        self.lost.clear()
        self.events.clear()

    def check_lasers(self, now: float, tip_range: float, mid_range: float,
                     tip_age_s: float = 0.0, mid_age_s: float = 0.0) -> str | None:
        """The reason to stop at ``now`` (None: go on, without the lasers in :attr:`lost`),
        from the lasers' last ranges [m] and how old they are [s]: before the step, which must
        not see them if they are bad."""
        return (self.check_laser(now, "laser/tip", tip_range, tip_age_s)
                or self.check_laser(now, "laser/mid", mid_range, mid_age_s))

    def check_laser(self, now: float, name: str, value: float, age_s: float = 0.0) -> str | None:
        """:meth:`check_lasers` for one laser (``name``) as its sample ``value`` comes: a good
        one brings a lost laser back."""
        if self.reason is not None:
            return self.reason
        if math.isnan(value):
            return self._bad(now, name, f"{name} reads NaN (sensor error) at {now:.3f} s")
        if math.isinf(value):
            return self._bad(now, name, f"{name} reads {'below' if value < 0 else 'above'} its "
                                        f"range at {now:.3f} s")
        if age_s > self.rules.stall_s:
            return self.check_stall(now, name, age_s)
        if self.lost.pop(name, None) is not None:
            self.events.append(f"{name} back at {now:.3f} s: controlling on both lasers again")
        return None

    def check_stall(self, now: float, name: str, age_s: float) -> str | None:
        """The reason to stop at ``now`` (None: go on) when laser ``name``'s newest sample is
        ``age_s`` old (against the other laser's newest); never brings it back."""
        if self.reason is None and age_s > self.rules.stall_s:
            return self._bad(now, name, f"{name} stalled: no sample for {age_s * 1e3:.1f} ms "
                                        f"at {now:.3f} s")
        return self.reason

    def _bad(self, now: float, name: str, why: str) -> str | None:
        if not self.rules.one_laser:
            self.reason = why
            return why
        if name not in self.lost:
            self.lost[name] = why
            if len(self.lost) == 1:
                other = "laser/mid" if name == "laser/tip" else "laser/tip"
                self.events.append(f"{why}: controlling on {other} and the hub alone")
        if len(self.lost) == 2:
            self.reason = f"both lasers lost ({'; '.join(self.lost.values())})"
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
