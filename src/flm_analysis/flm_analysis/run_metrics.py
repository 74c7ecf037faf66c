"""The figures flm compares recorded moves by. Pure (numpy; a move of a bag as a run through
flm_common.bag.moves, aligned on its trigger's rising edge, deflections from the baseline
before it). Per run:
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
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flm_common import contract
from flm_common.bag.moves import BASELINE_S, Run, load_run, resample
from flm_common.bag.reader import BagError, columns, open_bag
from flm_sim.design.residual import residual_frequency_damping

__all__ = [
    "NOISE_FACTOR",
    "RESIDUAL_S",
    "SETTLE_FRACTION",
    "FreeVibration",
    "Metrics",
    "curve_differences",
    "free_vibration",
    "hub_rotation_deg",
    "metrics",
]

SETTLE_FRACTION = 0.05
NOISE_FACTOR = 4.0
RESIDUAL_S = 3.0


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
