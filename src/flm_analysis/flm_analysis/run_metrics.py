"""One recorded move as a run, and the figures flm compares runs by. Pure (numpy; bags through
flm_common.bag.reader).

A run is aligned on its trigger's rising edge (t = 0, the move's first setpoint); the lasers'
ranges become deflections by the contract's convention (deflection = range - the range before
the edge: the median over ``BASELINE_S`` before it). Per run:
- peak |deflection| and RMS deflection of the tip and the mid-link point during the move
  (rising to falling edge);
- after the falling edge (the move's last setpoint): the residual vibration amplitude (peak
  |deflection| in the first second), the settling time (after which |deflection| stays within
  ``SETTLE_FRACTION`` of the peak during the move, or ``NOISE_FACTOR`` times the baseline's
  noise if that is larger), and the dominant frequency and damping ratio
  of the residual (zero crossings refined by the spectrum's peak; the slope of the logarithm of
  successive extrema: zeta = -slope / (2 pi f));
- the hub's tracking error (joint_states position - hub/reference position) during the move.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from flm_common import contract
from flm_common.arrays import FloatArray
from flm_common.bag.reader import Bag, BagError, columns, open_bag
from flm_common.stamps import to_ns
from flm_sim.design.residual import residual_frequency_damping

__all__ = [
    "BASELINE_S",
    "NOISE_FACTOR",
    "RESIDUAL_S",
    "SETTLE_FRACTION",
    "FreeVibration",
    "Metrics",
    "Run",
    "build_run",
    "curve_differences",
    "free_vibration",
    "hub_rotation_deg",
    "load_run",
    "metrics",
    "resample",
]

BASELINE_S = 0.2
SETTLE_FRACTION = 0.05
NOISE_FACTOR = 4.0
RESIDUAL_S = 3.0


@dataclass
class Run:
    """One move of a bag: its time series, aligned on the trigger's rising edge, and its set-up."""

    name: str
    move_s: float  # falling - rising edge
    t: dict[str, FloatArray]  # per laser: time from the rising edge [s]
    deflection: dict[str, FloatArray]  # per laser [m], NaN where the sensor had no value
    hub_t: FloatArray
    hub_angle: FloatArray  # rad
    ref_t: FloatArray
    ref_angle: FloatArray
    rate_hz: float
    truncated: bool
    config: dict[str, str]
    noise_m: dict[str, float]  # standard deviation of the baseline, per laser
    #: chunks of the bag left out as damaged (their CRC did not match), a line each
    damaged: tuple[str, ...] = ()


def _edges(bag: Bag) -> list[tuple[int, bool]]:
    if contract.TOPIC_TRIGGER.name not in bag.topics:
        raise BagError(f"{bag.path}: no {contract.TOPIC_TRIGGER.name} topic: record it with "
                       "the lasers (the move is aligned on it)")
    edges = []
    for _, msg in bag.messages(contract.TOPIC_TRIGGER.name):
        edges.append((to_ns(msg.header.stamp), msg.source == contract.TRIGGER_RISING))
    return sorted(edges)


def load_run(path: str | Path, move: int = 0) -> Run:
    """The ``move``-th move (0-based) of a bag as a run; BagError names what is missing."""
    bag = open_bag(path)
    edges = _edges(bag)
    lasers = {"tip": contract.TOPIC_LASER_TIP.name, "mid": contract.TOPIC_LASER_MID.name}
    for topic in lasers.values():
        if topic not in bag.topics:
            raise BagError(f"{bag.path}: no {topic} topic")
    wanted = [*lasers.values(), *(t for t in (contract.TOPIC_JOINT_STATES.name,
                                              contract.TOPIC_HUB_REFERENCE.name)
                                  if t in bag.topics)]
    raws = bag.raw_many(wanted)  # one pass over the bag
    series: dict[str, tuple[npt.NDArray[np.int64], FloatArray]] = {}
    for laser, topic in lasers.items():
        c = columns(bag, topic, raws.pop(topic))  # the bytes go as soon as they are decoded
        if "range" not in c:
            raise BagError(f"{bag.path}: {topic} has no readable message"
                           + (" (cut short: no complete chunk)" if bag.truncated else ""))
        series[laser] = (c["stamp"], c["range"])
    joints = {}
    for key, topic in (("hub", contract.TOPIC_JOINT_STATES.name),
                       ("ref", contract.TOPIC_HUB_REFERENCE.name)):
        if topic in raws:
            c = columns(bag, topic, raws.pop(topic))
            joints[key] = (c["stamp"], c.get("position0", np.zeros(0)))
    run = build_run(Path(path).name, str(bag.path), edges, series, joints.get("hub"),
                    joints.get("ref"), move, bag.truncated, bag.custom_data)
    return replace(run, damaged=tuple(bag.corrupt)) if bag.corrupt else run


def build_run(name: str, where: str, edges: list[tuple[int, bool]],
              lasers: dict[str, tuple[npt.NDArray[np.int64], FloatArray]],
              hub: tuple[npt.NDArray[np.int64], FloatArray] | None,
              ref: tuple[npt.NDArray[np.int64], FloatArray] | None, move: int = 0,
              truncated: bool = False, config: dict[str, str] | None = None) -> Run:
    """A run from its samples (stamps [ns] and values), a bag's or a live node's; ``where``
    names the source in the errors."""
    # an edge from before the first laser sample is not of this recording: a transient-local
    # trigger delivers old edges to a new subscriber
    firsts = [int(stamps[0]) for stamps, _ in lasers.values() if len(stamps)]
    edges = sorted(e for e in edges if not firsts or e[0] >= min(firsts))
    rising = [t for t, up in edges if up]
    if not rising:
        raise BagError(f"{where}: no rising trigger edge: no move was recorded")
    if move >= len(rising):
        raise BagError(f"{where}: {len(rising)} rising trigger edge(s); there is no move "
                       f"{move} (moves are counted from 0)")
    t0 = rising[move]
    falling = [t for t, up in edges if not up and t > t0]
    if not falling:
        raise BagError(f"{where}: the trigger never falls after its rising edge at "
                       f"{t0 * 1e-9:.3f} s: the bag ends during the move")
    t1 = falling[0]
    if len(rising) > move + 1 and rising[move + 1] < t1:
        raise BagError(f"{where}: two rising edges before a falling one: the trigger line "
                       "is not the servo's")
    t: dict[str, FloatArray] = {}
    deflection: dict[str, FloatArray] = {}
    rates: dict[str, float] = {}
    noise: dict[str, float] = {}
    for laser, (stamps, ranges) in lasers.items():
        topic = f"laser/{laser}"
        if len(stamps) < 10:
            raise BagError(f"{where}: {topic} has {len(stamps)} messages")
        tt = (stamps - t0) * 1e-9
        r = np.where(np.isfinite(ranges), ranges, np.nan)
        before = (tt >= -BASELINE_S) & (tt < 0.0) & np.isfinite(r)
        if before.sum() < 10:
            raise BagError(f"{where}: {topic} has no baseline: fewer than 10 valid samples "
                           f"in the {BASELINE_S:g} s before the trigger")
        t[laser] = tt
        deflection[laser] = r - float(np.median(r[before]))
        noise[laser] = float(np.std(r[before]))
        rates[laser] = (len(tt) - 1) / max(tt[-1] - tt[0], 1e-9)
    if abs(rates["tip"] - rates["mid"]) > 0.01 * max(rates.values()):
        raise BagError(f"{where}: laser/tip at {rates['tip']:.1f} Hz but laser/mid at "
                       f"{rates['mid']:.1f} Hz: mismatched rates (not one DAQ)")
    empty = np.zeros(0)
    hub_t, hub_angle = ((hub[0] - t0) * 1e-9, hub[1]) if hub is not None else (empty, empty)
    ref_t, ref_angle = ((ref[0] - t0) * 1e-9, ref[1]) if ref is not None else (empty, empty)
    ref_t, ref_angle = _this_moves_setpoints(ref_t, ref_angle)
    return Run(name, (t1 - t0) * 1e-9, t, deflection, hub_t, hub_angle, ref_t, ref_angle,
               float(rates["tip"]), truncated, config or {}, noise)


#: setpoints further apart than this are of different moves [s] (the control period is ms)
SETPOINT_GAP_S = 0.1


def _this_moves_setpoints(ref_t: FloatArray, ref_angle: FloatArray
                          ) -> tuple[FloatArray, FloatArray]:
    """The move's own hub/reference samples: the contiguous run of setpoints from its edge on
    (a bag of one move may also hold the start of the next, e.g. repeats' move back)."""
    first = int(np.searchsorted(ref_t, -SETPOINT_GAP_S))
    if first >= len(ref_t):
        return ref_t[:0], ref_angle[:0]
    gaps = np.flatnonzero(np.diff(ref_t[first:]) > SETPOINT_GAP_S)
    end = first + (int(gaps[0]) + 1 if len(gaps) else len(ref_t) - first)
    return ref_t[first:end], ref_angle[first:end]


@dataclass
class Metrics:
    """A move's figures at each laser: peak, RMS, residual after the move, settling time."""

    peak_mm: dict[str, float]
    rms_mm: dict[str, float]
    residual_mm: dict[str, float]
    settling_s: dict[str, float]
    frequency_hz: float
    damping_ratio: float
    tracking_error_deg: float  # max |hub - reference| during the move (NaN: not recorded)
    move_s: float
    rate_hz: float
    #: the trigger's rising / falling edge against the first / last setpoint (hub/reference),
    #: edge - setpoint [ms]; NaN without hub/reference
    trigger_vs_setpoints_ms: tuple[float, float] = (math.nan, math.nan)
    #: the hub's rotation from the rising to the falling edge [deg] (NaN: no joint_states)
    rotation_deg: float = math.nan

    def as_dict(self) -> dict[str, Any]:
        """The figures as plain data (JSON)."""
        return asdict(self)


def metrics(run: Run) -> Metrics:
    """The figures of one run."""
    peak, rms, residual, settling = {}, {}, {}, {}
    for laser in ("tip", "mid"):
        t, y = run.t[laser], run.deflection[laser]
        during = (t >= 0) & (t <= run.move_s) & np.isfinite(y)
        after = (t > run.move_s) & np.isfinite(y)
        peak[laser] = 1e3 * float(np.abs(y[during]).max()) if during.any() else math.nan
        rms[laser] = 1e3 * float(np.sqrt(np.mean(y[during] ** 2))) if during.any() else math.nan
        first_s = after & (t <= run.move_s + 1.0)
        residual[laser] = 1e3 * float(np.abs(y[first_s]).max()) if first_s.any() else math.nan
        # within a fraction of the peak, or of the sensor's noise if that is larger
        band = max(SETTLE_FRACTION * peak[laser] * 1e-3, NOISE_FACTOR * run.noise_m[laser])
        outside = np.flatnonzero(after & (np.abs(y) > band))
        settling[laser] = (float(t[outside[-1]] - run.move_s) if len(outside) else 0.0)
    tip_t, tip = run.t["tip"], run.deflection["tip"]
    window = (tip_t > run.move_s + 0.05) & (tip_t <= run.move_s + RESIDUAL_S)
    f, zeta = residual_frequency_damping(tip_t[window], tip[window])
    tracking = math.nan
    if len(run.hub_t) and len(run.ref_t) > 1:
        during = (run.hub_t >= run.ref_t[0]) & (run.hub_t <= run.ref_t[-1])
        if during.any():
            ref = np.interp(run.hub_t[during], run.ref_t, run.ref_angle)
            tracking = math.degrees(float(np.abs(run.hub_angle[during] - ref).max()))
    edges = ((-1e3 * float(run.ref_t[0]), 1e3 * float(run.move_s - run.ref_t[-1]))
             if len(run.ref_t) else (math.nan, math.nan))
    return Metrics(peak, rms, residual, settling, f, zeta, tracking, run.move_s, run.rate_hz,
                   edges, hub_rotation_deg(run))


def hub_rotation_deg(run: Run) -> float:
    """The hub's rotation from the trigger's rising to its falling edge [deg], from
    joint_states (NaN without)."""
    if len(run.hub_angle) < 2:
        return math.nan
    start = float(np.interp(0.0, run.hub_t, run.hub_angle))
    end = float(np.interp(run.move_s, run.hub_t, run.hub_angle))
    return math.degrees(end - start)


def _setpoint0(run: Run) -> float:
    """When the move's first setpoint was due, from the rising edge (0 without hub/reference).

    The setpoints are stamped when sent, each up to a wake-up late on its grid; the grid's
    origin is their lower envelope (the least late), not the first one, which may have been
    the late one."""
    t = run.ref_t
    if len(t) < 3:
        return float(t[0]) if len(t) else 0.0
    # one setpoint per cycle, the k-th the curve at k periods (a late one keeps its number:
    # rounding stamps onto a grid would misnumber one sent more than half a period late); the
    # period from all of them (a least-squares line): a median of jittery differences may be
    # off by 10 us, which over a move's 250 setpoints moves the origin by 2.5 ms
    k = np.arange(len(t), dtype=float)
    period = float(np.polyfit(k, t, 1)[0])
    return float(np.min(t - k * period))


def curve_differences(base: Run, other: Run) -> dict[str, float]:
    """``other`` against ``base`` sample by sample, both aligned on their rising edges, from
    ``BASELINE_S`` before it to the end of the shorter run: the largest deflection difference
    in % of the base's largest deflection there, the largest hub angle difference [deg] (the
    hub aligned on its first setpoint), and the difference of the moves' durations (falling -
    rising edge) [ms]."""
    end = min(base.t["tip"][-1], other.t["tip"][-1], base.t["mid"][-1], other.t["mid"][-1])
    grid = np.arange(-BASELINE_S, end, 1e-3)
    yb, yo = resample(base, grid), resample(other, grid)
    out: dict[str, float] = {}
    for laser in ("tip", "mid"):
        both = np.isfinite(yb[laser]) & np.isfinite(yo[laser])
        peak = float(np.abs(yb[laser][both]).max()) if both.any() else math.nan
        diff = float(np.abs(yo[laser][both] - yb[laser][both]).max()) if both.any() else math.nan
        out[f"{laser}_max_diff_mm"] = 1e3 * diff
        out[f"{laser}_max_diff_pct_of_peak"] = 100.0 * diff / peak if peak > 0 else math.nan
    out["hub_max_diff_deg"] = out["hub_p99_diff_deg"] = math.nan
    if len(base.hub_t) > 1 and len(other.hub_t) > 1:
        # the hub is stamped on the driver's clock, the trigger on the DAQ's: each run's hub
        # is aligned on when its own first setpoint was due (same clock), when hub/reference
        # was recorded
        hub_b, hub_o = base.hub_t - _setpoint0(base), other.hub_t - _setpoint0(other)
        lo = max(hub_b[0], hub_o[0], -BASELINE_S)
        hi = min(hub_b[-1], hub_o[-1], end)
        at = hub_b[(hub_b >= lo) & (hub_b <= hi)]
        if len(at):
            theirs = np.interp(at, hub_o, other.hub_angle)
            ours = np.interp(at, hub_b, base.hub_angle)
            diff = np.degrees(np.abs(theirs - ours))
            out["hub_max_diff_deg"] = float(diff.max())
            # a read the host held up between its stamp and the servo's answer is stamped
            # early: the 99th percentile is the figure such single samples do not move
            out["hub_p99_diff_deg"] = float(np.percentile(diff, 99))
    out["move_duration_diff_ms"] = 1e3 * (other.move_s - base.move_s)
    return out


def resample(run: Run, grid: FloatArray) -> dict[str, FloatArray]:
    """Deflections [m] on a common time grid (NaN outside the run)."""
    out: dict[str, FloatArray] = {}
    for laser in ("tip", "mid"):
        t, y = run.t[laser], run.deflection[laser]
        ok = np.isfinite(y)
        out[laser] = np.interp(grid, t[ok], y[ok], left=np.nan, right=np.nan)
    return out


@dataclass
class FreeVibration:
    """The free vibration after a move: its frequency and damping ratio at the tip."""

    name: str
    pairs: int | None  # from the bag's configuration
    frequency_hz: float
    damping_ratio: float


def free_vibration(path: str | Path) -> FreeVibration:
    """The tip's free vibration in a bag: after a move's falling edge when the bag has a
    trigger, else (a hammer test) from its largest excursion on."""
    bag = open_bag(path)
    config = bag.custom_data
    pairs = None
    if "run.cable_pairs" in config:
        pairs = int(float(config["run.cable_pairs"]))
    elif "node.twin" in config:
        import json

        pairs = int(json.loads(config["node.twin"]).get("cable_pairs", 1))
    if contract.TOPIC_TRIGGER.name in bag.topics and any(
            True for _ in bag.messages(contract.TOPIC_TRIGGER.name)):
        m = metrics(load_run(path))
        f, zeta = m.frequency_hz, m.damping_ratio
    else:
        if contract.TOPIC_LASER_TIP.name not in bag.topics:
            raise BagError(f"{bag.path}: no {contract.TOPIC_LASER_TIP.name} topic")
        c = columns(bag, contract.TOPIC_LASER_TIP.name)
        t = (c["stamp"] - c["stamp"][0]) * 1e-9
        y = c["range"] - np.nanmedian(c["range"][t > t[-1] - 1.0])
        start = int(np.nanargmax(np.abs(y)))
        f, zeta = residual_frequency_damping(t[start:], y[start:])
    if not math.isfinite(f):
        raise BagError(f"{bag.path}: no free vibration found in laser/tip")
    return FreeVibration(Path(path).name, pairs, f, zeta)
