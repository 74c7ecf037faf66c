"""The paper's study on the twin: frequencies, moves with 0/1/2 pairs and three payloads, the
second pair's location and the buckling check, written up as a Markdown report with figures
like the paper's (Fig. 3, 4, 6, 9, 13, 15). Pure: no rclpy; the ``flm demo`` command drives it.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flm_sim.design.calibration import Measurement, calibrate
from flm_sim.design.shaping import shape_figure, shape_study
from flm_sim.physics.attach import second_pair_location
from flm_sim.physics.buckling import (
    MIN_SECOND_PAIR_FRACTION,
    compression_along_move,
    critical_loads,
    second_pair_lines,
    with_second_pair,
)
from flm_sim.physics.cable_state import cable_state
from flm_sim.physics.chain import ChainModel, SimResult
from flm_sim.physics.config import TwinConfig, preset
from flm_sim.physics.energy_check import energy_check
from flm_sim.physics.hammer import hammer_test
from flm_sim.physics.modes import euler_bernoulli_shapes, natural_modes, pinned_tip_modes
from flm_sim.physics.references import (
    PAPER_ANSYS_HZ,
    PAPER_HAMMER_HZ,
    PAPER_MOVE,
    PAPER_SECOND_PAIR_X,
)

__all__ = ["HELD_PRETENSIONS_N", "MID_LASER_X_M", "PAIRS", "PAYLOADS_KG", "SWEEP_X_M", "T_END_S",
           "StudyResult", "calibration_honesty", "record_bags", "run_study", "second_pair_sweep"]

PAYLOADS_KG = (0.18, 0.12, 0.06)
PAIRS = (0, 1, 2)
T_END_S = 2.0
#: where the second pair goes in the sweep [m] (0.293 l added)
SWEEP_X_M = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45)
#: the rig's mid-link laser [m]: where the sweep measures the mid deflection
MID_LASER_X_M = 0.3
#: pretensions held in the alternative fits of the paper preset [N]
HELD_PRETENSIONS_N = (0.0, 2.0, 5.0)


@dataclass
class StudyResult:
    """What ``flm demo`` wrote and measured: the report, the frequencies, the runs, the second
    pair's place and the other sections' figures."""

    out: Path
    frequencies: dict[str, list[list[float]]]
    runs: dict[str, dict[str, float]]
    attach: dict[str, float]
    buckling: dict[str, Any]
    sweep: list[dict[str, float]] = field(default_factory=list)
    calibration: list[dict[str, float]] = field(default_factory=list)
    buckling_lines: list[str] = field(default_factory=list)
    hammer: dict[str, list[float]] = field(default_factory=dict)
    #: a blow's energy drift per pair count, with and without the energy projection
    energy: list[dict[str, float]] = field(default_factory=list)
    #: the plain move and each shaper (at the mode and 10 % off): residual, time added
    shaping: list[dict[str, Any]] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    #: each preset's cable state for 0, 1, 2 pairs (the frequencies' variant)
    cable_states: dict[str, list[str]] = field(default_factory=dict)


def _summary(res: SimResult) -> dict[str, float]:
    during, after = res.t <= PAPER_MOVE.duration, res.t > PAPER_MOVE.duration
    return {
        "peak_tip_mm": 1e3 * float(np.abs(res.sensor_deflection[during, 0]).max()),
        "peak_mid_mm": 1e3 * float(np.abs(res.sensor_deflection[during, 1]).max()),
        "residual_tip_mm": 1e3 * float(np.abs(res.sensor_deflection[after, 0]).max()),
        "peak_tension_n": float(res.tensions.max()) if res.tensions.size else 0.0,
        "peak_torque_nm": float(np.abs(res.hub_torque).max()),
    }


def second_pair_sweep(base: TwinConfig) -> list[dict[str, float]]:
    """Two pairs, the second at each of SWEEP_X_M and 0.293 l: the chain's critical load, its
    first frequency, and the peak tip and mid-link (x = 0.3 m) deflection of the paper's move."""
    x_values = sorted({*SWEEP_X_M, round(MIN_SECOND_PAIR_FRACTION * base.link.length, 4)})
    rows = []
    for x in x_values:
        cfg = with_second_pair(base, x)
        res = ChainModel(cfg, sensor_x=[base.link.length, MID_LASER_X_M]).simulate(
            PAPER_MOVE, T_END_S, output_rate=1000.0)
        rows.append({"x_m": x, "critical_load_n": critical_loads(cfg).chain_with_cables_n,
                     "first_hz": float(natural_modes(cfg, count=1).frequencies_hz[0]),
                     "peak_tip_mm": 1e3 * float(np.abs(res.sensor_deflection[:, 0]).max()),
                     "peak_mid_mm": 1e3 * float(np.abs(res.sensor_deflection[:, 1]).max())})
    return rows


def calibration_honesty(base: TwinConfig) -> list[dict[str, float]]:
    """The paper preset's fit (E, Ec, T0 to the three ANSYS frequencies) and fits with T0
    held: each one's values, residual on the ANSYS frequencies, residual on the paper's hammer
    frequencies (not fitted) and the fraction of its buckling load the link is under at rest."""
    ansys = [Measurement(p, f) for p, f in enumerate(PAPER_ANSYS_HZ)]
    hammer = [Measurement(p, f) for p, f in enumerate(PAPER_HAMMER_HZ)]
    rows = []
    for t0 in (None, *HELD_PRETENSIONS_N):
        if t0 is None:
            res = calibrate(base, ansys, held_out=hammer)
        else:
            res = calibrate(base.with_overrides({"cables.pretension": t0}), ansys,
                            unknowns=("E", "Ec"), held_out=hammer)
        rows.append({"held_t0_n": math.nan if t0 is None else t0,
                     "e_gpa": res.fitted["E"] * 1e-9, "ec_gpa": res.fitted["Ec"] * 1e-9,
                     "t0_n": res.fitted.get("T0", t0 or 0.0),
                     "rms_ansys_percent": res.rms_residual_percent,
                     "rms_hammer_percent": res.held_out_rms_percent,
                     "degrees_of_freedom": res.degrees_of_freedom,
                     "condition_number": res.condition_number,
                     "buckling_fraction_at_rest": res.buckling_fraction_at_rest})
    return rows


def run_study(out: Path, base: TwinConfig | None = None, preset_name: str = "nominal",
              progress: Callable[[str], None] = print) -> StudyResult:
    """Run everything, write ``out/report.md``, ``out/figures/*.png``, ``out/runs/*.npz`` and
    ``out/study.json``; return the figures' data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    start = time.perf_counter()
    base = base or preset(preset_name)
    out.mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    (out / "runs").mkdir(exist_ok=True)

    progress("natural frequencies and cable states (both presets) ...")
    frequencies: dict[str, list[list[float]]] = {}
    cable_states: dict[str, list[str]] = {}
    for name in ("nominal", "paper"):
        cases = [preset(name).with_overrides({"cables.pairs": p}) for p in PAIRS]
        # each in the variant its cables are in (flm_sim.physics.cable_state)
        frequencies[name] = [natural_modes(c).frequencies_hz.tolist() for c in cases]
        cable_states[name] = [cable_state(c, PAPER_MOVE).state for c in cases]
    shapes = {p: natural_modes(base.with_overrides({"cables.pairs": p})) for p in PAIRS}

    progress("moves: 0, 1 and 2 pairs x 3 payloads ...")
    results: dict[tuple[int, float], SimResult] = {}
    runs: dict[str, dict[str, float]] = {}
    for pairs in PAIRS:
        for mass in PAYLOADS_KG:
            cfg = base.with_overrides({"cables.pairs": pairs, "payload.mass": mass})
            res = ChainModel(cfg).simulate(PAPER_MOVE, T_END_S, output_rate=1000.0)
            results[pairs, mass] = res
            key = f"pairs{pairs}_payload{round(mass * 1000)}g"
            res.save_npz(out / "runs" / f"{key}.npz", config_json=json.dumps(cfg.to_dict()))
            runs[key] = _summary(res)

    progress("second pair location and buckling check ...")
    attach = second_pair_location(base, PAPER_MOVE)
    loads = critical_loads(base.with_overrides({"cables.pairs": 2}))
    check = compression_along_move(base.with_overrides({"cables.pairs": 1}), PAPER_MOVE)
    near = critical_loads(base.with_overrides({"cables.pairs": 1}), second_pair_x=0.1)
    progress("the second pair swept along the link ...")
    sweep = second_pair_sweep(base)
    progress("how much the paper preset's fit is worth ...")
    honesty = calibration_honesty(preset("nominal"))
    progress("input shapers of the move, no cables ...")
    shaping = shape_study(base.with_overrides({"cables.pairs": 0}))
    progress("the hammer test ...")
    hammers = {p: hammer_test(preset("paper").with_overrides({"cables.pairs": p}))
               for p in PAIRS}
    progress("the energy of a free vibration ...")
    energy = [energy_check(base.with_overrides({"cables.pairs": p})) for p in PAIRS]

    figures = []

    def save(fig: Any, name: str, caption: str) -> None:
        fig.tight_layout()
        fig.savefig(out / "figures" / name, dpi=110)
        plt.close(fig)
        figures.append((name, caption))

    for pairs, fig_no in ((0, 3), (1, 4)):
        fig, ax = plt.subplots(figsize=(6.4, 3.6))
        for mass in PAYLOADS_KG:
            r = results[pairs, mass]
            ax.plot(r.t, 1e3 * r.sensor_deflection[:, 0], label=f"{1000 * mass:.0f} g")
        ax.axvline(PAPER_MOVE.duration, color="0.6", lw=0.8, ls="--")
        ax.set(xlabel="time [s]", ylabel="tip deflection [mm]",
               title=f"Tip deflection, {'no cables' if pairs == 0 else 'one pair'} "
                     f"(cf. paper Fig. {fig_no})")
        ax.legend(title="payload")
        save(fig, f"fig{fig_no}_tip_{pairs}pairs.png",
             f"Tip deflection during and after the 45 deg / 1 s move, "
             f"{'no cables' if pairs == 0 else 'one pair at the tip'}, three payloads "
             f"(paper Fig. {fig_no}).")

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.plot(attach.curve_x_m, 1e3 * attach.curve_y_m, label=f"t = {attach.at_time_s:.3f} s")
    ax.axvline(attach.suggested_x_m, color="C1", ls="--", label="peak")
    ax.axvline(PAPER_SECOND_PAIR_X, color="0.5", ls=":", label="paper: 0.3 m")
    ax.set(xlabel="x along the link [m]", ylabel="deflection [mm]",
           title="Largest deflection curve, one pair, 180 g (cf. paper Fig. 6)")
    ax.legend()
    save(fig, "fig6_max_deflection_curve.png",
         "The deflection curve (hub frame) whose maximum is the largest of the move, one pair, "
         "180 g (paper Fig. 6).")

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for p in PAIRS:
        m = shapes[p]
        ax.plot(m.x, m.shapes[0], label=f"{p} pair(s): {m.frequencies_hz[0]:.2f} Hz")
    ax.set(xlabel="x along the link [m]", ylabel="mode 1 (normalized)",
           title="First mode shape, hub clamped (cf. paper Fig. 9)")
    ax.legend()
    save(fig, "fig9_mode_shapes.png", "First mode shape and frequency for 0, 1 and 2 pairs "
         "(paper Fig. 9).")

    fig, axes = plt.subplots(1, 2, figsize=(9.6, 3.6), sharey=True)
    bare = base.with_overrides({"cables.pairs": 0, "payload.mass": 0.0})
    for ax, support, chain in ((axes[0], "free", natural_modes(bare, count=3)),
                               (axes[1], "pinned", pinned_tip_modes(bare, 3))):
        fine = np.linspace(0.0, 1.0, 201)
        beam = euler_bernoulli_shapes(support, fine, 3)
        for k in range(3):
            ax.plot(fine * base.link.length, beam[k], color=f"C{k}", lw=1.0,
                    label=f"beam, mode {k + 1}")
            ax.plot(chain.x, chain.shapes[k], "o", color=f"C{k}", ms=3,
                    label=f"chain, {chain.frequencies_hz[k]:.1f} Hz")
        ax.set(xlabel="x along the link [m]", title=f"clamped-{support}")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("mode shape (normalized)")
    save(fig, "fig5_analytic_mode_shapes.png",
         "The first three mode shapes of the clamped-free and clamped-pinned beam (lines, "
         "Euler-Bernoulli) and of the chain (dots; no payload; tip pinned for the second) "
         "(paper Fig. 5).")

    fig, axes = plt.subplots(3, 1, figsize=(6.4, 7.2))
    for ax, p in zip(axes, PAIRS, strict=True):
        h = hammers[p]
        keep = h.frequency_hz <= 60.0
        ax.semilogy(h.frequency_hz[keep], h.amplitude[keep], lw=0.8)
        for f in h.modal_hz[h.modal_hz <= 60.0]:
            ax.axvline(f, color="C1", ls="--", lw=0.8)
        ax.axvline(PAPER_HAMMER_HZ[p], color="C3", ls=":", lw=1.2)
        ax.set(ylabel="|FFT| [m]", title=f"{p} pair(s): dashed the twin's modes, dotted the "
               f"paper's test {PAPER_HAMMER_HZ[p]} Hz")
    axes[-1].set_xlabel("frequency [Hz]")
    save(fig, "fig11_hammer_test.png",
         "The twin's hammer test, `paper` preset: a 0.002 N s impulse at the tip, the spectrum "
         "of the tip laser over 8 s, the twin's natural frequencies dashed and the paper's "
         "test frequencies dotted (paper Fig. 11).")

    fig, axes = plt.subplots(2, 2, figsize=(9.6, 6.0), sharex=True)
    xs = [r["x_m"] for r in sweep]
    for ax, key, label in ((axes[0, 0], "critical_load_n", "critical load [N]"),
                           (axes[0, 1], "first_hz", "first frequency [Hz]"),
                           (axes[1, 0], "peak_tip_mm", "peak tip deflection [mm]"),
                           (axes[1, 1], "peak_mid_mm", "peak mid-link deflection [mm]")):
        ax.plot(xs, [r[key] for r in sweep], "o-")
        ax.axvline(PAPER_SECOND_PAIR_X, color="0.5", ls=":", label="paper: 0.3 m")
        ax.axvline(MIN_SECOND_PAIR_FRACTION * base.link.length, color="C3", ls="--",
                   label="0.293 l (eq. 11)")
        ax.set(ylabel=label)
    axes[0, 0].axhline(critical_loads(base.with_overrides({"cables.pairs": 1}))
                       .chain_with_cables_n, color="0.3", lw=0.8, label="one pair")
    axes[0, 0].legend(fontsize=7)
    for ax in axes[1]:
        ax.set_xlabel("second pair at x [m]")
    save(fig, "second_pair_sweep.png",
         "The second pair moved from 0.05 to 0.45 m: the chain's critical load (one pair's "
         "drawn), the first frequency, and the peak tip and mid-link (x = 0.3 m) deflection of "
         "the 45 deg / 1 s move, 180 g; the paper's 0.3 m and its 0.293 l threshold marked.")

    shape_figure(shaping, out / "figures" / "shaped_moves.png")
    figures.append(("shaped_moves.png",
                    "The 45 deg / 1 s move without cables, plain and input-shaped for the first "
                    f"mode ({shaping.mode_hz:.3f} Hz): the tip's deflection, each shaper "
                    "designed at the mode (solid) and 10 % above it (dashed); the residual "
                    "after the move and the time each adds in the legend (`flm shape`)."))

    for pairs, fig_no in ((1, 13), (2, 15)):
        r = results[pairs, 0.18]
        fig, ax = plt.subplots(figsize=(6.4, 3.6))
        ax.plot(r.t, 1e3 * r.sensor_deflection[:, 0], label="tip")
        ax.plot(r.t, 1e3 * r.sensor_deflection[:, 1], label="mid-link (x = 0.3 m)")
        ax.axvspan(0.0, PAPER_MOVE.duration, color="0.92", label="move (trigger high)")
        ax.set(xlabel="time [s]", ylabel="deflection [mm]",
               title=f"Tip and mid-link, {pairs} pair(s), 180 g (cf. paper Fig. {fig_no})")
        ax.legend()
        save(fig, f"fig{fig_no}_tip_mid_{pairs}pairs.png",
             f"Tip and mid-link deflection with {pairs} pair(s), 180 g (paper Fig. {fig_no}).")

    study = StudyResult(
        out=out, frequencies=frequencies, runs=runs, cable_states=cable_states,
        attach={"suggested_x_m": attach.suggested_x_m, "chord_peak_x_m": attach.chord_peak_x_m,
                "mode_peak_x_m": attach.mode_peak_x_m,
                "clamped_pinned_x_m": attach.clamped_pinned_x_m},
        buckling={"paper_eq7_n": loads.paper_fixed_pinned_n,
                  "exact_fixed_pinned_n": loads.exact_fixed_pinned_n,
                  "chain_one_pair_n": critical_loads(base).chain_with_cables_n,
                  "chain_two_pairs_n": loads.chain_with_cables_n,
                  "fraction_in_compression": check.paper_fraction_in_compression,
                  "peak_compression_n": max(check.paper_peak_compression_n,
                                            check.twin_peak_compression_n),
                  "margin": check.margin,
                  "rest_compression_n": check.rest_compression_n,
                  "peak_total_compression_n": check.peak_total_compression_n,
                  "critical_total_n": check.critical_total_n,
                  "verdict": check.verdict},
        sweep=sweep, calibration=honesty,
        buckling_lines=[*second_pair_lines(near), *second_pair_lines(loads)[1:]],
        hammer={str(p): h.peaks_hz(3).tolist() for p, h in hammers.items()},
        energy=[{"pairs": e.pairs, "impulse_n_s": e.impulse_n_s, "t_end_s": e.t_end_s,
                 "projected": e.projected, "plain": e.plain,
                 "largest_correction": e.largest_correction, "switches": e.switches}
                for e in energy],
        shaping=[{"kind": "none", "design_off": 0.0, "duration_s": shaping.plain.duration_s,
                  "added_s": 0.0, "residual_tip_m": shaping.plain.residual_m,
                  "reduction": 0.0},
                 *({"kind": r.kind, "design_off": r.design_off, "duration_s": r.duration_s,
                    "added_s": r.added_s, "residual_tip_m": r.residual_m,
                    "reduction": r.reduction} for r in shaping.runs)],
        figures=[name for name, _ in figures])
    study.wall_s = time.perf_counter() - start
    _write_report(study, figures, preset_name)
    (out / "study.json").write_text(json.dumps({
        "frequencies_hz": frequencies, "runs": runs, "attach": study.attach,
        "buckling": study.buckling, "second_pair_sweep": study.sweep,
        "calibration": study.calibration, "hammer_peaks_hz": study.hammer,
        "energy": study.energy,
        "shaping": study.shaping,
        "wall_s": study.wall_s}, indent=1, default=_json_number))
    return study


def _json_number(value: Any) -> Any:
    return float(value)


def _write_report(study: StudyResult, figures: list[tuple[str, str]], preset_name: str) -> None:
    lines = [
        "# The paper's study on the twin",
        "",
        f"Preset `{preset_name}` for the moves; N = 20; 45 deg / 1 s 3-4-5 move, 1 s settling; "
        f"made by `flm demo` in {study.wall_s:.1f} s.",
        "",
        "## Fundamental frequencies [Hz], hub clamped",
        "",
        "| pairs | nominal steel | `paper` preset (calibrated) | paper, ANSYS | paper, hammer |",
        "|---|---|---|---|---|",
    ]
    states = study.cable_states or {"nominal": ["-"] * 3, "paper": ["-"] * 3}
    for p in PAIRS:
        lines.append(f"| {p} | {study.frequencies['nominal'][p][0]:.3f} "
                     f"({states['nominal'][p]}) | {study.frequencies['paper'][p][0]:.3f} "
                     f"({states['paper'][p]}) | {PAPER_ANSYS_HZ[p]:.3f} | "
                     f"{PAPER_HAMMER_HZ[p]:.3f} |")
    lines += ["", "Each in its cable state for the move (flm_sim.physics.cable_state): "
              "`one_cable`, nominal steel without pretension, one cable of each pair pulling at "
              "a time; `taut`, the `paper` preset's 15.3 N keeping both taut. Nominal steel is "
              "far stiffer than the paper's rig; the `paper` preset is fitted to the ANSYS "
              "values (see docs/physics.md).", "",
              "## Moves", "",
              "| run | peak tip [mm] | peak mid-link [mm] | residual tip [mm] | peak tension [N] |"
              " peak torque [N m] |", "|---|---|---|---|---|---|"]
    for key, r in study.runs.items():
        lines.append(f"| {key} | {r['peak_tip_mm']:.4f} | {r['peak_mid_mm']:.4f} | "
                     f"{r['residual_tip_mm']:.4f} | {r['peak_tension_n']:.3f} | "
                     f"{r['peak_torque_nm']:.3f} |")
    a, b = study.attach, study.buckling
    lines += ["", "## Second pair location (Section 3)", "",
              f"- peak of the largest deflection curve: x = {a['suggested_x_m']:.3f} m",
              f"- the same curve measured from the hub-tip chord: x = {a['chord_peak_x_m']:.3f} m",
              f"- first mode with the tip pair: x = {a['mode_peak_x_m']:.3f} m",
              f"- clamped-pinned beam: x = {a['clamped_pinned_x_m']:.3f} m; the paper: "
              f"{PAPER_SECOND_PAIR_X} m",
              "", "## Buckling (Section 3.1-3.2)", "",
              f"- eq. 7: {b['paper_eq7_n']:.1f} N; exact fixed-pinned "
              f"{b['exact_fixed_pinned_n']:.1f} N; the chain with one pair "
              f"{b['chain_one_pair_n']:.1f} N, with two {b['chain_two_pairs_n']:.1f} N",
              f"- the 45 deg / 1 s move with one pair: in compression "
              f"{100 * b['fraction_in_compression']:.1f} % of the move (eq. 6), peak total "
              f"compression {b['peak_total_compression_n']:.2f} N (at rest "
              f"{b['rest_compression_n']:.2f} N) against a total critical load "
              f"{b['critical_total_n']:.1f} N: margin {b['margin']:.2f}x, {b['verdict']}",
              "", "The paper's rule for the second pair, and the chain's figures beside it "
              "(N = 20):", "", "```", *study.buckling_lines, "```", "",
              "### The second pair along the link", "",
              "| x2 [m] | critical load [N] | first frequency [Hz] | peak tip [mm] | "
              "peak mid-link [mm] |", "|---|---|---|---|---|"]
    for r in study.sweep:
        lines.append(f"| {r['x_m']:.4f} | {r['critical_load_n']:.1f} | {r['first_hz']:.2f} | "
                     f"{r['peak_tip_mm']:.4f} | {r['peak_mid_mm']:.4f} |")
    lines += ["", "Any second pair raises the chain's buckling load above one pair's, inside "
              "0.293 l too: the paper's eq. 9-11 compare segment loads, not the link's.", "",
              "## What the `paper` preset is, and is not", "",
              "The preset fits E, Ec and T0 to the three ANSYS frequencies: three numbers, "
              "three unknowns, no residual and no degree of freedom left to test the model "
              "with. It puts the link at rest under the share of its buckling load given "
              "below: its frequencies then come mostly from that compression. Fits with T0 "
              "held show what else explains the same data, and how each does on the "
              "paper's hammer-test frequencies (1.356 / 6.66 / 12.31 Hz), which none was "
              "fitted to:", "",
              "| T0 | E [GPa] | Ec [GPa] | T0 [N] | RMS on ANSYS [%] | RMS on hammer [%] | "
              "dof | condition | at rest / buckling |", "|---|---|---|---|---|---|---|---|---|"]
    for r in study.calibration:
        held = "fitted" if math.isnan(r["held_t0_n"]) else f"held {r['held_t0_n']:g} N"
        lines.append(f"| {held} | {r['e_gpa']:.2f} | {r['ec_gpa']:.2f} | {r['t0_n']:.2f} | "
                     f"{r['rms_ansys_percent']:.3g} | {r['rms_hammer_percent']:.2f} | "
                     f"{r['degrees_of_freedom']} | {r['condition_number']:.3g} | "
                     f"{100 * r['buckling_fraction_at_rest']:.0f} % |")
    lines += ["", "What it reproduces: the ANSYS table (by construction). What flm does not "
              "model: the experiments' deflections, roughly ten times the simulated ones, and "
              "their higher-frequency content (the paper's Figs. 14 and 16): the cables are "
              "straight springs here, with no bending, sag or slack zones along them, and the "
              "clamp and hub are rigid; see docs/physics.md.", "",
              "The twin's hammer test (Fig. 11), `paper` preset: spectrum peaks at "
              + "; ".join(f"{p} pair(s) {', '.join(f'{f:.2f}' for f in study.hammer[str(p)])} "
                          f"Hz" for p in PAIRS) + ".", ""]
    first = study.energy[0]
    lines += ["## Energy of a free vibration", "",
              f"A {first['impulse_n_s']:g} N s blow at the tip, hub held, damping off, "
              f"{first['t_end_s']:g} s at the default step: the largest drift of the energy "
              "from its start (100 Hz samples), with the integrator's energy projection and "
              "without it (docs/physics.md: the chain's unresolved highest modes walk through "
              "the cables' switching), the projection's largest correction in one step (relative "
              "to the energy), and the cables' changes of state seen from one sample to the "
              "next:", "",
              "| pairs | with the projection | without | largest correction | switches |",
              "|---|---|---|---|---|"]
    lines += [f"| {e['pairs']} | {e['projected']:.1e} | {e['plain']:.1e} | "
              f"{e['largest_correction']:.1e} | {e['switches']} |" for e in study.energy]
    lines += ["",
              "## Shaped moves", "",
              "The 45 deg / 1 s move without cables leaves the tip vibrating (the paper's "
              "Fig. 3: 16 mm). `move.shaper` on hub_driver and the twin convolves the 3-4-5 "
              "curve with a shaper's impulses for the modes that carry the tip's residual "
              "(here the first alone; `flm shape`):", "",
              "| shaper | designed | duration [s] | adds [s] | residual tip [mm] | cut |",
              "|---|---|---|---|---|---|"]
    for run in study.shaping:
        design = "-" if run["kind"] == "none" else (
            "at the mode" if abs(run["design_off"]) < 1e-9 else
            f"{100 * run['design_off']:+.0f} %")
        lines.append(f"| {run['kind']} | {design} | {run['duration_s']:.3f} | "
                     f"{run['added_s']:.3f} | {1e3 * run['residual_tip_m']:.3f} | "
                     f"{100 * run['reduction']:.1f} % |")
    lines += ["", "## Figures", ""]
    for name, caption in figures:
        lines += [f"![{caption}](figures/{name})", "", f"*{caption}*", ""]
    lines += ["Time series of every run: `runs/*.npz` (numpy.load; keys t, sensor_deflection, "
              "joints, tensions, hub_angle, ...).", ""]
    (study.out / "report.md").write_text("\n".join(lines))


def record_bags(out: Path, preset_name: str, progress: Callable[[str], None] = print,
                namespace: str = "flm") -> list[Path]:
    """The study's moves as the twin in ``namespace`` would publish them, one bag per run under
    ``out/bags`` (written afresh): 0, 1 and 2 pairs x 3 payloads, the move at 0.5 s, 3 s
    each."""
    import shutil

    from flm_sim.twin.bag import write_scenario

    folder = out / "bags"
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    progress("bags: the same moves on the twin's topics ...")
    paths = []
    for pairs in PAIRS:
        for mass in PAYLOADS_KG:
            path = folder / f"pairs{pairs}_payload{round(mass * 1000)}g"
            write_scenario(path, {"preset": preset_name, "cable_pairs": pairs,
                                  "payload_kg": mass}, 3.0, 0.5,
                           custom_data={"run.cable_pairs": str(pairs),
                                        "run.payload_kg": f"{mass:g}"}, namespace=namespace)
            paths.append(path)
    return paths
