"""A controller's setpoints streamed into a move (hub/setpoint_stream), one rule set for
hub_driver and the twin: what is accepted, what is refused and counted, and the fall back to
the plain move. Pure: no rclpy, no clock, no threads (tested by property, test_setpoint_stream).

A controlled move is an ordinary move (armed, validated, its trigger raised with its first
setpoint and lowered with its last) whose setpoints a controller may correct during the move
and for ``tail_s`` after it, while the link still rings. Each streamed setpoint is an absolute
hub angle, rate and acceleration for a move time (seconds since the move's first setpoint).
What the hub drives is the move's own curve plus the accepted correction (setpoint - curve),
carried forward as a quadratic (its rate and acceleration) until the next one, for at most
``missed_cycles`` + 1 periods (then held), as a position-controlled servo holds a goal.

Refused, counted and never driven: a malformed or non-finite setpoint; one older than
``missed_cycles`` + 1 periods or more than two periods ahead; one outside the angle, velocity
or acceleration limits; a correction that could pass ``max_correction_rad`` (where it is, where
its quadratic carries it, or where a fall back's brake would stop it); a correction that jumps
from the present one by more than the limits allow in a period; anything after a fall back.
So the correction driven never passes its bound, whatever streams and however late the hub's
cycles run (tested by property).

Fall back (latched for the move): no accepted setpoint for ``missed_cycles`` periods (the
controller stopped), or none in the move's first ``first_wait_s`` (it never started). The
correction is then braked to rest and taken back to zero within half the limits
(:class:`BlendOut`), and the move goes on along its own curve: never a step in the goal.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from flm_common.move_validation import MoveLimits

__all__ = ["MIN_BLEND_S", "REFUSALS", "BlendOut", "Piece", "StreamRules", "StreamState",
           "StreamedSetpoint", "accept", "blend_out", "brake_distance", "carried",
           "correction_at", "counts_text", "end_window", "hold_s", "reach", "stream_values"]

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


#: the 3-4-5 polynomial's peak rate and acceleration per unit of its height and duration: a
#: ramp P(x) = 10 x^3 - 15 x^4 + 6 x^5 of height h over T peaks at 1.875 h / T and
#: 5.774 h / T^2 (at x = 1/2 and x = 1/2 -+ sqrt(3)/6)
_PEAK_RATE = 1.875
_PEAK_ACCEL = 5.7735
#: the brake's rate falls as v (1 - 3 x^2 + 2 x^3) (no step in the acceleration at either
#: end; the angle stays a quartic, which the twin's quintic pieces hold); its deceleration
#: peaks at 1.5 v / T
_BRAKE_DECEL = 1.5


def _ramp(x: float) -> tuple[float, float, float]:
    """The 3-4-5 ramp and its first two derivatives at x in [0, 1]."""
    x = min(max(x, 0.0), 1.0)
    return (x**3 * (10.0 - 15.0 * x + 6.0 * x * x), 30.0 * x * x * (1.0 - x) ** 2,
            60.0 * x * (1.0 - x) * (1.0 - 2.0 * x))


@dataclass(frozen=True)
class BlendOut:
    """The correction's way back to zero after a fall back, from (``angle``, ``rate``) at move
    time ``t``, in two phases within half the limits: the correction's rate braked to rest
    along a cubic (``brake_s``; it travels ``rate * brake_s / 2`` on), then
    the correction taken back to zero by a 3-4-5 move (``return_s``). Never further from zero
    than :attr:`peak`: a single quintic from a moving correction overshoots by a fraction of
    rate x duration (0.2 rad/s over 2 s took 9 deg to 12.3 deg)."""

    t: float
    angle: float
    rate: float
    brake_s: float
    return_s: float

    @property
    def stop(self) -> float:
        """Where the brake brings the correction to rest [rad]."""
        return self.angle + 0.5 * self.rate * self.brake_s

    @property
    def peak(self) -> float:
        """The largest |correction| the blend drives [rad] (both phases are monotonic)."""
        return max(abs(self.angle), abs(self.stop))

    @property
    def duration(self) -> float:
        """The blend's length [s]."""
        return self.brake_s + self.return_s

    @property
    def end(self) -> float:
        """The move time the correction is gone."""
        return self.t + self.duration

    def at(self, t: float) -> tuple[float, float, float]:
        """The correction's angle, rate and acceleration at move time ``t``."""
        s = max(0.0, t - self.t)
        if s < self.brake_s:
            x = s / self.brake_s
            return (self.angle + self.rate * self.brake_s * (x - x**3 + 0.5 * x**4),
                    self.rate * (1.0 - 3.0 * x * x + 2.0 * x**3),
                    self.rate * 6.0 * x * (x - 1.0) / self.brake_s)
        if s >= self.duration:
            return 0.0, 0.0, 0.0
        p, dp, ddp = _ramp((s - self.brake_s) / self.return_s)
        h = -self.stop
        return (self.stop + h * p, h * dp / self.return_s, h * ddp / self.return_s**2)

    def pieces(self) -> list[tuple[float, list[float], float]]:
        """The blend as polynomials: (move time, coefficients in the time since it, lowest
        power first, duration) for each phase."""
        T1, T2, v, h = self.brake_s, self.return_s, self.rate, -self.stop
        out = []
        if T1 > 0.0:
            out.append((self.t, [self.angle, v, 0.0, -v / T1**2, 0.5 * v / T1**3], T1))
        out.append((self.t + T1, [self.stop, 0.0, 0.0, 10.0 * h / T2**3, -15.0 * h / T2**4,
                                  6.0 * h / T2**5], T2))
        return out


def brake_distance(rate: float, limits: MoveLimits) -> float:
    """How far a correction moving at ``rate`` travels on while :func:`blend_out` brakes it
    [rad, signed]."""
    return 0.5 * rate * _BRAKE_DECEL * abs(rate) / (0.5 * limits.max_acceleration)


def blend_out(t: float, angle: float, rate: float, limits: MoveLimits) -> BlendOut:
    """The blend of a correction (``angle``, ``rate`` at move time ``t``) to zero that stays
    within half the limits' acceleration and velocity (added to the move's own, which keeps
    the other half): the brake as short as the acceleration allows, the return at least
    :data:`MIN_BLEND_S`, slow against the link's modes, so that taking the correction back
    does not ring the link again (a 0.1 s blend of 0.04 deg left 3.5 mm of ringing on the
    twin)."""
    a_max = 0.5 * limits.max_acceleration
    v_max = 0.5 * limits.max_velocity
    brake = _BRAKE_DECEL * abs(rate) / a_max
    h = abs(angle + 0.5 * rate * brake)
    back = max(MIN_BLEND_S, math.sqrt(_PEAK_ACCEL * h / a_max), _PEAK_RATE * h / v_max)
    return BlendOut(t, angle, rate, brake, back)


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


def counts_text(state: StreamState) -> str:
    """What the stream of a move came to, as the hub's words for its end or fall back say it:
    "1249 setpoints taken, 3 refused (stale 2, jump 1)"."""
    refused = state.refused_count()
    why = f" ({', '.join(f'{r} {n}' for r, n in state.refused)})" if refused else ""
    return f"{state.accepted} setpoints taken, {refused} refused{why}"


def hold_s(rules: StreamRules) -> float:
    """How long after it is accepted a setpoint's quadratic is carried forward [s]: the
    periods after which a stopped stream falls back, and one more; a hub held up longer (its
    lost cycles are not the controller's) holds the correction where that leaves it."""
    return (rules.missed_cycles + 1) * rules.period_s


def carried(rules: StreamRules, state: StreamState, t: float) -> tuple[float, float, float]:
    """The accepted correction at move time ``t``: its quadratic up to :func:`hold_s` after it
    was accepted, then held (zero before the first)."""
    piece = state.piece
    if piece is None:
        return 0.0, 0.0, 0.0
    until = state.accepted_at + hold_s(rules)
    if t <= until:
        return piece.at(t)
    return piece.at(until)[0], 0.0, 0.0


def reach(rules: StreamRules, piece: Piece, until: float) -> float:
    """The furthest from zero [rad] a correction carried as ``piece`` up to move time
    ``until`` can be driven, its blend's brake included, if the hub falls back at any instant
    on the way: the brake's stop c + k v |v| is extreme where the rate is zero or at either
    end (its derivative is v (1 + 2 k a sign(v)), zero only with v)."""
    instants = [piece.t, max(piece.t, until)]
    if piece.accel != 0.0:
        vertex = piece.t - piece.rate / piece.accel
        if piece.t < vertex < until:
            instants.append(vertex)
    worst = 0.0
    for t in instants:
        angle, rate, _ = piece.at(t)
        worst = max(worst, abs(angle), abs(angle + brake_distance(rate, rules.limits)))
    return worst


def end_window(rules: StreamRules, state: StreamState, t: float) -> StreamState:
    """The controlled window over at move time ``t``: the correction in force blended out."""
    now = carried(rules, state, t)
    return dataclasses.replace(state, blend=blend_out(t, now[0], now[1], rules.limits))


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
        now = carried(rules, state, t)
        blend = blend_out(t, now[0], now[1], rules.limits)
        return (dataclasses.replace(state, fallback=reason, blend=blend), blend.at(t),
                reason)
    return state, carried(rules, state, t), None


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
    # the bound holds for whatever the hub then drives: the quadratic as far as it is carried,
    # and the brake of a fall back at any instant on the way
    if reach(rules, piece, now + hold_s(rules)) > rules.max_correction_rad:
        return state._refuse("correction_bound"), "correction_bound"
    # the new correction against the one in force, at the instant the new one starts from (a
    # controller's consecutive setpoints join there; later they part by their accelerations)
    present = carried(rules, state, sp.move_time)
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
