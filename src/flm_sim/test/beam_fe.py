"""An Euler-Bernoulli beam finite-element model of the cable-stiffened link, written apart from
flm_sim (no import of it) as the outside reference for its statics and buckling: Hermite cubic
elements (w, w' per node), the hub clamped, each cable pair a lateral spring at its attachment
(a taut cable of stiffness EA/L_c resists k sin^2(theta) laterally, its tension T another
T cos^2(theta) / L_c) and, pretensioned, an axial dead load 2 T0 cos(theta) compressing the
link inboard of it (the element geometric stiffness of a beam-column). Textbook forms: e.g.
Przemieniecki, Theory of Matrix Structural Analysis, ch. 5 and 15."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.linalg


def _element(ei: float, le: float) -> tuple[np.ndarray, np.ndarray]:
    k = ei / le**3 * np.array([[12, 6 * le, -12, 6 * le],
                               [6 * le, 4 * le**2, -6 * le, 2 * le**2],
                               [-12, -6 * le, 12, -6 * le],
                               [6 * le, 2 * le**2, -6 * le, 4 * le**2]])
    g = 1.0 / (30 * le) * np.array([[36, 3 * le, -36, 3 * le],
                                    [3 * le, 4 * le**2, -3 * le, -le**2],
                                    [-36, -3 * le, 36, -3 * le],
                                    [3 * le, -le**2, -3 * le, 4 * le**2]])
    return k, g


def _assemble(length: float, ei: float, elements: int, compression: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    le = length / elements
    size = 2 * (elements + 1)
    k, g = np.zeros((size, size)), np.zeros((size, size))
    ke, ge = _element(ei, le)
    for e in range(elements):
        idx = slice(2 * e, 2 * e + 4)
        k[idx, idx] += ke - compression[e] * ge
        g[idx, idx] += ge
    return k, g


def _stiffness(length: float, ei: float, attach_x: Sequence[float], anchor: float,
               cable_ea: float, pretension: float, elements: int) -> np.ndarray:
    """The clamped link's stiffness with its pairs as lateral springs: without pretension one
    cable of each pair acts (the one the deflection stretches), with it both, and the
    compression it brings inboard of each pair."""
    le = length / elements
    compression = np.zeros(elements)
    springs: dict[int, float] = {}
    for x in attach_x:
        node = round(x / le)
        lc = math.hypot(x, anchor)
        sin, cos = anchor / lc, x / lc
        acting = 2 if pretension > 0.0 else 1
        springs[node] = springs.get(node, 0.0) + acting * cable_ea / lc * sin**2 \
            + 2 * pretension * cos**2 / lc
        compression[:node] += 2 * pretension * cos
    k, _ = _assemble(length, ei, elements, compression)
    for node, stiffness in springs.items():
        k[2 * node, 2 * node] += stiffness
    return k


def tip_deflection(length: float, ei: float, attach_x: Sequence[float], anchor: float,
                   cable_ea: float, pretension: float, force: float,
                   elements: int = 100) -> float:
    """Tip deflection [m] under a lateral tip ``force`` [N], small deflections. Without
    pretension one cable of each pair is taut (the one the deflection stretches); with it, both
    (while the force is too small to slacken one)."""
    k = _stiffness(length, ei, attach_x, anchor, cable_ea, pretension, elements)
    f = np.zeros(k.shape[0])
    f[-2] = force
    return float(np.linalg.solve(k[2:, 2:], f[2:])[-2])


def buckling_load(length: float, ei: float, attach_x: Sequence[float], anchor: float,
                  cable_ea: float, elements: int = 100) -> float:
    """The compressive tip dead load [N] at which the link with its taut pairs (both cables of
    each a spring, no pretension) buckles."""
    le = length / elements
    k, g = _assemble(length, ei, elements, np.zeros(elements))
    for x in attach_x:
        node = round(x / le)
        lc = math.hypot(x, anchor)
        k[2 * node, 2 * node] += 2 * cable_ea / lc * (anchor / lc) ** 2
    return float(scipy.linalg.eigh(k[2:, 2:], g[2:, 2:], eigvals_only=True,
                                   subset_by_index=[0, 0])[0])


def natural_frequencies(length: float, ei: float, mass_per_length: float, tip_mass: float,
                        attach_x: Sequence[float], anchor: float, cable_ea: float,
                        pretension: float, count: int = 3, elements: int = 100) -> np.ndarray:
    """The first ``count`` natural frequencies [Hz] of the clamped link with a tip point mass
    and its pairs as lateral springs (the consistent mass matrix). Without pretension one
    cable of each pair pulls at a time, on either side of the swing alike: one cable's
    spring; with pretension both act, with the compression it brings."""
    le = length / elements
    k = _stiffness(length, ei, attach_x, anchor, cable_ea, pretension, elements)
    me = mass_per_length * le / 420.0 * np.array([
        [156, 22 * le, 54, -13 * le], [22 * le, 4 * le**2, 13 * le, -3 * le**2],
        [54, 13 * le, 156, -22 * le], [-13 * le, -3 * le**2, -22 * le, 4 * le**2]])
    m = np.zeros_like(k)
    for e in range(elements):
        idx = slice(2 * e, 2 * e + 4)
        m[idx, idx] += me
    m[-2, -2] += tip_mass
    w2 = scipy.linalg.eigh(k[2:, 2:], m[2:, 2:], eigvals_only=True,
                           subset_by_index=[0, count - 1])
    return np.sqrt(w2) / (2.0 * math.pi)
