"""``flm sweep``: the twin over a design space, on Dask. A grid (``--grid KEY=LO:HI:COUNT``,
repeat for a product) or a Latin hypercube (``--sample N --range KEY=LO:HI``); per configuration
the answers of flm_sim.sweep.cases; a Parquet table and report.md in ``--out``. A rerun with
the same settings runs only what the table lacks (an interrupted sweep resumes)."""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from flm_common.cli_support import CliError, SubParsers, show

__all__ = ["SWEEP_MODULES", "design_from_args", "register", "sweep_text"]


def register(sub: SubParsers) -> None:
    """Add ``flm sweep`` to the command line."""
    from flm_sim.commands.options import add_model_options

    p = sub.add_parser("sweep", help="the twin over a grid or a random design of its parameters, "
                                     "on Dask (a Parquet table and a report)")
    add_model_options(p)
    design = p.add_argument_group("design")
    design.add_argument("--grid", action="append", default=[], metavar="KEY=LO:HI:COUNT",
                        help="a swept parameter by dotted name: COUNT values from LO to HI, or "
                             "KEY=V1,V2,... (repeat: every combination), e.g. "
                             "cables.second_pair_x=0.05:0.45:9")
    design.add_argument("--sample", type=int, metavar="N",
                        help="N configurations of a Latin hypercube over the --range items")
    design.add_argument("--range", dest="ranges", action="append", default=[],
                        metavar="KEY=LO:HI", help="(--sample) a parameter's range (repeat)")
    design.add_argument("--seed", type=int, default=0, help="(--sample) the design's seed (0)")
    move = p.add_argument_group("move")
    move.add_argument("--target-deg", type=float, default=45.0,
                      help="hub move [deg] unless move.target_deg is swept (45)")
    move.add_argument("--duration", type=float, default=1.0,
                      help="move duration [s] unless move.duration_s is swept (1)")
    move.add_argument("--settle", type=float, default=1.0,
                      help="simulated time after the move [s] (1)")
    run = p.add_argument_group("engine")
    run.add_argument("--scheduler", metavar="ADDRESS",
                     help="an existing Dask scheduler, e.g. tcp://HOST:8786 (default: a "
                          "LocalCluster this command starts and stops)")
    run.add_argument("--connect-timeout", type=float, default=30.0,
                     help="(--scheduler) how long to try to reach it [s] (30)")
    run.add_argument("--workers", type=int,
                     help="the LocalCluster's worker processes (default: one per core)")
    run.add_argument("--serial", action="store_true",
                     help="no Dask: a plain loop in this process")
    run.add_argument("--batch-size", type=int, help="configurations per task (default: about "
                                                    "eight tasks per worker, at most 50)")
    p.add_argument("--out", type=Path, default=Path("out/sweep"),
                   help="folder of results.parquet, report.md, figures/ (out/sweep)")
    p.add_argument("--no-report", action="store_true", help="the table only")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_sweep)


def design_from_args(args: argparse.Namespace, settings: Any) -> tuple[list[dict[str, float]],
                                                                       list[str]]:
    """The sweep's cases from the grid or sample options, and the keys they vary."""
    from flm_sim.sweep.cases import (
        check_design,
        grid_design,
        parse_grid,
        parse_range,
        sample_design,
    )

    if bool(args.grid) == (args.sample is not None):
        raise CliError("give either --grid items or --sample N with --range items")
    if args.sample is not None:
        ranges = [parse_range(item) for item in args.ranges]
        design = sample_design(args.sample, ranges, args.seed)
        swept = [k for k, _, _ in ranges]
    else:
        if args.ranges:
            raise CliError("--range goes with --sample; a grid takes --grid KEY=LO:HI:COUNT")
        grids = [parse_grid(item) for item in args.grid]
        design = grid_design(grids)
        swept = [k for k, _ in grids]
    check_design(settings, design)
    return design, swept


#: what flm sweep needs beyond the twin (in the venv's requirements; on a lab PC by pip)
SWEEP_MODULES = ("dask", "distributed", "pyarrow", "tqdm")


def _check_modules() -> None:
    import importlib.util

    missing = [m for m in SWEEP_MODULES if importlib.util.find_spec(m) is None]
    if missing:
        raise CliError(f"flm sweep needs {', '.join(missing)}: pip install "
                       f"{' '.join(missing)} (rosdep has no keys for them)")


def _sweep(args: argparse.Namespace) -> int:
    _check_modules()
    from flm_sim.commands.options import overrides_from_args
    from flm_sim.sweep.cases import SweepError, SweepSettings
    from flm_sim.sweep.engine import run_sweep
    from flm_sim.sweep.report import write_report

    if args.workers is not None and args.workers < 1:
        raise CliError(f"--workers must be >= 1, got {args.workers}")
    if args.batch_size is not None and args.batch_size < 1:
        raise CliError(f"--batch-size must be >= 1, got {args.batch_size}")
    if args.serial and (args.scheduler or args.workers):
        raise CliError("--serial runs here: no --scheduler or --workers with it")
    try:
        settings = SweepSettings(preset=args.preset, overrides=overrides_from_args(args),
                                 target_deg=args.target_deg, duration_s=args.duration,
                                 settle_s=args.settle)
        design, swept = design_from_args(args, settings)
        outcome = run_sweep(settings, design, args.out, scheduler=args.scheduler,
                            workers=args.workers, serial=args.serial,
                            batch_size=args.batch_size, progress=not args.no_progress,
                            connect_timeout=args.connect_timeout)
    except SweepError as exc:
        raise CliError(str(exc)) from exc
    except OSError as exc:
        raise CliError(f"the sweep could not reach its scheduler or write {args.out}: "
                       f"{exc}") from exc
    summary = {"configurations": len(design), "ran": outcome.ran, "reused": outcome.reused,
               "failed": outcome.failed, "engine": outcome.engine, "workers": outcome.workers,
               "wall_s": outcome.wall_s, "configurations_per_s": outcome.rate,
               "table": str(args.out / "results.parquet"), "swept": swept,
               "grid": bool(args.grid), "warnings": outcome.warnings}
    if not args.no_report:
        summary["report"] = str(write_report(args.out, settings, swept, outcome.rows, summary))
    return show(summary, args.json, sweep_text)


def sweep_text(summary: Mapping[str, Any]) -> str:
    """``flm sweep``'s summary as the text it prints."""
    lines = [f"warning: {warning}" for warning in summary["warnings"]]
    lines.append(f"flm sweep: {summary['configurations']} configurations over "
                 f"{', '.join(summary['swept'])}: {summary['ran']} run on {summary['engine']} "
                 f"in {summary['wall_s']:.1f} s ({summary['configurations_per_s']:.1f}/s), "
                 f"{summary['reused']} already in the table, {summary['failed']} failed")
    lines.append(f"  table: {summary['table']}" + (f"; report: {summary['report']}"
                                                   if "report" in summary else ""))
    return "\n".join(lines)
