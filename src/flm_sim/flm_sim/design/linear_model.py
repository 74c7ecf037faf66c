"""The twin linearized about rest, as a state-space model for controller design (`flm linearize`).

About the straight link at rest, hub at angle 0, for one cable variant (``taut``: both cables
of each pair act, with their pretension; ``one_cable``: one of each pair, as without
pretension; by default the one the configuration's small motions have),
the chain's mass, damping and stiffness matrices (flm_sim.physics.linearization, the joint
dampers) give

    x = [phi, phi', beta_1 .. beta_N, beta_1' .. beta_N']      (rad, rad/s)
    x' = A x + B u,   y = C x + D u

with ``u`` either the hub's angular acceleration [rad/s^2] (``input="angle"``: the hub
prescribed, as the twin's default drive and the servo's position loop make it; integrate it
twice for the angle) or the motor torque [N m] on the free hub (``input="torque"``: the motor's
and the hub's inertia, no loop). The segment angles are in the hub frame, so the link sees the
hub's acceleration as -phi'' on every segment. Outputs: the tip and the mid laser's range minus
its standoff [m] (the link's lateral deflection at the lasers, hub frame: range = standoff +
deflection), and the hub angle [rad]. No rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from flm_common.arrays import FloatArray
from flm_sim.physics.cable_state import variant_for
from flm_sim.physics.chain import ChainModel, arc_weights
from flm_sim.physics.config import TwinConfig
from flm_sim.physics.linearization import joint_matrix, linearize

__all__ = ["INPUTS", "LASER_X_M", "LinearModel", "linear_model"]

INPUTS = ("angle", "torque")
#: the lasers' places along the link [m], as the twin node has them (TwinSettings.laser_x_m)
LASER_X_M = (0.5, 0.3)


@dataclass
class LinearModel:
    """A continuous state-space model (A, B, C, D) about rest, with its states', input's and
    outputs' names."""

    a: FloatArray
    b: FloatArray
    c: FloatArray
    d: FloatArray
    input: str
    variant: str
    state_names: list[str]
    input_name: str
    output_names: list[str]
    units: dict[str, str] = field(default_factory=dict)

    def poles(self) -> NDArray[np.complexfloating[Any, Any]]:
        """The eigenvalues of A."""
        return np.linalg.eigvals(self.a).astype(complex)

    def frequencies_hz(self) -> FloatArray:
        """The oscillatory poles' undamped natural frequencies [Hz], ascending."""
        p = self.poles()
        osc = p[p.imag > 1e-9]
        return np.sort(np.abs(osc)) / (2.0 * np.pi)

    def frequency_response(self, frequency_hz: FloatArray) -> NDArray[np.complex128]:
        """G(j w) for each output (outputs, frequencies), the single input."""
        n = self.a.shape[0]
        out = np.empty((self.c.shape[0], len(frequency_hz)), dtype=complex)
        eye = np.eye(n)
        for k, f in enumerate(frequency_hz):
            s = 2j * np.pi * f
            x = np.linalg.solve(s * eye - self.a, self.b[:, 0])
            out[:, k] = self.c @ x + self.d[:, 0]
        return out

    def save(self, path: Path) -> list[Path]:
        """``path``.npz and ``path``.mat (scipy.io.savemat): A, B, C, D, and the names and
        units of the states, input and outputs."""
        import scipy.io

        data = {"A": self.a, "B": self.b, "C": self.c, "D": self.d,
                "state_names": np.array(self.state_names), "input_name": self.input_name,
                "output_names": np.array(self.output_names),
                "units": np.array([f"{k}: {v}" for k, v in self.units.items()]),
                "variant": self.variant}
        path.parent.mkdir(parents=True, exist_ok=True)
        npz, mat = path.with_suffix(".npz"), path.with_suffix(".mat")
        np.savez(npz, **data)  # type: ignore[arg-type]
        scipy.io.savemat(mat, data)
        return [npz, mat]


def linear_model(config: TwinConfig, input: str = "angle", variant: str | None = None,
                 laser_x_m: tuple[float, float] = LASER_X_M) -> LinearModel:
    """The linear model of ``config`` from ``input`` (hub angle or torque) to the hub angle and the
    lasers at ``laser_x_m``, in a cable ``variant`` (default: the one of its small motions,
    flm_sim.physics.cable_state.variant_for)."""
    if input not in INPUTS:
        raise ValueError(f"input must be one of {INPUTS}, got {input!r}")
    variant = variant_for(config) if variant is None else variant
    model = ChainModel(config)
    m, k = linearize(model, variant)
    c = joint_matrix(model.cj)
    n = model.segments
    ones = np.ones(n)
    # with absolute angles phi + beta_i the kinetic energy's matrix is mu in all of them, so
    # the hub row couples by mu 1 and carries 1' mu 1 besides its own inertia
    if input == "angle":
        minv_k = np.linalg.solve(m, k)
        minv_c = np.linalg.solve(m, c)
        a = np.zeros((2 * n + 2, 2 * n + 2))
        a[0, 1] = 1.0
        a[2:n + 2, n + 2:] = np.eye(n)
        a[n + 2:, 2:n + 2] = -minv_k
        a[n + 2:, n + 2:] = -minv_c
        b = np.zeros((2 * n + 2, 1))
        b[1, 0] = 1.0
        b[n + 2:, 0] = -ones  # mu^-1 (mu 1) phi''
        input_name, input_unit = "hub angular acceleration", "rad/s^2"
    else:
        hub = config.hub
        inertia = hub.inertia + hub.servo_inertia
        coupling = m @ ones
        full_m = np.zeros((n + 1, n + 1))
        full_m[0, 0] = inertia + ones @ m @ ones
        full_m[0, 1:] = coupling
        full_m[1:, 0] = coupling
        full_m[1:, 1:] = m
        full_k = np.zeros((n + 1, n + 1))
        full_k[1:, 1:] = k
        full_c = np.zeros((n + 1, n + 1))
        full_c[1:, 1:] = c
        minv = np.linalg.inv(full_m)
        size = n + 1
        a = np.zeros((2 * size, 2 * size))
        a[:size, size:] = np.eye(size)
        a[size:, :size] = -minv @ full_k
        a[size:, size:] = -minv @ full_c
        b = np.zeros((2 * size, 1))
        b[size:, 0] = minv[:, 0]  # the torque acts on the hub's coordinate
        # reorder to [phi, phi', beta, beta'] as for the angle input
        order = [0, size, *range(1, size), *range(size + 1, 2 * size)]
        a = a[np.ix_(order, order)]
        b = b[order]
        input_name, input_unit = "motor torque", "N m"
    cmat = np.zeros((3, 2 * n + 2))
    for row, x in enumerate(laser_x_m):
        cmat[row, 2:n + 2] = arc_weights(x, n, model.seg_len)  # y = sum_i w_i beta_i
    cmat[2, 0] = 1.0
    names = ["hub_angle", "hub_rate", *(f"beta_{i + 1}" for i in range(n)),
             *(f"beta_{i + 1}_rate" for i in range(n))]
    outputs = [f"laser_tip_range_minus_standoff (x = {laser_x_m[0]:g} m)",
               f"laser_mid_range_minus_standoff (x = {laser_x_m[1]:g} m)", "hub_angle"]
    units = {"states": "rad, rad/s (segment angles in the hub frame)",
             "input": input_unit, "outputs": "m, m, rad", "time": "s"}
    return LinearModel(a, b, cmat, np.zeros((3, 1)), input, variant, names, input_name,
                       outputs, units)
