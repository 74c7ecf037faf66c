"""The paper's study on the twin: frequencies, moves with 0/1/2 pairs and three payloads, the
second pair's location and the buckling check, written up as a Markdown report with figures
like the paper's (Fig. 3, 4, 6, 9, 13, 15). Pure: no rclpy; the ``flm demo`` command drives it.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flm_sim.attach import second_pair_location
from flm_sim.buckling import compression_along_move, critical_loads
from flm_sim.chain import ChainModel, SimResult
from flm_sim.config import TwinConfig, preset
from flm_sim.modes import natural_modes
from flm_sim.references import (
    PAPER_ANSYS_HZ,
    PAPER_HAMMER_HZ,
    PAPER_MOVE,
    PAPER_SECOND_PAIR_X,
)

PAYLOADS_KG = (0.18, 0.12, 0.06)
PAIRS = (0, 1, 2)
T_END_S = 2.0


@dataclass
class StudyResult:
    out: Path
    frequencies: dict[str, list[list[float]]]
    runs: dict[str, dict[str, float]]
    attach: dict[str, float]
    buckling: dict[str, float]
    figures: list[str] = field(default_factory=list)
    wall_s: float = 0.0


def _summary(res: SimResult) -> dict[str, float]:
    during, after = res.t <= PAPER_MOVE.duration, res.t > PAPER_MOVE.duration
    return {
        "peak_tip_mm": 1e3 * float(np.abs(res.sensor_deflection[during, 0]).max()),
        "peak_mid_mm": 1e3 * float(np.abs(res.sensor_deflection[during, 1]).max()),
        "residual_tip_mm": 1e3 * float(np.abs(res.sensor_deflection[after, 0]).max()),
        "peak_tension_n": float(res.tensions.max()) if res.tensions.size else 0.0,
        "peak_torque_nm": float(np.abs(res.hub_torque).max()),
    }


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

    progress("natural frequencies (both presets) ...")
    frequencies: dict[str, list[list[float]]] = {}
    for name in ("nominal", "paper"):
        cfg = preset(name)
        frequencies[name] = [
            natural_modes(cfg.with_overrides({"cables.pairs": p}), "taut").frequencies_hz
            .tolist() for p in PAIRS]
    shapes = {p: natural_modes(base.with_overrides({"cables.pairs": p}), "taut") for p in PAIRS}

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
        out=out, frequencies=frequencies, runs=runs,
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
                  "margin": check.margin},
        figures=[name for name, _ in figures])
    study.wall_s = time.perf_counter() - start
    _write_report(study, figures, preset_name)
    (out / "study.json").write_text(json.dumps({
        "frequencies_hz": frequencies, "runs": runs, "attach": study.attach,
        "buckling": study.buckling, "wall_s": study.wall_s}, indent=1))
    return study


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
    for p in PAIRS:
        lines.append(f"| {p} | {study.frequencies['nominal'][p][0]:.3f} | "
                     f"{study.frequencies['paper'][p][0]:.3f} | {PAPER_ANSYS_HZ[p]:.3f} | "
                     f"{PAPER_HAMMER_HZ[p]:.3f} |")
    lines += ["", "Nominal steel is far stiffer than the paper's rig; the `paper` preset is fitted "
              "to the ANSYS values (see docs/physics.md).", "",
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
              f"{100 * b['fraction_in_compression']:.1f} % of the move (eq. 6), peak "
              f"{b['peak_compression_n']:.2f} N, margin {b['margin']:.0f}x", "",
              "## Figures", ""]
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

    from flm_sim.twin_bag import write_scenario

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
