"""What the vibration_controller node does with what it hears, without ROS: the hub's move
(hub/moving, hub/reference), the encoder (joint_states) and the two lasers in, the setpoints
to stream out, and when to stop. Pure (times are the messages' stamps, in ns).

A move starts when hub/moving rises; its time origin is the stamp of its first hub/reference
(the hub's first setpoint), the same origin hub_driver and the twin count a setpoint's
``time_from_start`` from. Each DAQ sample (both lasers with one stamp), at most once a control
period, is one step for the sample's instant (its stamp plus the lasers' output lag, as the
contract stamps them): the lasers' deflections, the encoder's angle less the move's, and the
move's acceleration and jerk then go to the LQG step, and the setpoint (the move's angle, rate
and acceleration plus the correction) goes out for that instant, stamped with the sample's
stamp. How late each step is taken (``now`` - the instant) is kept: the delivery the design's
latency must cover, against the rig's. It streams through
the move and ``tail_s`` after it, then stops; the watchdogs stop it early
(flm_sim.control.watchdog). With gains that have the one-laser observers, a laser lost (NaN,
out of range, stalled) is stepped without: each sample of the other laser steps alone, and the
lost laser's next good sample brings it back.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Literal

from flm_common.contract import LASER_STANDOFF_M
from flm_sim.control.lqg_step import LqgGains, LqgStep
from flm_sim.control.watchdog import Watchdog, WatchdogRules

__all__ = ["ControlRunner", "OutSetpoint", "RunnerSettings"]

Phase = Literal["idle", "waiting", "controlling", "done", "stopped"]
#: the lasers' topics, in the runner's order (0: tip, 1: mid)
LASERS = ("laser/tip", "laser/mid")
#: a pair's bits with both lasers in
BOTH_LASERS = 0b11


@dataclass(frozen=True)
class RunnerSettings:
    """The runner's settings: the lasers' output lag [s], how long after the move it controls
    [s] (hub_driver's ``stream.tail_s``), the correction's bound [rad], the lasers' stall time
    [s], the hub's control period [s]."""

    laser_lag_s: float = 0.002
    tail_s: float = 1.5
    max_correction_rad: float = math.radians(10.0)
    stall_s: float = 0.05
    #: the hub's control period (hub_driver's control_rate_hz) [s]: its references' grid
    hub_period_s: float = 0.004
    #: the move's and the correction's acceleration together stay within it [rad/s^2] (under
    #: hub_driver's limit, which refuses a setpoint beyond it)
    accel_limit: float = 9.0
    #: a sample stepped this long after its DAQ instant stops the control [s]: the design
    #: assumed a few ms (flm control design --latency-ms), and corrections computed from
    #: samples this stale drive the link instead of damping it (on a host whose load held the
    #: controller's deliveries up by 0.3-0.7 s, the correction grew to 6 deg before the hub's
    #: bound refused it)
    max_age_s: float = 0.025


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
                                               1.0 / gains.rate_hz, self.settings.stall_s,
                                               one_laser=gains.one_laser))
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
        self._pairs: dict[int, list[float]] = {}  # stamp -> [tip, mid, lasers in (bits)]
        self._first_ref_ns: int | None = None  # the present move's first reference
        self._last_ref_ns: int | None = None
        #: each step's lasers' age when it was taken (now - stamp) [s]
        self.ages: deque[float] = deque(maxlen=5000)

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
            self._pairs.clear()
            self._jerk = 0.0
            self.moves += 1
        elif not moving and self.phase in ("waiting", "controlling"):
            self._end_ns = stamp_ns
            if self.phase == "waiting":
                self.phase = "done"

    def on_reference(self, stamp_ns: int, angle: float, rate: float, accel: float) -> None:
        """hub/reference: the move's own setpoint sent at ``stamp_ns``. The hub samples its
        curve on its grid and sends each sample when its cycle runs: the stamps jitter by the
        host's delays, the values do not. So each sample is put back on the grid (the first's
        stamp plus whole periods of the hub's, ``hub_period_s``): extrapolating from a
        jittered stamp put the move's angle off by its rate times the jitter (0.7 mrad at
        0.5 ms), and the jerk off by far more."""
        # a move's first reference is the first after a pause in them (they come only while
        # a move runs): hub/moving may come after it on a loaded host, and the origin taken
        # from a later reference put the move's curve off by its rate times the delay
        if self._last_ref_ns is None or stamp_ns - self._last_ref_ns > 50 * 1_000_000:
            self._first_ref_ns = stamp_ns
        self._last_ref_ns = stamp_ns
        if self.phase == "waiting":
            self._t0_ns = self._first_ref_ns
            self.phase = "controlling"
        if self._t0_ns is None:
            return
        grid = self._slot_of(stamp_ns, angle, rate, accel)
        if self._ref is not None and grid > self._ref[0]:
            self._jerk = (accel - self._ref[3]) / ((grid - self._ref[0]) * 1e-9)
        self._ref = (grid, angle, rate, accel)

    def _slot_of(self, stamp_ns: int, angle: float, rate: float, accel: float) -> int:
        """The grid instant [ns] of a reference sent at ``stamp_ns``: the first's stamp plus
        whole hub periods. Which slot it is, the values tell: the one whose curve, carried on
        from the last reference, they continue (the stamp gives a first guess: a cycle more
        than half a period late, or one after slots the hub dropped, put by its stamp alone
        the curve a period off, the move's rate times 4 ms, and the hub refused the setpoints
        as jumps). At the move's ends, where the slots' values hardly differ, a slot amiss
        costs as little."""
        assert self._t0_ns is not None
        period = round(self.settings.hub_period_s * 1e9)
        guess = self._t0_ns + round((stamp_ns - self._t0_ns) / period) * period
        last = self._ref
        if last is None or last[0] < self._t0_ns or stamp_ns - self._t0_ns < period // 2:
            return guess
        last_ns, a0, v0, acc0 = last
        T = period * 1e-9
        widest = max(1, round((guess - last_ns) / period)) + 2

        def mismatch(n: int) -> float:
            h = n * T
            return (abs(a0 + v0 * h + 0.5 * acc0 * h * h - angle) + T * abs(v0 + acc0 * h - rate)
                    + 0.5 * T * T * abs(acc0 + self._jerk * h - accel))

        best = min(range(1, widest + 1), key=mismatch)
        return last_ns + best * period

    def on_hub_fallback(self, text: str) -> None:
        """The hub fell back to its own curve (hub/result): the corrections no longer act, so
        the model would drift from the link; this move's control ends."""
        if self.phase in ("waiting", "controlling"):
            self._stop(f"the hub fell back ({text})")

    def on_joint(self, stamp_ns: int, position: float, velocity: float) -> None:
        """joint_states: the encoder read at ``stamp_ns``."""
        self._joint = (stamp_ns, position, velocity)

    def on_laser(self, which: int, stamp_ns: int, range_m: float,
                 now_ns: int | None = None) -> list[OutSetpoint]:
        """A laser sample (0: tip, 1: mid) that came at ``now_ns``: the setpoints to stream,
        one per DAQ sample it completes (both lasers of one stamp) on the control period's
        grid, in stamp order. The DAQ delivers its samples in bursts, the two lasers' apart:
        a sample is stepped when its pair is whole, never skipped for its partner's lateness;
        with its partner lost, alone."""
        self._laser[which] = (stamp_ns, range_m)
        if self.phase not in ("waiting", "controlling"):
            if math.isfinite(range_m):
                # a running mean over the last ~100 samples at rest
                n = self._rest_samples[which] = min(self._rest_samples[which] + 1, 100)
                self.rest[which] += (range_m - self.rest[which]) / n
            return []
        if self.phase != "controlling":
            return []
        if self._end_ns is not None and \
                stamp_ns - self._end_ns > self.settings.tail_s * 1e9:
            self.phase = "done"
            return []
        pair = self._pairs.setdefault(stamp_ns, [math.nan, math.nan, 0.0])
        pair[which] = range_m
        pair[2] = float(int(pair[2]) | 1 << which)  # the lasers in: bit 0 tip, bit 1 mid
        other = self._laser[1 - which]
        now = (stamp_ns - (self._t0_ns or stamp_ns)) * 1e-9
        # this laser's sample as it comes; the other's newest lagging this one by stall_s:
        # the other laser has stalled
        was_lost = LASERS[1 - which] in self.watchdog.lost
        reason = self.watchdog.check_laser(now, LASERS[which], range_m) or \
            self.watchdog.check_stall(now, LASERS[1 - which],
                                      (stamp_ns - other[0]) * 1e-9 if other is not None
                                      else 0.0)
        if reason is not None:
            self._stop(reason)
            return []
        lost = self.watchdog.lost
        if LASERS[1 - which] in lost and not was_lost:
            # the samples that waited for it over the stall time are too old to act on: dropped
            # (the gap propagated, as for lost samples), this one stepped alone
            for stamp in [k for k in self._pairs if k < stamp_ns]:
                del self._pairs[stamp]
        # a pair is whole when every laser not lost is in it (both, but for a loss: this runs
        # at 1 kHz)
        needed = BOTH_LASERS if not lost else \
            sum(1 << i for i, name in enumerate(LASERS) if name not in lost)
        out: list[OutSetpoint] = []
        for stamp in sorted(k for k, v in self._pairs.items() if int(v[2]) & needed == needed):
            tip, mid, _ = self._pairs.pop(stamp)
            if self._last_step_ns is not None and \
                    stamp - self._last_step_ns < self.period_ns - 500_000:
                continue  # between two steps of the control period
            # a lost laser's value is none (its bad reading, or its partner's alone)
            tip = math.nan if LASERS[0] in lost or not math.isfinite(tip) else tip
            mid = math.nan if LASERS[1] in lost or not math.isfinite(mid) else mid
            step = self._step(stamp, tip, mid, now_ns)
            if step is not None:
                out.append(step)
            elif self.stopped:
                return out
            # else a sample the move cannot use (before it, or its curve unknown)
        # pairs that will never be whole (a sample lost): dropped once a newer one stepped
        for stamp in [k for k in self._pairs if self._last_step_ns is not None and
                      k < self._last_step_ns]:
            del self._pairs[stamp]
        return out

    # -- the step ----------------------------------------------------------------------------
    def _step(self, stamp_ns: int, tip_m: float, mid_m: float,
              now_ns: int | None) -> OutSetpoint | None:
        assert self._t0_ns is not None and self._ref is not None
        # the step is for the DAQ's sample instant (on the DAQ's even grid: the hub takes the
        # setpoints' times as they are, so they must not jitter with their delivery); how late
        # it is taken is the design's latency (flm control design --latency-ms)
        at_ns = stamp_ns + round(self.settings.laser_lag_s * 1e9)
        if now_ns is not None:
            age = (now_ns - at_ns) * 1e-9
            self.ages.append(age)
            if age > self.settings.max_age_s and at_ns >= (self._t0_ns or at_ns):
                self._stop(f"its samples come {1e3 * age:.1f} ms late (limit "
                           f"{1e3 * self.settings.max_age_s:g} ms) at "
                           f"{(at_ns - (self._t0_ns or at_ns)) * 1e-9:.3f} s")
                return None
        t = (at_ns - self._t0_ns) * 1e-9
        ref_ns, angle, rate, accel = self._ref
        if at_ns < self._t0_ns:
            return None  # a sample from before the move, delivered late: not the move's
        if (self._end_ns is None or at_ns < self._end_ns) and \
                at_ns - ref_ns > 2.5 * self.settings.hub_period_s * 1e9:
            # the move's curve known only up to a reference this old (a loaded host delivers
            # them late): extrapolated, it lags the hub's by the move's rate times the delay
            # and the hub refuses it as a jump; no setpoint until the references catch up
            return None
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
        # the periods since the last step: a lost sample, or one skipped as too late, leaves a
        # gap the hub carried the last correction through
        periods = 1 if self._last_step_ns is None else \
            max(1, round((stamp_ns - self._last_step_ns) / self.period_ns))
        cmd = self.step.step(tip_m - self.rest[0], mid_m - self.rest[1],
                             hub - nominal[0], nominal[2], jerk, self.settings.accel_limit,
                             periods)
        reason = self.watchdog.check_correction(t, cmd.angle)
        if reason is not None:
            self._stop(reason)
            return None
        self._last_step_ns = stamp_ns
        self.steps += 1
        return OutSetpoint(stamp_ns, t, nominal[0] + cmd.angle, nominal[1] + cmd.rate,
                           nominal[2] + cmd.accel)

    @property
    def stopped(self) -> bool:
        """Whether this move's control has stopped (a watchdog, the hub's fallback)."""
        return self.phase == "stopped"

    def _stop(self, reason: str) -> None:
        """The control of this move ends (latched until the next); nothing more streams."""
        self.phase = "stopped"
        self.reason = reason
