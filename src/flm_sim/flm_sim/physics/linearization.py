"""The chain linearized about the straight rest state: mass and stiffness matrices in the segment
angles, analytic. Stiffness = bending springs + each acting cable's axial stiffness k g g^T +
every cable's tension times the Hessian of its length (the geometric stiffness that pretension
brings, including the compression it puts into the link). Two cable variants:

- ``taut``: both cables of a pair act as linear springs (a pretensioned pair, or T0 -> 0+);
- ``one_cable``: one cable of each pair acts: tension-only cables without pretension, where
  one pulls at a time (exactly, at any amplitude); with pretension, the limit a pair that goes
  slack on its swings tends to (flm_sim.physics.cable_state says which a configuration is in).

Below the chain and the modes alike (the chain's damping uses the bare link's first mode), so
it takes the model as what it reads (:class:`Linearizable`), not as a ChainModel import. No
rclpy.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from flm_common.arrays import FloatArray
from flm_sim.physics.config import TwinConfig

__all__ = ["VARIANTS", "Linearizable", "cable_terms", "generalized_eigh", "joint_matrix",
           "linearize"]

VARIANTS = ("taut", "one_cable")


class Linearizable(Protocol):
    """What :func:`linearize` reads of a chain model (flm_sim.physics.chain.ChainModel)."""

    # read-only (properties): a protocol's plain attributes would have to match invariantly
    @property
    def config(self) -> TwinConfig:
        """The model's configuration."""
    @property
    def segments(self) -> int:
        """The number of segments N."""
    @property
    def mu(self) -> FloatArray:
        """(N, N) mass matrix of the straight link."""
    @property
    def kj(self) -> FloatArray:
        """(N,) joint stiffnesses."""
    @property
    def cab(self) -> FloatArray:
        """(cables, 4): each cable's anchor, stiffness, ..."""
    @property
    def wc(self) -> FloatArray:
        """(cables, N): the cables' attachment weights."""


def joint_matrix(coefficients: FloatArray) -> FloatArray:
    """D^T diag(coefficients) D in the segment angles, with D beta the joints' relative angles
    (the hub joint's relative to the hub): the bending springs' stiffness matrix from K_j, or
    the joint dampers' damping matrix from c_j."""
    n = len(coefficients)
    relative = np.eye(n) - np.eye(n, k=-1)
    return relative.T @ np.diag(coefficients) @ relative


def cable_terms(model: Linearizable) -> list[tuple[float, float, FloatArray, FloatArray]]:
    """Each cable's (anchor [m], axial stiffness [N/m], g, H) about the straight rest state:
    g = d length / d beta (N,), so that a small motion stretches the cable by g . beta and
    changes its tension by stiffness * g . beta, and H its length's Hessian (N, N)."""
    n = model.segments + 1
    beta = np.zeros(n - 1)  # the straight rest state
    e = np.stack([np.cos(beta), np.sin(beta)])  # (2, N)
    e_perp = np.stack([-np.sin(beta), np.cos(beta)])
    out = []
    for c in range(model.cab.shape[0]):
        anchor, stiffness, _, _ = model.cab[c]
        w = model.wc[c]
        d = e @ w - np.array([0.0, anchor])
        length = float(np.hypot(*d))
        u = d / length
        jp = e_perp * w  # d p / d beta_i, (2, N)
        g = u @ jp
        hess = (jp.T @ jp - np.outer(g, g)) / length - np.diag(w * (u @ e))
        out.append((float(anchor), float(stiffness), g, hess))
    return out


def linearize(model: Linearizable, variant: str = "taut") -> tuple[FloatArray, FloatArray]:
    """Mass and stiffness matrices (N, N) in the segment angles about the straight rest state."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    # straight link: cos(beta_i - beta_j) = 1, so the mass matrix is mu itself
    m = model.mu.copy()
    k = joint_matrix(model.kj)
    pre = model.config.cables.pretension  # the tension of every cable at rest
    for anchor, stiffness, g, hess in cable_terms(model):
        if variant == "taut" or anchor > 0.0:
            k += stiffness * np.outer(g, g)
        k += pre * hess
    return m, k


def generalized_eigh(k: FloatArray, m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eigenvalues (ascending) and M-orthonormal eigenvectors of K v = w^2 M v (numpy only)."""
    low = np.linalg.cholesky(m)
    inv = np.linalg.inv(low)
    w2, y = np.linalg.eigh(inv @ k @ inv.T)
    return w2, inv.T @ y
