"""Repeated trials as statistics: the runs of ``flm compare`` grouped by set-up and
move, each metric as mean, standard deviation and range over the repeats, with the twin's value
beside it and whether it lies inside the spread. Pure (no rclpy, no files).

A group is the runs whose bags store the same set-up (flm_common.rig_setup) and whose moves
agree: the hub's rotation within ``ROTATION_TOL`` (0.5 deg, or 2 % of it) and the trigger's
duration within ``DURATION_TOL`` (20 ms, or 5 % of it), as repeats of one commanded move on
one rig do (a lab's other moves differ by more: 30 against 45 deg, 0.8 against 1 s). The
spread is the repeats' range [min, max] widened by the measurement's own resolution
(``RESOLUTION``: what one run cannot tell apart, e.g. the laser noise for a peak), since five
repeats of a very repeatable rig can span less than that."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["DURATION_TOL", "METRICS", "RESOLUTION", "ROTATION_TOL", "group_runs",
           "groups_text"]

#: (absolute, relative) tolerance of one move's repeats: rotation [deg], duration [s]
ROTATION_TOL = (0.5, 0.02)
DURATION_TOL = (0.02, 0.05)
#: (label, key in a run's metrics, sub-key or None)
METRICS: tuple[tuple[str, str, str | None], ...] = (
    ("peak tip mm", "peak_mm", "tip"), ("peak mid mm", "peak_mm", "mid"),
    ("RMS tip mm", "rms_mm", "tip"), ("RMS mid mm", "rms_mm", "mid"),
    ("resid tip mm", "residual_mm", "tip"), ("settle tip s", "settling_s", "tip"),
    ("f Hz", "frequency_hz", None), ("zeta", "damping_ratio", None),
    ("track deg", "tracking_error_deg", None))
#: what one run resolves of each metric, beyond which a difference is real: the lasers'
#: 1 kHz sampling and ~0.01 mm noise, a residual frequency from a few seconds of signal
RESOLUTION: dict[str, float] = {
    "peak tip mm": 0.02, "peak mid mm": 0.02, "RMS tip mm": 0.01, "RMS mid mm": 0.01,
    "resid tip mm": 0.02, "settle tip s": 0.05, "f Hz": 0.05, "zeta": 0.002,
    "track deg": 0.01}


def _value(run: Mapping[str, Any], key: str, sub: str | None) -> float:
    value = run[key][sub] if sub is not None else run[key]
    return float(value) if value is not None else math.nan


def _close(a: float, b: float, tolerance: tuple[float, float]) -> bool:
    return abs(a - b) <= max(tolerance[0], tolerance[1] * max(abs(a), abs(b)))


def _same_move(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    ra, rb = float(a.get("rotation_deg", math.nan)), float(b.get("rotation_deg", math.nan))
    rotation = (math.isnan(ra) and math.isnan(rb)) or _close(ra, rb, ROTATION_TOL)
    return rotation and _close(float(a["move_s"]), float(b["move_s"]), DURATION_TOL)


def group_runs(runs: Sequence[Mapping[str, Any]], setups: Sequence[str],
               twins: Sequence[Mapping[str, Any] | None]) -> list[dict[str, Any]]:
    """``runs``: each recorded run's row (name, metrics); ``setups``: each one's set-up, as a
    line ("" when its bag stores none); ``twins``: the twin's row for each (None: not run).
    Groups in the order of their first run."""
    groups: list[dict[str, Any]] = []
    members: list[list[int]] = []
    for i, run in enumerate(runs):
        for group, idx in zip(groups, members, strict=True):
            if group["setup"] == setups[i] and _same_move(runs[idx[0]], run):
                idx.append(i)
                break
        else:
            groups.append({"setup": setups[i]})
            members.append([i])
    for group, idx in zip(groups, members, strict=True):
        group["runs"] = [runs[i]["name"] for i in idx]
        group["indices"] = list(idx)  # into ``runs``: names may repeat
        rotations = [float(runs[i].get("rotation_deg", math.nan)) for i in idx]
        group["move"] = {"rotation_deg": float(np.mean(rotations)),
                         "duration_s": float(np.mean([runs[i]["move_s"] for i in idx]))}
        group["metrics"] = {}
        for label, key, sub in METRICS:
            values = np.array([_value(runs[i], key, sub) for i in idx])
            values = values[np.isfinite(values)]
            twin_values = [_value(t, key, sub) for t in (twins[i] for i in idx) if t]
            twin = float(np.mean(twin_values)) if twin_values else math.nan
            stats: dict[str, Any] = {"n": len(values), "mean": math.nan, "std": math.nan,
                                     "min": math.nan, "max": math.nan, "twin": twin,
                                     "inside": None}
            if len(values):
                stats.update(mean=float(values.mean()), min=float(values.min()),
                             max=float(values.max()),
                             std=float(values.std(ddof=1)) if len(values) > 1 else math.nan)
                if math.isfinite(twin):
                    pad = RESOLUTION[label]
                    stats["inside"] = bool(stats["min"] - pad <= twin <= stats["max"] + pad)
            group["metrics"][label] = stats
    return groups


def _fmt(x: float, digits: int) -> str:
    return "-" if not math.isfinite(x) else f"{x:.{digits}f}"


def groups_text(groups: Sequence[Mapping[str, Any]]) -> str:
    """Each group of two runs or more: a table of its metrics over the repeats."""
    lines: list[str] = []
    for k, group in enumerate(groups, 1):
        if len(group["runs"]) < 2:
            continue
        move = group["move"]
        lines += ["", f"group {k}: {len(group['runs'])} repeats of "
                  f"{_fmt(move['rotation_deg'], 1)} deg in {_fmt(move['duration_s'], 3)} s; "
                  f"set-up: {group['setup'] or 'not stored'}",
                  f"  {'metric':14} {'mean':>9} {'std':>9} {'min':>9} {'max':>9} "
                  f"{'twin':>9}  inside"]
        for label, stats in group["metrics"].items():
            digits = 4 if label == "zeta" else 3
            inside = {True: "yes", False: "NO", None: "-"}[stats["inside"]]
            lines.append(f"  {label:14} " + " ".join(
                f"{_fmt(stats[c], digits):>9}" for c in ("mean", "std", "min", "max", "twin"))
                + f"  {inside}")
    return "\n".join(lines)
