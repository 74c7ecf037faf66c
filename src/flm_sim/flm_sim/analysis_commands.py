"""The paper's analyses on the twin as ``flm`` commands: modes, attach, buckling."""

from __future__ import annotations

import argparse
from typing import Any

from flm_common.cli_support import CliError, emit_json

from flm_sim.cli_options import (
    add_model_options,
    add_move_options,
    config_from_args,
    move_from_args,
)
from flm_sim.references import PAPER_ANSYS_HZ, PAPER_HAMMER_HZ, PAPER_SECOND_PAIR_X

__all__ = ["register"]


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
