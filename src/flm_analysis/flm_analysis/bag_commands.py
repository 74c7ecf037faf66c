"""``flm compare``, ``flm info`` and ``flm reindex``: recorded moves compared (table, report,
JSON), what a bag holds, and a bag cut short (killed recorder, full disk) made whole."""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from flm_analysis.bag_setup import GivenSetup
from flm_common.cli_support import CliError, SubParsers, show

__all__ = ["compare_result", "compare_text", "register_compare", "register_info",
           "register_reindex", "reindex_text"]


def register_compare(sub: SubParsers) -> None:
    """``flm compare``."""
    p = sub.add_parser("compare", help="compare recorded moves (bags): table, report, JSON")
    p.add_argument("bags", nargs="+", type=Path, help="bag folders (or .mcap files)")
    p.add_argument("--out", type=Path, default=Path("out/compare"),
                   help="where report.md, compare.png and compare.json go (out/compare)")
    p.add_argument("--json", action="store_true", help="print the JSON instead of the table")
    p.add_argument("--against-twin", action="store_true",
                   help="compare each bag with the twin running the bag's own move on the "
                        "bag's set-up (refused when a bag stores none and none is given)")
    p.add_argument("--setup", type=Path, metavar="FILE",
                   help="the rig's set-up file (docs/setup.md), in place of the bags'")
    p.add_argument("--pairs", type=int, choices=(0, 1, 2),
                   help="cable pairs mounted, in place of the bags' set-up")
    p.add_argument("--payload", type=float, metavar="KG",
                   help="tip payload [kg], in place of the bags' set-up")
    p.add_argument("--preset", default="nominal",
                   help="the twin's preset with --pairs and --payload alone (nominal)")
    p.set_defaults(func=_compare)


def register_info(sub: SubParsers) -> None:
    """``flm info``."""
    p = sub.add_parser("info", help="a bag's topics, counts, rates, gaps and run configuration")
    p.add_argument("bag", type=Path, help="a bag folder (or its .mcap file)")
    p.add_argument("--json", action="store_true", help="as JSON")
    p.set_defaults(func=_info)


def register_reindex(sub: SubParsers) -> None:
    """``flm reindex``."""
    p = sub.add_parser("reindex", help="make a bag cut short (killed recorder, full disk) whole, "
                                       "as ros2 bag reindex does: summary and metadata.yaml")
    p.add_argument("bags", nargs="+", type=Path, help="bag folders")
    p.add_argument("--force", action="store_true",
                   help="rewrite the summary and metadata.yaml of a bag that looks whole too")
    p.add_argument("--json", action="store_true", help="as JSON")
    p.set_defaults(func=_reindex)


def _compare(args: argparse.Namespace) -> int:
    from flm_analysis.bag_setup import GivenSetup
    from flm_common.bag.reader import BagError

    given = GivenSetup(args.setup, args.pairs, args.payload, args.preset)
    if given.any() and not args.against_twin:
        raise CliError("--setup, --pairs and --payload are the twin's: use them with "
                       "--against-twin")
    try:
        result = compare_result(args.bags, args.out, args.against_twin, given)
    except BagError as exc:
        raise CliError(str(exc)) from exc
    except OSError as exc:
        raise CliError(f"cannot write under {args.out}: {exc}") from exc
    return show(result, args.json, compare_text)


def compare_result(bags: list[Path], out: Path, against_twin: bool,
                   given: GivenSetup | None = None) -> dict[str, Any]:
    """Each bag's move as metrics (and, ``against_twin``, the twin's run of the same move on
    the bag's set-up, or ``given``'s, after each), the differences against the first, the
    repeats of one set-up and move as statistics, written as a report under ``out``."""
    from flm_analysis.bag_setup import bag_setup
    from flm_analysis.compare import load_runs, write_report
    from flm_analysis.run_metrics import metrics

    given = given or GivenSetup()
    runs = load_runs(bags)
    setups = []
    for run in runs:
        setup, _ = bag_setup(run.config, run.name)
        setups.append(setup.describe() if setup is not None else "")
    if against_twin:
        from flm_analysis.against_twin import twin_runs
        from flm_sim.physics.kernel_cache import ensure_compiled

        ensure_compiled()
        runs = [r for pair in zip(runs, twin_runs(runs, out / "twin", given), strict=True)
                for r in pair]
    report = write_report(runs, [metrics(r) for r in runs], out, setups, against_twin)
    return {**report, "report": str(out / "report.md")}


def compare_text(result: Mapping[str, Any]) -> str:
    """``flm compare``'s result as the table it prints."""
    from flm_analysis.compare import table
    from flm_analysis.repeats import groups_text

    warnings = [f"warning: {line}" for run in result["runs"] for line in run.get("damaged", [])]
    repeats = groups_text(result.get("groups", []))
    return "\n".join([*warnings, table(result["runs"]), *([repeats] if repeats else []), "",
                      f"report: {result['report']}"])


def _info(args: argparse.Namespace) -> int:
    from flm_analysis.bag_info import bag_info, info_text
    from flm_common.bag.reader import BagError

    try:
        info = bag_info(args.bag)
    except BagError as exc:
        raise CliError(str(exc)) from exc
    return show(info, args.json, info_text)


def _reindex(args: argparse.Namespace) -> int:
    from flm_common.bag.repair import reindex
    from flm_common.errors import BagError

    try:
        result = {"bags": [reindex(bag, force=args.force) for bag in args.bags]}
    except BagError as exc:
        raise CliError(str(exc)) from exc
    return show(result, args.json, reindex_text)


def reindex_text(result: Mapping[str, Any]) -> str:
    """``flm reindex``'s result as the lines it prints."""
    lines = []
    for bag in result["bags"]:
        if bag["action"] == "whole":
            lines.append(f"{bag['bag']}: whole already (--force rewrites its summary)")
            continue
        extra = [f"{bag['cut_bytes']} bytes of a half-written record cut off"] \
            if bag["cut_bytes"] else []
        if bag["corrupt_chunks"]:
            extra.append(f"{bag['corrupt_chunks']} damaged chunks left out")
        lines.append(f"{bag['bag']}: {bag['action']} ({bag['storage']}): {bag['messages']} "
                     f"messages on {len(bag['topics'])} topics"
                     + (f"; {', '.join(extra)}" if extra else ""))
    return "\n".join(lines)
