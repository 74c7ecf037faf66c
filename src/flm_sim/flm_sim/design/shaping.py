"""`flm shape`: what the input shapers of the hub's move (flm_common.input_shaper, the same ones
hub_driver and the twin run) do on the twin: the residual vibration at a laser (the tip by
default, or mid-link) after the plain 3-4-5 move and after each shaper, designed for the modes
that carry that residual (flm_sim.design.residual_modes; several modes: the shapers
convolved), exactly and with every frequency OFF_FRACTION above and below, and the time each
adds. Pure.

The targets it is held to: every shaper designed right cuts the residual by
TARGET_CUT; the robust ones (ZVD, EI) keep ROBUST_CUT with the frequencies 10 % off. Where a
configuration misses one, the study says so and why: a cable going slack in the move (the
residual then comes from the cables' slack and taut changes, which no linear shaper cancels),
a link near buckling (its response is amplitude-dependent), or a residual spread over more
modes than the design takes.

The residual is measured as ``flm compare`` and ``flm sweep`` measure it: the peak |deflection|
in the first second after the move's last setpoint.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flm_common.arrays import FloatArray
from flm_common.input_shaper import SHAPERS, ShapedMove, ShaperSpec, shaped
from flm_common.trajectory import Move345
from flm_sim.design.identification import IdentifiedModel
from flm_sim.design.residual_modes import (
    LEFT_FRACTION,
    OUTPUTS,
    ResidualMode,
    design_modes,
    residual_modes,
)
from flm_sim.physics.cable_state import CableState, cable_state
from flm_sim.physics.chain import ChainModel
from flm_sim.physics.config import TwinConfig

__all__ = ["MISMATCH", "OFF_FRACTION", "RESIDUAL_WINDOW_S", "ROBUST", "ROBUST_CUT", "TARGET_CUT",
           "ShapeStudy", "ShapedRun", "residual_peak", "shape_figure", "shape_lines",
           "shape_study", "shape_study_on_model", "shape_summary", "shaper_parameters"]

#: the window after the move in which the residual vibration is measured [s]
RESIDUAL_WINDOW_S = 1.0
#: a mode carrying the residual this far (a fraction) from every frequency given is warned of
MISMATCH = 0.05
#: the design error the robustness is judged at
OFF_FRACTION = 0.10
#: the cut every shaper designed at the right frequencies is held to
TARGET_CUT = 0.90
#: the cut the robust shapers keep with the frequencies OFF_FRACTION off
ROBUST_CUT = 0.85
ROBUST = ("zvd", "ei")


def residual_peak(t: FloatArray, y: FloatArray, end_s: float,
                  window_s: float = RESIDUAL_WINDOW_S) -> float:
    """Peak |y| in ``window_s`` after ``end_s``, the move's last setpoint."""
    after = (t > end_s) & (t <= end_s + window_s)
    return float(np.abs(y[after]).max())


@dataclass
class ShapedRun:
    """One shaped run: the shaper, the modes it was designed for, the residual it left."""

    kind: str
    design_hz: tuple[float, ...]  # the frequencies it was designed at
    design_off: float  # their relative error (0: the twin's own modes)
    duration_s: float  # first to last setpoint
    added_s: float  # what the shaper adds to the 3-4-5 move
    residual_m: float  # at the study's output laser
    reduction: float  # 1 - residual / the plain move's
    t: FloatArray = field(repr=False)
    y: FloatArray = field(repr=False)


@dataclass
class ShapeStudy:
    """The shapers of a configuration against its plain move: each run and its residual."""

    output: str
    #: the twin's cable state (None: a study on a model identified from a bag)
    state: CableState | None
    #: the residual's modes at the output, largest first, and the ones designed for
    modes: list[ResidualMode]
    design: list[ResidualMode]
    plain: ShapedRun
    runs: list[ShapedRun]
    warnings: list[str] = field(default_factory=list)

    @property
    def mode_hz(self) -> float:
        """The first design mode's frequency [Hz]."""
        return self.design[0].hz

    @property
    def mode_zeta(self) -> float:
        """The first design mode's damping ratio."""
        return self.design[0].zeta


def shaper_parameters(design: Sequence[ResidualMode]) -> dict[str, Any]:
    """The hub nodes' move.shaper_* parameters for a design (with move.shaper the kind)."""
    first, *more = design
    return {"move.shaper_hz": round(first.hz, 4), "move.shaper_zeta": round(first.zeta, 6),
            "move.shaper_more_hz": [round(m.hz, 4) for m in more],
            "move.shaper_more_zeta": [round(m.zeta, 6) for m in more]}


#: what a study runs a move on: the move -> times [s] and the output laser's deflection [m]
Plant = Callable[[Move345 | ShapedMove], tuple[FloatArray, FloatArray]]


def shape_study(config: TwinConfig, target_deg: float = 45.0, duration_s: float = 1.0,
                off: float = OFF_FRACTION, design_hz: Sequence[float] | None = None,
                output: str = "tip", output_rate: float = 1000.0) -> ShapeStudy:
    """Every shaper for the modes carrying the twin's residual at ``output`` (or at
    ``design_hz``), run on the twin, exactly and ``off`` above and below them."""
    if output not in OUTPUTS:
        raise ValueError(f"output must be one of {list(OUTPUTS)}, got {output!r}")
    base = Move345(0.0, math.radians(target_deg), duration_s)
    model = ChainModel(config)
    column = 0 if output == "tip" else 1

    def twin(move: Move345 | ShapedMove) -> tuple[FloatArray, FloatArray]:
        t_end = move.duration + RESIDUAL_WINDOW_S
        res = model.simulate(move, t_end + 0.5 / output_rate, output_rate=output_rate)
        return res.t, res.sensor_deflection[:, column]

    return _study(twin, base, residual_modes(config, base, output), design_hz, off, output,
                  cable_state(config, base))


def shape_study_on_model(model: IdentifiedModel, target_deg: float = 45.0,
                         duration_s: float = 1.0, off: float = OFF_FRACTION,
                         design_hz: Sequence[float] | None = None,
                         output: str = "tip") -> ShapeStudy:
    """As :func:`shape_study`, for the rig a bag recorded: the design from the modes
    identified there (their amplitudes at ``output``), each move run through the model
    identified from it (flm_sim.design.identification)."""
    if output not in OUTPUTS:
        raise ValueError(f"output must be one of {list(OUTPUTS)}, got {output!r}")
    base = Move345(0.0, math.radians(target_deg), duration_s)
    column = 0 if output == "tip" else 1
    found = model.modes[:-1]  # the last is the residual flexibility, not a mode of the link
    total = sum(m.amplitude_m[output] for m in found) or 1.0
    modes = sorted((ResidualMode(m.hz, m.zeta, m.amplitude_m[output],
                                 m.amplitude_m[output] / total) for m in found),
                   key=lambda m: -m.share)

    def identified(move: Move345 | ShapedMove) -> tuple[FloatArray, FloatArray]:
        t = np.arange(0.0, move.duration + RESIDUAL_WINDOW_S + model.dt, model.dt)
        return t, model.simulate(move.sample(t)[0])[column]

    return _study(identified, base, modes, design_hz, off, output, None)


def _study(plant: Plant, base: Move345, modes: list[ResidualMode],
           design_hz: Sequence[float] | None, off: float, output: str,
           state: CableState | None) -> ShapeStudy:
    """Every shaper for the design (the modes' own, or at ``design_hz``) run on ``plant``."""
    if design_hz:
        # the modes given, each with the damping of the mode nearest it
        design = [ResidualMode(hz, min(modes, key=lambda m: abs(m.hz - hz)).zeta, math.nan,
                               math.nan) for hz in design_hz]
    else:
        design = design_modes(modes)
    if not design:
        raise ValueError("no mode carries the residual: nothing to shape for")

    def run(kind: str, error: float, plain: float | None) -> ShapedRun:
        at = tuple(m.hz * (1.0 + error) for m in design)
        spec = None if kind == "none" else ShaperSpec(
            kind, at[0], design[0].zeta, tuple((h, m.zeta) for h, m in zip(
                at[1:], design[1:], strict=True)))
        move = shaped(base, spec)
        t, y = plant(move)
        residual = residual_peak(t, y, move.duration)
        added = move.shaper.delay if isinstance(move, ShapedMove) else 0.0
        return ShapedRun(kind, at, error, move.duration, added, residual,
                         1.0 - residual / plain if plain else 0.0, t, y)

    plain = run("none", 0.0, None)
    runs = [run(kind, error, plain.residual_m) for kind in SHAPERS[1:]
            for error in (0.0, off, -off)]
    return ShapeStudy(output, state, modes, design, plain, runs,
                      _warnings(state, modes, design, runs, off, output))


def _warnings(state: CableState | None, modes: list[ResidualMode], design: list[ResidualMode],
              runs: list[ShapedRun], off: float, output: str) -> list[str]:
    """What the study warns of: the targets missed, and why."""
    out = []
    short = [r for r in runs if r.design_off == 0.0 and r.reduction < TARGET_CUT]
    fragile = [r for r in runs if r.kind in ROBUST and r.design_off != 0.0
               and r.reduction < ROBUST_CUT]
    if short or fragile:
        missed = ", ".join(
            [f"{r.kind} cuts {100 * r.reduction:.0f} %" for r in short]
            + [f"{r.kind} {100 * r.design_off:+.0f} % off cuts {100 * r.reduction:.0f} %"
               for r in fragile])
        covered = sum(m.share for m in modes
                      if any(abs(m.hz / d.hz - 1.0) <= MISMATCH for d in design))
        if 1.0 - covered > 2 * LEFT_FRACTION:
            why = (f"the frequencies designed for leave {100 * (1.0 - covered):.0f} % of the "
                   "residual in other modes")
        elif state is None:
            why = ("the identified model's modes leave it (a mode the identification did not "
                   "see, or the rig not linear there): add modes with --hz")
        elif state.state in ("slack_in_move", "partly_slack"):
            where = "in the move" if state.state == "slack_in_move" else "after the move"
            why = (f"a cable goes slack {where} (cable state {state.state}), so the residual "
                   "comes from its slack and taut changes, which no linear shaper cancels: "
                   f"raise cables.pretension above {state.linear_swing_n:.2g} N")
        elif state.near_buckling:
            why = (f"the link is near buckling ({100 * state.buckling_fraction:.0f} % of its "
                   "first mode's stiffness taken by the pretension): its response is "
                   "amplitude-dependent; lower the pretension")
        else:
            why = (f"the modes designed for carry {100 * covered:.0f} % of the residual; the "
                   "rest is spread over others: add them with --hz")
        out.append(f"target missed ({missed}; the targets: {100 * TARGET_CUT:.0f} % designed "
                   f"right, {100 * ROBUST_CUT:.0f} % for ZVD and EI {100 * off:.0f} % off): "
                   f"{why}")
    # frequencies given (--hz) that miss a mode the residual needs cancelled
    for mode in design_modes(modes):
        if all(abs(mode.hz / m.hz - 1.0) > MISMATCH for m in design):
            out.append(f"the {output} residual rings at {mode.hz:.2f} Hz too "
                       f"({100 * mode.share:.0f} % of it), which the frequencies given do not "
                       f"cancel: add --hz {mode.hz:.2f}")
    return out


def shape_summary(study: ShapeStudy) -> dict[str, Any]:
    """The study as plain data: the cable state, the residual's modes and the design's, and
    each run's figures (the plain move's, each shaper's)."""
    def run(r: ShapedRun) -> dict[str, Any]:
        return {k: getattr(r, k) for k in ("kind", "design_hz", "design_off", "duration_s",
                                           "added_s", "residual_m", "reduction")}

    def mode(m: ResidualMode) -> dict[str, float]:
        return {"hz": m.hz, "zeta": m.zeta, "amplitude_m": m.amplitude_m, "share": m.share}

    state = study.state
    return {"output": study.output, "cable_state": state.state if state else "identified",
            "cable_state_text": state.describe() if state else
            "not modelled: the design and the runs are the model identified from the bag",
            "modes": [mode(m) for m in study.modes[:4]],
            "design": [mode(m) for m in study.design],
            "parameters": shaper_parameters(study.design),
            "plain": run(study.plain), "shapers": [run(r) for r in study.runs],
            "warnings": study.warnings}


def shape_lines(summary: Mapping[str, Any]) -> list[str]:
    """:func:`shape_summary` as text."""
    plain = summary["plain"]
    design = " + ".join(f"{m['hz']:.3f} Hz" + (f" ({100 * m['share']:.0f} %)"
                                                if math.isfinite(m["share"]) else "")
                        for m in summary["design"])
    lines = [f"cables: {summary['cable_state_text']}",
             f"residual at the {summary['output']} laser, by mode: "
             + ", ".join(f"{m['hz']:.3f} Hz {100 * m['share']:.0f} %"
                         for m in summary["modes"][:3]),
             f"designed for: {design}",
             f"  plain 3-4-5 move: {plain['duration_s']:g} s, residual "
             f"{1e3 * plain['residual_m']:.3f} mm",
             f"  {'shaper':<7}{'off':>6}{'duration':>11}{'adds':>9}{'residual':>12}{'cut':>9}"]
    for r in summary["shapers"]:
        off = f"{100 * r['design_off']:+.0f} %" if r["design_off"] else "-"
        lines.append(f"  {r['kind']:<7}{off:>6}{r['duration_s']:>9.3f} s"
                     f"{r['added_s']:>7.3f} s{1e3 * r['residual_m']:>9.3f} mm"
                     f"{100 * r['reduction']:>8.1f} %")
    params = summary["parameters"]
    lines.append("  on the hub nodes: move.shaper <kind>, "
                 + ", ".join(f"{k} {v}" for k, v in params.items()))
    lines.extend(f"  warning: {w}" for w in summary["warnings"])
    return lines


def shape_figure(study: ShapeStudy, path: Path) -> None:
    """The tip's deflection for the plain move and each shaper at the design frequency (solid)
    and off it (dashed), time from the move's start (for flm shape and the demo report)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.plot(study.plain.t, 1e3 * study.plain.y, color="k",
            label=f"3-4-5 ({1e3 * study.plain.residual_m:.2f} mm after)")
    colors = {"zv": "C0", "zvd": "C1", "ei": "C2"}
    for run in study.runs:
        if run.design_off < 0.0:
            continue  # below the modes: as the curve above them, drawn once
        exact = run.design_off == 0.0
        label = f"{run.kind}" + ("" if exact else f" {100 * run.design_off:+.0f} %") + \
            f" ({1e3 * run.residual_m:.2f} mm, +{run.added_s:.2f} s)"
        ax.plot(run.t, 1e3 * run.y, color=colors[run.kind], ls="-" if exact else "--",
                lw=1.0, label=label)
    ax.set_xlabel("time from the move's start [s]")
    ax.set_ylabel(f"{study.output} deflection [mm]")
    modes = " + ".join(f"{m.hz:.3f}" for m in study.design)
    ax.set_title(f"input shapers for the {study.output}'s residual modes, {modes} Hz")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
