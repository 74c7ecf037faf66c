"""flm_analysis's ``flm`` subcommands: ``flm demo`` (the paper's study on the twin)."""

from __future__ import annotations

import argparse
from pathlib import Path

from flm_driver.cli_support import CliError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the paper's study on the twin, written up under --out")
    p.add_argument("--out", type=Path, default=Path("out"), help="output folder (out)")
    p.add_argument("--preset", default="nominal", help="physical preset of the moves")
    p.set_defaults(func=_demo)


def _demo(args: argparse.Namespace) -> int:
    from flm_analysis.twin_study import run_study
    from flm_sim.config import ConfigError, preset

    try:
        base = preset(args.preset)
    except ConfigError as exc:
        raise CliError(str(exc)) from exc
    try:
        study = run_study(args.out, base, args.preset)
    except OSError as exc:
        raise CliError(f"cannot write under {args.out}: {exc}") from exc
    print(f"done in {study.wall_s:.1f} s: {args.out / 'report.md'} "
          f"({len(study.figures)} figures, {len(study.runs)} runs)")
    return 0
