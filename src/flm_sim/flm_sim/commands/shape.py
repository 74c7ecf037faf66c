"""``flm shape``: the input shapers of the hub's move on the twin (flm_sim.design.shaping)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from flm_common.cli_support import CliError, SubParsers, show
from flm_sim.commands.options import (
    add_model_options,
    add_move_options,
    config_from_args,
    move_from_args,
)

__all__ = ["register", "shape_result", "shape_text"]


def register(sub: SubParsers) -> None:
    """Add ``flm shape`` to the command line."""
    p = sub.add_parser("shape", help="input shapers of the hub's move on the twin, for the modes "
                                     "that carry the residual at a laser: the residual each "
                                     "leaves, designed right and 10 %% off")
    add_model_options(p)
    add_move_options(p)
    p.add_argument("--off", type=float, default=0.10,
                   help="the design error the robustness is judged at, a fraction (0.1)")
    p.add_argument("--output", choices=("tip", "mid"), default="tip",
                   help="the laser whose residual the shapers cancel (tip)")
    p.add_argument("--hz", type=float, action="append",
                   help="design the shapers at this frequency [Hz]; repeat for several modes "
                        "(default: the modes that carry the residual at --output)")
    p.add_argument("--from-bag", type=Path, nargs="+", metavar="BAG",
                   help="design for the rig these bags recorded: the modes flm identify finds "
                        "in them, each shaper run through the model identified from them "
                        "(instead of the twin)")
    p.add_argument("--out", type=Path, default=Path("out/shape"),
                   help="folder for shape.png (out/shape)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_shape)


def _shape(args: argparse.Namespace) -> int:
    from flm_sim.design.shaping import shape_study

    config = config_from_args(args)
    move_from_args(args)  # the move's own checks, as every command's
    if not (math.isfinite(args.off) and 0.0 <= args.off < 1.0):
        raise CliError(f"--off must be a fraction from 0 to 1, got {args.off}")
    for hz in args.hz or ():
        if not (math.isfinite(hz) and hz > 0.0):
            raise CliError(f"--hz must be > 0, got {hz}")
    try:
        if args.from_bag:
            from flm_sim.commands.identify import identified
            from flm_sim.design.shaping import shape_study_on_model

            _, _, model = identified(args.from_bag)
            study = shape_study_on_model(model, args.target_deg, args.duration, args.off,
                                         args.hz, args.output)
        else:
            study = shape_study(config, args.target_deg, args.duration, args.off, args.hz,
                                args.output)
    except ValueError as exc:
        raise CliError(str(exc)) from exc
    return show(shape_result(study, args.out / "shape.png"), args.json, shape_text)


def shape_result(study: Any, figure: Path) -> dict[str, Any]:
    """The study as data (flm_sim.design.shaping.shape_summary) and its figure, written to
    ``figure``."""
    from flm_sim.design.shaping import shape_figure, shape_summary

    shape_figure(study, figure)
    return {**shape_summary(study), "figure": str(figure)}


def shape_text(result: Mapping[str, Any]) -> str:
    """``flm shape``'s result as the text it prints."""
    from flm_sim.design.shaping import shape_lines

    return "\n".join([*shape_lines(result), f"  figure: {result['figure']}"])
