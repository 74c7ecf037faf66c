"""Active vibration control from the lasers: a discrete LQR with a Kalman observer (LQG) for a
configuration (``flm control design``). Pure; the design is python-control's (``c2d``,
``dlqr``, ``dlqe``, ``frd``, ``stability_margins``) on scipy, the run-time step is
flm_sim.control.lqg_step's.

The plant is the link in the hub frame reduced to its first ``modes`` (flm_sim.physics.modes,
in the cable state's variant, with the joint dampers' modal ratios): each modal coordinate
eta_i (M-normalized shapes) is driven by the hub's acceleration,

    eta_i'' + 2 zeta_i w_i eta_i' + w_i^2 eta_i = -gamma_i (a + u),   gamma = phi^T M 1,

the 3-4-5 move's own acceleration a (known) plus the controller's correction u. The H54 is
position controlled: the controller streams the move's angle plus a correction dphi, with
dphi'' = u, so dphi and dphi' are the model's hub states. Outputs: the two lasers' deflections
(sum_i c_l,i eta_i, small angles) read ``laser_lag_s`` late (the ILD1402's output lag), and the
encoder's dphi (hub angle less the move's). The correction reaches the servo ``latency_s`` after
the lasers were read (the node and the bus), modelled exactly in the sampled input.

Why reduced: the chain's higher modes lie far above the control rate's Nyquist frequency and
the lasers hardly see them; the first modes keep the design well conditioned and the step cheap
(a product of a 13 x 13 matrix at 500 Hz). What the LQR weighs (``Weights``): the vibration's
modal energy (kinetic and potential, so that each mode counts by what it stores), the hub's
correction and its rate (so that the hub returns to the move's target) and the input. It
regulates about the deflection the move's acceleration forces (see lqg_step), so that it damps
the ringing and leaves the move's own bending alone.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from flm_common.arrays import FloatArray
from flm_common.contract import LASER_MID_X_M, LASER_TIP_X_M
from flm_sim.control.lqg_step import ONE_LASER_KEYS, LqgGains
from flm_sim.physics.cable_state import variant_for
from flm_sim.physics.chain import ChainModel, arc_weights
from flm_sim.physics.config import TwinConfig
from flm_sim.physics.linearization import generalized_eigh, linearize
from flm_sim.physics.modes import modal_damping

__all__ = ["ENCODER_NOISE_RAD", "LASER_LAG_S", "LASER_NOISE_M", "LATENCY_S", "MODES", "RATE_HZ",
           "ControlDesign", "ModalPlant", "Weights", "closed_loop_poles", "closed_loop_poles_of",
           "design_lqg", "margins", "modal_plant", "one_laser_observers",
           "plant_from_identified"]

#: the controller's rate [Hz]
RATE_HZ = 500.0
#: the link's modes the controller models
MODES = 3
#: the lasers' output lag (the twin's laser model; the ILD1402's at its 1.5 kHz setting) [s]
LASER_LAG_S = 0.002
#: from the DAQ's sample to the correction acting at the servo [s]: the controller, DDS, and
#: the hub's wait for its next cycle (the live twin: 2-3 ms; a rig: measure, docs/control.md)
LATENCY_S = 0.003
#: the lasers' noise (ILD1402, unaveraged) [m] and the H54 encoder's step (2 pi / 501923) [rad]
LASER_NOISE_M = 12e-6
ENCODER_NOISE_RAD = 2.0 * math.pi / 501923


@dataclass(frozen=True)
class Weights:
    """The LQR's weights and the observer's noise, in SI units squared: ``kinetic`` and
    ``potential`` on each mode's energy terms (eta'^2 and w^2 eta^2), ``angle`` and ``rate`` on
    the hub's correction (rad^2, (rad/s)^2), ``input`` on its acceleration ((rad/s^2)^2).
    ``process_noise``: the uncertainty of the hub's acceleration [rad/s^2] the observer
    expects (the servo does not follow its goal exactly); ``hub_tracking``: how far the encoder
    may read off the commanded angle [rad]."""

    kinetic: float = 1e4
    potential: float = 1e3
    angle: float = 1.0
    rate: float = 2.0
    input: float = 1.0
    process_noise: float = 2.0
    #: how far the observer expects the encoder to read off the commanded angle [rad]: not
    #: the encoder's 1.25e-5 rad step but the servo's tracking of its goals (a cycle's lag at
    #: the move's rate is 6e-3 rad), which it must not take for the link's motion
    hub_tracking: float = 2e-3

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"weight {name} must be finite and >= 0, got {value}")
        for name in ("input", "process_noise", "angle", "hub_tracking"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"weight {name} must be > 0 (the design needs it)")


@dataclass(frozen=True)
class ModalPlant:
    """The continuous reduced plant in x = [dphi, dphi', eta, eta']."""

    a: FloatArray
    b: FloatArray  # the correction's acceleration
    b_nominal: FloatArray  # the move's acceleration
    c: FloatArray  # (3, n): tip, mid deflection, dphi
    gamma: FloatArray  # the modes' participation in the hub's acceleration
    omega: FloatArray  # rad/s
    zeta: FloatArray
    variant: str

    @property
    def modes(self) -> int:
        """The modes modelled."""
        return len(self.omega)


@dataclass
class ControlDesign:
    """A discrete LQG controller of one configuration, with what it does."""

    gains: LqgGains
    plant: ModalPlant
    weights: Weights
    laser_lag_s: float
    latency_s: float
    lag_samples: int
    closed_loop_poles: FloatArray = field(default_factory=lambda: np.zeros(0))
    gain_margin_db: float = math.nan
    phase_margin_deg: float = math.nan
    modes_hz: list[float] = field(default_factory=list)
    modes_zeta: list[float] = field(default_factory=list)

    def damping_ratios(self) -> FloatArray:
        """The closed loop's poles' damping ratios (of their continuous equivalents)."""
        s = np.log(self.closed_loop_poles.astype(complex)) * self.gains.rate_hz
        return np.asarray(-s.real / np.maximum(np.abs(s), 1e-12))

    def pole_frequencies_hz(self) -> FloatArray:
        """The closed loop's poles' natural frequencies [Hz] (continuous equivalents)."""
        s = np.log(self.closed_loop_poles.astype(complex)) * self.gains.rate_hz
        return np.asarray(np.abs(s) / (2.0 * math.pi))


def _control() -> Any:
    from flm_sim.design.identification import _control as control

    return control()


def modal_plant(config: TwinConfig, modes: int = MODES,
                laser_x_m: tuple[float, float] = (LASER_TIP_X_M, LASER_MID_X_M)
                ) -> ModalPlant:
    """The reduced plant of ``config`` in its cable state's variant."""
    if modes < 1:
        raise ValueError(f"the controller needs at least one mode, got {modes}")
    model = ChainModel(config)
    variant = variant_for(config)
    m, k = linearize(model, variant)
    w2, phi = generalized_eigh(k, m)
    if w2[0] <= 0.0:
        raise ValueError("the link is unstable at rest (it buckles): no controller for it")
    modes = min(modes, len(w2))
    phi = phi[:, :modes]
    omega = np.sqrt(w2[:modes])
    zeta = modal_damping(model.cj, phi, omega)
    gamma = phi.T @ m @ np.ones(model.segments)
    lasers = np.array([arc_weights(x, model.segments, model.seg_len) @ phi
                       for x in laser_x_m])
    return _plant(omega, zeta, gamma, lasers, variant)


def _plant(omega: FloatArray, zeta: FloatArray, gamma: FloatArray, lasers: FloatArray,
           variant: str) -> ModalPlant:
    """The continuous plant in x = [dphi, dphi', eta, eta'] of modes (``omega``, ``zeta``,
    participation ``gamma``) that the lasers read with ``lasers`` (2, modes)."""
    modes = len(omega)
    n = 2 + 2 * modes
    a = np.zeros((n, n))
    a[0, 1] = 1.0
    a[2:2 + modes, 2 + modes:] = np.eye(modes)
    a[2 + modes:, 2:2 + modes] = -np.diag(omega**2)
    a[2 + modes:, 2 + modes:] = -np.diag(2.0 * zeta * omega)
    b_nom = np.zeros(n)
    b_nom[2 + modes:] = -gamma
    b_u = b_nom.copy()
    b_u[1] = 1.0
    c = np.zeros((3, n))
    c[:2, 2:2 + modes] = lasers
    c[2, 0] = 1.0
    return ModalPlant(a, b_u, b_nom, c, gamma, omega, zeta, variant)


def plant_from_identified(model: Any) -> ModalPlant:
    """The reduced plant of a model flm identify built from bags
    (flm_sim.design.identification.IdentifiedModel): each mode's g s^2 / (s^2 + 2 zeta w s +
    w^2) of the hub angle is a modal coordinate driven by the hub's acceleration that each
    laser reads with its gain g (its residual-flexibility mode too)."""
    modes = list(model.modes)
    omega = np.array([2.0 * math.pi * m.hz for m in modes])
    zeta = np.array([m.zeta for m in modes])
    # only each mode's product of participation and laser gain is observable (g = -c gamma):
    # the coordinates are scaled as the twin's M-normalized ones nearly are, the tip reading
    # each with a unit gain, so that the LQR's energy weights mean what they mean for the
    # twin's model (a unit participation made the higher modes' coordinates 40 times larger
    # and the design that much harsher on them)
    gains = np.asarray(model.gains)[:2]
    tip = np.where(np.abs(gains[0]) > 0.0, gains[0], 1.0)
    return _plant(omega, zeta, -tip, gains / tip, "identified")


def _sampled(plant: ModalPlant, dt: float, latency_s: float,
             lag: int) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """The plant sampled at ``dt`` with the input ``latency_s`` late and the lasers ``lag``
    samples late: X = [x, u_1 .. u_d+1, z_1 .. z_lag] (u_j: the input j periods ago; z: the
    lasers' past readings). A latency of d periods and a fraction f: the input of d periods
    ago acts from f into the period, the one before it until then."""
    control = _control()
    n0 = len(plant.b)
    d = math.floor(latency_s / dt + 1e-9)
    frac = latency_s - d * dt
    inputs = np.column_stack([plant.b, plant.b_nominal])
    whole = control.c2d(control.ss(plant.a, inputs, np.eye(n0), np.zeros((n0, 2))), dt)
    ad = np.asarray(whole.A)
    gamma_t = np.asarray(whole.B)
    # Gamma(T - f) of the input that starts acting this period, Gamma(T) - Gamma(T - f) of the
    # one before it (a ZOH delayed by part of a period)
    if frac > 1e-12:
        early = control.c2d(control.ss(plant.a, plant.b[:, None], np.eye(n0),
                                       np.zeros((n0, 1))), dt - frac)
        b0 = np.asarray(early.B)[:, 0]
    else:
        b0 = gamma_t[:, 0]
    b1 = gamma_t[:, 0] - b0
    nu = d + 1  # the inputs kept: u_1 (last period's) .. u_d+1
    n = n0 + nu + 2 * lag
    a = np.zeros((n, n))
    a[:n0, :n0] = ad
    b = np.zeros(n)
    if d == 0:
        b[:n0] = b0
    else:
        a[:n0, n0 + d - 1] = b0  # u_d
    a[:n0, n0 + d] += b1  # u_d+1
    b[n0] = 1.0  # u_1 next = u now
    for j in range(1, nu):
        a[n0 + j, n0 + j - 1] = 1.0  # u_j+1 next = u_j
    b_nom = np.zeros(n)
    b_nom[:n0] = gamma_t[:, 1]
    c = np.zeros((3, n))
    z0 = n0 + nu
    if lag == 0:
        c[:2, :n0] = plant.c[:2]
    else:
        # z_1 = the lasers one sample ago, z_j+1 = z_j one more
        a[z0:z0 + 2, :n0] = plant.c[:2]
        for j in range(1, lag):
            a[z0 + 2 * j:z0 + 2 * j + 2, z0 + 2 * (j - 1):z0 + 2 * j] = np.eye(2)
        c[0, n - 2] = c[1, n - 1] = 1.0
    c[2, :n0] = plant.c[2]
    # the servo's own tracking error: as a correction's acceleration over a whole period
    b_track = np.zeros(n)
    b_track[1:n0] = gamma_t[1:, 0]
    return a, b, b_nom, c, b_track


def design_lqg(config: TwinConfig, rate_hz: float = RATE_HZ, weights: Weights | None = None,
               modes: int = MODES, laser_lag_s: float = LASER_LAG_S,
               latency_s: float = LATENCY_S, plant: ModalPlant | None = None) -> ControlDesign:
    """The LQG controller of ``config`` (or of ``plant``, an identified one) at ``rate_hz``,
    with its closed loop's poles and its margins (loop broken at the plant's input)."""
    control = _control()
    weights = weights or Weights()
    if not (math.isfinite(rate_hz) and 20.0 <= rate_hz <= 5000.0):
        raise ValueError(f"the control rate must be 20-5000 Hz, got {rate_hz}")
    dt = 1.0 / rate_hz
    if not (math.isfinite(latency_s) and 0.0 <= latency_s <= 0.05):
        raise ValueError(f"the latency must be 0-50 ms, got {latency_s * 1e3:g} ms")
    if not (math.isfinite(laser_lag_s) and 0.0 <= laser_lag_s <= 0.05):
        raise ValueError(f"the lasers' lag must be 0-50 ms, got {laser_lag_s * 1e3:g} ms")
    plant = plant or modal_plant(config, modes)
    lag = round(laser_lag_s * rate_hz)
    a, b, b_nom, c, b_track = _sampled(plant, dt, latency_s, lag)
    n0, m = len(plant.b), plant.modes
    q = np.zeros((len(b), len(b)))
    idx = np.arange(m)
    q[2 + idx, 2 + idx] = weights.potential * plant.omega**2
    q[2 + m + idx, 2 + m + idx] = weights.kinetic
    q[0, 0] = weights.angle
    q[1, 1] = weights.rate
    k, _, _ = control.dlqr(a, b[:, None], q, np.array([[weights.input]]))
    k = np.asarray(k)[0]
    # the observer: the hub's acceleration uncertain by process_noise (as the move's enters),
    # and the correction's (the servo's own tracking) by a tenth of it, else the hub states'
    # poles stay on the unit circle; the lasers' and the encoder's noise
    g = np.column_stack([b_nom, b_track])
    qn = np.diag([weights.process_noise**2, (0.1 * weights.process_noise)**2])
    rn = np.diag([LASER_NOISE_M**2, LASER_NOISE_M**2,
                  max(ENCODER_NOISE_RAD, weights.hub_tracking)**2])
    gain = _observer_gain(a, g, c, qn, rn, (0, 1, 2))
    # with one laser lost, the other's and the hub's own Kalman gain (the lost one's column 0)
    without_tip, without_mid = (_observer_gain(a, g, c, qn, rn, keep)
                                for keep in ((1, 2), (0, 2)))
    # the quasi-static deflection the move forces, eta = -gamma a / w^2 (and its rate, from the
    # jerk); the lasers' delayed readings of it alike
    ref_a = np.zeros(len(b))
    ref_j = np.zeros(len(b))
    ref_a[2:2 + m] = -plant.gamma / plant.omega**2
    ref_j[2 + m:2 + 2 * m] = -plant.gamma / plant.omega**2
    z0 = len(b) - 2 * lag
    for j in range(lag):
        ref_a[z0 + 2 * j:z0 + 2 * j + 2] = plant.c[:2, :n0] @ ref_a[:n0]
    gains = LqgGains(rate_hz, a, b, b_nom, c, k, gain, ref_a, ref_j, without_tip, without_mid)
    design = ControlDesign(gains, plant, weights, laser_lag_s, latency_s, lag,
                           modes_hz=(plant.omega / (2 * math.pi)).tolist(),
                           modes_zeta=plant.zeta.tolist())
    design.closed_loop_poles = closed_loop_poles(gains)
    design.gain_margin_db, design.phase_margin_deg = margins(gains)
    return design


def _observer_gain(a: FloatArray, g: FloatArray, c: FloatArray, qn: FloatArray,
                   rn: FloatArray, keep: tuple[int, ...]) -> FloatArray:
    """The current estimate's Kalman gain (n, 3) from the outputs ``keep`` alone (the others'
    columns zero). dlqe's gain is the predictor's (x_k+1|k = A x_k|k-1 + L (y - C x_k|k-1)),
    its P the prediction's covariance: the current estimate's gain, which the step uses (the
    lasers' newest sample acts at once), is P C^T (C P C^T + R)^-1 (L = A M)."""
    control = _control()
    rows = list(keep)
    cs, rs = c[rows], rn[np.ix_(rows, rows)]
    _, p_prior, _ = control.dlqe(a, g, cs, qn, rs)
    p_prior = np.asarray(p_prior)
    gain = np.zeros((len(a), 3))
    gain[:, rows] = p_prior @ cs.T @ np.linalg.inv(cs @ p_prior @ cs.T + rs)
    return gain


def _controller_matrices(g: LqgGains) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The controller from y to u as a state-space system (state: the prediction X_k|k-1)."""
    n = g.states
    closed = g.a - np.outer(g.b, g.k)
    filt = np.eye(n) - g.m @ g.c
    return closed @ filt, closed @ g.m, -(g.k @ filt)[None, :], -(g.k @ g.m)[None, :]


def one_laser_observers(g: LqgGains) -> dict[str, float]:
    """The largest |z| of the estimate's error dynamics with each laser lost ("tip", "mid":
    the other laser's and the hub's observer; below 1: it converges), none without them."""
    out = {}
    for key in ONE_LASER_KEYS:
        m = getattr(g, key)
        if m is not None:
            out[key.removeprefix("m_without_")] = float(
                np.abs(np.linalg.eigvals(g.a - g.a @ m @ g.c)).max())
    return out


def closed_loop_poles(g: LqgGains) -> FloatArray:
    """The poles of the plant and the controller together (the interconnection's own matrix,
    not the separation principle's union that it should equal)."""
    return closed_loop_poles_of(g, g)


def closed_loop_poles_of(controller: LqgGains, plant: LqgGains) -> FloatArray:
    """The poles of ``controller`` closing the loop around ``plant``'s model (another
    configuration's design: its A, B, C, with the same inputs and outputs)."""
    ac, bc, cc, dc = _controller_matrices(controller)
    g = plant
    top = np.hstack([g.a + g.b[:, None] @ dc @ g.c, g.b[:, None] @ cc])
    bottom = np.hstack([bc @ g.c, ac])
    poles = np.linalg.eigvals(np.vstack([top, bottom]))
    return np.asarray(poles[np.argsort(-np.abs(poles))])


def margins(g: LqgGains) -> tuple[float, float]:
    """Gain [dB] and phase [deg] margins of the loop broken at the plant's input."""
    control = _control()
    dt = 1.0 / g.rate_hz
    plant = control.ss(g.a, g.b[:, None], g.c, np.zeros((3, 1)), dt)
    controller = control.ss(*_controller_matrices(g), dt)
    loop = -controller * plant  # negative feedback u = -C(z) y
    # on the loop's frequency response, densely to the Nyquist frequency (the polynomial
    # method loses accuracy at this order)
    omega = np.logspace(-2, math.log10(math.pi * g.rate_hz * 0.999), 4000)
    gm, pm, *_ = control.stability_margins(control.frd(loop, omega))
    return (20.0 * math.log10(gm) if np.isfinite(gm) and gm > 0 else math.inf,
            float(pm) if np.isfinite(pm) else math.inf)
