"""What the vibration_controller node does with what it hears, without ROS: the hub's move
(hub/moving, hub/reference), the encoder (joint_states) and the two lasers in, the setpoints
to stream out, and when to stop. Pure (times are the messages' stamps, in ns).

A move starts when hub/moving rises; its time origin is the stamp of its first hub/reference
(the hub's first setpoint), the same origin hub_driver and the twin count a setpoint's
``time_from_start`` from. Each DAQ sample (both lasers with one stamp), at most once a control
period, is one step: the lasers' deflections, the encoder's angle less the move's, and the
move's acceleration and jerk at the sample's instant (its stamp plus the lasers' output lag, as
the contract stamps them) go to the LQG step, and the setpoint (the move's angle, rate and
acceleration plus the correction) goes out stamped with the sample's stamp. It streams through
the move and ``tail_s`` after it, then stops; the watchdogs stop it early
(flm_sim.control.watchdog).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from flm_common.contract import LASER_STANDOFF_M
from flm_sim.control.lqg_step import LqgGains, LqgStep
from flm_sim.control.watchdog import Watchdog, WatchdogRules

__all__ = ["ControlRunner", "OutSetpoint", "RunnerSettings"]

Phase = Literal["idle", "waiting", "controlling", "done", "stopped"]


@dataclass(frozen=True)
class RunnerSettings:
    """The runner's settings: the lasers' output lag [s], how long after the move it controls
    [s] (hub_driver's ``stream.tail_s``), the correction's bound [rad], the lasers' stall time
    [s]."""

    laser_lag_s: float = 0.002
    tail_s: float = 1.5
    max_correction_rad: float = math.radians(10.0)
    stall_s: float = 0.010


@dataclass(frozen=True)
class OutSetpoint:
    """A setpoint to stream: the laser sample's stamp [ns], the move time it is for [s], the
    hub's angle [rad], rate [rad/s] and acceleration [rad/s^2]."""

    stamp_ns: int
    move_time: float
    angle: float
    rate: float
    accel: float


class ControlRunner:
    """One controller's run over moves; one thread calls it (the node's executor)."""

    def __init__(self, gains: LqgGains, settings: RunnerSettings | None = None) -> None:
        self.settings = settings or RunnerSettings()
        self.step = LqgStep(gains)
        self.period_ns = round(1e9 / gains.rate_hz)
        self.watchdog = Watchdog(WatchdogRules(self.settings.max_correction_rad,
                                               1.0 / gains.rate_hz, self.settings.stall_s))
        self.phase: Phase = "idle"
        self.reason = ""  # why the last move's control stopped early
        self.steps = 0
        self.moves = 0
        self._t0_ns: int | None = None
        self._end_ns: int | None = None  # the move's last setpoint (hub/moving fell)
        self._ref: tuple[int, float, float, float] | None = None  # stamp, angle, rate, accel
        self._jerk = 0.0
        self._joint: tuple[int, float, float] | None = None  # stamp, position, velocity
        self._laser: list[tuple[int, float] | None] = [None, None]  # (stamp, range) tip, mid
        # each laser's range at rest, averaged while no move runs: deflection = range - it (the
        # contract's), so that a laser mounted off its nominal standoff reads 0 at rest
        self.rest = [LASER_STANDOFF_M, LASER_STANDOFF_M]
        self._rest_samples = [0, 0]
        self._last_step_ns: int | None = None

    # -- inputs ----------------------------------------------------------------------------
    def on_moving(self, moving: bool, stamp_ns: int) -> None:
        """hub/moving: a move starts (rising) or its last setpoint went out (falling)."""
        if moving and self.phase not in ("waiting", "controlling"):
            self.phase = "waiting"
            self.reason = ""
            self.step.reset()
            self.watchdog.reset()
            self._t0_ns = self._end_ns = self._ref = None
            self._last_step_ns = None
            self._jerk = 0.0
            self.moves += 1
        elif not moving and self.phase in ("waiting", "controlling"):
            self._end_ns = stamp_ns
            if self.phase == "waiting":
                self.phase = "done"

    def on_reference(self, stamp_ns: int, angle: float, rate: float, accel: float) -> None:
        """hub/reference: the move's own setpoint sent at ``stamp_ns``."""
        if self.phase == "waiting":
            self._t0_ns = stamp_ns
            self.phase = "controlling"
        if self._ref is not None and stamp_ns > self._ref[0]:
            self._jerk = (accel - self._ref[3]) / ((stamp_ns - self._ref[0]) * 1e-9)
        self._ref = (stamp_ns, angle, rate, accel)

    def on_joint(self, stamp_ns: int, position: float, velocity: float) -> None:
        """joint_states: the encoder read at ``stamp_ns``."""
        self._joint = (stamp_ns, position, velocity)

    def on_laser(self, which: int, stamp_ns: int, range_m: float) -> OutSetpoint | None:
        """A laser sample (0: tip, 1: mid): the setpoint to stream, when this sample completes
        a step."""
        self._laser[which] = (stamp_ns, range_m)
        if self.phase not in ("waiting", "controlling"):
            if math.isfinite(range_m):
                # a running mean over the last ~100 samples at rest
                n = self._rest_samples[which] = min(self._rest_samples[which] + 1, 100)
                self.rest[which] += (range_m - self.rest[which]) / n
            return None
        if self.phase != "controlling":
            return None
        other = self._laser[1 - which]
        if self._end_ns is not None and \
                stamp_ns - self._end_ns > self.settings.tail_s * 1e9:
            self.phase = "done"
            return None
        age = (stamp_ns - other[0]) * 1e-9 if other is not None else math.inf
        tip, mid = self._laser
        reason = self.watchdog.check_lasers(
            (stamp_ns - (self._t0_ns or stamp_ns)) * 1e-9,
            tip[1] if tip is not None else math.nan, mid[1] if mid is not None else math.nan,
            age if which == 1 else 0.0, age if which == 0 else 0.0)
        if reason is not None:
            self._stop(reason)
            return None
        if other is None or other[0] != stamp_ns or (
                self._last_step_ns is not None and
                stamp_ns - self._last_step_ns < self.period_ns - 500_000):
            return None  # the sample's other laser has not come yet, or stepped already
        return self._step(stamp_ns)

    # -- the step ----------------------------------------------------------------------------
    def _step(self, stamp_ns: int) -> OutSetpoint | None:
        assert self._t0_ns is not None and self._ref is not None
        tip, mid = self._laser
        assert tip is not None and mid is not None
        at_ns = stamp_ns + round(self.settings.laser_lag_s * 1e9)  # when the DAQ sampled
        t = (at_ns - self._t0_ns) * 1e-9
        ref_ns, angle, rate, accel = self._ref
        jerk = self._jerk
        if self._end_ns is not None and at_ns >= self._end_ns:
            rate = accel = jerk = 0.0  # the hold after the move
        dt = (at_ns - ref_ns) * 1e-9
        nominal = (angle + rate * dt + 0.5 * accel * dt * dt, rate + accel * dt, accel)
        if self._joint is None:
            self._stop("no joint_states from the hub")
            return None
        joint_ns, position, velocity = self._joint
        hub = position + velocity * (at_ns - joint_ns) * 1e-9
        cmd = self.step.step(tip[1] - self.rest[0], mid[1] - self.rest[1],
                             hub - nominal[0], nominal[2], jerk)
        reason = self.watchdog.check_correction(t, cmd.angle)
        if reason is not None:
            self._stop(reason)
            return None
        self._last_step_ns = stamp_ns
        self.steps += 1
        return OutSetpoint(stamp_ns, t, nominal[0] + cmd.angle, nominal[1] + cmd.rate,
                           nominal[2] + cmd.accel)

    def _stop(self, reason: str) -> None:
        """The control of this move ends (latched until the next); nothing more streams."""
        self.phase = "stopped"
        self.reason = reason
