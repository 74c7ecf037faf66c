"""The paper's analyses on the twin as ``flm`` commands: modes, attach, buckling."""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping, Sequence
from types import SimpleNamespace
from typing import Any

from flm_common.cli_support import CliError, SubParsers, show
from flm_common.trajectory import Move345
from flm_sim.commands.options import (
    add_model_options,
    add_move_options,
    config_from_args,
    move_from_args,
)
from flm_sim.physics.config import TwinConfig
from flm_sim.physics.references import PAPER_ANSYS_HZ, PAPER_HAMMER_HZ, PAPER_SECOND_PAIR_X

__all__ = ["attach_result", "attach_text", "buckling_result", "buckling_text", "modes_result",
           "modes_text", "register_attach", "register_buckling", "register_modes"]


def register_modes(sub: SubParsers) -> None:
    """``flm modes``."""
    p = sub.add_parser("modes", help="natural frequencies and mode shapes (hub clamped)")
    add_model_options(p)
    add_move_options(p)
    p.add_argument("--variant", choices=("state", "taut", "one_cable", "both"), default="state",
                   help="the cable variant: the one each case's cables are in for the move "
                        "(state, default; flm_sim.physics.cable_state), either, or both")
    p.add_argument("--count", type=int, default=3, help="modes per case (3)")
    p.add_argument("--convergence", action="store_true", help="add a table over N")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_modes)


def register_attach(sub: SubParsers) -> None:
    """``flm attach``."""
    p = sub.add_parser("attach", help="where to attach the second pair (paper Section 3)")
    add_model_options(p)
    add_move_options(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_attach)


def register_buckling(sub: SubParsers) -> None:
    """``flm buckling``."""
    p = sub.add_parser("buckling", help="critical loads and the compression check of a move")
    add_model_options(p)
    add_move_options(p)
    p.add_argument("--second-pair-x", type=float,
                   help="a second pair at this position [m], in the chain and in eq. 8 "
                        "(default: the config's)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_buckling)


def _modes(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    move = move_from_args(args)
    variants = {"state": (None,), "both": ("taut", "one_cable")}.get(args.variant,
                                                                     (args.variant,))
    pairs = (config.cables.pairs,) if args.pairs is not None else (0, 1, 2)
    try:
        result = modes_result(config, variants, pairs, args.count, args.convergence, move)
    except ValueError as exc:
        raise CliError(str(exc)) from exc
    return show({"preset": args.preset, **result}, args.json, modes_text)


def modes_result(config: TwinConfig, variants: Sequence[str | None], pairs: Sequence[int],
                 count: int, with_convergence: bool,
                 move: Move345 | None = None) -> dict[str, Any]:
    """Each case's cable state for ``move`` (default: the rig's 45 deg in 1 s), its natural
    frequencies and first mode shape for each of ``variants`` (None: the state's), the paper's
    beside them, and (``with_convergence``) the first frequency over N."""
    from flm_sim.physics.cable_state import DEFAULT_MOVE, cable_state
    from flm_sim.physics.modes import convergence, natural_modes

    rows = []
    for n_pairs in pairs:
        case = config.with_overrides({"cables.pairs": n_pairs})
        state = cable_state(case, move or DEFAULT_MOVE)
        for variant in variants:
            if n_pairs == 0 and variant != variants[0]:
                continue
            res = natural_modes(case, variant, count)
            rows.append({"pairs": n_pairs, "variant": res.variant if n_pairs else "-",
                         "state": state.state, "state_variant": state.variant,
                         "state_text": state.describe(),
                         "frequencies_hz": res.frequencies_hz.tolist(),
                         "paper_ansys_hz": PAPER_ANSYS_HZ[n_pairs],
                         "paper_hammer_hz": PAPER_HAMMER_HZ[n_pairs],
                         "mode1_x": res.x.tolist(), "mode1_shape": res.shapes[0].tolist()})
    table = None
    if with_convergence:
        table = {f"{p}_pairs": convergence(config.with_overrides({"cables.pairs": p}),
                                           variant=variants[0], count=count)
                 for p in pairs}
    return {"segments": config.link.segments, "count": count,
            "variant": variants[0] or "state", "cases": rows, "convergence": table}


def modes_text(result: Mapping[str, Any]) -> str:
    """``flm modes``'s result as the table it prints."""
    count = result["count"]
    lines = [f"natural frequencies, hub clamped, preset {result['preset']}, "
             f"N = {result['segments']}",
             f"{'pairs':>5} {'cables':>10} " + " ".join(f"{'f' + str(i + 1) + ' [Hz]':>10}"
                                                        for i in range(count))
             + f" {'ANSYS':>8} {'hammer':>8}"]
    states: dict[int, str] = {}
    for r in result["cases"]:
        mark = "*" if r["pairs"] and r["variant"] == r["state_variant"] else " "
        lines.append(f"{r['pairs']:>5} {r['variant']:>9}{mark} "
                     + " ".join(f"{f:>10.4f}" for f in r["frequencies_hz"])
                     + f" {r['paper_ansys_hz']:>8.3f} {r['paper_hammer_hz']:>8.3f}")
        states.setdefault(r["pairs"], r["state_text"])
    lines.append("cable state for the move (* marks its variant):")
    lines.extend(f"  {p} pair{'s' if p != 1 else ''}: {text}" for p, text in states.items())
    for name, conv in (result["convergence"] or {}).items():
        lines.append(f"\nconvergence over N, {name.replace('_', ' ')} ({result['variant']}):")
        for row in conv:
            change = row.get("change_first_percent")
            note = f"  change {change:+.4f} %" if change is not None else ""
            lines.append(f"  N = {row['segments']:>3}: f1 = {row['frequencies_hz'][0]:.5f} Hz"
                         f"{note}")
    return "\n".join(lines)


def _attach(args: argparse.Namespace) -> int:
    return show(attach_result(config_from_args(args), move_from_args(args)), args.json,
                attach_text)


def attach_result(config: TwinConfig, move: Move345) -> dict[str, Any]:
    """Where the second pair goes (paper Section 3), by each of the ways of finding it."""
    from flm_sim.physics.attach import second_pair_location

    res = second_pair_location(config, move)
    return {"suggested_x_m": res.suggested_x_m, "suggested_fraction": res.suggested_fraction,
            "peak_deflection_m": res.peak_deflection_m, "at_time_s": res.at_time_s,
            "chord_peak_x_m": res.chord_peak_x_m, "mode_peak_x_m": res.mode_peak_x_m,
            "clamped_pinned_x_m": res.clamped_pinned_x_m, "paper_x_m": PAPER_SECOND_PAIR_X,
            "link_length_m": config.link.length,
            "curve_x_m": res.curve_x_m, "curve_y_m": res.curve_y_m}


def attach_text(result: Mapping[str, Any]) -> str:
    """``flm attach``'s result as the lines it prints."""
    length = result["link_length_m"]
    lines = ["second pair location (paper Section 3), one pair at the tip:",
             f"  largest deflection curve of the move: t = {result['at_time_s']:.3f} s, "
             f"peak {1e3 * result['peak_deflection_m']:+.4f} mm"]
    for label, key in (("peak of that curve (suggested)", "suggested_x_m"),
                       ("peak measured from the hub-tip chord", "chord_peak_x_m"),
                       ("peak of the first mode with the tip pair", "mode_peak_x_m"),
                       ("clamped-pinned beam, first mode", "clamped_pinned_x_m"),
                       ("the paper's choice", "paper_x_m")):
        x = result[key]
        lines.append(f"  {label:<42} x = {x:.4f} m ({x / length:.3f} l)")
    return "\n".join(lines)


def _buckling(args: argparse.Namespace) -> int:
    try:
        result = buckling_result(config_from_args(args), move_from_args(args),
                                 args.second_pair_x)
    except ValueError as exc:
        raise CliError(str(exc)) from exc
    return show(result, args.json, buckling_text)


def buckling_result(config: TwinConfig, move: Move345,
                    second_pair_x: float | None) -> dict[str, Any]:
    """The critical loads (the paper's, exact, the chain's) and the no-compression check of
    the move; ``second_pair_x``: a second pair there, in the chain and in eq. 8."""
    from flm_sim.physics.buckling import compression_along_move, critical_loads, with_second_pair

    if second_pair_x is not None:  # the pair moved in the model, not only in eq. 8
        config = with_second_pair(config, second_pair_x)
    loads = critical_loads(config)
    check = compression_along_move(config, move) if config.cables.pairs else None
    return {"link": {"flexural_rigidity_nm2": config.link.flexural_rigidity,
                     "length_m": config.link.length, "segments": config.link.segments,
                     "cable_pairs": config.cables.pairs,
                     "pretension_n": config.cables.pretension},
            "move": {"target_deg": math.degrees(move.delta),
                     "duration_s": move.duration},
            "critical_loads": {**vars(loads), "paper_rule_holds": loads.paper_rule_holds},
            "compression": {**vars(check), "verdict": check.verdict} if check else None}


def buckling_text(result: Mapping[str, Any]) -> str:
    """``flm buckling``'s result as the lines it prints."""
    from flm_sim.physics.buckling import second_pair_lines

    link, loads = result["link"], SimpleNamespace(**result["critical_loads"])
    lines = [f"critical loads, EI = {link['flexural_rigidity_nm2']:.4g} N m^2, "
             f"l = {link['length_m']} m:",
             f"  eq. 7, 2 pi^2 EI/l^2 (paper)          {loads.paper_fixed_pinned_n:9.2f} N",
             f"  exact fixed-pinned, 20.19 EI/l^2      {loads.exact_fixed_pinned_n:9.2f} N",
             f"  the N = {link['segments']} chain, tip pinned          "
             f"{loads.chain_pinned_n:9.2f} N"]
    if link["cable_pairs"] or loads.second_pair_x_m is not None:
        where = "" if loads.second_pair_x_m is None else \
            f", second pair at {loads.second_pair_x_m:.3f} m"
        lines.append(f"  the chain with its cables (T0 = {link['pretension_n']:g} N{where})  "
                     f"{loads.chain_with_cables_n:9.2f} N (on top of the pretension's "
                     "compression)")
    lines += second_pair_lines(loads)  # type: ignore[arg-type]
    check = result["compression"]
    if check:
        move = result["move"]
        lines += [
            f"no-compression condition (eq. 6) on the {move['target_deg']:g} deg / "
            f"{move['duration_s']:g} s move, tan(theta) = {check['tan_theta']:.3f}:",
            f"  paper's rigid analysis (payload alone): in compression "
            f"{100 * check['paper_fraction_in_compression']:.1f} % of the move, peak "
            f"{check['paper_peak_compression_n']:.2f} N",
            f"  twin, every segment: in compression "
            f"{100 * check['twin_fraction_in_compression']:.1f} % of the move; at rest "
            f"{check['rest_compression_n']:.2f} N (the pretension), the move adds up to "
            f"{check['twin_peak_compression_n']:.2f} N, peak "
            f"{check['peak_total_compression_n']:.2f} N",
            f"  margin: total critical load {check['critical_total_n']:.1f} N (at rest "
            f"{check['critical_total_n'] - check['critical_load_n']:.1f} N + "
            f"{check['critical_load_n']:.1f} N) over the peak total compression: "
            f"{check['margin']:.2f}x  {check['verdict']}"]
    return "\n".join(lines)
