"""``flm linearize``: the twin about rest as a state-space model (A, B, C, D), .npz, .mat, Bode."""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from flm_common.cli_support import CliError, SubParsers, show
from flm_sim.commands.options import (
    add_model_options,
    config_from_args,
)

__all__ = ["linearize_result", "linearize_text", "register"]


def register(sub: SubParsers) -> None:
    """Add ``flm linearize`` to the command line."""
    p = sub.add_parser("linearize", help="a state-space model about rest for controller "
                       "design (A, B, C, D as .npz and .mat, Bode plots)")
    add_model_options(p)
    p.add_argument("--input", choices=("angle", "torque"), default="angle",
                   help="angle: the hub prescribed, input its angular acceleration [rad/s^2]; "
                        "torque: the motor torque [N m] on the free hub (angle)")
    p.add_argument("--variant", choices=("state", "taut", "one_cable"), default="state",
                   help="the cable variant: the one the configuration's small motions have "
                        "(state, default: one_cable without pretension, else taut), both of "
                        "each pair acting (taut), or one (one_cable)")
    p.add_argument("--from-bag", type=Path, nargs="+", metavar="BAG",
                   help="the model of the rig these bags recorded instead of the twin's: "
                        "flm identify's (hub angle -> lasers, discrete), written the same way")
    p.add_argument("--out", type=Path, default=Path("out/linear"),
                   help="folder for model.npz, model.mat and bode.png (out/linear)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_linearize)


def _linearize(args: argparse.Namespace) -> int:
    if args.from_bag:
        from flm_sim.commands.identify import identified, identify_result, identify_text

        records, modes, model = identified(args.from_bag)
        return show(identify_result(records, modes, model, args.out), args.json,
                    identify_text)
    try:
        result = linearize_result(config_from_args(args), args.input,
                                  None if args.variant == "state" else args.variant, args.out)
    except (ValueError, OSError) as exc:
        raise CliError(str(exc)) from exc
    return show(result, args.json, linearize_text)


def linearize_result(config: Any, input_name: str, variant: str | None,
                     out: Path) -> dict[str, Any]:
    """The model written under ``out`` (model.npz, model.mat, bode.png) in ``variant`` (None:
    the one of the configuration's small motions), the cable state of the default move, its
    three lowest oscillating poles and the modes they are checked against."""
    import numpy as np

    from flm_sim.design.linear_model import linear_model
    from flm_sim.physics.cable_state import cable_state
    from flm_sim.physics.modes import natural_modes

    lin = linear_model(config, input_name, variant)
    modes = natural_modes(config, lin.variant, 3).frequencies_hz
    state = cable_state(config)
    paths = lin.save(out / "model")
    bode = out / "bode.png"
    _bode_figure(lin, bode)
    poles = lin.poles()
    osc = poles[poles.imag > 1e-9]
    osc = osc[np.argsort(np.abs(osc))][:3]
    return {"input": lin.input_name, "input_unit": lin.units["input"], "variant": lin.variant,
            "cable_state": state.state, "cable_state_text": state.describe(),
            "states": len(lin.state_names), "outputs": lin.output_names,
            "files": [str(p) for p in [*paths, bode]],
            "pole_frequencies_hz": (np.abs(osc) / (2 * np.pi)).tolist(),
            "pole_damping_ratios": (-osc.real / np.abs(osc)).tolist(),
            "modes_hz": modes.tolist()}


def linearize_text(result: Mapping[str, Any]) -> str:
    """``flm linearize``'s result as the text it prints."""
    lines = [f"linear model about rest, {result['variant']} cables, input: {result['input']} "
             f"[{result['input_unit']}], {result['states']} states, outputs: "
             f"{', '.join(result['outputs'])}"]
    for f, z, m in zip(result["pole_frequencies_hz"], result["pole_damping_ratios"],
                       result["modes_hz"], strict=False):
        lines.append(f"  pole {f:10.4f} Hz, damping ratio {z:.3g}   (flm modes: {m:.4f} Hz)")
    lines.append(f"  cables in the default 45 deg move: {result['cable_state_text']}")
    lines.append("  written: " + ", ".join(result["files"]))
    return "\n".join(lines)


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
