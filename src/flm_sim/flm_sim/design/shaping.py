"""`flm shape`: what the input shapers of the hub's move (flm_common.input_shaper, the same ones
hub_driver and the twin run) do on the twin: the residual tip vibration after the move for the
plain 3-4-5 move and each shaper, designed for the twin's first mode and 10 % off it, and the
time each adds. Pure.

The residual is measured as ``flm compare`` and ``flm sweep`` measure it: the peak |tip
deflection| in the first second after the move's last setpoint.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flm_common.arrays import FloatArray
from flm_common.input_shaper import SHAPERS, ShapedMove, ShaperSpec, shaped
from flm_common.trajectory import Move345
from flm_sim.design.residual import residual_frequency_damping
from flm_sim.physics.chain import ChainModel
from flm_sim.physics.config import TwinConfig
from flm_sim.physics.modes import first_mode

__all__ = ["MISMATCH", "OFF_FRACTION", "RESIDUAL_WINDOW_S", "ShapeStudy", "ShapedRun",
           "residual_peak", "shape_figure", "shape_lines", "shape_study", "shape_summary"]

#: the window after the move in which the residual vibration is measured [s]
RESIDUAL_WINDOW_S = 1.0
#: the plain move's residual this far from the design frequency (a fraction) is warned of
MISMATCH = 0.05
#: the design error the robustness is judged at
OFF_FRACTION = 0.10


def residual_peak(t: FloatArray, y: FloatArray, end_s: float,
                  window_s: float = RESIDUAL_WINDOW_S) -> float:
    """Peak |y| in ``window_s`` after ``end_s``, the move's last setpoint."""
    after = (t > end_s) & (t <= end_s + window_s)
    return float(np.abs(y[after]).max())


@dataclass
class ShapedRun:
    """One shaped run: the shaper, the mode it was designed for, the residual it left."""

    kind: str
    design_hz: float
    design_off: float  # the design frequency's relative error (0: the twin's own mode)
    duration_s: float  # first to last setpoint
    added_s: float  # what the shaper adds to the 3-4-5 move
    residual_tip_m: float
    reduction: float  # 1 - residual / the plain move's
    t: FloatArray = field(repr=False)
    tip: FloatArray = field(repr=False)


@dataclass
class ShapeStudy:
    """The shapers of a configuration against its plain move: each run and its residual."""

    mode_hz: float
    mode_zeta: float
    plain: ShapedRun
    runs: list[ShapedRun]
    #: the plain move's residual at the tip: its dominant frequency [Hz], and a warning when
    #: that is not the frequency the shapers were designed for
    residual_hz: float = math.nan
    warning: str | None = None


def shape_study(config: TwinConfig, target_deg: float = 45.0, duration_s: float = 1.0,
                off: float = OFF_FRACTION, design_hz: float | None = None,
                output_rate: float = 1000.0) -> ShapeStudy:
    """Every shaper for the twin's first mode (or ``design_hz``) and ``off`` above it."""
    hz, zeta = first_mode(config)
    design = hz if design_hz is None else design_hz
    model = ChainModel(config)
    base = Move345(0.0, math.radians(target_deg), duration_s)

    def run(kind: str, at_hz: float, error: float, plain: float | None) -> ShapedRun:
        move = shaped(base, None if kind == "none" else ShaperSpec(kind, at_hz, zeta))
        t_end = move.duration + RESIDUAL_WINDOW_S
        res = model.simulate(move, t_end + 0.5 / output_rate, output_rate=output_rate)
        tip = res.sensor_deflection[:, 0]
        residual = residual_peak(res.t, tip, move.duration)
        added = move.shaper.delay if isinstance(move, ShapedMove) else 0.0
        return ShapedRun(kind, at_hz, error, move.duration, added, residual,
                         1.0 - residual / plain if plain else 0.0, res.t, tip)

    plain = run("none", design, 0.0, None)
    runs = []
    for kind in SHAPERS[1:]:
        for error in (design / hz - 1.0, design * (1.0 + off) / hz - 1.0):
            runs.append(run(kind, hz * (1.0 + error), error, plain.residual_tip_m))
    after = plain.t > plain.duration_s
    residual_hz, _ = residual_frequency_damping(plain.t[after], plain.tip[after])
    warning = None
    if math.isfinite(residual_hz) and abs(residual_hz / design - 1.0) > MISMATCH:
        warning = (f"the tip's residual rings at {residual_hz:.2f} Hz, not at the "
                   f"{design:.2f} Hz the shapers are designed for (another cable state or a "
                   "higher mode carries it), so they cut less than designed: try --hz "
                   f"{residual_hz:.2f}")
    return ShapeStudy(hz, zeta, plain, runs, residual_hz, warning)


def shape_summary(study: ShapeStudy) -> dict[str, Any]:
    """The study as plain data: the mode, and each run's figures (the plain move's, each
    shaper's)."""
    def run(r: Any) -> dict[str, Any]:
        return {k: getattr(r, k) for k in ("kind", "design_hz", "design_off", "duration_s",
                                           "added_s", "residual_tip_m", "reduction")}
    return {"mode_hz": study.mode_hz, "mode_zeta": study.mode_zeta, "plain": run(study.plain),
            "shapers": [run(r) for r in study.runs], "residual_hz": study.residual_hz,
            "warning": study.warning}


def shape_lines(summary: Mapping[str, Any]) -> list[str]:
    """:func:`shape_summary` as text."""
    plain = summary["plain"]
    lines = [f"first mode of the twin: {summary['mode_hz']:.4f} Hz, damping ratio "
             f"{summary['mode_zeta']:.3g}",
             f"  plain 3-4-5 move: {plain['duration_s']:g} s, residual tip vibration "
             f"{1e3 * plain['residual_tip_m']:.3f} mm",
             f"  {'shaper':<7}{'designed at':>18}{'duration':>11}{'adds':>9}{'residual':>12}"
             f"{'cut':>9}"]
    for r in summary["shapers"]:
        design = f"{r['design_hz']:.3f} Hz" + (f" ({100 * r['design_off']:+.0f} %)"
                                               if abs(r["design_off"]) > 1e-9 else "")
        lines.append(f"  {r['kind']:<7}{design:>18}{r['duration_s']:>9.3f} s"
                     f"{r['added_s']:>7.3f} s{1e3 * r['residual_tip_m']:>9.3f} mm"
                     f"{100 * r['reduction']:>8.1f} %")
    if summary.get("warning"):
        lines.append(f"  warning: {summary['warning']}")
    return lines


def shape_figure(study: ShapeStudy, path: Path) -> None:
    """The tip's deflection for the plain move and each shaper at the design frequency (solid)
    and off it (dashed), time from the move's start (for flm shape and the demo report)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.plot(study.plain.t, 1e3 * study.plain.tip, color="k",
            label=f"3-4-5 ({1e3 * study.plain.residual_tip_m:.2f} mm after)")
    colors = {"zv": "C0", "zvd": "C1", "ei": "C2"}
    for run in study.runs:
        exact = abs(run.design_off) < 1e-9
        label = f"{run.kind}" + ("" if exact else f" {100 * run.design_off:+.0f} %") + \
            f" ({1e3 * run.residual_tip_m:.2f} mm, +{run.added_s:.2f} s)"
        ax.plot(run.t, 1e3 * run.tip, color=colors[run.kind], ls="-" if exact else "--",
                lw=1.0, label=label)
    ax.set_xlabel("time from the move's start [s]")
    ax.set_ylabel("tip deflection [mm]")
    ax.set_title(f"input shapers for the first mode, {study.mode_hz:.3f} Hz")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
