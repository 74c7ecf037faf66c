"""Options every twin command shares (the model, the move) and their reading, in one place."""

from __future__ import annotations

import argparse
import math
from typing import Any

from flm_common.assignments import assignments
from flm_common.cli_support import CliError

__all__ = ["add_model_options", "add_move_options", "config_from_args", "move_from_args",
           "overrides_from_args"]


def add_model_options(p: argparse.ArgumentParser) -> None:
    """Options shared by every command that builds the twin."""
    g = p.add_argument_group("twin")
    g.add_argument("--preset", default="nominal", help="physical preset: nominal or paper")
    g.add_argument("--segments", type=int, help="number of rigid segments N (2-200)")
    g.add_argument("--pairs", type=int, choices=(0, 1, 2), help="cable pairs")
    g.add_argument("--payload", type=float, help="tip payload [kg] (paper: 0.18, 0.12, 0.06)")
    g.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="any twin parameter by dotted path, e.g. cables.pretension=2 (repeat)")


def add_move_options(p: argparse.ArgumentParser) -> None:
    """Add the move's options (target, duration) to a command."""
    g = p.add_argument_group("move")
    g.add_argument("--target-deg", type=float, default=45.0, help="hub move [deg] (45)")
    g.add_argument("--duration", type=float, default=1.0, help="move duration [s] (1)")


def overrides_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """The twin overrides of add_model_options: ``--set`` items, then the shorthands."""
    overrides: dict[str, Any] = dict(assignments(args.overrides, "--set", CliError))
    for key, value in (("link.segments", args.segments), ("cables.pairs", args.pairs),
                       ("payload.mass", args.payload)):
        if value is not None:
            overrides[key] = value
    return overrides


def config_from_args(args: argparse.Namespace) -> Any:
    """The twin's configuration the model options name (ConfigError for a bad one)."""
    from flm_sim.physics.config import ConfigError, preset

    overrides = overrides_from_args(args)
    try:
        return preset(args.preset, overrides)
    except ConfigError as exc:
        raise CliError(str(exc)) from exc


def move_from_args(args: argparse.Namespace) -> Any:
    """The 3-4-5 move the move options name."""
    from flm_common.trajectory import Move345

    try:
        return Move345(0.0, math.radians(args.target_deg), args.duration)
    except ValueError as exc:
        raise CliError(str(exc)) from exc
