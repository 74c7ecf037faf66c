"""Fit the twin's physical parameters to recorded responses, not only to frequencies: E, Ec,
T0 and the link's damping ratio (any subset) so that the twin's lasers follow the recorded
lasers through each move and the free vibration after it (`flm calibrate --from-bag`). Pure
(numpy, scipy).

Each record is a move of a bag with its set-up (pairs, payload) and its move (target,
duration); the twin runs the same move (its hub prescribed, as the servo's position loop makes
it), its lasers sampled at RATE_HZ. How late the lasers read against the trigger's edge (the
laser's own lag, the servo's output's) is fitted with the rest, one delay for all records
(within MAX_DELAY_S). The residual is the difference of the deflections on that grid, each
laser of each record divided by its own RMS, so that the tip and the mid laser, a ringing bare
link and a stiff cabled one count alike. Least squares in log space (scipy's trust-region
reflective), from a start near the answer (the frequencies' fit: a time series has a minimum
wherever a ringing's phase wraps round) and STARTS - 1 points scattered SPREAD around it (a
seeded Halton sequence): the best is reported with how many
starts reached it and the other minima found, the uncertainties from the Jacobian and the
residual's variance (the data's noise, as the fit sees it), and the sensitivities (the
normalized Jacobian's columns, its singular values and condition number).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.stats

from flm_common.arrays import FloatArray
from flm_common.trajectory import Move345
from flm_sim.design.calibration import checked_unknowns, multistart
from flm_sim.errors import CalibrationError
from flm_sim.physics.chain import ChainModel, SimulationError
from flm_sim.physics.config import TwinConfig

__all__ = ["BOUNDS", "MAX_DELAY_S", "PARAMETERS", "RATE_HZ", "SPREAD", "STARTS", "ResponseFit",
           "ResponseRecord", "fit_responses"]

#: the unknowns and the dotted config paths they set
PARAMETERS = {"E": "link.youngs_modulus", "Ec": "cables.youngs_modulus",
              "T0": "cables.pretension", "zeta": "damping.ratio"}
#: each unknown's range
BOUNDS = {"E": (1e8, 1e13), "Ec": (1e7, 1e13), "T0": (1e-3, 1e3), "zeta": (1e-5, 0.2)}
#: the residual's grid [Hz]
RATE_HZ = 250.0
#: the largest delay of the lasers against the trigger the fit may find [s]
MAX_DELAY_S = 0.02
#: starts of the fit (the start and points scattered around it), and how far (a factor)
STARTS = 4
SPREAD = 1.25
LASERS = ("tip", "mid")


@dataclass
class ResponseRecord:
    """A recorded move to fit: its set-up's overrides of the base config (pairs, payload), the
    move, the lasers' deflections (2, n) [m] at times ``t`` [s] from the move's start."""

    name: str
    overrides: dict[str, Any]
    move: Move345
    t: FloatArray
    deflection: FloatArray


@dataclass
class ResponseFit:
    """What the fit found and what it is worth."""

    fitted: dict[str, float]
    uncertainty_percent: dict[str, float]
    config_overrides: dict[str, float]
    #: per record and laser: RMS of the residual in % of the measured RMS
    residuals_percent: dict[str, dict[str, float]]
    rms_residual_percent: float
    #: d (residual / RMS) / d ln p, column norms: how much each unknown moves the responses
    sensitivity: dict[str, float]
    singular_values: list[float]
    condition_number: float
    starts: int
    starts_at_best: int
    other_minima: list[dict[str, Any]] = field(default_factory=list)
    evaluations: int = 0
    #: how late the lasers read against the trigger's edge, fitted [s]
    delay_s: float = 0.0

    @property
    def global_verdict(self) -> str:
        """Whether the starts agree on the optimum."""
        if self.starts_at_best == self.starts:
            return f"every start ({self.starts}) reached this optimum"
        return (f"{self.starts_at_best} of {self.starts} starts reached this optimum; "
                f"{len(self.other_minima)} other minimum/minima found: the fit may not be "
                "global")


def _start_values(base: TwinConfig) -> dict[str, float]:
    return {"E": base.link.youngs_modulus, "Ec": base.cables.youngs_modulus,
            "T0": max(base.cables.pretension, 1.0), "zeta": max(base.damping.ratio, 1e-4)}


def fit_responses(base: TwinConfig, records: Sequence[ResponseRecord],
                  unknowns: Sequence[str] = ("E", "Ec", "T0", "zeta"),
                  starts: int = STARTS, max_evaluations: int = 200,
                  start: Mapping[str, float] | None = None,
                  spread: float = SPREAD) -> ResponseFit:
    """Fit ``unknowns`` so that the twin (``base`` with each record's set-up) follows every
    record's lasers; the other parameters stay at ``base``'s. From ``start`` (default: the
    base's values) and ``starts`` - 1 points scattered up to ``spread`` (a factor) around it.

    A time series' residual has a minimum wherever the ringing's phase wraps round, so a start
    must be near: from frequencies (flm identify's modes through flm_sim.design.calibration,
    as flm calibrate --from-bag does), not a decade away."""
    unknowns = checked_unknowns(unknowns, PARAMETERS)
    if not records:
        raise CalibrationError("no recorded moves to fit")
    if all(int(r.overrides.get("cables.pairs", base.cables.pairs)) == 0 for r in records) \
            and {"Ec", "T0"} & set(unknowns):
        raise CalibrationError("moves without cables cannot determine Ec or T0: fix them "
                               "(--fix) or add a bag with cables")
    if base.damping.mode != "ratio" and "zeta" in unknowns:
        raise CalibrationError("the damping ratio is fitted with damping.mode = ratio")
    grids = [_grid(r) for r in records]
    scales = [np.sqrt(np.mean(y**2, axis=1)) for _, y in grids]
    for r, s in zip(records, scales, strict=True):
        if not np.all(s > 0):
            raise CalibrationError(f"{r.name}: a laser reads no deflection")
    evaluations = 0

    first = {**_start_values(base), **(start or {})}
    origin = np.log([max(first[u], BOUNDS[u][0]) for u in unknowns])

    def values(x: FloatArray) -> dict[str, float]:
        # the coordinates: each unknown's logarithm from the start's (so that the finite
        # differences step a thousandth of each), then the delay [ms]
        return {u: float(math.exp(o + xi))
                for u, o, xi in zip(unknowns, origin, x[:-1], strict=True)}

    def residual(x: FloatArray) -> FloatArray:
        nonlocal evaluations
        evaluations += 1
        overrides = {PARAMETERS[k]: v for k, v in values(x).items()}
        parts = []
        for r, (t, y), s in zip(records, grids, scales, strict=True):
            model = _simulate(base.with_overrides({**overrides, **r.overrides}), r.move, t,
                              1e-3 * float(x[-1]))
            parts.append(((model - y) / s[:, None]).ravel())
        return np.concatenate(parts)

    ms = 1e3 * MAX_DELAY_S
    lower = np.array([*(np.log([BOUNDS[u][0] for u in unknowns]) - origin), -ms])
    upper = np.array([*(np.log([BOUNDS[u][1] for u in unknowns]) - origin), ms])
    x0 = np.clip(np.zeros(len(unknowns) + 1), lower, upper)
    scatter = scipy.stats.qmc.Halton(len(unknowns), seed=0).random(max(starts - 1, 0))
    points = [x0, *(np.array([*(x0[:-1] + math.log(spread) * (2.0 * h - 1.0)), 0.0])
                    for h in scatter)]
    fit, at_best, others = multistart(residual, points, lower, upper, values, 0.01,
                                      (ValueError, SimulationError), diff_step=1e-3,
                                      xtol=1e-6, ftol=1e-8, max_nfev=max_evaluations)
    jac = fit.jac[:, :-1]  # the unknowns' columns (the delay is a nuisance)
    sv = np.linalg.svd(jac, compute_uv=False)
    if sv[-1] < 1e-9 * max(sv[0], 1e-300):
        weak = unknowns[int(np.argmin(np.linalg.norm(jac, axis=0)))]
        raise CalibrationError(f"these moves do not determine {unknowns}: they are "
                               f"insensitive to {weak}; fix it (--fix) and fit the rest")
    # residual variance per degree of freedom: the noise as the fit sees it
    n = len(fit.fun)
    variance = float(fit.fun @ fit.fun) / max(n - len(unknowns) - 1, 1)
    cov = variance * np.linalg.inv(jac.T @ jac)
    delay = 1e-3 * float(fit.x[-1])
    fitted = values(fit.x)
    if "T0" in fitted and fitted["T0"] <= BOUNDS["T0"][0] * 1.0001:
        fitted["T0"] = 0.0
    overrides = {PARAMETERS[k]: v for k, v in fitted.items()}
    per_record: dict[str, dict[str, float]] = {}
    for r, (t, y), s in zip(records, grids, scales, strict=True):
        model = _simulate(base.with_overrides({**overrides, **r.overrides}), r.move, t, delay)
        per_record[r.name] = {laser: float(100.0 * np.sqrt(np.mean((model[k] - y[k]) ** 2))
                                           / s[k]) for k, laser in enumerate(LASERS)}
    return ResponseFit(
        fitted=fitted,
        uncertainty_percent={u: 100.0 * float(math.sqrt(cov[i, i]))
                             for i, u in enumerate(unknowns)},
        config_overrides=overrides, residuals_percent=per_record,
        rms_residual_percent=float(100.0 * np.sqrt(np.mean(fit.fun**2))),
        sensitivity={u: float(np.linalg.norm(jac[:, i])) for i, u in enumerate(unknowns)},
        delay_s=delay,
        singular_values=sv.tolist(), condition_number=float(sv[0] / sv[-1]),
        starts=len(points), starts_at_best=at_best, other_minima=others,
        evaluations=evaluations)


def _grid(record: ResponseRecord) -> tuple[FloatArray, FloatArray]:
    """The record on the residual's grid (RATE_HZ from the move's start), NaN-free."""
    t = np.arange(0.0, float(record.t[-1]), 1.0 / RATE_HZ)
    rows = []
    for k in range(2):
        ok = np.isfinite(record.deflection[k])
        rows.append(np.interp(t, record.t[ok], record.deflection[k][ok]))
    return t, np.vstack(rows)


def _simulate(config: TwinConfig, move: Move345, t: FloatArray, delay_s: float) -> FloatArray:
    """The twin's lasers (tip, x = 0.3 m) at times ``t``, read ``delay_s`` late."""
    model = ChainModel(config, sensor_x=[config.link.length, 0.3])
    res = model.simulate(move, float(t[-1]) + 2.0 / RATE_HZ, output_rate=RATE_HZ * 4)
    return np.vstack([np.interp(t - delay_s, res.t, res.sensor_deflection[:, k],
                                left=0.0) for k in range(2)])
