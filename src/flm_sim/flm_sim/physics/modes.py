"""Natural frequencies and mode shapes of the chain about its static equilibrium, hub clamped,
from its analytic linearization (flm_sim.physics.linearization: the ``taut`` and ``one_cable``
cable variants, by default the one the configuration's small motions have:
flm_sim.physics.cable_state); the closed forms they are checked against (Euler-Bernoulli shapes, the
clamped-pinned peak). No rclpy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from flm_common.arrays import FloatArray
from flm_sim.physics.cable_state import variant_for
from flm_sim.physics.chain import ChainModel
from flm_sim.physics.config import TwinConfig
from flm_sim.physics.linearization import generalized_eigh, joint_matrix, linearize

__all__ = ["ModalResult", "clamped_pinned_peak", "convergence", "euler_bernoulli_shapes",
           "first_mode", "modal_damping", "natural_modes", "pinned_tip_modes"]


@dataclass
class ModalResult:
    """Natural frequencies and mode shapes of one configuration and cable variant."""

    frequencies_hz: FloatArray
    #: (modes, N + 1): lateral deflection of each joint, largest |value| = 1, tip side positive.
    shapes: FloatArray
    x: FloatArray  # arc length of each joint [m]
    variant: str
    segments: int
    pairs: int


def natural_modes(config: TwinConfig, variant: str | None = None,
                  count: int = 3) -> ModalResult:
    """The first ``count`` modes of ``config`` (hub clamped) for a cable variant (default: the
    one its small motions have, flm_sim.physics.cable_state.variant_for)."""
    variant = variant_for(config) if variant is None else variant
    model = ChainModel(config)
    m, k = linearize(model, variant)
    count = min(count, m.shape[0])
    w2, vecs = generalized_eigh(k, m)
    w2, vecs = w2[:count], vecs[:, :count]
    if w2[0] <= 0.0:
        raise ValueError("the link is unstable at rest (pretension above its buckling load?): "
                         f"lowest eigenvalue {w2[0]:.4g}")
    # lateral deflection of each joint for a small rotation pattern: y_k = sum_(i<k) L beta_i
    shapes = np.vstack([np.zeros(count), np.cumsum(model.seg_len * vecs, axis=0)]).T
    peaks = shapes[np.arange(count), np.argmax(np.abs(shapes), axis=1)]
    shapes /= np.where(peaks != 0.0, peaks, 1.0)[:, None]
    x = np.arange(model.segments + 1) * model.seg_len
    return ModalResult(np.sqrt(w2) / (2.0 * np.pi), shapes, x, variant, model.segments,
                       config.cables.pairs)


def first_mode(config: TwinConfig, variant: str | None = None) -> tuple[float, float]:
    """The first mode's frequency [Hz] and damping ratio (hub clamped), for a cable variant
    (default: the one its small motions have, as :func:`natural_modes`). The ratio is the
    joint dampers' modal one, phi^T C phi / (2 omega) for the M-normalized shape phi
    (C = D^T diag(c_j) D, as the integrator's dampers)."""
    model = ChainModel(config)
    m, k = linearize(model, variant_for(config) if variant is None else variant)
    w2, vecs = generalized_eigh(k, m)
    if w2[0] <= 0.0:
        raise ValueError("the link is unstable at rest: it has no first mode to shape for")
    omega = math.sqrt(w2[0])
    zeta = float(modal_damping(model.cj, vecs[:, :1], np.array([omega]))[0])
    return omega / (2.0 * math.pi), zeta


def modal_damping(cj: FloatArray, phi: FloatArray, omega: FloatArray) -> FloatArray:
    """Each mode's damping ratio from the joint dampers c_j: phi^T C phi / (2 omega) for the
    M-normalized shapes ``phi`` (N, modes), C = D^T diag(c_j) D as the integrator's dampers."""
    c = joint_matrix(cj)
    return np.asarray(np.einsum("ij,ik,kj->j", phi, c, phi) / (2.0 * omega))


def pinned_tip_modes(config: TwinConfig, count: int = 3) -> ModalResult:
    """The chain's modes with its tip pinned laterally instead of its cables (the limit of
    infinitely stiff cables at the tip): the chain's side of the clamped-pinned beam."""
    import scipy.linalg

    bare = ChainModel(config.with_overrides({"cables.pairs": 0}))
    m, k = linearize(bare)
    # the tip's lateral constraint sum_i L beta_i = 0, eliminated with a null-space basis
    z = scipy.linalg.null_space(np.full((1, bare.segments), bare.seg_len))
    w2, vecs = generalized_eigh(z.T @ k @ z, z.T @ m @ z)
    count = min(count, len(w2))
    beta = z @ vecs[:, :count]
    shapes = np.vstack([np.zeros(count), np.cumsum(bare.seg_len * beta, axis=0)]).T
    peaks = shapes[np.arange(count), np.argmax(np.abs(shapes), axis=1)]
    shapes /= np.where(peaks != 0.0, peaks, 1.0)[:, None]
    x = np.arange(bare.segments + 1) * bare.seg_len
    return ModalResult(np.sqrt(w2[:count]) / (2.0 * np.pi), shapes, x, "pinned", bare.segments,
                       0)


def convergence(config: TwinConfig, segments: Sequence[int] = (5, 10, 20, 40, 80),
                variant: str | None = None, count: int = 3) -> list[dict[str, float | list[float]]]:
    """Frequencies over N with each row's change from the previous N (the 1/N^2 trend)."""
    rows: list[dict[str, float | list[float]]] = []
    previous = None
    for n in segments:
        f = natural_modes(config.with_overrides({"link.segments": n}), variant, count)
        row: dict[str, float | list[float]] = {"segments": n,
                                               "frequencies_hz": f.frequencies_hz.tolist()}
        if previous is not None:
            row["change_first_percent"] = 100.0 * (f.frequencies_hz[0] / previous - 1.0)
        previous = float(f.frequencies_hz[0])
        rows.append(row)
    return rows


def clamped_pinned_peak() -> float:
    """x/l where the first mode of a clamped-pinned Euler-Bernoulli beam peaks (0.5809...)."""
    import scipy.optimize

    lam = scipy.optimize.brentq(lambda z: np.tan(z) - np.tanh(z), 3.8, 3.95)
    sigma = (np.cosh(lam) - np.cos(lam)) / (np.sinh(lam) - np.sin(lam))
    x = np.linspace(0.0, 1.0, 200001)
    shape = np.cosh(lam * x) - np.cos(lam * x) - sigma * (np.sinh(lam * x) - np.sin(lam * x))
    return float(x[np.argmax(np.abs(shape))])



def euler_bernoulli_shapes(support: str, x: FloatArray, count: int = 3) -> FloatArray:
    """The first ``count`` mode shapes (count, len(x)) of a uniform Euler-Bernoulli beam
    clamped at x = 0 and ``free`` or ``pinned`` at x = 1 (no tip mass), largest |value| = 1
    with the largest value positive: the analytic side of the paper's Fig. 5."""
    import scipy.optimize

    if support == "free":  # cos(z) cosh(z) = -1
        def equation(z: float) -> float:
            return float(np.cos(z) * np.cosh(z) + 1.0)
    elif support == "pinned":  # tan(z) = tanh(z)
        def equation(z: float) -> float:
            return float(np.sin(z) * np.cosh(z) - np.cos(z) * np.sinh(z))
    else:
        raise ValueError(f"support must be 'free' or 'pinned', got {support!r}")
    roots: list[float] = []
    z = 0.5
    while len(roots) < count:
        if equation(z) * equation(z + 0.05) < 0.0:
            roots.append(scipy.optimize.brentq(equation, z, z + 0.05))
        z += 0.05
    out = np.empty((count, len(x)))
    for k, lam in enumerate(roots):
        if support == "free":
            sigma = (np.cosh(lam) + np.cos(lam)) / (np.sinh(lam) + np.sin(lam))
        else:
            sigma = (np.cosh(lam) - np.cos(lam)) / (np.sinh(lam) - np.sin(lam))
        shape = np.cosh(lam * x) - np.cos(lam * x) - sigma * (np.sinh(lam * x) - np.sin(lam * x))
        peak = shape[np.argmax(np.abs(shape))]
        out[k] = shape / peak
    return out
