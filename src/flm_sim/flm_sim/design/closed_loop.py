"""A move on the twin's chain with a vibration controller in the loop, without ROS: what
``flm study control`` and ``flm control design`` measure. Pure (numpy and the twin's engine).

Each control period the twin's devices are advanced (flm_sim.twin.core: the chain, the lasers'
lag, noise and 1.5 kHz update, their quantization), the controller reads the DAQ's last laser
sample and the encoder, and its correction reaches the servo ``latency_s`` later (the engine's
:meth:`~flm_sim.twin.core.TwinEngine.correct`, as a streamed goal does). The controller's
watchdogs are the node's (flm_sim.control.watchdog): a correction past its bound, or a laser
that reads NaN when the gains have no observer without it (or both lasers), ends the control
and the correction is blended out (flm_common.setpoint_stream), the move going on as planned;
with that observer, the control goes on with the other laser.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flm_common.arrays import FloatArray
from flm_common.contract import LASER_STANDOFF_M
from flm_common.input_shaper import ShapedMove, ShaperSpec, shaped
from flm_common.move_validation import MoveLimits
from flm_common.setpoint_stream import StreamedSetpoint
from flm_common.trajectory import Move345
from flm_sim.control.lqg_step import LqgGains, LqgStep
from flm_sim.control.watchdog import Watchdog, WatchdogRules
from flm_sim.physics.config import TwinConfig
from flm_sim.physics.laser_model import LaserModel
from flm_sim.twin.core import Chunk, TwinEngine, TwinSettings

__all__ = [
    "H54_ACCEL_LIMIT",
    "H54_TORQUE_LIMIT_NM",
    "H54_VELOCITY_LIMIT",
    "HUB_LIMITS",
    "ClosedLoopRun",
    "Disturbance",
    "run_move",
    "settling_time",
]

#: the H54-100-S500-R's figures the study holds the runs to (ROBOTIS e-manual, docs/sources.md):
#: its continuous speed 29.2 rev/min [rad/s] and continuous torque 25.3 N m; the acceleration
#: is hub_driver's default limit (the e-manual gives none) [rad/s^2]
H54_VELOCITY_LIMIT = 29.2 * 2.0 * math.pi / 60.0
H54_ACCEL_LIMIT = 10.0
H54_TORQUE_LIMIT_NM = 25.3
#: hub_driver's (and the twin's) default limits, which the stream's guard holds setpoints to
HUB_LIMITS = MoveLimits(-math.pi / 2, math.pi / 2, 2.0, 10.0)
#: the tip's residual the settling time counts to [m]
SETTLED_M = 1e-4


@dataclass(frozen=True)
class Disturbance:
    """What the run does to the controller beside the plant: the lasers' noise multiplied,
    latency added, one laser lost (reads NaN) for a while."""

    noise_factor: float = 1.0
    extra_latency_s: float = 0.0
    lost_laser: str | None = None  # "tip" or "mid"
    lost_from_s: float = 0.5  # move time
    lost_for_s: float = 1.0


@dataclass
class ClosedLoopRun:
    """One run, sampled at the control rate; times from the move's start [s]."""

    t: FloatArray
    tip: FloatArray  # deflection [m] (the twin's chain, not the lasers' reading)
    mid: FloatArray
    hub: FloatArray  # angle [rad]
    rate: FloatArray  # rad/s
    accel: FloatArray  # commanded hub acceleration [rad/s^2] (move + correction)
    torque: FloatArray  # N m
    correction: FloatArray  # rad
    move_end_s: float
    target: float
    fallback: str | None = None
    fallback_at_s: float = math.nan
    refused: int = 0  # setpoints the hub's stream guard refused

    def figures(self) -> dict[str, float]:
        """The study's figures of the run."""
        after = self.t >= self.move_end_s
        rate_hz = 1.0 / float(self.t[1] - self.t[0])
        energy = float(np.sum(np.abs(self.torque * self.rate)) / rate_hz)
        end = int(np.searchsorted(self.t, self.move_end_s))
        return {"peak_tip_mm": 1e3 * float(np.abs(self.tip).max()),
                "peak_mid_mm": 1e3 * float(np.abs(self.mid).max()),
                "peak_tip_after_mm": 1e3 * float(np.abs(self.tip[after]).max()),
                "settle_s": settling_time(self.t, self.tip, self.move_end_s),
                "hub_error_end_deg": math.degrees(float(self.hub[end] - self.target)),
                "hub_error_final_deg": math.degrees(float(self.hub[-1] - self.target)),
                "peak_correction_deg": math.degrees(float(np.abs(self.correction).max())),
                "peak_rate": float(np.abs(self.rate).max()),
                "peak_accel": float(np.abs(self.accel).max()),
                "peak_torque_nm": float(np.abs(self.torque).max()),
                "energy_j": energy}


def settling_time(t: FloatArray, tip: FloatArray, move_end_s: float,
                  within_m: float = SETTLED_M) -> float:
    """Seconds after the move's end until the tip stays within ``within_m`` (inf: not in the
    run)."""
    after = t >= move_end_s
    over = np.flatnonzero(after & (np.abs(tip) > within_m))
    if len(over) == 0:
        return 0.0
    if over[-1] >= len(t) - 1:
        return math.inf
    return float(t[over[-1] + 1] - move_end_s)


def run_move(config: TwinConfig, gains: LqgGains | None, move: Move345,
             after_s: float = 2.0, shaper: ShaperSpec | None = None,
             disturbance: Disturbance | None = None, latency_s: float = 3e-3,
             laser_lag_s: float = 2e-3, noise_seed: int = 0,
             max_correction_rad: float = math.radians(10.0),
             limits: MoveLimits | None = None,
             on_step: Callable[[Chunk, list[StreamedSetpoint]], None] | None = None,
             lead_s: float = 0.05, hub_rate_hz: float = 250.0) -> ClosedLoopRun:
    """``move`` (shaped by ``shaper``) on ``config``'s twin, under ``gains`` (None: open loop),
    for the move and ``after_s`` after it, with ``disturbance``; the controller's setpoint
    reaches the twin's hub ``latency_s`` after its laser sample (rounded to the DAQ's 1 ms).
    ``on_step``: called with each DAQ step's devices' output and the setpoints the controller
    streamed in it (a bag's writer); ``lead_s``: rest before the move [s] (the lasers' first
    samples come a lag after the start); ``hub_rate_hz``: the hub's control rate, which its
    stream rules count cycles of (hub_driver's default)."""
    disturbance = disturbance or Disturbance()
    rate_hz = gains.rate_hz if gains is not None else 500.0
    laser = LaserModel(lag_s=laser_lag_s,
                       noise_m=LaserModel().noise_m * disturbance.noise_factor)
    limits = limits or HUB_LIMITS
    engine = TwinEngine(config, TwinSettings(control_rate_hz=hub_rate_hz, daq_rate_hz=1000.0,
                                             laser=laser, noise_seed=noise_seed,
                                             limits=limits,
                                             stream_max_correction_rad=max_correction_rad,
                                             stream_tail_s=after_s))
    every = round(1000.0 / rate_hz)  # DAQ steps per controller step
    engine.enable(True)
    curve = shaped(move, shaper)
    if lead_s > 0.0:
        lead = engine.advance(round(lead_s * 1000.0))
        if on_step is not None:
            on_step(lead, [])
    engine.command_move(move.target, move.duration, shaper, controlled=gains is not None)
    t0 = engine._next_tick() * engine.dt  # the move's first setpoint
    steps = round((t0 - engine.time + curve.duration + after_s) * 1000.0)
    delay = max(0, round((latency_s + disturbance.extra_latency_s) * 1000.0))
    step = LqgStep(gains) if gains is not None else None
    watchdog = Watchdog(WatchdogRules(max_correction_rad=max_correction_rad,
                                      period_s=1.0 / rate_hz,
                                      one_laser=gains is not None and gains.one_laser))
    out: dict[str, list[float]] = {k: [] for k in
                                   ("t", "tip", "mid", "hub", "rate", "accel", "torque", "corr")}
    stopped: str | None = None  # the controller's watchdog
    in_flight: list[tuple[int, StreamedSetpoint]] = []  # (arrival step, setpoint)
    sensor = engine.model.sensor_weights
    torque = 0.0
    for k in range(1, steps + 1):
        while in_flight and in_flight[0][0] <= engine.step:
            engine.stream(in_flight.pop(0)[1])
        chunk = engine.advance(1)
        sent: list[StreamedSetpoint] = []
        if k % every:
            if on_step is not None:
                on_step(chunk, sent)
            continue
        t = engine.time
        tm = t - t0
        deflection = np.sin(engine.q[1:]) @ sensor.T
        ref = curve.at(tm)
        if len(chunk.joint):
            torque = float(chunk.joint[-1, 2])
        # the encoder between the hub's samples: the prescribed hub is where its profile is
        angle, rate, _ = engine.reference_at(t)
        correction = float(angle - ref[0])
        commanded = engine.reference_at(t)[2]  # the move's and the correction's
        if step is not None and stopped is None and tm >= -1e-9:
            ranges = chunk.laser[-1].copy()
            if disturbance.lost_laser is not None and \
                    disturbance.lost_from_s <= tm < disturbance.lost_from_s + \
                    disturbance.lost_for_s:
                ranges[0 if disturbance.lost_laser == "tip" else 1] = math.nan
            stopped = watchdog.check_lasers(tm, float(ranges[0]), float(ranges[1]))
            if stopped is None:
                # a lost laser is none to the step (its one-laser observer then)
                tip_m, mid_m = (math.nan if name in watchdog.lost else float(r) - LASER_STANDOFF_M
                                for name, r in zip(("laser/tip", "laser/mid"), ranges,
                                                   strict=True))
                cmd = step.step(float(tip_m), float(mid_m), correction, ref[2],
                                _jerk(curve, tm), 0.9 * limits.max_acceleration)
                stopped = watchdog.check_correction(tm, cmd.angle)
            if stopped is None:
                sent.append(StreamedSetpoint(tm, ref[0] + cmd.angle, ref[1] + cmd.rate,
                                             ref[2] + cmd.accel))
                in_flight.append((engine.step + delay, sent[-1]))
        if on_step is not None:
            on_step(chunk, sent)
        _record(out, tm, deflection, angle, rate, commanded, torque, correction)
    arr = {k: np.asarray(v) for k, v in out.items()}
    state = engine.stream_state or engine.last_stream
    fallback = state.fallback if state is not None else None
    at = next((t - t0 for t, text in engine.stream_events if "fallback" in text), math.nan)
    return ClosedLoopRun(arr["t"], arr["tip"], arr["mid"], arr["hub"], arr["rate"], arr["accel"],
                         arr["torque"], arr["corr"], curve.duration, move.target,
                         stopped or fallback, at,
                         refused=state.refused_count() if state is not None else 0)


def _record(out: dict[str, list[float]], tm: float, deflection: FloatArray, angle: float,
            rate: float, accel: float, torque: float, correction: float) -> None:
    for key, value in (("t", tm), ("tip", deflection[0]), ("mid", deflection[1]),
                       ("hub", angle), ("rate", rate), ("accel", accel), ("torque", torque),
                       ("corr", correction)):
        out[key].append(float(value))


def _jerk(curve: Move345 | ShapedMove, tm: float, h: float = 1e-4) -> float:
    """The move's jerk at ``tm`` (a central difference of its acceleration; 0 outside it)."""
    duration = float(curve.duration)
    if not 0.0 <= tm < duration:
        return 0.0
    at = curve.at
    lo, hi = max(0.0, tm - h), min(duration, tm + h)
    return float((at(hi)[2] - at(lo)[2]) / (hi - lo))
