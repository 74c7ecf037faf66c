"""``flm calibrate``: E, Ec, T0 (and the link's damping) fitted to measured frequencies, from
the command line or measured in bags (free vibration, hammer tests), with what the fit is worth.
flm_analysis's, as it reads bags; the fit is flm_sim.design.calibration's."""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from flm_common.assignments import assignments
from flm_common.cli_support import CliError, SubParsers, show
from flm_sim.commands.options import add_model_options, config_from_args
from flm_sim.physics.references import PAPER_ANSYS_HZ, PAPER_HAMMER_HZ

__all__ = ["calibration_text", "measure_bag", "register"]


def register(sub: SubParsers) -> None:
    """Add ``flm calibrate`` to the command line."""
    p = sub.add_parser("calibrate", help="fit E, Ec, T0 (and beta) to measured frequencies")
    add_model_options(p)
    p.add_argument("--freq", action="append", default=[], metavar="PAIRS:HZ",
                   help="a measured fundamental frequency, e.g. 1:6.66 (repeat)")
    p.add_argument("--paper", action="store_true",
                   help="use the paper's ANSYS frequencies 1.191 / 6.244 / 12.466 Hz")
    p.add_argument("--paper-hammer", action="store_true",
                   help="use the paper's test (hammer) frequencies 1.356 / 6.66 / 12.31 Hz")
    p.add_argument("--check", action="append", default=[], metavar="PAIRS:HZ",
                   help="a frequency not to fit, only to report the fit's residual on (repeat)")
    p.add_argument("--check-paper-hammer", action="store_true",
                   help="report the fit's residuals on the paper's hammer frequencies")
    p.add_argument("--unknowns", nargs="+", default=["E", "Ec", "T0"],
                   help="what to fit, from E Ec T0 (default: all three; with --from-bag also "
                        "zeta, the link's damping ratio, fitted by default)")
    p.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                   help="hold a parameter at a value, e.g. cables.pretension=2 or T0=2: set, "
                        "and no longer an unknown (repeat)")
    p.add_argument("--variant", choices=("state", "taut", "one_cable"), default="state",
                   help="the cable variant the frequencies are modelled in: each "
                        "configuration's own (state: one_cable without pretension, else "
                        "taut), or one for all")
    p.add_argument("--sigma", type=float, default=0.01,
                   help="relative uncertainty of each frequency (0.01)")
    p.add_argument("--damping", metavar="PAIRS:ZETA",
                   help="a measured damping ratio of the fundamental, to fit the link's "
                        "damping.ratio")
    p.add_argument("--bags", nargs="+", type=Path, default=[], metavar="BAG",
                   help="free-vibration or hammer-test bags: their tip frequency (and the "
                        "first one's damping) are measured and fitted")
    p.add_argument("--from-bag", nargs="+", type=Path, default=[], metavar="BAG",
                   help="fit E, Ec, T0 and the link's damping ratio to the recorded responses "
                        "(both lasers through each move and after it), from a start the "
                        "frequencies flm identify finds give; each bag's set-up from the bag "
                        "(or --setup-style options of flm compare)")
    p.add_argument("--starts", type=int, default=None,
                   help="(--from-bag) starts of the fit, the first near the frequencies' fit "
                        "(4)")
    p.add_argument("--bag-pairs", type=int, choices=(0, 1, 2),
                   help="the bags' cable pairs, when their configuration does not say")
    p.add_argument("--write-preset", metavar="NAME",
                   help="store the result as a preset in config/presets.yaml")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_calibrate)


def measure_bag(path: Path, pairs: int | None) -> Any:
    """A bag's free vibration: its tip frequency and damping ratio, and the cable pairs."""
    from flm_analysis.run_metrics import free_vibration
    from flm_common.bag.reader import BagError

    try:
        vibration = free_vibration(path)
    except BagError as exc:
        raise CliError(str(exc)) from exc
    if pairs is not None:
        vibration.pairs = pairs
    if vibration.pairs is None:
        raise CliError(f"{path}: the bag does not say how many cable pairs the rig had; give "
                       "--bag-pairs")
    return vibration


def _held(args: argparse.Namespace, unknowns: list[str],
          parameters: Mapping[str, str]) -> list[str]:
    """The unknowns left once ``--fix NAME=VALUE`` (an unknown's name or its dotted path)
    holds some: each fixed value goes into the overrides."""
    for name, value in assignments(args.fix, "--fix", CliError, "NAME=VALUE").items():
        short = next((k for k, path in parameters.items() if name in (k, path)), None)
        args.overrides.append(f"{parameters.get(short or name, name)}={value}")
        if short in unknowns:
            unknowns.remove(short)
    if not unknowns:
        raise CliError("every unknown is fixed: nothing to fit")
    return unknowns


def _parse_pairs_value(item: str, what: str) -> tuple[int, float]:
    pairs, sep, value = item.partition(":")
    try:
        if not sep:
            raise ValueError
        n = int(pairs)
        x = float(value)
    except ValueError:
        raise CliError(f"{what} takes PAIRS:VALUE, e.g. 1:6.66, got {item!r}") from None
    if n not in (0, 1, 2):
        raise CliError(f"{what}: pairs must be 0, 1 or 2, got {n}")
    return n, x


def _calibrate(args: argparse.Namespace) -> int:
    from flm_sim.design.calibration import PARAMETERS, CalibrationError, Measurement, calibrate

    if args.from_bag:
        return _calibrate_responses(args)
    unknowns = _held(args, list(args.unknowns), PARAMETERS)
    config = config_from_args(args)
    freqs = [_parse_pairs_value(f, "--freq") for f in args.freq]
    if args.paper:
        freqs += list(enumerate(PAPER_ANSYS_HZ))
    if args.paper_hammer:
        freqs += list(enumerate(PAPER_HAMMER_HZ))
    checks = [_parse_pairs_value(f, "--check") for f in args.check]
    if args.check_paper_hammer:
        checks += list(enumerate(PAPER_HAMMER_HZ))
    measured_damping = None
    bags = []
    for path in args.bags:
        vibration = measure_bag(path, args.bag_pairs)
        freqs.append((vibration.pairs, vibration.frequency_hz))
        bags.append({"bag": str(path), "pairs": vibration.pairs,
                     "frequency_hz": vibration.frequency_hz,
                     "damping_ratio": vibration.damping_ratio})
        if measured_damping is None and math.isfinite(vibration.damping_ratio) \
                and vibration.damping_ratio > 0:
            measured_damping = (vibration.pairs, vibration.damping_ratio)
    if not freqs:
        raise CliError("give measured frequencies with --freq PAIRS:HZ, --bags or --paper")
    variant = None if args.variant == "state" else args.variant
    data = [Measurement(p, f, variant) for p, f in freqs]
    damping = _parse_pairs_value(args.damping, "--damping") if args.damping else \
        measured_damping
    try:
        res = calibrate(config, data, unknowns, args.sigma, damping,
                        [Measurement(p, f, variant) for p, f in checks])
    except CalibrationError as exc:
        raise CliError(str(exc)) from exc
    if args.write_preset:
        from flm_sim.design.presets_file import write_calibrated_preset

        write_calibrated_preset(args.write_preset, args.preset, data, res, variant)
    result = {**dataclasses.asdict(res), "held_out_rms_percent": res.held_out_rms_percent,
              "measurements": [{"pairs": m.pairs, "frequency_hz": m.frequency_hz}
                               for m in data],
              "variant": args.variant, "sigma": args.sigma, "bags": bags,
              "written_preset": args.write_preset}
    return show(result, args.json, calibration_text)


def calibration_text(result: Mapping[str, Any]) -> str:
    """A fit, honest about itself: values, residual and degrees of freedom, sensitivities, the
    buckling fraction at rest, and the held-out residuals."""
    lines = [f"{b['bag']}: {b['pairs']} pair(s), {b['frequency_hz']:.4f} Hz, damping ratio "
             f"{b['damping_ratio']:.4f}" for b in result["bags"]]
    units = {"E": ("GPa", 1e-9), "Ec": ("GPa", 1e-9), "T0": ("N", 1.0)}
    data = result["measurements"]
    lines.append(f"calibration of {', '.join(result['fitted'])} to {len(data)} frequencies "
                 f"(variant {result['variant']}, sigma {100 * result['sigma']:g} %):")
    for name, value in result["fitted"].items():
        unit, scale = units[name]
        lines.append(f"  {name:>3} = {value * scale:10.4f} {unit}  +- "
                     f"{result['uncertainty_percent'][name]:.2f} %")
    if result["damping_ratio"] is not None:
        lines.append(f"  damping.ratio = {result['damping_ratio']:.4g} (the link's first mode "
                     f"without cables; beta = {result['beta']:.4g} s)")
    lines.append(f"  {'pairs':>5} {'measured':>10} {'model':>10} {'residual':>10}")
    for m, f, r in zip(data, result["model_hz"], result["residuals_percent"], strict=True):
        lines.append(f"  {m['pairs']:>5} {m['frequency_hz']:>10.4f} {f:>10.4f} {r:>+9.4f} %")
    dof = result["degrees_of_freedom"]
    lines.append(f"  RMS residual {result['rms_residual_percent']:.3g} % with {dof} degree(s) "
                 "of freedom" + (": as many data as unknowns, the fit is exact by construction "
                                 "and tests nothing" if dof == 0 else ""))
    names = list(result["fitted"])
    lines.append("  sensitivities d ln f / d ln p: " + "; ".join(
        f"{m['pairs']} pair(s): " + ", ".join(f"{n} {j:+.3f}" for n, j in zip(names, row,
                                                                              strict=True))
        for m, row in zip(data, result["jacobian"], strict=True)))
    lines.append(f"  condition number {result['condition_number']:.3g}")
    lines.append(f"  best of {result['starts']} starts ({result['starts_at_best']} ended there)"
                 + ("; other minima: " + "; ".join(
                     f"{o['rms_residual_percent']:.3g} % RMS at "
                     + ", ".join(f"{k} {_value_text(k, v)}" for k, v in o["fitted"].items())
                     for o in result["other_minima"]) if result["other_minima"] else
                    ": no other minimum found"))
    fraction = result["buckling_fraction_at_rest"]
    lines.append(f"  at rest the link is under {100 * fraction:.0f} % of its buckling load"
                 + (": its frequencies then come mostly from that compression" if fraction > 0.5
                    else ""))
    if result["held_out"]:
        lines.append("  not fitted: " + "; ".join(
            f"{h['pairs']} pair(s) {h['measured_hz']:g} Hz, model {h['model_hz']:.4f} Hz "
            f"({h['residual_percent']:+.2f} %)" for h in result["held_out"])
            + f"; RMS {result['held_out_rms_percent']:.2f} %")
    if result["written_preset"]:
        lines.append(f"  written as preset {result['written_preset']!r}")
    return "\n".join(lines)


def _value_text(name: str, value: float) -> str:
    """A fitted value as the report prints it: moduli in GPa, the pretension in N."""
    return f"{value:.3g} N" if name == "T0" else f"{value / 1e9:.3g} GPa"


def _calibrate_responses(args: argparse.Namespace) -> int:
    """``flm calibrate --from-bag``: the time-series fit (flm_sim.design.response_fit)."""
    from flm_sim.design.response_fit import PARAMETERS, STARTS, fit_responses

    unknowns = [u if u != "damping" else "zeta" for u in args.unknowns]
    if "zeta" not in unknowns and args.unknowns == ["E", "Ec", "T0"]:
        unknowns.append("zeta")  # the default: the damping too
    unknowns = _held(args, unknowns, PARAMETERS)
    base = config_from_args(args)
    records, start, identified = response_records(args.from_bag, base, unknowns)
    starts = STARTS if args.starts is None else args.starts
    if starts < 1:
        raise CliError(f"--starts must be >= 1, got {starts}")
    from flm_sim.errors import CalibrationError

    try:
        fit = fit_responses(base, records, unknowns, starts=starts, start=start)
    except CalibrationError as exc:
        raise CliError(str(exc)) from exc
    result = {**dataclasses.asdict(fit), "global_verdict": fit.global_verdict,
              "start": start, "identified": identified,
              "records": [r.name for r in records]}
    return show(result, args.json, response_text)


def response_records(bags: list[Path], base: Any, unknowns: list[str]
                     ) -> tuple[list[Any], dict[str, float], list[dict[str, Any]]]:
    """Every move of ``bags`` as a record to fit (its set-up from the bag), and the start:
    E, Ec, T0 fitted to the fundamental frequencies flm identify finds in them (where they
    determine them), the damping ratio of a bare link's fundamental if one was recorded."""
    from flm_analysis.bag_setup import GivenSetup, twin_values
    from flm_common.bag.moves import load_runs
    from flm_common.bag.reader import BagError
    from flm_common.trajectory import Move345
    from flm_sim.design.calibration import Measurement, calibrate
    from flm_sim.design.identification import decay_of, free_decay_modes, record_of
    from flm_sim.design.response_fit import ResponseRecord
    from flm_sim.errors import CalibrationError

    records: list[Any] = []
    measured: dict[int, Any] = {}
    found: list[dict[str, Any]] = []
    start: dict[str, float] = {}
    for path in bags:
        try:
            for move, run in enumerate(load_runs(path)):
                values = twin_values(run, GivenSetup())
                record = record_of(run)
                modes = free_decay_modes(*decay_of(record))
                pairs = int(values.get("cable_pairs", base.cables.pairs))
                overrides = {"cables.pairs": pairs,
                             "payload.mass": float(values.get("payload_kg",
                                                              base.payload.mass))}
                name = f"{path.name} move {move}"
                keep = record.t >= 0.0
                records.append(ResponseRecord(
                    name, overrides,
                    Move345(0.0, math.radians(float(values["move.target_deg"])),
                            float(values["move.duration_s"])),
                    record.t[keep], record.deflection[:, keep]))
                if modes:
                    # the fundamental: the lowest mode the decay shows
                    first = min(modes, key=lambda m: m.hz)
                    measured.setdefault(pairs, first)
                    found.append({"record": name, "pairs": pairs, "hz": first.hz,
                                  "zeta": first.zeta})
        except (BagError, ValueError) as exc:
            raise CliError(f"{path}: {exc}") from exc
    freq_unknowns = [u for u in unknowns if u in ("E", "Ec", "T0")]
    if freq_unknowns and len(measured) >= len(freq_unknowns):
        try:
            fit = calibrate(base, [Measurement(p, m.hz) for p, m in sorted(measured.items())],
                            freq_unknowns)
            start.update(fit.fitted)
        except CalibrationError:
            pass  # the frequencies do not determine them: the base's values start the fit
    if 0 in measured and "zeta" in unknowns:
        start["zeta"] = measured[0].zeta
    return records, start, found


def response_text(result: Mapping[str, Any]) -> str:
    """``flm calibrate --from-bag``'s result as the text it prints."""
    lines = [f"{f['record']}: {f['pairs']} pair(s), fundamental {f['hz']:.4f} Hz, damping "
             f"ratio {f['zeta']:.4g} (flm identify)" for f in result["identified"]]
    start = ", ".join(f"{k} {_any_value_text(k, v)}" for k, v in result["start"].items())
    lines.append(f"fit of {', '.join(result['fitted'])} to the lasers of "
                 f"{len(result['records'])} recorded move(s), from "
                 + (f"{start} (the frequencies' fit; the rest the preset's)" if start
                    else "the preset's values"))
    for name, value in result["fitted"].items():
        lines.append(f"  {name:>4} = {_any_value_text(name, value):>12}  +- "
                     f"{result['uncertainty_percent'][name]:.2f} %   sensitivity "
                     f"{result['sensitivity'][name]:.3g}")
    lines.append(f"  the lasers' delay against the trigger: {1e3 * result['delay_s']:.2f} ms")
    lines.append(f"  RMS residual {result['rms_residual_percent']:.3g} % of the measured RMS; "
                 "per move: " + "; ".join(
                     f"{name} tip {r['tip']:.2f} %, mid {r['mid']:.2f} %"
                     for name, r in result["residuals_percent"].items()))
    lines.append(f"  singular values {', '.join(f'{s:.3g}' for s in result['singular_values'])}"
                 f", condition number {result['condition_number']:.3g}")
    lines.append(f"  {result['global_verdict']}" + ("; other minima: " + "; ".join(
        f"{o['rms_residual_percent']:.3g} % at " + ", ".join(
            f"{k} {_any_value_text(k, v)}" for k, v in o["fitted"].items())
        for o in result["other_minima"]) if result["other_minima"] else ""))
    return "\n".join(lines)


def _any_value_text(name: str, value: float) -> str:
    return f"{value:.4g}" if name == "zeta" else _value_text(name, value)
