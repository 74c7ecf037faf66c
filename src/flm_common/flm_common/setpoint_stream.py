"""A controller's setpoints streamed into a move (hub/setpoint_stream), one rule set for
hub_driver and the twin: what is accepted, what is refused and counted, and the fall back to
the plain move. Pure: no rclpy, no clock, no threads (tested by property, test_setpoint_stream).

A controlled move is an ordinary move (armed, validated, its trigger raised with its first
setpoint and lowered with its last) whose setpoints a controller may correct during the move
and for ``tail_s`` after it, while the link still rings. Each streamed setpoint is an absolute
hub angle, rate and acceleration for a move time (seconds since the move's first setpoint).
What the hub drives is the move's own curve plus the accepted correction (setpoint - curve),
carried forward as a quadratic (its rate and acceleration) until the next one, as a
position-controlled servo holds a goal.

Refused, counted and never driven: a malformed or non-finite setpoint; one older than
``missed_cycles`` + 1 periods or more than two periods ahead (a cycle the stream wakes runs up
to a period before its slot); one outside the angle, velocity or
acceleration limits; a correction beyond ``max_correction_rad``; a correction that jumps from
the present one by more than the limits allow in a period; anything after a fall back.

Fall back (latched for the move): no accepted setpoint for ``missed_cycles`` periods (the
controller stopped), or none in the move's first ``first_wait_s`` (it never started). The
correction is then blended out by a quintic within the limits, and the move goes on along its
own curve: never a step in the goal.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from flm_common.move_validation import MoveLimits

__all__ = ["MIN_BLEND_S", "REFUSALS", "BlendOut", "Piece", "StreamRules", "StreamState",
           "StreamedSetpoint", "accept", "blend_out", "correction_at", "stream_values"]

#: why a setpoint is refused: the counters' names (diagnostics, docs/hub_driver.md)
REFUSALS = ("malformed", "not_finite", "stale", "early", "angle_limit", "velocity_limit",
            "acceleration_limit", "correction_bound", "jump", "after_fallback", "not_streaming")
#: the shortest blend of a correction back to zero [s]
MIN_BLEND_S = 2.0
#: how far the new correction may jump from the present one [rad], beside what the
#: acceleration limit allows in a period: a controller's consecutive setpoints join within
#: micro-radians
JUMP_TOLERANCE_RAD = 1e-4


@dataclass(frozen=True)
class StreamRules:
    """The stream's limits: the hub's period and limits, the correction's bound, the periods
    without a setpoint that mean the controller stopped, and how long after the move it may
    still correct."""

    period_s: float
    limits: MoveLimits
    max_correction_rad: float = math.radians(10.0)
    missed_cycles: int = 2
    tail_s: float = 1.5
    #: how long the move waits for the controller's first setpoint [s]: it sees the move start
    #: on hub/reference and steps on the next whole DAQ sample (on the emulated rig 5-30 ms
    #: later); the move's first 0.1 s turn the hub by 0.9 % of its angle
    first_wait_s: float = 0.1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period_s) and self.period_s > 0.0):
            raise ValueError(f"period_s must be > 0, got {self.period_s}")
        if not (math.isfinite(self.max_correction_rad) and self.max_correction_rad > 0.0):
            raise ValueError("max_correction_rad must be > 0")
        if self.missed_cycles < 1:
            raise ValueError("missed_cycles must be >= 1")
        for name in ("tail_s", "first_wait_s"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0.0):
                raise ValueError(f"{name} must be >= 0")


@dataclass(frozen=True)
class StreamedSetpoint:
    """One setpoint of the stream: the hub's angle [rad], rate [rad/s] and acceleration
    [rad/s^2] from move time ``move_time`` [s] on."""

    move_time: float
    angle: float
    rate: float
    accel: float
    #: the header stamp: the laser sample it was computed from [ns] (0: not known)
    stamp_ns: int = 0


@dataclass(frozen=True)
class Piece:
    """A correction from move time ``t`` on: angle + rate tau + accel tau^2 / 2."""

    t: float
    angle: float
    rate: float
    accel: float

    def at(self, t: float) -> tuple[float, float, float]:
        """The correction's angle, rate and acceleration at move time ``t``."""
        tau = t - self.t
        return (self.angle + self.rate * tau + 0.5 * self.accel * tau * tau,
                self.rate + self.accel * tau, self.accel)


@dataclass(frozen=True)
class BlendOut:
    """The correction's way back to zero after a fall back: a quintic from (angle, rate, 0) at
    move time ``t`` to (0, 0, 0) at ``t + duration``."""

    t: float
    angle: float
    rate: float
    duration: float

    def at(self, t: float) -> tuple[float, float, float]:
        """The correction's angle, rate and acceleration at move time ``t``."""
        if t >= self.t + self.duration:
            return 0.0, 0.0, 0.0
        s = max(0.0, t - self.t)
        # p(s) = a0 + a1 s + a3 s^3 + a4 s^4 + a5 s^5 with p(T) = p'(T) = p''(T) = 0, p''(0) = 0
        a0, a1, _, a3, a4, a5 = self.coefficients()
        return (a0 + a1 * s + a3 * s**3 + a4 * s**4 + a5 * s**5,
                a1 + 3 * a3 * s**2 + 4 * a4 * s**3 + 5 * a5 * s**4,
                6 * a3 * s + 12 * a4 * s**2 + 20 * a5 * s**3)

    @property
    def end(self) -> float:
        """The move time the correction is gone."""
        return self.t + self.duration

    def coefficients(self) -> list[float]:
        """The blend as polynomial coefficients in (t - self.t), lowest power first."""
        T = self.duration
        a0, a1 = self.angle, self.rate
        return [a0, a1, 0.0, (-10.0 * a0 - 6.0 * a1 * T) / T**3,
                (15.0 * a0 + 8.0 * a1 * T) / T**4, (-6.0 * a0 - 3.0 * a1 * T) / T**5]


def blend_out(t: float, angle: float, rate: float, limits: MoveLimits) -> BlendOut:
    """The blend of a correction (``angle``, ``rate`` at move time ``t``) to zero that stays
    within half the limits' acceleration and velocity (added to the move's own, which keeps
    the other half), and lasts at least :data:`MIN_BLEND_S`: slow against the link's modes, so
    that taking the correction back does not ring the link again (a 0.1 s blend of 0.04 deg
    left 3.5 mm of ringing on the twin)."""
    a_max = 0.5 * limits.max_acceleration
    v_max = 0.5 * limits.max_velocity
    # the quintic's peak acceleration is at most 5.8 |angle| / T^2 + 3.3 |rate| / T, its peak
    # velocity 1.9 |angle| / T + |rate|
    duration = max(MIN_BLEND_S, math.sqrt(11.6 * abs(angle) / a_max), 6.6 * abs(rate) / a_max,
                   3.8 * abs(angle) / max(v_max - abs(rate), 1e-3 * v_max))
    return BlendOut(t, angle, rate, duration)


@dataclass(frozen=True)
class StreamState:
    """The stream of one controlled move: the correction in force, the fall back, the counts."""

    piece: Piece | None = None
    accepted_at: float = 0.0  # the move time the last setpoint was accepted at
    fallback: str | None = None
    blend: BlendOut | None = None
    accepted: int = 0
    refused: tuple[tuple[str, int], ...] = ()
    #: the hub's cycles run without a new setpoint (-1: one came since the last cycle)
    idle_cycles: int = 0

    def refused_count(self, reason: str | None = None) -> int:
        """Setpoints refused (for ``reason``, or all)."""
        return sum(n for r, n in self.refused if reason is None or r == reason)

    def _refuse(self, reason: str) -> StreamState:
        counts = dict(self.refused)
        counts[reason] = counts.get(reason, 0) + 1
        return dataclasses.replace(self, refused=tuple(sorted(counts.items())))


def correction_at(rules: StreamRules, state: StreamState, t: float,
                  cycle: bool = True) -> tuple[StreamState, tuple[float, float, float],
                                               str | None]:
    """The correction to drive at move time ``t``, and the fall back's reason if it falls
    back now; ``cycle``: ``t`` is one of the hub's cycles (the stopped stream is counted in
    cycles the hub ran, so that a hub held up for a while does not blame the controller for
    its own lost slots). The move's first ``first_wait_s`` wait for the controller's first
    setpoint, driving none."""
    if state.blend is not None:
        return state, state.blend.at(t), None
    if state.fallback is not None:
        return state, (0.0, 0.0, 0.0), None
    if cycle:
        state = dataclasses.replace(state, idle_cycles=state.idle_cycles + 1)
    if state.piece is None:
        late = t > rules.first_wait_s + 1e-9
    else:
        late = state.idle_cycles >= rules.missed_cycles
    if late:
        reason = (f"the controller's setpoints stopped for {rules.missed_cycles} cycles"
                  if state.piece is not None else
                  f"no setpoint from the controller in the move's first "
                  f"{rules.first_wait_s * 1e3:g} ms")
        now = state.piece.at(t) if state.piece is not None else (0.0, 0.0, 0.0)
        blend = blend_out(t, now[0], now[1], rules.limits)
        return (dataclasses.replace(state, fallback=reason, blend=blend), blend.at(t),
                reason)
    return state, (state.piece.at(t) if state.piece is not None else (0.0, 0.0, 0.0)), None


def accept(rules: StreamRules, state: StreamState, setpoint: StreamedSetpoint,
           curve: tuple[float, float, float], now: float) -> tuple[StreamState, str | None]:
    """Take ``setpoint`` at move time ``now``, given the move's own ``curve`` (angle, rate,
    acceleration) at the setpoint's time: the new state and None, or the unchanged state (with
    the refusal counted) and the refusal's reason (one of :data:`REFUSALS`)."""
    lim = rules.limits
    sp = setpoint
    values = (sp.move_time, sp.angle, sp.rate, sp.accel)
    if state.fallback is not None:
        return state._refuse("after_fallback"), "after_fallback"
    if not all(math.isfinite(v) for v in values):
        return state._refuse("not_finite"), "not_finite"
    if sp.move_time < now - (rules.missed_cycles + 1) * rules.period_s:
        return state._refuse("stale"), "stale"
    if state.piece is not None and sp.move_time < state.piece.t:
        return state._refuse("stale"), "stale"  # older than the one in force: out of order
    if sp.move_time > now + 2.0 * rules.period_s:
        return state._refuse("early"), "early"
    if not lim.min_position <= sp.angle <= lim.max_position:
        return state._refuse("angle_limit"), "angle_limit"
    if abs(sp.rate) > lim.max_velocity:
        return state._refuse("velocity_limit"), "velocity_limit"
    if abs(sp.accel) > lim.max_acceleration:
        return state._refuse("acceleration_limit"), "acceleration_limit"
    piece = Piece(sp.move_time, sp.angle - curve[0], sp.rate - curve[1], sp.accel - curve[2])
    if abs(piece.angle) > rules.max_correction_rad:
        return state._refuse("correction_bound"), "correction_bound"
    # the new correction against the one in force, at the instant the new one starts from (a
    # controller's consecutive setpoints join there; later they part by their accelerations)
    present = state.piece.at(sp.move_time) if state.piece is not None else (0.0, 0.0, 0.0)
    new = (piece.angle, piece.rate)
    if abs(new[0] - present[0]) > JUMP_TOLERANCE_RAD + \
            0.5 * lim.max_acceleration * rules.period_s**2 or \
            abs(new[1] - present[1]) > lim.max_acceleration * rules.period_s:
        return state._refuse("jump"), "jump"
    return dataclasses.replace(state, piece=piece, accepted_at=now,
                               accepted=state.accepted + 1, idle_cycles=-1), None


def stream_values(active: StreamState | None,
                  last: StreamState | None) -> dict[str, object]:
    """What /diagnostics says of the controlled moves: whether one runs, the last one's
    setpoints taken and refused, and its fall back."""
    state = active if active is not None else last
    if state is None:
        return {"controlled_move": "none yet"}
    return {"controlled_move": "running" if active is not None else "ended",
            "controlled_setpoints_taken": state.accepted,
            "controlled_setpoints_refused": ", ".join(f"{r} {n}" for r, n in state.refused)
            or "none",
            "controller_fallback": state.fallback or "none"}
