"""``flm shape``: the input shapers of the hub's move on the twin (flm_sim.shaping)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from flm_common.cli_support import CliError, emit_json

from flm_sim.cli_options import (
    add_model_options,
    add_move_options,
    config_from_args,
    move_from_args,
)

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("shape", help="input shapers of the hub's move on the twin: the residual "
                                     "vibration of each, designed right and 10 %% off")
    add_model_options(p)
    add_move_options(p)
    p.add_argument("--off", type=float, default=0.10,
                   help="the design error the robustness is judged at, a fraction (0.1)")
    p.add_argument("--hz", type=float,
                   help="design the shapers at this frequency [Hz] (default: the twin's first "
                        "mode)")
    p.add_argument("--out", type=Path, default=Path("out/shape"),
                   help="folder for shape.png (out/shape)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_shape)


def _shape(args: argparse.Namespace) -> int:
    from flm_sim.shaping import shape_figure, shape_lines, shape_study

    config = config_from_args(args)
    move_from_args(args)  # the move's own checks, as every command's
    if not (math.isfinite(args.off) and 0.0 <= args.off < 1.0):
        raise CliError(f"--off must be a fraction from 0 to 1, got {args.off}")
    if args.hz is not None and not (math.isfinite(args.hz) and args.hz > 0.0):
        raise CliError(f"--hz must be > 0, got {args.hz}")
    try:
        study = shape_study(config, args.target_deg, args.duration, args.off, args.hz)
    except ValueError as exc:
        raise CliError(str(exc)) from exc
    figure = args.out / "shape.png"
    shape_figure(study, figure)
    if args.json:
        emit_json({"mode_hz": study.mode_hz, "mode_zeta": study.mode_zeta,
                   "plain": _run_summary(study.plain),
                   "shapers": [_run_summary(r) for r in study.runs], "figure": str(figure)})
        return 0
    print("\n".join(shape_lines(study)))
    print(f"  figure: {figure}")
    return 0


def _run_summary(run: Any) -> dict[str, Any]:
    return {k: getattr(run, k) for k in ("kind", "design_hz", "design_off", "duration_s",
                                         "added_s", "residual_tip_m", "reduction")}
