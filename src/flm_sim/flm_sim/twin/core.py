"""The twin as the rig's devices see it: the chain, the hub's commands, the lasers and the DAQ's
trigger, advanced in chunks of simulated time. Pure (no rclpy): the live `twin` node and
`flm simulate --bag` both drive this one class and only turn its samples into messages.

Time is counted in whole physics steps (the DAQ's 1 ms by default) so that stamps never drift.
A move commanded at step k starts at the next control tick after k (its first setpoint: the
driver streams setpoints on its control grid); the servo raises the trigger with that setpoint
and lowers it with the last, and the DAQ sees each edge at the first of its samples at or after
the edge (plus the configured trigger delay). The lasers' samples are stamped, as the rig's daq
stamps them, with the time they measured: the DAQ's sample time minus the laser's output lag.

``flm emulate`` streams a servo's goals into :meth:`TwinEngine.follow_setpoint` instead, and a
vibration controller's setpoints of a controlled move reach it through :meth:`TwinEngine.stream`
(hub_driver's rules, flm_common.setpoint_stream).
"""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from flm_common.arrays import FloatArray
from flm_common.contract import LASER_MID_X_M, LASER_TIP_X_M
from flm_common.errors import MoveRejected
from flm_common.input_shaper import ShaperSpec, pieces_of
from flm_common.move_validation import HubMove, MoveLimits, require_enabled, validate_move
from flm_common.setpoint_stream import (
    StreamedSetpoint,
    StreamRules,
    StreamState,
    accept,
    correction_at,
    counts_text,
    end_window,
    hold_s,
)
from flm_sim.physics.chain import ChainModel
from flm_sim.physics.config import TwinConfig
from flm_sim.physics.hub_profile import HubProfile
from flm_sim.physics.laser_model import LaserModel

__all__ = ["CHUNK_STEPS", "HISTORY_S", "Chunk", "TwinEngine", "TwinSettings"]

#: The stretch of simulated time [DAQ steps] the live node computes ahead of the wall clock.
#: A run does not depend on how it is cut into chunks (the integrator keeps its state), so the
#: bag writer takes larger ones.
CHUNK_STEPS = 10
#: How far back [s] the lasers' lagged measurements may reach (lag + one update, with margin).
HISTORY_S = 0.05


@dataclass(frozen=True)
class TwinSettings:
    """The twin node's devices' settings: the control and DAQ rates, the trigger's delay, the
    limits, the lasers."""

    control_rate_hz: float = 250.0
    daq_rate_hz: float = 1000.0
    #: the trigger edge's delay after the first (and the last) setpoint [s]
    trigger_delay_s: float = 0.0
    limits: MoveLimits = field(default_factory=lambda: MoveLimits(-math.pi, math.pi, 2.0, 10.0))
    laser: LaserModel = field(default_factory=LaserModel)
    #: arc lengths [m] of the tip and mid-link lasers' spots (the contract's frames)
    laser_x_m: tuple[float, float] = (LASER_TIP_X_M, LASER_MID_X_M)
    noise_seed: int = 0
    curve_rate_hz: float = 30.0
    #: a controlled move's correction bound [rad] and how long after the move it takes
    #: setpoints [s] (hub/setpoint_stream, flm_common.setpoint_stream)
    stream_max_correction_rad: float = math.radians(10.0)
    stream_tail_s: float = 1.5
    stream_missed_cycles: int = 2

    def __post_init__(self) -> None:
        for name in ("control_rate_hz", "daq_rate_hz", "curve_rate_hz"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not (math.isfinite(self.trigger_delay_s) and self.trigger_delay_s >= 0.0):
            raise ValueError("trigger_delay_s must be finite and >= 0")
        ratio = self.daq_rate_hz / self.control_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError("the DAQ rate must be a whole multiple of the control rate, got "
                             f"{self.daq_rate_hz} and {self.control_rate_hz} Hz")


@dataclass
class Chunk:
    """Everything the devices produce in one stretch of simulated time (times in s)."""

    joint_t: FloatArray
    joint: FloatArray  # (n, 3): angle rad, rate rad/s, torque N m
    reference_t: FloatArray
    reference: FloatArray  # (n, 3): commanded angle, rate, acceleration, only while moving
    laser_t: FloatArray
    laser: FloatArray  # (n, 2): tip and mid ranges [m], REP-117 specials
    trigger: list[tuple[float, bool]] = field(default_factory=list)  # (time, rising)
    moving: list[tuple[float, bool]] = field(default_factory=list)
    curve_t: FloatArray = field(default_factory=lambda: np.zeros(0))
    curves: FloatArray = field(default_factory=lambda: np.zeros((0, 0, 2)))
    tensions: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))  # at joint_t
    #: at curve_t, each mounted cable (cable_names' order): its attachment on the deflected
    #: link (n, cables, 2) [m, hub frame], its tension (n, cables) [N], its hub anchor's y [m]
    cable_ends: FloatArray = field(default_factory=lambda: np.zeros((0, 0, 2)))
    cable_tensions: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))
    cable_anchors_y: tuple[float, ...] = ()


def _recentred(coef: FloatArray, shift: float) -> FloatArray:
    """The coefficients of p(tau + shift) in tau, for p(tau) = sum_j coef[j] tau^j."""
    n = len(coef)
    out = np.zeros(n)
    for j in range(n):
        out[j] = sum(math.comb(i, j) * coef[i] * shift ** (i - j) for i in range(j, n))
    return out


class TwinEngine:
    """Thread-safe: commands may come from service callbacks while a thread advances it."""

    def __init__(self, config: TwinConfig, settings: TwinSettings | None = None) -> None:
        self.settings = settings or TwinSettings()
        self.config = config
        self.dt = 1.0 / self.settings.daq_rate_hz
        # the physics steps on the DAQ's grid: every output is on it
        solver_dt = config.solver.dt
        self.substeps = max(1, math.ceil(self.dt / solver_dt - 1e-9))
        self.model = ChainModel(config, sensor_x=list(self.settings.laser_x_m))
        self.control_every = round(self.settings.daq_rate_hz / self.settings.control_rate_hz)
        self._lock = threading.RLock()
        self.q, self.v = self.model.rest_state()
        self._solver = self.model.new_solver_state()
        self.step = 0
        self._pieces_t: list[float] = [0.0]
        self._pieces: list[list[float]] = [[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]]
        self._profile = HubProfile.hold(0.0)
        self._keep_base()
        #: armed: torque on, moves accepted; like the servo, the twin starts disarmed
        self.enabled = False
        #: a move is accepted and not yet finished (a second one is refused)
        self.moving = False
        self._moving_span = (-1, -1)  # steps of the first and last setpoint of the move
        self._events: list[tuple[int, str]] = []  # (step, rise|fall|moving_on|moving_off)
        self._rng = np.random.default_rng(self.settings.noise_seed)
        # recent deflections for the lasers' lagged, 1.5 kHz measurements: (t, y, dy/dt)
        self._history_t = np.zeros(0)
        self._history = np.zeros((0, 2, 2))
        self._record_history(np.array([0.0]), self.q[None, :], self.v[None, :])
        self._curve_next = 0.0
        self.stream_rules = StreamRules(1.0 / self.settings.control_rate_hz,
                                        self.settings.limits,
                                        self.settings.stream_max_correction_rad,
                                        self.settings.stream_missed_cycles,
                                        self.settings.stream_tail_s)
        #: a controlled move's stream (None: none runs), its move, its first setpoint's time
        self.stream_state: StreamState | None = None
        self.last_stream: StreamState | None = None
        self._stream_move: HubMove | None = None
        self._stream_t0 = 0.0
        #: what the stream did, for the node's log and hub/result: (sim time, text)
        self.stream_events: list[tuple[float, str]] = []
        #: how late each streamed setpoint arrived: its move time to the step it acts from [s]
        self.stream_lags: deque[float] = deque(maxlen=5000)

    # -- state ---------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """The simulation time [s]."""
        return self.step * self.dt

    def reference_at(self, t: float) -> tuple[float, float, float]:
        """Angle, rate and acceleration of the hub's reference at ``t``."""
        angle, rate, accel = self._profile.sample(np.array([t]))
        return float(angle[0]), float(rate[0]), float(accel[0])

    # -- commands ------------------------------------------------------------------------
    def command_move(self, target: float, duration: float, shaper: ShaperSpec | None = None,
                     controlled: bool = False) -> HubMove:
        """Validate and schedule a move (shaped by ``shaper`` if given) from the present
        commanded angle; its first setpoint is the next step; ``controlled``: it takes
        streamed setpoints (:meth:`stream`). Raises MoveRejected with the user's message."""
        with self._lock:
            require_enabled(self.enabled)
            if self.stream_state is not None:
                raise MoveRejected("rejected: the last controlled move is still settling under "
                                   "its controller")
            first = self._next_tick()
            t0 = first * self.dt
            present = self.reference_at(t0)[0]
            move = validate_move(present, target, duration, self.settings.limits, self.moving,
                                 shaper)
            # the last setpoint is the first tick at or after the move's end
            ticks = math.ceil(move.duration * self.settings.control_rate_hz - 1e-9)
            last = first + ticks * self.control_every
            self._cut_profile(t0)
            for offset, coef in pieces_of(move):
                self._append_piece(t0 + offset, coef)
            self._keep_base()
            self.moving = True
            self._moving_span = (first, last)
            if controlled:
                self.stream_state = StreamState()
                self._stream_move = move
                self._stream_t0 = t0
            delay = round(self.settings.trigger_delay_s / self.dt)
            self._events += [(first, "moving_on"), (last, "moving_off"),
                             (first + delay, "rise"), (last + delay, "fall")]
            return move

    def stream(self, setpoint: StreamedSetpoint) -> str | None:
        """A streamed setpoint of a controlled move, arriving now (the present step): taken
        (None) and driven from then on, or refused: why (flm_common.setpoint_stream)."""
        with self._lock:
            state, move = self.stream_state, self._stream_move
            if state is None or move is None or not self.enabled:
                return "not_streaming"
            now = self.step * self.dt - self._stream_t0
            self.stream_lags.append(now - setpoint.move_time)
            curve = move.at(setpoint.move_time)
            state, reason = accept(self.stream_rules, state, setpoint, curve, now)
            self.stream_state = state
            if reason is None:
                self._drive_stream(now)
            return reason

    def _drive_stream(self, now: float, cycle: bool = False) -> None:
        """The stream's correction from move time ``now`` on, as the hub's next cycles drive
        it: the accepted piece carried until it falls back, the blend after; ``cycle``: now is
        one of the hub's control cycles."""
        state = self.stream_state
        assert state is not None
        state, _, reason = correction_at(self.stream_rules, state, now, cycle)
        if reason is not None:
            self.stream_events.append((self.time, f"controller fallback at {now:.3f} s: "
                                                  f"{reason}; the correction is blended out "
                                                  f"({counts_text(state)})"))
        if state.blend is not None:
            # each phase from its start on: the brake's, then the return's (which replaces
            # what the brake's piece holds after it)
            for t, coef, duration in state.blend.pieces():
                self._correct_polynomial(self._stream_t0 + t, coef, duration)
        elif state.piece is not None:
            p = state.piece
            self._correct_polynomial(self._stream_t0 + p.t, [p.angle, p.rate, 0.5 * p.accel],
                                     state.accepted_at + hold_s(self.stream_rules) - p.t)
        self.stream_state = state

    def _stream_tick(self) -> None:
        """Before each advance: the fall back of a stopped stream, and the end of a controlled
        move after its tail."""
        state = self.stream_state
        if state is None:
            return
        now = self.step * self.dt - self._stream_t0
        rules = self.stream_rules
        assert self._stream_move is not None
        until = self._stream_move.duration + rules.tail_s
        if not self.enabled:
            self.last_stream, self.stream_state = state, None
            return
        if now >= until - 1e-9 and state.blend is None:
            self.stream_state = end_window(rules, state, now)
            self.stream_events.append((self.time, f"controlled move: {until:.3f} s over "
                                                  f"({counts_text(self.stream_state)}); the "
                                                  "correction is blended out"))
            self._drive_stream(now)
            return
        if state.blend is not None:
            if now >= state.blend.end:
                self.last_stream, self.stream_state = state, None
            return
        if state.fallback is None:
            self._drive_stream(now, self.step % self.control_every == 0)

    def stop(self) -> bool:
        """Abort a running move at once and hold the present commanded angle. True if a move
        was running."""
        with self._lock:
            if self.stream_state is not None:
                self.last_stream, self.stream_state = self.stream_state, None
            if not self.moving:
                return False
            at = self._next_tick()
            t = at * self.dt
            angle = self.reference_at(t)[0]
            self._cut_profile(t)
            self._append_piece(t, [angle, 0.0, 0.0, 0.0, 0.0, 0.0])
            self._keep_base()
            delay = round(self.settings.trigger_delay_s / self.dt)
            self._events = [e for e in self._events if e[1] in ("moving_on", "rise")]
            self._events += [(at, "moving_off"), (at + delay, "fall")]
            self._moving_span = (self._moving_span[0], at)
            return True

    def enable(self, on: bool) -> None:
        """Torque on or off; off stops a running move first."""
        with self._lock:
            if not on:
                self.stop()
            self.enabled = on

    def _next_tick(self) -> int:
        """The first step after the present one on the control grid."""
        return (self.step // self.control_every + 1) * self.control_every

    def follow_setpoint(self, t: float, angle: float, rate: float, accel: float,
                        hold_after_s: float) -> None:
        """A servo's goal placed at simulated time ``t``: from then on (not before the present
        step, which is computed already) the hub's reference is the quadratic through
        ``angle`` at ``t`` with ``rate`` and ``accel``; after ``hold_after_s`` without a newer
        goal it holds where that reaches (the servo model's input in ``flm emulate``)."""
        with self._lock:
            start = max(t, self.step * self.dt)
            end = t + hold_after_s
            self._prune_profile(self.step * self.dt)
            self._cut_profile(start)
            if end > start:
                tau = start - t
                self._append_piece(start, [angle + rate * tau + 0.5 * accel * tau**2,
                                           rate + accel * tau, 0.5 * accel, 0.0, 0.0, 0.0],
                                   rebuild=False)
                h = hold_after_s
                self._append_piece(end, [angle + rate * h + 0.5 * accel * h**2, 0.0, 0.0, 0.0,
                                         0.0, 0.0])
            else:
                self._append_piece(start, [angle, 0.0, 0.0, 0.0, 0.0, 0.0])
            self._keep_base()

    def _correct_polynomial(self, t: float, coef: list[float], hold_after_s: float) -> None:
        """A correction to the commanded motion placed at simulated time ``t`` (from the
        present step on, which is not computed yet): the hub's reference is the commanded
        profile (the move, or the hold after it) plus the polynomial ``coef`` in tau = time
        since ``t`` (lowest power first); after ``hold_after_s`` the correction stays where
        that reaches. What a position-controlled servo does with a streamed goal of move +
        correction (the vibration controller's input)."""
        with self._lock:
            start = max(t, self.step * self.dt)
            tau = start - t
            full = np.zeros(6)
            full[:len(coef)] = coef
            corr = _recentred(full, tau)
            h = max(0.0, hold_after_s - tau)
            reached = np.zeros(6)
            reached[0] = float(np.polyval(corr[::-1], h))
            base_t = np.array(self._base_t)
            self._prune_profile(self.step * self.dt)
            self._cut_profile(start)
            breaks = sorted({start, start + h} | {b for b in self._base_t if b > start})
            for b in breaks:
                k = max(0, int(np.searchsorted(base_t, b, side="right")) - 1)
                piece = _recentred(np.asarray(self._base[k]), b - base_t[k] if b >= base_t[k]
                                   else 0.0)
                extra = _recentred(corr, b - start) if b < start + h - 1e-12 else reached
                self._append_piece(b, (piece + extra).tolist(), rebuild=False)
            self._profile = HubProfile(np.array(self._pieces_t), np.array(self._pieces))

    def _keep_base(self) -> None:
        """The commanded profile, without corrections: what :meth:`correct` adds to."""
        self._base_t = list(self._pieces_t)
        self._base = [list(c) for c in self._pieces]
        self._base_profile = HubProfile(np.array(self._base_t), np.array(self._base))

    def _prune_profile(self, t: float) -> None:
        """Forget the pieces that ended before ``t`` (a stream of goals adds one per goal)."""
        active = max(0, int(np.searchsorted(self._pieces_t, t, side="right")) - 1)
        if active > 0:
            self._pieces_t = self._pieces_t[active:]
            self._pieces = self._pieces[active:]

    def _cut_profile(self, t: float) -> None:
        keep = [i for i, ts in enumerate(self._pieces_t) if ts < t - 1e-12 or i == 0]
        self._pieces_t = [self._pieces_t[i] for i in keep]
        self._pieces = [self._pieces[i] for i in keep]

    def _append_piece(self, t: float, coef: list[float], rebuild: bool = True) -> None:
        self._pieces_t.append(t)
        self._pieces.append(coef)
        if rebuild:
            self._profile = HubProfile(np.array(self._pieces_t), np.array(self._pieces))

    # -- time ----------------------------------------------------------------------------
    def advance(self, steps: int) -> Chunk:
        """Simulate ``steps`` more DAQ periods and return what the devices produced in them."""
        with self._lock:
            self._stream_tick()
            k0 = self.step
            qs, vs, _ = self.model.advance(self._profile, self.q, self.v, k0 * self.substeps,
                                           steps * self.substeps, self.dt / self.substeps,
                                           self.substeps, solver_state=self._solver)
            self.q, self.v = qs[-1].copy(), vs[-1].copy()
            self.step = k0 + steps
            ks = np.arange(k0 + 1, k0 + steps + 1)
            t = ks * self.dt
            self._record_history(t, qs[1:], vs[1:])
            chunk = self._sample(ks, t, qs[1:], vs[1:])
            return chunk

    def laser_readings(self, sample_times: FloatArray,
                       rng: np.random.Generator | None) -> FloatArray | None:
        """The lasers' readings [m] (tip, mid per row) a DAQ takes at ``sample_times``, from
        the simulation so far: their values were measured an output lag before, so they can be
        read up to a lag ahead of the present step. None if one was measured later than that
        (advance first). ``rng``: the noise's own generator (None: no noise)."""
        measured = self.settings.laser.measurement_times(sample_times)
        with self._lock:
            if len(measured) == 0 or measured.max() > self._history_t[-1] + 1e-12:
                return None
            return self._ranges_measured(measured, rng)

    def _ranges_measured(self, measured: FloatArray,
                         rng: np.random.Generator | None) -> FloatArray:
        """The lasers' ranges for measurement times within the simulated history."""
        return self.settings.laser.ranges(self._deflection_at(measured), rng)

    def _record_history(self, t: FloatArray, qs: FloatArray, vs: FloatArray) -> None:
        w = self.model.sensor_weights
        y = np.sin(qs[:, 1:]) @ w.T
        dy = (np.cos(qs[:, 1:]) * vs[:, 1:]) @ w.T
        # keep 50 ms before the new samples: the lasers look back by their lag and update
        keep = self._history_t > t[0] - HISTORY_S
        self._history_t = np.concatenate([self._history_t[keep], t])
        self._history = np.concatenate([self._history[keep], np.stack([y, dy], axis=-1)])

    def _deflection_at(self, times: FloatArray) -> FloatArray:
        """Cubic Hermite interpolation of the sensor deflections between physics samples."""
        ht, hist = self._history_t, self._history
        if len(ht) == 1:  # at the start: nothing to interpolate
            return np.repeat(hist[:1, :, 0], len(times), axis=0)
        times = np.clip(times, ht[0], ht[-1])
        i = np.clip(np.searchsorted(ht, times, side="right") - 1, 0, len(ht) - 2)
        h = ht[i + 1] - ht[i]
        s = ((times - ht[i]) / h)[:, None]
        y0, d0 = hist[i, :, 0], hist[i, :, 1]
        y1, d1 = hist[i + 1, :, 0], hist[i + 1, :, 1]
        h = h[:, None]
        return ((2 * s**3 - 3 * s**2 + 1) * y0 + (s**3 - 2 * s**2 + s) * h * d0
                + (-2 * s**3 + 3 * s**2) * y1 + (s**3 - s**2) * h * d1)

    def _sample(self, ks: NDArray[np.int64], t: FloatArray, qs: FloatArray,
                vs: FloatArray) -> Chunk:
        laser = self.settings.laser
        ranges = self._ranges_measured(laser.measurement_times(t), self._rng)
        control = ks % self.control_every == 0
        out = self.model.outputs(t[control], qs[control], vs[control], self._profile)
        joint = np.stack([out.hub_angle, out.hub_rate, out.hub_torque], axis=-1)
        # hub/reference is the move's own curve, a controller's correction left out (as
        # hub_driver's: the controller takes it for the move it corrects)
        refs = np.stack(self._base_profile.sample(t[control]), axis=-1)
        first, last = self._moving_span
        moving_mask = (ks[control] >= first) & (ks[control] <= last)
        # stamped when measured; the first samples of a run would be stamped before its start
        measured = t - laser.lag_s
        kept = measured >= 0.0
        chunk = Chunk(joint_t=t[control], joint=joint, reference_t=t[control][moving_mask],
                      reference=refs[moving_mask], laser_t=measured[kept], laser=ranges[kept],
                      tensions=out.tensions)
        due = sorted(e for e in self._events if e[0] <= ks[-1])
        self._events = [e for e in self._events if e[0] > ks[-1]]
        for k, kind in due:
            if kind in ("rise", "fall"):
                chunk.trigger.append((k * self.dt, kind == "rise"))
            else:
                chunk.moving.append((k * self.dt, kind == "moving_on"))
                if kind == "moving_off":
                    self.moving = False
        curve_times = []
        while self._curve_next <= t[-1] + 1e-12:
            curve_times.append(self._curve_next)
            self._curve_next += 1.0 / self.settings.curve_rate_hz
        if curve_times:
            idx = np.clip(np.searchsorted(t, np.array(curve_times) - 1e-12), 0, len(t) - 1)
            chunk.curve_t = t[idx]
            chunk.curves = self.model.joint_positions(qs[idx])
            if self.model.cable_names:
                chunk.cable_tensions = self.model.outputs(t[idx], qs[idx], vs[idx],
                                                          self._profile).tensions
                chunk.cable_ends = self._cable_ends(chunk.curves)
                chunk.cable_anchors_y = self._anchors_y
        return chunk

    def _cable_ends(self, curves: FloatArray) -> FloatArray:
        """Each cable's attachment on the deflected link: the chain's polyline at the cable's
        arc length (its attach_x)."""
        cables = self.config.cables
        segment = self.config.link.length / self.config.link.segments
        arc = np.repeat(np.asarray(cables.attach_x[:cables.pairs], dtype=float), 2) / segment
        i = np.clip(np.floor(arc).astype(int), 0, curves.shape[1] - 2)
        f = (arc - i)[None, :, None]
        ends: FloatArray = curves[:, i] + f * (curves[:, i + 1] - curves[:, i])
        return ends

    @property
    def _anchors_y(self) -> tuple[float, ...]:
        offset = self.config.cables.anchor_offset
        return tuple(sign * offset for _ in range(self.config.cables.pairs)
                     for sign in (1.0, -1.0))
