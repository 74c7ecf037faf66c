"""The finite-segment model of the cable-stiffened link (paper eq. 1-2) and its time integration.

N rigid segments joined by revolute joints with torsional springs K = EI/L_seg (2EI/L_seg at the
hub), joint dampers, a tip payload, and tension-only cables from the hub to the link. The hub
follows the 3-4-5 move exactly (the paper's driver constraint) or through a servo model. Planar
and geometrically exact: large hub rotation, foreshortening and the cables' changing geometry
are kept; only the segments themselves are rigid. The heavy lifting is in chain_kernels.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from flm_common.arrays import FloatArray
from flm_common.input_shaper import ShapedMove
from flm_common.trajectory import Move345
from flm_sim.errors import SimulationError
from flm_sim.physics.config import CableConfig, TwinConfig
from flm_sim.physics.hub_profile import HubProfile

__all__ = ["TABLEAUS", "ChainModel", "SimResult", "SimulationError", "arc_weights",
           "link_damping_beta", "warm_up"]

_SQRT3 = math.sqrt(3.0)
#: Butcher tableaus (a, b) of the Gauss collocation methods used as integrators.
TABLEAUS: dict[str, tuple[FloatArray, FloatArray]] = {
    "midpoint": (np.array([[0.5]]), np.array([1.0])),
    "gauss4": (np.array([[0.25, 0.25 - _SQRT3 / 6.0], [0.25 + _SQRT3 / 6.0, 0.25]]),
               np.array([0.5, 0.5])),
}


def arc_weights(x: float, segments: int, seg_len: float) -> FloatArray:
    """How much of each segment lies between the hub and arc length ``x``: a point's hub-frame
    position is sum_i w_i (cos beta_i, sin beta_i)."""
    w = np.clip(x - seg_len * np.arange(segments), 0.0, seg_len)
    w[w < 1e-12 * seg_len] = 0.0
    weights: FloatArray = w
    return weights


@dataclass
class SimResult:
    """Time series of a simulation, all SI, angles in rad, positions in the hub frame."""

    t: FloatArray
    hub_angle: FloatArray
    hub_rate: FloatArray
    hub_accel: FloatArray
    hub_torque: FloatArray
    reference: FloatArray  # (nt, 3): commanded angle, rate, acceleration
    joints: FloatArray  # (nt, N + 1, 2): the deflection curve, x and y of each joint
    sensor_x: FloatArray  # arc lengths of the sensor points
    sensor_deflection: FloatArray  # (nt, len(sensor_x))
    tensions: FloatArray  # (nt, cables), cable order: pair 1 (+y, -y), pair 2 (+y, -y)
    axial_force: FloatArray  # (nt, N): tension > 0 at the inboard end of each segment
    q: FloatArray  # (nt, N + 1) raw state
    v: FloatArray
    stats: dict[str, float] = field(default_factory=dict)

    def save_npz(self, path: str | Path, **extra: Any) -> None:
        """Write the model's matrices and arrays to an .npz file."""
        arrays = {k: getattr(self, k) for k in (
            "t", "hub_angle", "hub_rate", "hub_accel", "hub_torque", "reference", "joints",
            "sensor_x", "sensor_deflection", "tensions", "axial_force")}
        np.savez_compressed(path, **arrays, **extra)


class ChainModel:
    """The chain built from a :class:`TwinConfig`: arrays for the kernels, simulation, energy."""

    def __init__(self, config: TwinConfig, sensor_x: Sequence[float] | None = None) -> None:
        self.config = config
        link, payload, cables = config.link, config.payload, config.cables
        n = link.segments
        self.segments = n
        self.seg_len = link.length / n
        self.seg_mass = link.mass / n
        self.tip_mass = payload.tip_mass
        L, m, mt = self.seg_len, self.seg_mass, self.tip_mass
        idx = np.arange(n)
        outboard = m * (n - 1 - idx) + mt  # mass beyond the outer end of segment i
        big = np.maximum.outer(idx, idx)
        self.mu = L * L * (m / 2.0 + m * (n - 1 - big) + mt)
        own = m * (L * L + link.thickness**2) / 12.0
        self.mu[idx, idx] = L * L * (m / 4.0 + outboard) + own
        self.mu[n - 1, n - 1] += payload.rotary_inertia
        self.gm = L * (m / 2.0 + outboard)
        self.body = np.array([L, m, own, mt, payload.rotary_inertia])
        ei = link.flexural_rigidity
        self.kj = np.full(n, ei / L)
        self.kj[0] = 2.0 * ei / L
        damping = config.damping
        if damping.mode == "joint":
            self.cj = np.full(n, damping.joint_coefficient)
        elif damping.mode == "stiffness":
            self.cj = damping.beta * self.kj
        else:
            self.cj = link_damping_beta(config) * self.kj
        self.cable_names: list[str] = []
        weights, rows = [], []
        for pair in range(cables.pairs):
            x = cables.attach_x[pair]
            w = arc_weights(x, n, L)
            for side, sign in (("pos", 1.0), ("neg", -1.0)):
                anchor = sign * cables.anchor_offset
                # the straight length as the kernels compute it, so that a cable without
                # pretension is exactly at its rest length when the link is straight
                rest = _straight_length(w, anchor)
                k = cables.youngs_modulus * cables.area / rest
                weights.append(w)
                rows.append([anchor, k, rest - cables.pretension / k, cables.damping])
                self.cable_names.append(f"pair{pair + 1}_{side}")
        self.wc = np.array(weights) if weights else np.zeros((1, n))
        self.cab = np.array(rows) if rows else np.zeros((0, 4))
        hub = config.hub
        servo = hub.drive == "servo"
        rigid = link.mass * link.length**2 / 3.0 + mt * link.length**2
        # hub.inertia is the hub with the clamp (when it sits there) about the shaft axis
        inertia: float = hub.inertia
        if servo:
            inertia += hub.servo_inertia
        bandwidth = 2.0 * math.pi * hub.servo_bandwidth_hz
        self.par = np.array([
            inertia, config.gravity,
            hub.servo_inertia * bandwidth**2 if servo else 0.0,
            2.0 * hub.servo_damping_ratio * hub.servo_inertia * bandwidth if servo else 0.0,
            inertia + rigid, 1.0 if servo else 0.0])
        # default sensor points: the tip and the mid-link laser at the second pair's place
        mid = cables.attach_x[1] if len(cables.attach_x) > 1 else 0.6 * link.length
        xs = [link.length, mid] if sensor_x is None else list(sensor_x)
        for x in xs:
            if not 0.0 < x <= link.length:
                raise ValueError(f"sensor point {x} m is not on the link (0, {link.length}]")
        self.sensor_x = np.array(xs, dtype=float)
        self.sensor_weights = np.array([arc_weights(x, n, L) for x in xs])

    # -- state helpers -------------------------------------------------------------------
    def rest_state(self, hub_angle: float = 0.0) -> tuple[FloatArray, FloatArray]:
        """The straight link at rest (an equilibrium with or without a symmetric pretension)."""
        q = np.zeros(self.segments + 1)
        q[0] = hub_angle
        return q, np.zeros_like(q)

    def joint_positions(self, qs: FloatArray) -> FloatArray:
        """The deflection curve of states ``qs`` (nt, N + 1): every joint's (x, y) in the hub
        frame, (nt, N + 1, 2), without the dynamics that :meth:`outputs` also computes."""
        segments = self.seg_len * np.stack([np.cos(qs[:, 1:]), np.sin(qs[:, 1:])], axis=-1)
        joints = np.zeros((qs.shape[0], self.segments + 1, 2))
        joints[:, 1:] = np.cumsum(segments, axis=1)
        return joints

    def energy(self, q: FloatArray, v: FloatArray) -> float:
        """Total mechanical energy [J] of a state (see chain_kernels.energy)."""
        ck = _kernels()
        return float(ck.energy(q, v, self.mu, self.gm, self.kj, self.cj, self.wc, self.cab,
                               self.par))

    def lateral(self, q: FloatArray, x: float) -> float:
        """Deflection [m] of the link point at arc length ``x`` (hub frame y)."""
        return float(arc_weights(x, self.segments, self.seg_len) @ np.sin(q[1:]))

    def static_deflection(self, tip_force: float = 0.0, hub_angle: float = 0.0,
                          iterations: int = 100) -> FloatArray:
        """Equilibrium under a lateral force [N] at the tip (hub-frame +y), hub clamped: the
        minimum of the potential energy, by Newton steps with a backtracking line search on it.
        Tension-only cables make the energy's curvature jump where a cable goes slack or taut
        (at rest without pretension both are exactly at their rest length): a full Newton step
        from a tangent that sees no cable overshoots, the line search keeps each step downhill."""
        ck = _kernels()
        q, v = self.rest_state(hub_angle)
        n = q.size
        mass = np.empty((n, n))
        rhs = np.empty(n)
        grad = np.zeros((max(self.cab.shape[0], 1), n - 1))
        tension = np.zeros(max(self.cab.shape[0], 1))
        stiff = np.empty((n, n))
        damp = np.empty((n, n))
        ref = np.array([hub_angle, 0.0, 0.0])
        tip_w = arc_weights(self.config.link.length, self.segments, self.seg_len)

        def potential(state: FloatArray) -> float:
            return self.energy(state, v) - tip_force * float(tip_w @ np.sin(state[1:]))

        def force(state: FloatArray) -> FloatArray:
            ck.dynamics(state, v, ref, self.mu, self.gm, self.kj, self.cj, self.wc, self.cab,
                        self.par, mass, rhs, grad, tension)
            return rhs[1:] + tip_force * tip_w * np.cos(state[1:])

        for _ in range(iterations):
            f = force(q)
            ck.tangent(q, self.kj, self.cj, self.wc, self.cab, grad, tension, self.par, stiff,
                       damp)
            step = np.linalg.solve(stiff[1:, 1:], f)
            if np.abs(step).max() < 1e-15:
                break
            here, slope = potential(q), -float(f @ step)
            scale = 1.0
            while scale > 1e-6:
                trial = q.copy()
                trial[1:] += scale * step
                # downhill, or at the energy's round-off near the minimum (a Newton step there)
                if potential(trial) <= here + 1e-4 * scale * slope + 1e-14 * abs(here):
                    break
                scale *= 0.5
            q[1:] += scale * step
        return q

    # -- simulation ----------------------------------------------------------------------
    def advance(self, profile: HubProfile, q0: FloatArray, v0: FloatArray, first_step: int,
                steps: int, dt: float, out_every: int = 1, integrator: str | None = None,
                solver_state: Any = None,
                ) -> tuple[FloatArray, FloatArray, dict[str, float]]:
        """Integrate ``steps`` steps of ``dt`` from (q0, v0) at t = first_step * dt (times are
        counted in steps, so they never drift); the raw states every
        ``out_every`` steps (the start included). The building block of simulate and the live
        twin, which advances in chunks and passes the same ``solver_state`` (from
        :meth:`new_solver_state`) each time, so that its run does not depend on the chunks."""
        ck = _kernels()
        method = integrator or self.config.solver.integrator
        q0 = np.ascontiguousarray(q0, dtype=float)
        v0 = np.ascontiguousarray(v0, dtype=float)
        wall = time.perf_counter()
        defect = 0.0  # the largest energy defect projected away, relative (0: none)
        if method == "rk4":
            qs, vs, status, stats = ck.integrate_rk4(
                q0, v0, float(first_step), dt, steps, out_every, profile.t0, profile.coef,
                self.mu, self.gm,
                self.kj, self.cj, self.wc, self.cab, self.par)
        elif method in TABLEAUS:
            a, b = TABLEAUS[method]
            lam, tt, tinv = _stage_eigenvectors(method)
            solver = self.config.solver
            if solver_state is None:
                solver_state = self.new_solver_state(method)
            qs, vs, status, stats = ck.integrate_irk(
                q0, v0, float(first_step), dt, steps, out_every, ck.Tableau(a, b, lam, tt, tinv),
                profile.t0, profile.coef, self.kernel_model(), solver.tolerance,
                solver.max_iterations, solver.energy_projection, solver_state)
            defect = float(solver_state.balance[ck.B_DEFECT])
        else:
            raise ValueError(f"unknown integrator {method!r}; choose from {[*TABLEAUS, 'rk4']}")
        wall = time.perf_counter() - wall
        if status != ck.STATUS_OK:
            what = "did not converge" if status == ck.STATUS_NOT_CONVERGED else "became non-finite"
            when = (first_step + stats[0]) * dt
            raise SimulationError(f"the {method} integration {what} at t = {when:.6f} s "
                                  f"(dt = {dt:g} s); try a smaller solver.dt")
        return qs, vs, {"steps": float(stats[0]), "newton_iterations": float(stats[1]),
                        "factorizations": float(stats[2]), "event_splits": float(stats[3]),
                        "energy_defect": defect, "dt": dt, "wall_s": wall}

    def new_solver_state(self, integrator: str | None = None) -> Any:
        """A fresh integrator state (chain_kernels.SolverState; see :meth:`advance`)."""
        stages = TABLEAUS[integrator or self.config.solver.integrator][0].shape[0]
        return _kernels().new_solver_state(stages, self.segments + 1, self.cab.shape[0])

    def kernel_model(self) -> Any:
        """The model's arrays as the kernels take them (chain_kernels.Model)."""
        return _kernels().Model(self.mu, self.gm, self.kj, self.cj, self.wc, self.cab,
                                self.par, self.body)

    def simulate(self, reference: HubProfile | Move345 | ShapedMove, t_end: float,
                 output_rate: float = 1000.0, initial: tuple[FloatArray, FloatArray] | None = None,
                 integrator: str | None = None, dt: float | None = None) -> SimResult:
        """Integrate from ``initial`` (default: at rest on the reference's start angle) to
        ``t_end`` and return the outputs sampled at ``output_rate`` [Hz] from t = 0. A Move345
        starts at t = 0."""
        profile = reference if isinstance(reference, HubProfile) else \
            HubProfile.from_moves([(0.0, reference)])
        if not (math.isfinite(t_end) and t_end > 0.0):
            raise ValueError(f"t_end must be finite and > 0, got {t_end}")
        if not (math.isfinite(output_rate) and output_rate > 0.0):
            raise ValueError(f"output_rate must be finite and > 0, got {output_rate}")
        period = 1.0 / output_rate
        every = max(1, math.ceil(period / (dt or self.config.solver.dt) - 1e-9))
        nout = math.floor(t_end / period + 1e-9)
        if initial is None:
            initial = self.rest_state(float(profile.sample(0.0)[0]))
        qs, vs, stats = self.advance(profile, initial[0], initial[1], 0, nout * every,
                                     period / every, every, integrator)
        stats["real_time_factor"] = t_end / stats["wall_s"] if stats["wall_s"] > 0 else math.inf
        t = np.arange(nout + 1) * period
        return self.outputs(t, qs, vs, profile, stats)

    def outputs(self, t: FloatArray, qs: FloatArray, vs: FloatArray, profile: HubProfile,
                stats: dict[str, float] | None = None) -> SimResult:
        """Everything a user looks at, derived from raw states at times ``t``."""
        ck = _kernels()
        refs = np.ascontiguousarray(np.stack(profile.sample(t), axis=-1))
        accs, torque, tensions, joints, axial = ck.outputs(
            qs, vs, refs, self.seg_len, self.seg_mass, self.tip_mass, self.mu, self.gm,
            self.kj, self.cj, self.wc, self.cab, self.par)
        return SimResult(
            t=t, hub_angle=qs[:, 0].copy(), hub_rate=vs[:, 0].copy(), hub_accel=accs[:, 0],
            hub_torque=torque, reference=refs, joints=joints, sensor_x=self.sensor_x,
            sensor_deflection=np.sin(qs[:, 1:]) @ self.sensor_weights.T, tensions=tensions,
            axial_force=axial, q=qs, v=vs, stats=stats or {})


def link_damping_beta(config: TwinConfig) -> float:
    """beta [s] of c_j = beta K_j that gives the first mode of the link without cables (hub
    clamped) the damping ratio ``damping.ratio``: its modal stiffness is all bending, so
    beta = 2 ratio / omega_1."""
    ratio = config.damping.ratio
    if ratio == 0.0:
        return 0.0
    return 2.0 * ratio / _bare_link_omega(config.link, config.payload, config.hub.inertia)


@functools.lru_cache(maxsize=64)
def _bare_link_omega(link: Any, payload: Any, hub_inertia: float) -> float:
    from flm_sim.physics.config import CableConfig, DampingConfig, HubConfig
    from flm_sim.physics.linearization import generalized_eigh, linearize

    bare = TwinConfig(link=link, payload=payload, cables=CableConfig(pairs=0),
                      damping=DampingConfig(mode="joint", joint_coefficient=0.0),
                      hub=HubConfig(inertia=hub_inertia))
    m, k = linearize(ChainModel(bare), "taut")
    return float(math.sqrt(generalized_eigh(k, m)[0][0]))


def _kernels() -> Any:
    """The compiled kernels, imported on first use: analyses that need no time integration
    (modes, buckling, calibration) then never pay for loading numba."""
    from flm_sim.physics import chain_kernels

    return chain_kernels


def _straight_length(weights: FloatArray, anchor: float) -> float:
    """A cable's length with the link straight, summed in the kernels' order so that a cable
    without pretension is exactly at its rest length (zero tension) at rest."""
    px = 0.0
    for w in weights.tolist():
        px += w * 1.0
    return math.sqrt(px * px + anchor * anchor)


@functools.cache
def _stage_eigenvectors(method: str) -> tuple[NDArray[np.complex128], NDArray[np.complex128],
                                              NDArray[np.complex128]]:
    """Eigenvalues, eigenvectors and their inverse of a tableau's Butcher matrix, complex pairs
    as exact conjugates (the modal solve computes one member of each pair). Once per tableau:
    the live twin advances a step at a time."""
    lam, tt = np.linalg.eig(TABLEAUS[method][0].astype(complex))
    for k in range(len(lam)):
        if lam[k].imag > 0.0:
            partner = int(np.argmin(np.abs(lam - np.conj(lam[k]))))
            lam[partner] = np.conj(lam[k])
            tt[:, partner] = np.conj(tt[:, k])
    for array in (lam, tt):
        array.flags.writeable = False  # shared by every call
    tinv = np.linalg.inv(tt)
    tinv.flags.writeable = False
    return lam, tt, tinv


def warm_up() -> None:
    """Compile the kernels (cached on disk after the first run) outside any timed region."""
    model = ChainModel(TwinConfig(cables=CableConfig(pairs=2)))
    result = model.simulate(Move345(0.0, 0.1, 0.01), 0.004, output_rate=1000.0)
    model.simulate(Move345(0.0, 0.1, 0.01), 0.002, output_rate=1000.0, integrator="rk4",
                   dt=1e-5)
    model.energy(result.q[-1], result.v[-1])
