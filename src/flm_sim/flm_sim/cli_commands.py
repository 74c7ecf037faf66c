"""The twin's ``flm`` subcommands: modes, attach, buckling, linearize, shape, simulate (emulate
and sweep have their own modules; calibrate, which also reads bags, is flm_analysis's).

Each prints a readable report, or JSON with ``--json``. Bad input (an unknown parameter, a value
out of range) is a one-line error and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from flm_common.assignments import assignments
from flm_common.cli_support import CliError, emit_json

from flm_sim.cli_options import (
    add_model_options,
    add_move_options,
    config_from_args,
    move_from_args,
)
from flm_sim.references import PAPER_ANSYS_HZ, PAPER_HAMMER_HZ, PAPER_SECOND_PAIR_X


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("modes", help="natural frequencies and mode shapes (hub clamped)")
    add_model_options(p)
    p.add_argument("--variant", choices=("taut", "one_cable", "both"), default="both")
    p.add_argument("--count", type=int, default=3, help="modes per case (3)")
    p.add_argument("--convergence", action="store_true", help="add a table over N")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_modes)

    p = sub.add_parser("attach", help="where to attach the second pair (paper Section 3)")
    add_model_options(p)
    add_move_options(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_attach)

    p = sub.add_parser("buckling", help="critical loads and the compression check of a move")
    add_model_options(p)
    add_move_options(p)
    p.add_argument("--second-pair-x", type=float,
                   help="a second pair at this position [m], in the chain and in eq. 8 "
                        "(default: the config's)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_buckling)

    p = sub.add_parser("linearize", help="a state-space model about rest for controller "
                       "design (A, B, C, D as .npz and .mat, Bode plots)")
    add_model_options(p)
    p.add_argument("--input", choices=("angle", "torque"), default="angle",
                   help="angle: the hub prescribed, input its angular acceleration [rad/s^2]; "
                        "torque: the motor torque [N m] on the free hub (angle)")
    p.add_argument("--variant", choices=("taut", "one_cable"), default="taut",
                   help="the cable state: both of each pair act (taut), or one (one_cable)")
    p.add_argument("--out", type=Path, default=Path("out/linear"),
                   help="folder for model.npz, model.mat and bode.png (out/linear)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_linearize)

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
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="(--bag) any twin node parameter, as in config/twin.yaml (repeat)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_simulate)




def _modes(args: argparse.Namespace) -> int:
    from flm_sim.modes import convergence, natural_modes

    config = config_from_args(args)
    variants = ("taut", "one_cable") if args.variant == "both" else (args.variant,)
    pairs = (config.cables.pairs,) if args.pairs is not None else (0, 1, 2)
    rows = []
    for n_pairs in pairs:
        for variant in variants:
            if n_pairs == 0 and variant != variants[0]:
                continue
            cfg = config.with_overrides({"cables.pairs": n_pairs})
            try:
                res = natural_modes(cfg, variant, args.count)
            except ValueError as exc:
                raise CliError(str(exc)) from exc
            rows.append({"pairs": n_pairs, "variant": variant if n_pairs else "-",
                         "frequencies_hz": res.frequencies_hz.tolist(),
                         "paper_ansys_hz": PAPER_ANSYS_HZ[n_pairs],
                         "paper_hammer_hz": PAPER_HAMMER_HZ[n_pairs],
                         "mode1_x": res.x.tolist(), "mode1_shape": res.shapes[0].tolist()})
    table = None
    if args.convergence:
        table = {f"{p}_pairs": convergence(config.with_overrides({"cables.pairs": p}),
                                           variant=variants[0], count=args.count)
                 for p in pairs}
    if args.json:
        emit_json({"preset": args.preset, "segments": config.link.segments, "cases": rows,
                   "convergence": table})
        return 0
    print(f"natural frequencies, hub clamped, preset {args.preset}, N = {config.link.segments}")
    print(f"{'pairs':>5} {'cables':>10} " + " ".join(f"{'f' + str(i + 1) + ' [Hz]':>10}"
                                                     for i in range(args.count))
          + f" {'ANSYS':>8} {'hammer':>8}")
    for r in rows:
        print(f"{r['pairs']:>5} {r['variant']:>10} "
              + " ".join(f"{f:>10.4f}" for f in r["frequencies_hz"])
              + f" {r['paper_ansys_hz']:>8.3f} {r['paper_hammer_hz']:>8.3f}")
    if table:
        for name, conv in table.items():
            print(f"\nconvergence over N, {name.replace('_', ' ')} ({variants[0]}):")
            for row in conv:
                change = row.get("change_first_percent")
                note = f"  change {change:+.4f} %" if change is not None else ""
                first = row["frequencies_hz"]
                assert isinstance(first, list)
                print(f"  N = {row['segments']:>3}: f1 = {first[0]:.5f} Hz{note}")
    return 0


def _attach(args: argparse.Namespace) -> int:
    from flm_sim.attach import second_pair_location

    config = config_from_args(args)
    res = second_pair_location(config, move_from_args(args))
    out = {"suggested_x_m": res.suggested_x_m, "suggested_fraction": res.suggested_fraction,
           "peak_deflection_m": res.peak_deflection_m, "at_time_s": res.at_time_s,
           "chord_peak_x_m": res.chord_peak_x_m, "mode_peak_x_m": res.mode_peak_x_m,
           "clamped_pinned_x_m": res.clamped_pinned_x_m, "paper_x_m": PAPER_SECOND_PAIR_X,
           "curve_x_m": res.curve_x_m, "curve_y_m": res.curve_y_m}
    if args.json:
        emit_json(out)
        return 0
    length = config.link.length
    print("second pair location (paper Section 3), one pair at the tip:")
    print(f"  largest deflection curve of the move: t = {res.at_time_s:.3f} s, "
          f"peak {1e3 * res.peak_deflection_m:+.4f} mm")
    for label, x in (("peak of that curve (suggested)", res.suggested_x_m),
                     ("peak measured from the hub-tip chord", res.chord_peak_x_m),
                     ("peak of the first mode with the tip pair", res.mode_peak_x_m),
                     ("clamped-pinned beam, first mode", res.clamped_pinned_x_m),
                     ("the paper's choice", PAPER_SECOND_PAIR_X)):
        print(f"  {label:<42} x = {x:.4f} m ({x / length:.3f} l)")
    return 0


def _buckling(args: argparse.Namespace) -> int:
    from flm_sim.buckling import (
        compression_along_move,
        critical_loads,
        second_pair_lines,
        with_second_pair,
    )

    config = config_from_args(args)
    try:
        if args.second_pair_x is not None:  # the pair moved in the model, not only in eq. 8
            config = with_second_pair(config, args.second_pair_x)
        loads = critical_loads(config)
        check = compression_along_move(config, move_from_args(args)) \
            if config.cables.pairs else None
    except ValueError as exc:
        raise CliError(str(exc)) from exc
    out: dict[str, Any] = {"critical_loads": vars(loads),
                           "compression": vars(check) if check else None}
    if args.json:
        emit_json(out)
        return 0
    print(f"critical loads, EI = {config.link.flexural_rigidity:.4g} N m^2, "
          f"l = {config.link.length} m:")
    print(f"  eq. 7, 2 pi^2 EI/l^2 (paper)          {loads.paper_fixed_pinned_n:9.2f} N")
    print(f"  exact fixed-pinned, 20.19 EI/l^2      {loads.exact_fixed_pinned_n:9.2f} N")
    print(f"  the N = {config.link.segments} chain, tip pinned          "
          f"{loads.chain_pinned_n:9.2f} N")
    if config.cables.pairs or loads.second_pair_x_m is not None:
        where = "" if loads.second_pair_x_m is None else \
            f", second pair at {loads.second_pair_x_m:.3f} m"
        print(f"  the chain with its cables (T0 = {config.cables.pretension:g} N{where})  "
              f"{loads.chain_with_cables_n:9.2f} N (on top of the pretension's compression)")
    for line in second_pair_lines(loads):
        print(line)
    if check:
        print(f"no-compression condition (eq. 6) on the {args.target_deg:g} deg / "
              f"{args.duration:g} s move, tan(theta) = {check.tan_theta:.3f}:")
        print(f"  paper's rigid analysis (payload alone): in compression "
              f"{100 * check.paper_fraction_in_compression:.1f} % of the move, peak "
              f"{check.paper_peak_compression_n:.2f} N")
        print(f"  twin, every segment: in compression "
              f"{100 * check.twin_fraction_in_compression:.1f} % of the move; at rest "
              f"{check.rest_compression_n:.2f} N (the pretension), the move adds up to "
              f"{check.twin_peak_compression_n:.2f} N, peak {check.peak_total_compression_n:.2f} N")
        print(f"  margin: total critical load {check.critical_total_n:.1f} N (at rest "
              f"{check.critical_total_n - check.critical_load_n:.1f} N + "
              f"{check.critical_load_n:.1f} N) over the peak total compression: "
              f"{check.margin:.2f}x  {check.verdict}")
    return 0


def _linearize(args: argparse.Namespace) -> int:
    import numpy as np

    from flm_sim.linear_model import linear_model
    from flm_sim.modes import natural_modes

    config = config_from_args(args)
    try:
        lin = linear_model(config, args.input, args.variant)
        modes = natural_modes(config, args.variant, 3).frequencies_hz
        paths = lin.save(args.out / "model")
    except (ValueError, OSError) as exc:
        raise CliError(str(exc)) from exc
    bode = args.out / "bode.png"
    _bode_figure(lin, bode)
    poles = lin.poles()
    osc = poles[poles.imag > 1e-9]
    osc = osc[np.argsort(np.abs(osc))][:3]
    summary = {"input": lin.input_name, "variant": lin.variant, "states": len(lin.state_names),
               "outputs": lin.output_names, "files": [str(p) for p in [*paths, bode]],
               "pole_frequencies_hz": (np.abs(osc) / (2 * np.pi)).tolist(),
               "pole_damping_ratios": (-osc.real / np.abs(osc)).tolist(),
               "modes_hz": modes.tolist()}
    if args.json:
        emit_json(summary)
        return 0
    print(f"linear model about rest, {lin.variant} cables, input: {lin.input_name} "
          f"[{lin.units['input']}], {len(lin.state_names)} states, outputs: "
          f"{', '.join(lin.output_names)}")
    for f, z, m in zip(summary["pole_frequencies_hz"], summary["pole_damping_ratios"],
                       summary["modes_hz"], strict=False):
        print(f"  pole {f:10.4f} Hz, damping ratio {z:.3g}   (flm modes: {m:.4f} Hz)")
    print("  written: " + ", ".join(summary["files"]))
    return 0


def _bode_figure(lin: Any, path: Path) -> None:
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frequency = np.logspace(-1, 3, 800)
    response = lin.frequency_response(frequency)
    fig, axes = plt.subplots(2, len(lin.output_names), figsize=(12, 5.5), sharex=True)
    for col, name in enumerate(lin.output_names):
        axes[0, col].loglog(frequency, np.abs(response[col]))
        axes[0, col].set_title(name, fontsize=8)
        axes[1, col].semilogx(frequency, np.degrees(np.unwrap(np.angle(response[col]))))
        axes[1, col].set_xlabel("frequency [Hz]")
    axes[0, 0].set_ylabel(f"|G| [per {lin.units['input']}]")
    axes[1, 0].set_ylabel("phase [deg]")
    fig.suptitle(f"{lin.input_name} to the outputs, {lin.variant} cables")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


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


def _simulate(args: argparse.Namespace) -> int:
    from flm_sim.kernel_cache import ensure_compiled

    ensure_compiled()
    if args.bag is not None:
        return _simulate_bag(args)
    from flm_sim.chain import ChainModel, SimulationError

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
    inmove = res.t <= move.duration
    summary: dict[str, Any] = {
        "out": str(args.out), "samples": len(res.t), "real_time_factor":
        res.stats["real_time_factor"],
        "peak_tip_deflection_m": float(abs(res.sensor_deflection[inmove, 0]).max()),
        "peak_mid_deflection_m": float(abs(res.sensor_deflection[inmove, 1]).max()),
        "residual_tip_m": float(abs(res.sensor_deflection[~inmove, 0]).max())
        if (~inmove).any() else None,
        "peak_tension_n": float(res.tensions.max()) if res.tensions.size else 0.0,
        "peak_hub_torque_nm": float(abs(res.hub_torque).max()),
    }
    if args.json:
        emit_json(summary)
        return 0
    print(f"simulated {args.t_end:g} s ({len(res.t)} samples at {args.rate:g} Hz) in "
          f"{res.stats['wall_s']:.3f} s: {summary['real_time_factor']:.0f}x real time")
    print(f"  peak tip deflection during the move  {1e3 * summary['peak_tip_deflection_m']:.4f}"
          " mm")
    print(f"  peak mid-link deflection             {1e3 * summary['peak_mid_deflection_m']:.4f}"
          " mm")
    if summary["residual_tip_m"] is not None:
        print(f"  residual tip vibration after it      {1e3 * summary['residual_tip_m']:.4f} mm")
    print(f"  peak cable tension                   {summary['peak_tension_n']:.3f} N")
    print(f"  written to {args.out} (numpy.load; keys: t, sensor_deflection, joints, ...)")
    return 0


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
    from flm_sim.config import ConfigError
    from flm_sim.twin_bag import write_scenario

    values = twin_node_values(args, {"noise_seed": args.seed, "move.target_deg": args.target_deg,
                                     "move.duration_s": args.duration, "overrides": [""]})
    if args.bag.exists():
        raise CliError(f"{args.bag} exists already; a bag is never overwritten")
    try:
        counts = write_scenario(args.bag, values, args.t_end, args.move_at, args.storage,
                                namespace=args.namespace)
    except (ConfigError, ValueError) as exc:
        raise CliError(str(exc)) from exc
    if args.json:
        emit_json({"bag": str(args.bag), **counts})
        return 0
    print(f"wrote {args.bag} ({args.storage}): {args.t_end:g} s simulated in "
          f"{counts['wall_s']:.2f} s, {counts['real_time_factor']:.0f}x real time")
    for topic, n in sorted(counts["messages"].items()):
        print(f"  {topic:<24} {n} messages")
    return 0
