"""``flm control design``: the LQG vibration controller of a configuration (or of bags), written
as the vibration_controller node's parameter file, with its poles, margins and what it needs."""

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

__all__ = ["CONTROLLER_NODE", "add_weight_options", "design_result", "design_text", "register",
           "weights_from_args"]

#: the parameter file's node key: the controller in any namespace (rcl's rules)
CONTROLLER_NODE = "/**/vibration_controller"


def register(sub: SubParsers) -> None:
    """Add ``flm control`` (its verb ``design``) to the command line."""
    p = sub.add_parser("control", help="closed-loop vibration control from the lasers")
    verbs = p.add_subparsers(dest="control_verb", metavar="VERB", required=True)
    d = verbs.add_parser("design", help="a discrete LQR with a Kalman observer (LQG) for the "
                         "configuration, written as the vibration_controller's parameter file")
    add_model_options(d)
    add_move_options(d)
    add_weight_options(d)
    d.add_argument("--from-bag", type=Path, nargs="+", metavar="BAG",
                   help="design for the model flm identify builds from these bags instead "
                        "of the twin's")
    d.add_argument("--out", type=Path, default=Path("out/control/controller.yaml"),
                   help="the parameter file to write (out/control/controller.yaml)")
    d.add_argument("--json", action="store_true")
    d.set_defaults(func=_design)


def add_weight_options(p: argparse.ArgumentParser) -> None:
    """The design's options (rate, modes, delays, weights), shared with flm study control."""
    from flm_sim.design.vibration_control import LASER_LAG_S, LATENCY_S, MODES, RATE_HZ, Weights

    w = Weights()
    g = p.add_argument_group("controller")
    g.add_argument("--rate", type=float, default=RATE_HZ, help=f"control rate [Hz] ({RATE_HZ:g})")
    g.add_argument("--modes", type=int, default=MODES, help=f"modes modelled ({MODES})")
    g.add_argument("--latency-ms", type=float, default=1e3 * LATENCY_S,
                   help="from the DAQ's sample to the correction acting at the servo [ms]: the "
                        "controller's step delay (its /diagnostics: step_delay_p50_ms), DDS "
                        f"and the hub's wait for its cycle ({1e3 * LATENCY_S:g})")
    g.add_argument("--laser-lag-ms", type=float, default=1e3 * LASER_LAG_S,
                   help=f"the lasers' output lag [ms] ({1e3 * LASER_LAG_S:g})")
    for name, text in (("kinetic", "each mode's kinetic energy eta'^2"),
                       ("potential", "each mode's potential energy w^2 eta^2"),
                       ("angle", "the hub's correction [rad^2]"),
                       ("rate", "the correction's rate [(rad/s)^2]"),
                       ("input", "the correction's acceleration [(rad/s^2)^2]"),
                       ("process-noise", "the observer's hub acceleration noise [rad/s^2]"),
                       ("hub-tracking", "the observer's expected servo tracking error [rad]")):
        key = name.replace("-", "_")
        g.add_argument(f"--w-{name}", dest=f"w_{key}", type=float, default=getattr(w, key),
                       help=f"LQR weight on {text} ({getattr(w, key):g})"
                       if name not in ("process-noise", "hub-tracking")
                       else f"{text} ({getattr(w, key):g})")


def weights_from_args(args: argparse.Namespace) -> Any:
    """The Weights the options name (CliError for a bad one)."""
    from flm_sim.design.vibration_control import Weights

    try:
        return Weights(kinetic=args.w_kinetic, potential=args.w_potential, angle=args.w_angle,
                       rate=args.w_rate, input=args.w_input,
                       process_noise=args.w_process_noise, hub_tracking=args.w_hub_tracking)
    except ValueError as exc:
        raise CliError(str(exc)) from exc


def _design(args: argparse.Namespace) -> int:
    from flm_sim.design.vibration_control import design_lqg, plant_from_identified

    config = config_from_args(args)
    plant = None
    source = f"twin preset {args.preset}"
    if args.from_bag:
        from flm_sim.commands.identify import identified

        _, _, model = identified(args.from_bag)
        plant = plant_from_identified(model)
        source = "identified from " + ", ".join(p.name for p in args.from_bag)
    try:
        design = design_lqg(config, args.rate, weights_from_args(args), args.modes,
                            args.laser_lag_ms * 1e-3, args.latency_ms * 1e-3, plant)
        result = design_result(config, design, move_from_args(args), args.out, source)
    except (ValueError, OSError) as exc:
        raise CliError(str(exc)) from exc
    return show(result, args.json, design_text)


def design_result(config: Any, design: Any, move: Any, out: Path,
                  source: str) -> dict[str, Any]:
    """The design written to ``out`` and what it does: its closed loop's poles (frequency,
    damping ratio), its margins, and the default move on the twin under it."""
    import numpy as np
    import yaml

    from flm_sim.design.closed_loop import H54_ACCEL_LIMIT, H54_VELOCITY_LIMIT, run_move
    from flm_sim.design.vibration_control import one_laser_observers

    gains = design.gains
    parameters = {f"lqg.{k}": v for k, v in gains.as_parameters().items()}
    parameters["lqg.laser_lag_s"] = float(design.laser_lag_s)
    parameters["lqg.design"] = (f"{source}; {design.plant.variant} cables; "
                                f"{design.plant.modes} modes; weights {vars(design.weights)}")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("# flm control design: the vibration_controller's gains (do not edit: "
                   "design again)\n" + yaml.safe_dump(
                       {CONTROLLER_NODE: {"ros__parameters": parameters}}, sort_keys=False,
                       default_flow_style=None,
                       width=100))
    poles = design.closed_loop_poles
    osc = poles[poles.imag > 1e-9]
    hz = np.log(osc.astype(complex)) * gains.rate_hz
    order = np.argsort(np.abs(hz))
    run = run_move(config, gains, move, latency_s=design.latency_s,
                   laser_lag_s=design.laser_lag_s).figures()
    open_loop = run_move(config, None, move).figures()
    from flm_sim.physics.cable_state import cable_state

    state = cable_state(config, move).state if design.plant.variant != "identified" \
        else "identified"
    return {"source": source, "variant": design.plant.variant, "cable_state": state,
            "states": gains.states,
            "rate_hz": gains.rate_hz, "file": str(out),
            "modes_hz": design.modes_hz, "modes_zeta": design.modes_zeta,
            "max_pole_magnitude": float(np.abs(poles).max()),
            "one_laser_observers": one_laser_observers(gains),
            "pole_frequencies_hz": (np.abs(hz[order]) / (2 * math.pi)).tolist(),
            "pole_damping_ratios": (-hz[order].real / np.abs(hz[order])).tolist(),
            "gain_margin_db": design.gain_margin_db,
            "phase_margin_deg": design.phase_margin_deg,
            "weights": vars(design.weights),
            "move": {"target_deg": math.degrees(move.target), "duration_s": move.duration},
            "closed_loop": run, "open_loop": open_loop,
            "limits": {"velocity": H54_VELOCITY_LIMIT, "acceleration": H54_ACCEL_LIMIT}}


def design_text(result: Mapping[str, Any]) -> str:
    """``flm control design``'s result as the text it prints."""
    cl, ol, lim = result["closed_loop"], result["open_loop"], result["limits"]
    lines = [f"LQG vibration controller at {result['rate_hz']:g} Hz, {result['states']} states, "
             f"{result['source']} (cables: {result['cable_state']}, "
             f"{result['variant']} variant)",
             "  modes modelled: " + ", ".join(
                 f"{hz:.3f} Hz (zeta {z:.2g})"
                 for hz, z in zip(result["modes_hz"], result["modes_zeta"], strict=True)),
             f"  closed loop: every pole inside the unit circle (largest |z| "
             f"{result['max_pole_magnitude']:.5f})" if result["max_pole_magnitude"] < 1.0 else
             f"  closed loop UNSTABLE: a pole at |z| = {result['max_pole_magnitude']:.5f}",
             "  with a laser lost, the other's and the hub's observer (its error's largest |z|): "
             + ", ".join(f"{name} lost {z:.5f}" for name, z in
                         result["one_laser_observers"].items()),
             "  oscillating poles (continuous equivalents):"]
    for f, z in list(zip(result["pole_frequencies_hz"], result["pole_damping_ratios"],
                         strict=True))[:8]:
        lines.append(f"    {f:9.3f} Hz, damping ratio {z:.3f}")
    lines.append(f"  margins at the plant input: gain {result['gain_margin_db']:.1f} dB, phase "
                 f"{result['phase_margin_deg']:.1f} deg")
    mv = result["move"]
    lines.append(f"  the {mv['target_deg']:g} deg / {mv['duration_s']:g} s move on the twin, open "
                 "loop -> closed loop:")
    lines.append(f"    tip residual after the move {ol['peak_tip_after_mm']:.2f} -> "
                 f"{cl['peak_tip_after_mm']:.2f} mm; below 0.1 mm after "
                 f"{_seconds(ol['settle_s'])} -> {_seconds(cl['settle_s'])}")
    lines.append(f"    peak correction {cl['peak_correction_deg']:.2f} deg; peak hub velocity "
                 f"{cl['peak_rate']:.2f} rad/s (limit {lim['velocity']:.2f}), acceleration "
                 f"{cl['peak_accel']:.2f} rad/s^2 (limit {lim['acceleration']:.0f})")
    lines.append(f"    hub off its target at the move's end {cl['hub_error_end_deg']:.2f} deg, "
                 f"2 s later {cl['hub_error_final_deg']:.3f} deg")
    lines.append(f"  written: {result['file']} (ros2 run flm_sim vibration_controller "
                 "--ros-args --params-file ...)")
    return "\n".join(lines)


def _seconds(value: float) -> str:
    return "not within the run" if not math.isfinite(value) else f"{value:.3f} s"
