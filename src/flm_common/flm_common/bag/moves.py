"""One move of a bag as a run: its lasers' deflections, the hub's angle and its setpoints,
aligned on the trigger's rising edge (t = 0, the move's first setpoint). The lasers' ranges
become deflections by the contract's convention (deflection = range - the range before the
edge: the median over ``BASELINE_S`` before it). What flm compare measures of runs
(flm_analysis.run_metrics) and what flm identify fits (flm_sim.design.identification) read.
Pure (numpy; bags through flm_common.bag.reader)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import numpy.typing as npt

from flm_common import contract
from flm_common.arrays import FloatArray
from flm_common.bag.reader import Bag, BagError, columns, open_bag
from flm_common.stamps import to_ns

__all__ = ["BASELINE_S", "SETPOINT_GAP_S", "Run", "build_run", "load_run", "load_runs",
           "resample"]

BASELINE_S = 0.2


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


def load_runs(path: str | Path) -> Iterator[Run]:
    """Every move of a bag, in order, as runs (BagError as :func:`load_run`'s)."""
    move = 0
    while True:
        try:
            run = load_run(path, move)
        except BagError as exc:
            if move and "there is no move" in str(exc):
                return
            raise
        yield run
        move += 1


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


def resample(run: Run, grid: FloatArray) -> dict[str, FloatArray]:
    """Deflections [m] on a common time grid (NaN outside the run)."""
    out: dict[str, FloatArray] = {}
    for laser in ("tip", "mid"):
        t, y = run.t[laser], run.deflection[laser]
        ok = np.isfinite(y)
        out[laser] = np.interp(grid, t[ok], y[ok], left=np.nan, right=np.nan)
    return out
