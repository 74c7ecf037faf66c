"""flm_analysis's ``flm`` subcommands: ``flm demo`` (the paper's study on the twin), ``flm compare``
and ``flm info`` (bags)."""

from __future__ import annotations

import argparse
from pathlib import Path

from flm_common.cli_support import CliError

__all__ = ["register", "register_bag_commands"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the paper's study on the twin, written up under --out")
    p.add_argument("--out", type=Path, default=Path("out"), help="output folder (out)")
    p.add_argument("--preset", default="nominal", help="physical preset of the moves")
    p.add_argument("--namespace", default="flm",
                   help="the namespace the bags' topics are stored under (flm)")
    p.set_defaults(func=_demo)
    register_bag_commands(sub)


def _demo(args: argparse.Namespace) -> int:
    from flm_analysis.twin_study import run_study
    from flm_sim.config import ConfigError, preset
    from flm_sim.kernel_cache import ensure_compiled

    ensure_compiled()
    try:
        base = preset(args.preset)
    except ConfigError as exc:
        raise CliError(str(exc)) from exc
    from flm_analysis.compare import load_runs, write_report
    from flm_analysis.run_metrics import metrics
    from flm_analysis.twin_study import record_bags

    try:
        study = run_study(args.out, base, args.preset)
        bags = record_bags(args.out, args.preset, namespace=args.namespace)
        runs = load_runs(bags)
        write_report(runs, [metrics(r) for r in runs], args.out / "compare")
        with (args.out / "report.md").open("a") as report:
            report.write(f"\n## The same moves as bags\n\nEach run as the twin publishes it, "
                         f"one bag per run in `bags/` ({len(bags)} bags, MCAP), compared by "
                         "`flm compare bags/*` in [compare/report.md](compare/report.md).\n")
    except OSError as exc:
        raise CliError(f"cannot write under {args.out}: {exc}") from exc
    print(f"done in {study.wall_s:.1f} s: {args.out / 'report.md'} "
          f"({len(study.figures)} figures, {len(study.runs)} runs, {len(bags)} bags compared "
          f"in {args.out / 'compare'})")
    return 0


def register_bag_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("compare", help="compare recorded moves (bags): table, report, JSON")
    p.add_argument("bags", nargs="+", type=Path, help="bag folders (or .mcap files)")
    p.add_argument("--out", type=Path, default=Path("out/compare"),
                   help="where report.md, compare.png and compare.json go (out/compare)")
    p.add_argument("--json", action="store_true", help="print the JSON instead of the table")
    p.add_argument("--against-twin", action="store_true",
                   help="compare each bag with the twin running the bag's own move (parameters "
                        "from the bag's stored configuration, else --preset)")
    p.add_argument("--preset", default="nominal",
                   help="the twin's preset when the bag stores none (nominal)")
    p.set_defaults(func=_compare)
    p = sub.add_parser("info", help="a bag's topics, counts, rates, gaps and run configuration")
    p.add_argument("bag", type=Path, help="a bag folder (or its .mcap file)")
    p.add_argument("--json", action="store_true", help="as JSON")
    p.set_defaults(func=_info)


def _compare(args: argparse.Namespace) -> int:
    from flm_common.bag_reader import BagError
    from flm_common.cli_support import emit_json

    from flm_analysis.compare import load_runs, table, write_report
    from flm_analysis.run_metrics import metrics

    try:
        runs = load_runs(args.bags)
        if args.against_twin:
            from flm_analysis.against_twin import twin_runs
            from flm_sim.kernel_cache import ensure_compiled

            ensure_compiled()
            runs = [r for pair in zip(runs, twin_runs(runs, args.out / "twin", args.preset),
                                      strict=True) for r in pair]
    except BagError as exc:
        raise CliError(str(exc)) from exc
    results = [metrics(r) for r in runs]
    try:
        report = write_report(runs, results, args.out)
    except OSError as exc:
        raise CliError(f"cannot write under {args.out}: {exc}") from exc
    if args.json:
        emit_json(report)
    else:
        print(table(runs, results))
        print(f"\nreport: {args.out / 'report.md'}")
    return 0


def _info(args: argparse.Namespace) -> int:
    from flm_common.bag_reader import BagError
    from flm_common.cli_support import emit_json

    from flm_analysis.bag_info import bag_info, info_text

    try:
        info = bag_info(args.bag)
    except BagError as exc:
        raise CliError(str(exc)) from exc
    if args.json:
        emit_json(info)
    else:
        print(info_text(info))
    return 0
