"""``flm study control``: active vibration control against cable stiffening on the twin, a table,
a figure and a bag per run (flm_sim.design.control_study)."""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from flm_common.cli_support import CliError, SubParsers, show
from flm_sim.commands.options import add_move_options, move_from_args

__all__ = ["register", "study_result", "study_text"]


def register(sub: SubParsers) -> None:
    """Add ``flm study`` (its study ``control``) to the command line."""
    p = sub.add_parser("study", help="the studies that hold methods side by side on the twin")
    studies = p.add_subparsers(dest="study", metavar="STUDY", required=True)
    c = studies.add_parser("control", help="the default move open loop, shaped, under LQG "
                           "and with cables, for both presets; then the controller's "
                           "robustness")
    add_move_options(c)
    c.add_argument("--presets", nargs="+", default=["nominal", "paper"],
                   choices=("nominal", "paper"), help="the presets to run (both)")
    c.add_argument("--no-robustness", action="store_true", help="skip the robustness grid")
    c.add_argument("--no-bags", action="store_true", help="write no bag per run")
    c.add_argument("--out", type=Path, default=Path("out/study_control"),
                   help="folder for study.json, control.png and bags/ (out/study_control)")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=_control)


def _control(args: argparse.Namespace) -> int:
    try:
        result = study_result(move_from_args(args), args.presets, not args.no_robustness,
                              args.out, not args.no_bags,
                              lambda text: print(f"  running: {text}", file=sys.stderr,
                                                 flush=True))
    except (ValueError, OSError) as exc:
        raise CliError(str(exc)) from exc
    return show(result, args.json, study_text)


def study_result(move: Any, presets: list[str], robust: bool, out: Path, bags: bool,
                 progress: Any = None) -> dict[str, Any]:
    """Run the study; write study.json, control.png and (``bags``) one bag per run under
    ``out``; the result as JSON."""
    from flm_sim.design.control_study import row_dict, run_study

    out.mkdir(parents=True, exist_ok=True)
    runner = None
    written: dict[str, str] = {}
    if bags:
        from flm_sim.twin.bag import write_closed_loop

        folder = out / "bags"
        folder.mkdir(exist_ok=True)

        def runner(config: Any, gains: Any, mv: Any, label: str = "",
                   preset_name: str = "nominal", **kwargs: Any) -> Any:
            path = folder / _slug(label)
            if path.exists():
                import shutil

                shutil.rmtree(path)
            written[label] = str(path)
            return write_closed_loop(path, config, preset_name, gains, mv,
                                     custom_data={"study": label}, **kwargs)

    study = run_study(move, presets, robust, runner, progress or (lambda text: None))
    result = {"move": study["move"], "limits": study["limits"],
              "rows": [row_dict(r) for r in study["rows"]],
              "robust": [row_dict(r) for r in study["robust"]],
              "bags": written, "figure": str(out / "control.png")}
    _figure(study, out / "control.png")
    (out / "study.json").write_text(json.dumps(result, indent=1, default=_json_default))
    return result


def _json_default(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return float(value)


def _slug(label: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", label.lower()).strip("_")


def _fmt(value: float, digits: int = 2) -> str:
    if value is None or not math.isfinite(value):
        return "never" if value == math.inf else "-"
    return f"{value:.{digits}f}"


def study_text(result: Mapping[str, Any]) -> str:
    """``flm study control``'s result as the text it prints."""
    lim = result["limits"]
    mv = result["move"]
    lines = [f"the {mv['target_deg']:g} deg / {mv['duration_s']:g} s move on the twin; settle: "
             "the tip's residual below 0.1 mm for good, after the move [s]; H54 limits: "
             f"{lim['velocity']:.2f} rad/s, {lim['acceleration']:g} rad/s^2, "
             f"{lim['torque_nm']:g} N m",
             f"{'case':34s} {'tip':>6s} {'q-stat':>6s} {'mid':>6s} {'after':>7s} "
             f"{'settle':>7s} {'hub err':>8s} {'rate':>5s} {'accel':>5s} {'torque':>6s} "
             f"{'energy':>6s}",
             f"{'':34s} {'mm':>6s} {'mm':>6s} {'mm':>6s} {'mm':>7s} {'s':>7s} {'deg':>8s} "
             f"{'rad/s':>5s} {'r/s2':>5s} {'N m':>6s} {'J':>6s}"]

    def row(r: Mapping[str, Any], label: str) -> str:
        return (f"{label:34s} {_fmt(r['peak_tip_mm']):>6s} "
                f"{_fmt(r.get('quasi_static_mm', math.nan)):>6s} {_fmt(r['peak_mid_mm']):>6s} "
                f"{_fmt(r['peak_tip_after_mm'], 3):>7s} {_fmt(r['settle_s'], 3):>7s} "
                f"{_fmt(r['hub_error_end_deg'], 3):>8s} {_fmt(r['peak_rate']):>5s} "
                f"{_fmt(r['peak_accel']):>5s} {_fmt(r['peak_torque_nm'], 3):>6s} "
                f"{_fmt(r['energy_j'], 3):>6s}")

    for r in result["rows"]:
        lines.append(row(r, r["label"]))
        if r["note"]:
            lines.append(f"{'':4s}{r['note']}")
        if r.get("fallback"):
            lines.append(f"{'':4s}the controller stopped: {r['fallback']}")
    if result["robust"]:
        lines.append("")
        lines.append("robustness: the nominal bare link's LQG (largest closed-loop |z| on the "
                     "changed plant; settle against the design's)")
        base = result["robust"][0]["settle_s"]
        for r in result["robust"]:
            ratio = r["settle_s"] / base if base and math.isfinite(r["settle_s"]) else math.inf
            lines.append(row(r, r["label"]) + f"  |z| {_fmt(r['max_pole'], 5)}, settle "
                         f"{_fmt(ratio, 2)}x")
            if r["note"]:
                lines.append(f"{'':4s}{r['note']}")
    lines.append("q-stat: the tip's quasi-static deflection at the move's peak acceleration, "
                 "which no controller that keeps the move's duration takes away (only stiffer "
                 "links: cables)")
    if result["bags"]:
        lines.append(f"bags: {len(result['bags'])} under "
                     f"{Path(next(iter(result['bags'].values()))).parent} (flm compare A B)")
    lines.append(f"figure: {result['figure']}")
    return "\n".join(lines)


def _figure(study: Mapping[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = study["rows"]
    presets = sorted({r.label.split(",")[0] for r in rows}, key=lambda p: p != "nominal")
    fig, axes = plt.subplots(len(presets), 2, figsize=(12, 3.6 * len(presets)), squeeze=False)
    for i, name in enumerate(presets):
        for r in rows:
            if not r.label.startswith(name + ","):
                continue
            ax = axes[i, 0] if "bare link" in r.label else axes[i, 1]
            ax.plot(r.run.t, 1e3 * r.run.tip, lw=0.8, label=r.label.split(", ", 1)[1])
        for j, title in enumerate(("bare link: open loop, shaped, LQG",
                                   "cables against LQG")):
            ax = axes[i, j]
            ax.set_title(f"{name}: {title}", fontsize=9)
            ax.set_xlabel("time from the move's start [s]")
            ax.set_ylabel("tip deflection [mm]")
            ax.axvline(1.0, color="k", lw=0.5, ls=":")
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
