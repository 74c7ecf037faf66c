"""``flm identify BAG...``: the modes of each recorded move's residual vibration, and a discrete
state-space model of the hub angle -> the lasers fitted on the first move and judged on the
others (flm_sim.design.identification)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from flm_common.cli_support import CliError, SubParsers, show

__all__ = ["identified", "identify_result", "identify_text", "register"]


def register(sub: SubParsers) -> None:
    """Add ``flm identify`` to the command line."""
    p = sub.add_parser("identify", help="modes of the residual vibration after each recorded "
                                        "move, and a state-space model hub angle -> lasers "
                                        "fitted on one move, judged on the others")
    p.add_argument("bags", nargs="+", type=Path, metavar="BAG",
                   help="bags of moves (flm record, flm twin-bag, the rig's); every move of "
                        "each is taken")
    p.add_argument("--order", type=int, default=None,
                   help="the realization's order, twice the modes it can hold (12)")
    p.add_argument("--out", type=Path, default=Path("out/identify"),
                   help="folder for model.npz, model.mat and identify.png (out/identify)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_identify)


def _identify(args: argparse.Namespace) -> int:
    from flm_sim.design.identification import ORDER

    order = ORDER if args.order is None else args.order
    if order < 2 or order % 2:
        raise CliError(f"--order must be an even number >= 2, got {order}")
    records, modes, model = identified(args.bags, order)
    return show(identify_result(records, modes, model, args.out), args.json, identify_text)


def identified(bags: Sequence[Path], order: int | None = None) -> tuple[list[Any], list[Any],
                                                                         Any]:
    """Every move of ``bags`` as a record, each one's modes, and the model of the first one's
    modes fitted on it and scored on the others; CliError names a bag that cannot be."""
    from flm_common.bag.moves import load_runs
    from flm_common.bag.reader import BagError
    from flm_sim.design.identification import (
        ORDER,
        decay_of,
        free_decay_modes,
        modal_model,
        record_of,
    )

    records = []
    for path in bags:
        try:
            for move, run in enumerate(load_runs(path)):
                record = record_of(run)
                record.name = f"{path.name} move {move}"
                records.append(record)
        except (BagError, ValueError) as exc:
            raise CliError(str(exc)) from exc
    modes = []
    for record in records:
        t, y = decay_of(record)
        try:
            modes.append(free_decay_modes(t, y, order or ORDER))
        except ValueError as exc:
            raise CliError(f"{record.name}: {exc}") from exc
    if not modes[0]:
        raise CliError(f"{records[0].name}: no mode stands out of the lasers' noise after the "
                       "move: record a longer residual, or a larger move")
    try:
        model = modal_model(modes[0], records[0], records[1:])
    except ValueError as exc:
        raise CliError(str(exc)) from exc
    return records, modes, model


def identify_result(records: Sequence[Any], modes: Sequence[Sequence[Any]], model: Any,
                    out: Path) -> dict[str, Any]:
    """The modes and the model as data, the model written under ``out`` with its figure."""
    paths = model.save(out / "model")
    figure = out / "identify.png"
    _figure(records[1] if len(records) > 1 else records[0], model, figure)
    return {"records": [{"name": r.name, "move_s": r.move_end_s,
                         "residual_s": float(r.t[-1] - r.move_end_s),
                         "modes": [m.as_dict() for m in ms]}
                        for r, ms in zip(records, modes, strict=True)],
            "model": {"modes_hz": [m.hz for m in model.modes[:-1]],
                      "residual_mode_hz": model.modes[-1].hz, "dt": model.dt,
                      "states": model.a.shape[0], "fitted_on": records[0].name,
                      "scores": [{"record": s.record, "fitted_to": s.fitted_to, "vaf": s.vaf,
                                  "nrmse": s.nrmse, "vaf_ceiling": s.vaf_ceiling}
                                 for s in model.scores]},
            "files": [str(p) for p in [*paths, figure]]}


def identify_text(result: Mapping[str, Any]) -> str:
    """``flm identify``'s result as the text it prints."""
    lines = []
    for r in result["records"]:
        lines.append(f"{r['name']}: move {r['move_s']:.3f} s, {r['residual_s']:.2f} s of "
                     "free vibration after it")
        lines.append(f"  {'f [Hz]':>20} {'damping ratio':>22} {'tip [mm]':>18} {'mid [mm]':>18}")
        for m in r["modes"]:
            amp = "".join(f" {1e3 * m['amplitude_m'][k]:>8.4f} ± "
                          f"{1e3 * m['amplitude_std_m'][k]:.4f}" for k in ("tip", "mid"))
            lines.append(f"  {m['hz']:>10.4f} ± {m['hz_std']:.4f} "
                         f"{m['zeta']:>11.5f} ± {m['zeta_std']:.5f}{amp}")
    model = result["model"]
    modes = ", ".join(f"{h:.3f}" for h in model["modes_hz"])
    lines.append(f"model hub angle -> lasers: modes {modes} Hz and a residual flexibility "
                 f"({model['residual_mode_hz']:.0f} Hz), "
                 f"{model['states']} states, dt {1e3 * model['dt']:g} ms, fitted on "
                 f"{model['fitted_on']}")
    for s in model["scores"]:
        what = "fitted on" if s["fitted_to"] else "not fitted on"
        cells = ", ".join(f"{k} VAF {100 * s['vaf'][k]:.1f} % (noise allows "
                          f"{_percent(s['vaf_ceiling'][k])}), NRMSE {100 * s['nrmse'][k]:.1f} %"
                          for k in ("tip", "mid"))
        lines.append(f"  {s['record']} ({what}): {cells}")
    if not any(not s["fitted_to"] for s in model["scores"]):
        lines.append("  warning: every record was fitted on: give a second move (another bag, "
                     "or a bag of two moves) to judge the model on data it was not fitted to")
    lines.append("  written: " + ", ".join(result["files"]))
    return "\n".join(lines)


def _percent(value: float) -> str:
    return f"{100 * value:.1f} %" if math.isfinite(value) else "?"


def _figure(record: Any, model: Any, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    y = model.simulate(record.hub_angle)
    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for k, (ax, laser) in enumerate(zip(axes, ("tip", "mid"), strict=True)):
        ax.plot(record.t, 1e3 * record.deflection[k], color="0.5", lw=0.8, label="measured")
        ax.plot(record.t, 1e3 * y[k], color="C0", lw=1.0, label="identified model")
        ax.axvline(record.move_end_s, color="k", lw=0.5, ls=":")
        ax.set_ylabel(f"{laser} deflection [mm]")
        ax.legend(fontsize=8)
    axes[-1].set_xlabel("time from the move's start [s]")
    axes[0].set_title(f"{record.name}: the identified model against the lasers")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
