"""``flm simulate``: a move on the twin, as time series (.npz) or as the twin node's bag."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from flm_common.assignments import assignments
from flm_common.cli_support import CliError, SubParsers, show
from flm_sim.commands.options import (
    add_model_options,
    add_move_options,
    config_from_args,
    move_from_args,
)

__all__ = ["register", "scenario_text", "simulation_summary", "simulation_text", "twin_node_values"]


def register(sub: SubParsers) -> None:
    """Add ``flm simulate`` to the command line."""
    p = sub.add_parser("simulate", help="run a move on the twin and save the time series")
    add_model_options(p)
    add_move_options(p)
    p.add_argument("--t-end", type=float, default=2.0, help="simulated time [s] (2)")
    p.add_argument("--rate", type=float, default=1000.0, help="output rate [Hz] (1000)")
    out = p.add_mutually_exclusive_group(required=True)
    out.add_argument("--out", type=Path, help="output .npz (numpy.load) of the physics")
    out.add_argument("--bag", type=Path, help="a rosbag2 bag of what the twin node publishes")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                   help="bag storage (mcap)")
    p.add_argument("--namespace", default="flm",
                   help="(--bag) the namespace the topics are stored under, as the bringup "
                        "records them (flm: /flm/laser/tip)")
    p.add_argument("--move-at", type=float, default=0.5,
                   help="(--bag) simulated time of the move's start [s] (0.5; negative: none)")
    p.add_argument("--seed", type=int, default=0, help="(--bag) seed of the laser noise")
    p.add_argument("--epoch-ns", type=int, default=None,
                   help="(--bag) the wall time [ns] at simulated time 0, for a bag stamped "
                        "alike on every run; default: now (whole ms)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="(--bag) any twin node parameter, as in config/twin.yaml (repeat)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_simulate)


def _simulate(args: argparse.Namespace) -> int:
    from flm_sim.physics.kernel_cache import ensure_compiled

    ensure_compiled()
    if args.bag is not None:
        return _simulate_bag(args)
    from flm_sim.physics.chain import ChainModel, SimulationError

    config = config_from_args(args)
    move = move_from_args(args)
    if not (math.isfinite(args.t_end) and args.t_end > 0.0):
        raise CliError(f"--t-end must be > 0, got {args.t_end}")
    if not (math.isfinite(args.rate) and 0.0 < args.rate <= 1e5):
        raise CliError(f"--rate must be in (0, 1e5] Hz, got {args.rate}")
    try:
        res = ChainModel(config).simulate(move, args.t_end, output_rate=args.rate)
    except SimulationError as exc:
        raise CliError(str(exc)) from exc
    args.out.parent.mkdir(parents=True, exist_ok=True)
    res.save_npz(args.out, config_json=json.dumps(config.to_dict()))
    return show(simulation_summary(res, move.duration, args.out, args.t_end, args.rate),
                args.json, simulation_text)


def simulation_summary(res: Any, move_duration: float, out: Path, t_end: float,
                       rate: float) -> dict[str, Any]:
    """A simulation's figures: peaks during the move, the residual after it, the peak cable
    tension and hub torque, how fast it ran and where it was written."""
    inmove = res.t <= move_duration
    return {
        "out": str(out), "t_end_s": t_end, "rate_hz": rate, "samples": len(res.t),
        "wall_s": res.stats["wall_s"], "real_time_factor": res.stats["real_time_factor"],
        "peak_tip_deflection_m": float(abs(res.sensor_deflection[inmove, 0]).max()),
        "peak_mid_deflection_m": float(abs(res.sensor_deflection[inmove, 1]).max()),
        "residual_tip_m": float(abs(res.sensor_deflection[~inmove, 0]).max())
        if (~inmove).any() else None,
        "peak_tension_n": float(res.tensions.max()) if res.tensions.size else 0.0,
        "peak_hub_torque_nm": float(abs(res.hub_torque).max()),
    }


def simulation_text(summary: Mapping[str, Any]) -> str:
    """A simulation's summary as the text it prints."""
    lines = [f"simulated {summary['t_end_s']:g} s ({summary['samples']} samples at "
             f"{summary['rate_hz']:g} Hz) in {summary['wall_s']:.3f} s: "
             f"{summary['real_time_factor']:.0f}x real time",
             f"  peak tip deflection during the move  "
             f"{1e3 * summary['peak_tip_deflection_m']:.4f} mm",
             f"  peak mid-link deflection             "
             f"{1e3 * summary['peak_mid_deflection_m']:.4f} mm"]
    if summary["residual_tip_m"] is not None:
        lines.append(f"  residual tip vibration after it      "
                     f"{1e3 * summary['residual_tip_m']:.4f} mm")
    lines += [f"  peak cable tension                   {summary['peak_tension_n']:.3f} N",
              f"  written to {summary['out']} (numpy.load; keys: t, sensor_deflection, "
              "joints, ...)"]
    return "\n".join(lines)


def twin_node_values(args: argparse.Namespace, base: dict[str, Any] | None = None
                     ) -> dict[str, Any]:
    """The twin node's parameters from the model options and ``--param NAME=VALUE`` items,
    over ``base`` (a twin.yaml's); the options win."""
    import yaml

    values: dict[str, Any] = dict(base or {})
    if args.preset is not None:
        values["preset"] = args.preset
    if args.overrides:
        values["overrides"] = list(args.overrides)
    for key, value in (("segments", args.segments), ("cable_pairs", args.pairs),
                       ("payload_kg", args.payload)):
        if value is not None:
            values[key] = value
    for name, value in assignments(args.param, "--param", CliError, "NAME=VALUE").items():
        values[name] = yaml.safe_load(value)
    return values


def _simulate_bag(args: argparse.Namespace) -> int:
    from flm_sim.physics.config import ConfigError
    from flm_sim.twin.bag import write_scenario

    values = twin_node_values(args, {"noise_seed": args.seed, "move.target_deg": args.target_deg,
                                     "move.duration_s": args.duration, "overrides": [""]})
    if args.bag.exists():
        raise CliError(f"{args.bag} exists already; a bag is never overwritten")
    try:
        counts = write_scenario(args.bag, values, args.t_end, args.move_at, args.storage,
                                namespace=args.namespace, epoch_ns=args.epoch_ns)
    except (ConfigError, ValueError) as exc:
        raise CliError(str(exc)) from exc
    return show({"bag": str(args.bag), "storage": args.storage, "t_end_s": args.t_end,
                 **counts}, args.json, scenario_text)


def scenario_text(result: Mapping[str, Any]) -> str:
    """A scenario bag's summary as the text it prints."""
    lines = [f"wrote {result['bag']} ({result['storage']}): {result['t_end_s']:g} s simulated "
             f"in {result['wall_s']:.2f} s, {result['real_time_factor']:.0f}x real time"]
    for topic, n in sorted(result["messages"].items()):
        lines.append(f"  {topic:<24} {n} messages")
    return "\n".join(lines)
