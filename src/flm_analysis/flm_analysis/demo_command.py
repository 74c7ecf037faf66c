"""``flm demo``: the paper's study on the twin, its moves as bags, and those bags compared, all
written up under ``--out``."""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from flm_common.cli_support import CliError, SubParsers, show

__all__ = ["control_section", "demo_result", "demo_text", "register"]


def register(sub: SubParsers) -> None:
    """Add ``flm demo`` to the command line."""
    p = sub.add_parser("demo", help="the paper's study on the twin, written up under --out")
    p.add_argument("--out", type=Path, default=Path("out"), help="output folder (out)")
    p.add_argument("--preset", default="nominal", help="physical preset of the moves")
    p.add_argument("--namespace", default="flm",
                   help="the namespace the bags' topics are stored under (flm)")
    p.add_argument("--json", action="store_true", help="the summary as JSON")
    p.set_defaults(func=_demo)


def _demo(args: argparse.Namespace) -> int:
    from flm_sim.physics.config import ConfigError, preset
    from flm_sim.physics.kernel_cache import ensure_compiled

    ensure_compiled()
    try:
        base = preset(args.preset)
    except ConfigError as exc:
        raise CliError(str(exc)) from exc
    try:
        result = demo_result(args.out, base, args.preset, args.namespace)
    except OSError as exc:
        raise CliError(f"cannot write under {args.out}: {exc}") from exc
    return show(result, args.json, demo_text)


def demo_result(out: Path, base: Any, preset_name: str, namespace: str) -> dict[str, Any]:
    """The study (report.md and its figures), one bag per run, and flm compare over them."""
    from flm_analysis.compare import load_runs, write_report
    from flm_analysis.run_metrics import metrics
    from flm_analysis.twin_study import record_bags, run_study

    study = run_study(out, base, preset_name)
    bags = record_bags(out, preset_name, namespace=namespace)
    runs = load_runs(bags)
    write_report(runs, [metrics(r) for r in runs], out / "compare")
    with (out / "report.md").open("a") as report:
        report.write(f"\n## The same moves as bags\n\nEach run as the twin publishes it, "
                     f"one bag per run in `bags/` ({len(bags)} bags, MCAP), compared by "
                     "`flm compare bags/*` in [compare/report.md](compare/report.md).\n")
        report.write(control_section(out, preset_name))
    return {"report": str(out / "report.md"), "compare": str(out / "compare"),
            "wall_s": study.wall_s, "figures": len(study.figures), "runs": len(study.runs),
            "bags": [str(b) for b in bags]}


def control_section(out: Path, preset_name: str) -> str:
    """``flm study control`` on the demo's preset (its table, figure and bags under
    ``out/control``, the bags compared by flm compare), as the report's section."""
    import math

    from flm_analysis.compare import load_runs, write_report
    from flm_analysis.run_metrics import metrics
    from flm_common.trajectory import Move345
    from flm_sim.commands.study import study_result, study_text

    folder = out / "control"
    result = study_result(Move345(0.0, math.radians(45.0), 1.0), [preset_name], False, folder,
                          True)
    bags = [Path(p) for p in result["bags"].values()]
    runs = load_runs(bags)
    write_report(runs, [metrics(r) for r in runs], folder / "compare")
    return ("\n## Closed-loop vibration control against cables\n\n"
            "`flm study control` (docs/control.md): the default move open loop, shaped and "
            "under the LQG vibration controller, and with one and two cable pairs (the "
            "controller's robustness: `flm study control`, docs/control.md). Each run is a bag "
            f"in `control/bags/` ({len(bags)}), compared by `flm compare` in "
            "[control/compare/report.md](control/compare/report.md).\n\n```\n"
            + study_text(result) + "\n```\n\n![tip deflection](control/control.png)\n")


def demo_text(result: Mapping[str, Any]) -> str:
    """``flm demo``'s result as the line it prints."""
    return (f"done in {result['wall_s']:.1f} s: {result['report']} ({result['figures']} "
            f"figures, {result['runs']} runs, {len(result['bags'])} bags compared in "
            f"{result['compare']})")
