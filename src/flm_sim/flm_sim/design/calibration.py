"""Fit the twin's physical parameters to measured fundamental frequencies (and a decay).

Unknowns are chosen from ``E`` (the link's Young's modulus, i.e. EI), ``Ec`` (the cables') and
``T0`` (the pretension). They are fitted in log space (all are positive and span decades) by
least squares on relative frequency residuals. Before fitting, the data must determine every
unknown: at least as many frequencies as unknowns, and a Jacobian whose columns are independent;
otherwise the fit is refused with the reason. The reported uncertainty assumes the given
relative measurement uncertainty of each frequency.

Every fit says how much it is worth: its residual and its degrees of freedom (three frequencies
and three unknowns leave none: a zero residual then tests nothing), the sensitivities d ln f /
d ln p (the Jacobian) and their condition number, the fraction of its buckling load the link is
under at rest (a pretension near buckling makes the frequencies mostly the compression's), and
its residuals on frequencies it was not fitted to (``held_out``, e.g. the paper's hammer test).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize
import scipy.stats

from flm_sim.errors import CalibrationError
from flm_sim.physics.buckling import rest_buckling_fraction
from flm_sim.physics.cable_state import variant_for
from flm_sim.physics.chain import ChainModel
from flm_sim.physics.config import TwinConfig
from flm_sim.physics.linearization import generalized_eigh, joint_matrix, linearize
from flm_sim.physics.modes import natural_modes

__all__ = ["PARAMETERS", "STARTS", "T0_FLOOR", "CalibrationError", "CalibrationResult",
           "HeldOut", "Measurement", "calibrate", "checked_unknowns", "multistart",
           "stiffness_damping_beta"]

#: how many starts the fit tries: the base's values, and points scattered around them (a
#: seeded Halton sequence over a tenth to ten times each unknown). A least-squares fit finds a
#: minimum, not the minimum: with T0 held at 0 the fit to the paper's frequencies has two
#: (23.2 % RMS from the base's values, 21.4 % from E 60 GPa, Ec 13 GPa)
STARTS = 8

#: The fit's unknowns and the dotted config paths they set.
PARAMETERS = {"E": "link.youngs_modulus", "Ec": "cables.youngs_modulus",
              "T0": "cables.pretension"}
#: Below this, T0 is taken as 0 (a log-space fit cannot reach 0).
T0_FLOOR = 1e-3


@dataclass
class Measurement:
    """A measured fundamental frequency [Hz] of the link with ``pairs`` cable pairs, and the
    cable variant the model gives it in (None: the one of the configuration's small motions,
    flm_sim.physics.cable_state.variant_for: one_cable without pretension, else taut)."""

    pairs: int
    frequency_hz: float
    variant: str | None = None


@dataclass
class HeldOut:
    """A frequency the fit did not use, against the fitted model."""

    pairs: int
    measured_hz: float
    model_hz: float
    residual_percent: float


@dataclass
class CalibrationResult:
    """A calibration's result: the fitted values with their uncertainties, the model's and the
    measured frequencies, the held-out check."""

    fitted: dict[str, float]
    uncertainty_percent: dict[str, float]
    model_hz: list[float]
    measured_hz: list[float]
    residuals_percent: list[float]
    singular_values: list[float]
    beta: float | None = None
    config_overrides: dict[str, Any] = field(default_factory=dict)
    #: RMS of the fitted frequencies' residuals [%], and how many more data than unknowns
    rms_residual_percent: float = 0.0
    degrees_of_freedom: int = 0
    #: d ln f_i / d ln p_j at the fit: rows the data, columns the unknowns
    jacobian: list[list[float]] = field(default_factory=list)
    condition_number: float = math.nan
    #: compression at rest over the total buckling load, for the most compressed configuration
    #: of the data with cables (0: no pretension)
    buckling_fraction_at_rest: float = 0.0
    held_out: list[HeldOut] = field(default_factory=list)
    #: the link's first-mode damping ratio (damping.ratio) from a measured damping ratio
    damping_ratio: float | None = None
    #: the starts tried, how many ended at this (the best) minimum, and the other minima they
    #: found: [{"rms_residual_percent": ..., "fitted": {...}}], best first
    starts: int = 1
    starts_at_best: int = 1
    other_minima: list[dict[str, Any]] = field(default_factory=list)

    @property
    def held_out_rms_percent(self) -> float:
        """The RMS error [%] on the frequencies left out of the fit (nan without)."""
        if not self.held_out:
            return math.nan
        return float(np.sqrt(np.mean([h.residual_percent**2 for h in self.held_out])))


def _frequencies(base: TwinConfig, values: Mapping[str, float],
                 data: Sequence[Measurement]) -> np.ndarray:
    overrides = {PARAMETERS[k]: v for k, v in values.items()}
    out = []
    for m in data:
        cfg = base.with_overrides({**overrides, "cables.pairs": m.pairs})
        out.append(natural_modes(cfg, m.variant, count=1).frequencies_hz[0])
    return np.array(out)


def calibrate(base: TwinConfig, data: Sequence[Measurement],
              unknowns: Sequence[str] = ("E", "Ec", "T0"), rel_sigma: float = 0.01,
              damping_ratio: tuple[int, float] | None = None,
              held_out: Sequence[Measurement] = ()) -> CalibrationResult:
    """Fit ``unknowns`` to ``data`` (the other parameters held at ``base``'s values);
    optionally the link's damping from a measured damping ratio ``(pairs, zeta)`` of the
    fundamental; ``held_out``: frequencies to report the fit's residuals on, not fitted."""
    unknowns = checked_unknowns(unknowns, PARAMETERS)
    if not data:
        raise CalibrationError("no measured frequencies given")
    for m in data:
        if not (math.isfinite(m.frequency_hz) and m.frequency_hz > 0.0):
            raise CalibrationError(f"frequency {m.frequency_hz} Hz is not a positive number")
    if len(data) < len(unknowns):
        raise CalibrationError(
            f"{len(data)} frequencies cannot determine {len(unknowns)} unknowns {unknowns}: "
            "measure more cable configurations or fix some parameters")
    if all(m.pairs == 0 for m in data) and {"Ec", "T0"} & set(unknowns):
        raise CalibrationError("frequencies without cables cannot determine Ec or T0")
    measured = np.array([m.frequency_hz for m in data])
    start = {"E": base.link.youngs_modulus, "Ec": base.cables.youngs_modulus,
             "T0": max(base.cables.pretension, 1.0)}

    def values(x: np.ndarray) -> dict[str, float]:
        return {u: float(math.exp(xi)) for u, xi in zip(unknowns, x, strict=True)}

    def residual(x: np.ndarray) -> np.ndarray:
        res: np.ndarray = _frequencies(base, values(x), data) / measured - 1.0
        return res

    x0 = np.log([start[u] for u in unknowns])
    lower = np.log([{"E": 1e8, "Ec": 1e7, "T0": T0_FLOOR}[u] for u in unknowns])
    upper = np.log([{"E": 1e13, "Ec": 1e13, "T0": 1e3}[u] for u in unknowns])
    scatter = scipy.stats.qmc.Halton(len(unknowns), seed=0).random(STARTS - 1)
    starts = [x0, *(x0 + math.log(10.0) * (2.0 * scatter - 1.0))]
    fit, at_best, others = multistart(residual, starts, lower, upper, values, 1e-3,
                                      diff_step=1e-4, xtol=1e-12, ftol=1e-12, gtol=1e-12)
    jac = fit.jac
    sv = np.linalg.svd(jac, compute_uv=False)
    # a column that barely changes any frequency, or two that change them alike
    if sv[-1] < 1e-6 * max(sv[0], 1e-300) or sv[-1] < 1e-8:
        weak = unknowns[int(np.argmin(np.linalg.norm(jac, axis=0)))]
        raise CalibrationError(
            f"these frequencies do not determine {unknowns}: the data are insensitive to "
            f"{weak} or it trades off against another unknown (singular values "
            f"{[float(f'{s:.3g}') for s in sv]}); fix it and fit the rest")
    cov = rel_sigma**2 * np.linalg.inv(jac.T @ jac)
    fitted = values(fit.x)
    if "T0" in fitted and fitted["T0"] <= T0_FLOOR * 1.0001:
        fitted["T0"] = 0.0
    overrides = {PARAMETERS[k]: v for k, v in fitted.items()}
    fitted_config = base.with_overrides(overrides)
    held = []
    if held_out:
        model_held = _frequencies(fitted_config, {}, held_out)
        held = [HeldOut(m.pairs, m.frequency_hz, float(f),
                        float(100.0 * (f / m.frequency_hz - 1.0)))
                for m, f in zip(held_out, model_held, strict=True)]
    # measured frequencies relative: d(f/fm - 1)/d ln p = (f/fm) d ln f/d ln p
    ratio = (fit.fun + 1.0)[:, None]
    result = CalibrationResult(
        fitted=fitted,
        uncertainty_percent={u: 100.0 * float(math.sqrt(cov[i, i]))
                             for i, u in enumerate(unknowns)},
        model_hz=_frequencies(base, fitted, data).tolist(), measured_hz=measured.tolist(),
        residuals_percent=(100.0 * fit.fun).tolist(), singular_values=sv.tolist(),
        config_overrides=overrides,
        rms_residual_percent=float(100.0 * np.sqrt(np.mean(fit.fun**2))),
        degrees_of_freedom=len(data) - len(unknowns),
        jacobian=(jac / ratio).tolist(), condition_number=float(sv[0] / sv[-1]),
        buckling_fraction_at_rest=max((rest_buckling_fraction(
            fitted_config.with_overrides({"cables.pairs": p}))
            for p in {m.pairs for m in data} | {m.pairs for m in held_out} if p), default=0.0),
        held_out=held, starts=len(starts), starts_at_best=at_best, other_minima=others)
    if damping_ratio is not None:
        pairs, zeta = damping_ratio
        cfg = fitted_config.with_overrides({"cables.pairs": pairs})
        result.beta = stiffness_damping_beta(cfg, zeta)
        # the link's property: the ratio of its first mode without cables at that beta
        bare = natural_modes(cfg.with_overrides({"cables.pairs": 0}), "taut", 1)
        result.damping_ratio = result.beta * 2.0 * math.pi * float(bare.frequencies_hz[0]) / 2.0
        result.config_overrides.update({"damping.mode": "ratio",
                                        "damping.ratio": result.damping_ratio})
    return result


def checked_unknowns(unknowns: Sequence[str], parameters: Mapping[str, str]) -> list[str]:
    """``unknowns`` once each, in order; CalibrationError naming any a fit does not know."""
    out = list(dict.fromkeys(unknowns))
    bad = [u for u in out if u not in parameters]
    if bad:
        raise CalibrationError(f"unknown parameter(s) {bad}; choose from {list(parameters)}")
    return out


def multistart(residual: Callable[[np.ndarray], np.ndarray], starts: Sequence[np.ndarray],
               lower: np.ndarray, upper: np.ndarray,
               values: Callable[[np.ndarray], dict[str, float]], same_fraction: float,
               unstable: tuple[type[Exception], ...] = (ValueError,),
               **options: Any) -> tuple[Any, int, list[dict[str, Any]]]:
    """scipy's least squares from each start (within the bounds): the best fit, how many
    starts reached it, and the other minima found (their RMS residual [%] and values), each
    counted once (two residuals within ``same_fraction`` of each other, or 0.001 percentage
    points, are one minimum). CalibrationError if every start left the model's stable
    range (``unstable``: the model's own errors there)."""
    fits = []
    failure: Exception | None = None
    for x in starts:
        try:
            fits.append(scipy.optimize.least_squares(
                residual, np.clip(x, lower, upper), bounds=(lower, upper), **options))
        except unstable as exc:  # the model went unstable (e.g. pretension beyond buckling)
            failure = exc
    if not fits:
        raise CalibrationError(f"the fit left the model's stable range: {failure}")
    fits.sort(key=lambda f: float(f.cost))
    best = fits[0]

    def rms(f: Any) -> float:
        return float(100.0 * np.sqrt(np.mean(f.fun**2)))

    def same(a: float, b: float) -> bool:
        return abs(a - b) <= max(1e-3, same_fraction * max(a, b))

    others: list[dict[str, Any]] = []
    at_best = 0
    for f in fits:
        if same(rms(f), rms(best)):
            at_best += 1
        elif not any(same(rms(f), o["rms_residual_percent"]) for o in others):
            others.append({"rms_residual_percent": rms(f), "fitted": values(f.x)})
    return best, at_best, others


def stiffness_damping_beta(config: TwinConfig, zeta: float) -> float:
    """beta [s] of c_j = beta K_j that gives the fundamental the damping ratio ``zeta``: only
    the bending springs are damped, so zeta = beta (phi^T K_b phi) / (2 omega)."""
    if not (math.isfinite(zeta) and 0.0 < zeta < 1.0):
        raise CalibrationError(f"damping ratio must be in (0, 1), got {zeta}")
    model = ChainModel(config)
    m, k = linearize(model, variant_for(config))
    bending = joint_matrix(model.kj)
    w2, vecs = generalized_eigh(k, m)
    phi = vecs[:, 0]
    return float(2.0 * zeta * math.sqrt(w2[0]) / (phi @ bending @ phi))

