"""Compiled kernels of the finite-segment chain: dynamics, the implicit integrator, outputs.

Coordinates q = [phi, beta_1 .. beta_N]: the hub angle and each segment's angle in the hub frame
(beta_i = alpha_i - phi, alpha_i the absolute angle). Joint angles are theta = D beta
(theta_1 = beta_1, theta_i = beta_i - beta_(i-1)). With these, the mass matrix depends on beta
only through cos(beta_i - beta_j), and the bending springs and the cables (anchored on the hub)
do not depend on phi at all.

Everything here is numba-compiled (``kernel``: cached, GIL released) and allocation-free in the
time loop; the Python side (flm_sim.physics.chain) builds the arrays and interprets the results.
Parameter packing:

- ``mu`` (N, N): L^2 times the mass outboard of each pair of segments (see chain.py).
- ``gm`` (N): gravity weights L*(m/2 + outboard mass); ``kj``, ``cj`` (N): joint spring, damper.
- ``wc`` (nc, N): where each cable attaches, as a length along each segment; ``cab`` (nc, 4):
  anchor y on the hub, axial stiffness k, rest length L0, damping.
- ``par``: [hub inertia, gravity, kp, kd, feed-forward inertia, servo (0/1)].
- ``ref`` (3): the hub reference angle, rate and acceleration at the evaluation time.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = [
    "B_CARRIED",
    "B_DEFECT",
    "B_ENERGY",
    "ETA_FLOOR",
    "EVENT_ITERATIONS",
    "EVENT_PIECES",
    "EVENT_REL_TOL",
    "JAC_CACHE",
    "JS_FACTORIZATIONS",
    "JS_ITERATIONS",
    "JS_LU_ETA",
    "JS_LU_SLOT",
    "JS_MODAL_ETA",
    "JS_MODAL_SLOT",
    "PIECE_HALVINGS",
    "PROJECTION_LIMIT",
    "P_FEED_FORWARD",
    "P_GRAVITY",
    "P_HUB_INERTIA",
    "P_KD",
    "P_KP",
    "P_SERVO",
    "REFRESH_RATE",
    "STATUS_NOT_CONVERGED",
    "STATUS_NOT_FINITE",
    "STATUS_OK",
    "STRETCH_TOL",
    "EigenTable",
    "Model",
    "Scheme",
    "Solver",
    "SolverState",
    "Tableau",
    "Work",
    "applied_forces",
    "cable_events",
    "cable_stretches",
    "cholesky_solve",
    "dynamics",
    "energy",
    "hub_reference",
    "inline_kernel",
    "integrate_irk",
    "integrate_rk4",
    "inverse_dynamics",
    "kernel",
    "leaf_kernel",
    "lu_factor",
    "lu_solve",
    "new_solver_state",
    "outputs",
    "tangent",
]

#: compiled, cached, and without the GIL: a caller's other threads (the emulated servo answering
#: its driver while the DAQ's thread simulates a burst) run during the physics. numpy's error
#: model: a division by zero gives inf or nan (which the integrator reports as a non-finite
#: state) instead of a check at every division
kernel = njit(cache=True, nogil=True, error_model="numpy")
#: a kernel numba inlines into its callers: the time loop's calls passed hundreds of array
#: fields by value, as costly as the rest of a Newton iteration. CPython passes a call of over
#: 30 arguments as *args, which numba does not inline: such calls bundle arguments in tuples
inline_kernel = njit(cache=True, nogil=True, inline="always", error_model="numpy")
#: a kernel that allocates nothing, called at every stage: compiled without numba's reference
#: counting of its arrays (atomic operations that took a third of the time loop in a profile).
#: What it calls is compiled the same way, so that must allocate nothing either. (``_nrt`` is
#: numba's own flag; its type stubs do not list it.)
leaf_kernel = njit(cache=True, nogil=True, error_model="numpy",  # type: ignore[call-overload]
                   _nrt=False)

P_HUB_INERTIA = 0
P_GRAVITY = 1
P_KP = 2
P_KD = 3
P_FEED_FORWARD = 4
P_SERVO = 5

STATUS_OK = 0
STATUS_NOT_CONVERGED = 1
STATUS_NOT_FINITE = 2

#: A cable this close to its rest length [m] counts as on its kink (event located).
STRETCH_TOL = 1e-11
#: An event's cut is taken once the stretch left is below this part of its change over the piece.
EVENT_REL_TOL = 1e-5
#: Regula falsi (Illinois) iterations at most to locate an event.
EVENT_ITERATIONS = 12
#: Events resolved in one step at most (two pairs switch four cables at each crossing).
EVENT_PIECES = 16
#: The smallest contraction rate a first iteration is judged by (as eta = rate^0.8): the
#: simplified Newton contracts by 1e-4 to 1e-3 here. A rate measured on a piece a millionth of
#: a step long (corrections at round-off) was 4e-12: it let the next piece stop after one
#: iteration whose correction was 9e-3, and a 0.001 N s blow with two pairs gained 4.6e-3 of
#: its energy in that one step
ETA_FLOOR = 1e-4
#: Factorized Newton matrices kept for reuse (one per recurring cable state and step).
JAC_CACHE = 8
#: how many times a step's piece may be halved when its iteration does not converge
PIECE_HALVINGS = 6
#: the largest relative change of the link's rates an energy projection may make: a step's
#: energy defect is a quadrature error of the collocation (at most 8e-6 of the energy in a step
#: after a 0.01 N s blow, docs/physics.md); a larger one is not that, and is left for the
#: accuracy tests to see
PROJECTION_LIMIT = 1e-4
#: A Newton contraction rate above this makes the cached matrices be rebuilt.
REFRESH_RATE = 0.2


# -- named bundles of arrays ---------------------------------------------------------------
# numba compiles a NamedTuple as the plain tuple it is (its fields are read by index at compile
# time: no cost at run time), so the bundles the time loop passes keep their names. Bundles,
# not long argument lists: CPython passes a call of over 30 arguments as *args, which numba
# does not inline.
class Model(NamedTuple):
    """The chain's arrays (flm_sim.physics.chain.ChainModel; this module's docstring)."""

    mu: np.ndarray  # (N, N) mass weights
    gm: np.ndarray  # (N) gravity weights
    kj: np.ndarray  # (N) joint springs
    cj: np.ndarray  # (N) joint dampers
    wc: np.ndarray  # (nc, N) the cables' attachment lengths
    cab: np.ndarray  # (nc, 4) each cable's anchor, stiffness, rest length, damping
    par: np.ndarray  # hub inertia, gravity, kp, kd, feed-forward, servo (P_*)
    body: np.ndarray  # the body's inverse-dynamics weights


class Tableau(NamedTuple):
    """An s-stage Gauss tableau: a (s, s), b (s), and a's eigen-decomposition
    a = tt diag(lam) tinv (complex)."""

    a: np.ndarray
    b: np.ndarray
    lam: np.ndarray
    tt: np.ndarray
    tinv: np.ndarray


class Scheme(NamedTuple):
    """What a step uses of the tableau: a, a^2, c (row sums of a), b, b a."""

    ta: np.ndarray
    ta2: np.ndarray
    tc: np.ndarray
    tb: np.ndarray
    tba: np.ndarray


class EigenTable(NamedTuple):
    """The tableau's eigenvalues and eigenvectors, with two complex work arrays."""

    lam: np.ndarray
    tt: np.ndarray
    tinv: np.ndarray
    zz: np.ndarray  # (n) complex
    yy: np.ndarray  # (s, n) complex


class Work(NamedTuple):
    """The stage solver's work arrays, allocated once per solver state (n = N + 1 coordinates,
    s stages, nc cables)."""

    qi: np.ndarray  # (s, n) stage positions
    vi: np.ndarray  # (s, n) stage rates
    masses: np.ndarray  # (s, n, n) stage mass matrices
    rhs: np.ndarray  # (s, n) stage right-hand sides
    grads: np.ndarray  # (s, nc, N) the cables' length gradients at the stages
    tens: np.ndarray  # (s, nc) the cables' tensions at the stages
    stiff: np.ndarray  # (n, n) a stage's tangent stiffness
    damp: np.ndarray  # (n, n) and damping
    res: np.ndarray  # (s n) the stage residual
    refs: np.ndarray  # (s, 3) the hub reference at the stages
    cbs: np.ndarray  # (N) cos of the segment angles
    sbs: np.ndarray  # (N) sin
    gen: np.ndarray  # (n) generalized forces
    spare: np.ndarray  # (n) scratch
    cmx: np.ndarray  # (N) centres of mass, x
    cmy: np.ndarray  # (N) and y
    stage_stretch: np.ndarray  # (s, nc) the stages' cable stretches, from their last residual
    hub_power: np.ndarray  # (s) the prescribed hub's power at the stages
    stage_events: np.ndarray  # (s, nc) the stages' event functions (cable_events)


class Solver(NamedTuple):
    """What the Newton iteration keeps: work arrays, the LU cache and the modal cache."""

    work: Work
    jac: np.ndarray  # (JAC_CACHE, s n, s n) LU factors
    piv: np.ndarray  # (JAC_CACHE, s n) their pivots
    jac_keys: np.ndarray  # (JAC_CACHE, 3): used, cable state, h
    modal: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # phi, w2, gamma, keys
    eig_tab: EigenTable
    jac_state: np.ndarray  # JS_* below


class SolverState(NamedTuple):
    """Everything the implicit integrator keeps from one call to the next
    (:func:`new_solver_state`)."""

    acc: np.ndarray  # (s, n) the stage accelerations the next step starts from
    acc_prev: np.ndarray  # (s, n) the last step's
    trial: np.ndarray  # (s, n) a step's iterate
    work: Work
    jac: np.ndarray
    piv: np.ndarray
    jac_keys: np.ndarray
    modal: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    buffers: tuple[np.ndarray, np.ndarray]  # EigenTable's complex work arrays
    jac_state: np.ndarray  # JS_* below
    flags: np.ndarray  # [whether the last step was whole]
    balance: np.ndarray  # B_* below
    last_end: np.ndarray  # (2, n) the state the last call ended on


#: ``jac_state``: the next LU slot to replace, Newton iterations, factorizations (LU and
#: modal), the last contraction of the LU solves, the next modal slot, the last contraction of
#: the modal solves
JS_LU_SLOT, JS_ITERATIONS, JS_FACTORIZATIONS, JS_LU_ETA, JS_MODAL_SLOT, JS_MODAL_ETA = range(6)
#: ``balance``: the energy the next step starts from, the largest relative defect projected
#: away, whether the balance carries over to the next call (1.0)
B_ENERGY, B_DEFECT, B_CARRIED = range(3)


@leaf_kernel
def applied_forces(qs, vs, refs, r, cb, sb, kj, cj, wc, cab, par, outs, grads, tens, stretch):
    """Generalized forces of the springs, dampers, cables and (servo mode) the motor at row
    ``r`` of qs, vs, refs (q, v and the hub reference) into outs[r] (n). grads[r] (nc, N)
    receives d(length)/d(beta) of each cable, tens[r] (nc) its tension (zero when slack: a
    cable never pushes) and stretch[r] (nc) how far it is longer than its rest length (as
    :func:`cable_stretches`, to the bit). ``cb``, ``sb``: cos, sin of beta. Rows by index: the
    collocation's stages are rows of its work arrays, a single state a reshaped row."""
    n = qs.shape[1]
    nseg = n - 1
    for m in range(n):
        outs[r, m] = 0.0
    # bending springs and joint dampers act on theta = D beta
    for j in range(nseg):
        theta = qs[r, 1 + j] - (qs[r, j] if j > 0 else 0.0)
        dtheta = vs[r, 1 + j] - (vs[r, j] if j > 0 else 0.0)
        tau = kj[j] * theta + cj[j] * dtheta
        outs[r, 1 + j] -= tau
        if j > 0:
            outs[r, j] += tau
    # tension-only cables between the hub anchors and the link
    for c in range(cab.shape[0]):
        px = 0.0
        py = 0.0
        for i in range(nseg):
            px += wc[c, i] * cb[i]
            py += wc[c, i] * sb[i]
        dy = py - cab[c, 0]
        length = np.sqrt(px * px + dy * dy)
        stretch[r, c] = length - cab[c, 2]
        ux = px / length
        uy = dy / length
        rate = 0.0
        for i in range(nseg):
            g = wc[c, i] * (uy * cb[i] - ux * sb[i])
            grads[r, c, i] = g
            rate += g * vs[r, 1 + i]
        t = cab[c, 1] * (length - cab[c, 2])
        t = max(t + cab[c, 3] * rate, 0.0) if t > 0.0 else 0.0
        tens[r, c] = t
        if t > 0.0:
            for i in range(nseg):
                outs[r, 1 + i] -= t * grads[r, c, i]
    if par[P_SERVO] > 0.5:
        outs[r, 0] = (par[P_FEED_FORWARD] * refs[r, 2] + par[P_KP] * (refs[r, 0] - qs[r, 0])
                      + par[P_KD] * (refs[r, 1] - vs[r, 0]))


@leaf_kernel
def inverse_dynamics(qs, vs, accs, r, cb, sb, body, par, out, cmx, cmy):
    """out = M(q) a + c(q, v) - Q_gravity in O(N) at row ``r`` of qs, vs, accs (q, v, a):
    accelerations outwards, forces inwards.
    ``body`` = [segment length, segment mass, segment inertia about its centre, tip mass,
    tip rotary inertia]. Vectors are in hub-frame components (a rotation of inertial ones).
    ``cmx``, ``cmy`` (N): work space for the segments' centre accelerations."""
    n = qs.shape[1]
    nseg = n - 1
    seg_len = body[0]
    m = body[1]
    own = body[2]
    gx = -par[P_GRAVITY] * np.sin(qs[r, 0])
    gy = -par[P_GRAVITY] * np.cos(qs[r, 0])
    ax = 0.0
    ay = 0.0
    for i in range(nseg):
        w = vs[r, 0] + vs[r, 1 + i]
        al = accs[r, 0] + accs[r, 1 + i]
        ex = -al * sb[i] - w * w * cb[i]
        ey = al * cb[i] - w * w * sb[i]
        cmx[i] = ax + 0.5 * seg_len * ex - gx
        cmy[i] = ay + 0.5 * seg_len * ey - gy
        ax += seg_len * ex
        ay += seg_len * ey
    fx = body[3] * (ax - gx)
    fy = body[3] * (ay - gy)
    total = 0.0
    for i in range(nseg - 1, -1, -1):
        al = accs[r, 0] + accs[r, 1 + i]
        g = (-sb[i] * (seg_len * fx + 0.5 * seg_len * m * cmx[i])
             + cb[i] * (seg_len * fy + 0.5 * seg_len * m * cmy[i]) + own * al)
        if i == nseg - 1:
            g += body[4] * al
        out[1 + i] = g
        total += g
        fx += m * cmx[i]
        fy += m * cmy[i]
    out[0] = par[P_HUB_INERTIA] * accs[r, 0] + total


@kernel
def dynamics(q, v, ref, mu, gm, kj, cj, wc, cab, par, mass, rhs, grad, tension):
    """Fill the mass matrix and rhs = Q - c (generalized forces less velocity terms) at (q, v).
    See :func:`applied_forces` for ``grad`` and ``tension``."""
    nseg = q.shape[0] - 1
    _dynamics(q, v, ref, mu, gm, kj, cj, wc, cab, par, mass, rhs, grad, tension,
              np.empty((3, nseg)), np.empty((1, max(cab.shape[0], 1))))


@kernel
def _dynamics(q, v, ref, mu, gm, kj, cj, wc, cab, par, mass, rhs, grad, tension, trig, stretch):
    """:func:`dynamics` in given work space (``trig`` (3, N): cos, sin and squared rate of each
    segment; ``stretch`` (1, nc)): the outputs evaluate it at every stored state, without an
    allocation each time."""
    n = q.shape[0]
    nseg = n - 1
    cphi = np.cos(q[0])
    sphi = np.sin(q[0])
    cb = trig[0]
    sb = trig[1]
    w2 = trig[2]
    for i in range(nseg):
        cb[i] = np.cos(q[1 + i])
        sb[i] = np.sin(q[1 + i])
        w = v[0] + v[1 + i]
        w2[i] = w * w
    nc = max(cab.shape[0], 1)
    applied_forces(q.reshape((1, n)), v.reshape((1, n)), ref.reshape((1, 3)), 0, cb, sb, kj, cj,
                  wc, cab, par, rhs.reshape((1, n)), grad.reshape((1, nc, nseg)),
                  tension.reshape((1, nc)), stretch)
    total = 0.0
    for i in range(nseg):
        row = 0.0
        sc = 0.0
        ss = 0.0
        for j in range(nseg):
            mij = mu[i, j] * (cb[i] * cb[j] + sb[i] * sb[j])
            mass[1 + i, 1 + j] = mij
            row += mij
            sc += mu[i, j] * cb[j] * w2[j]
            ss += mu[i, j] * sb[j] * w2[j]
        mass[1 + i, 0] = row
        mass[0, 1 + i] = row
        total += row
        # velocity term c_i = sum_j mu_ij sin(beta_i - beta_j) (phi' + beta_j')^2, and
        # in-plane gravity along -y of base_link, which acts on the absolute angle alpha_i
        qa = -par[P_GRAVITY] * gm[i] * (cphi * cb[i] - sphi * sb[i])
        f = qa - (sb[i] * sc - cb[i] * ss)
        rhs[1 + i] += f
        rhs[0] += f
    mass[0, 0] = par[P_HUB_INERTIA] + total


@kernel
def tangent(q, kj, cj, wc, cab, grad, tension, par, stiff, damp):
    """Stiffness and damping matrices (n, n) of the bending springs, the taut cables and the
    servo loop: the Jacobian of -rhs with respect to q and v, with each taut cable's geometric
    stiffness T d2(length)/d(beta)2 but without the small inertial terms (the Newton iteration
    corrects for those)."""
    n = stiff.shape[0]
    nseg = n - 1
    stiff[:, :] = 0.0
    damp[:, :] = 0.0
    for j in range(nseg):
        stiff[1 + j, 1 + j] += kj[j]
        damp[1 + j, 1 + j] += cj[j]
        if j > 0:
            stiff[j, j] += kj[j]
            stiff[j, 1 + j] -= kj[j]
            stiff[1 + j, j] -= kj[j]
            damp[j, j] += cj[j]
            damp[j, 1 + j] -= cj[j]
            damp[1 + j, j] -= cj[j]
    cb = np.empty(nseg)
    sb = np.empty(nseg)
    for i in range(nseg):
        cb[i] = np.cos(q[1 + i])
        sb[i] = np.sin(q[1 + i])
    for c in range(cab.shape[0]):
        if tension[c] > 0.0:
            px = 0.0
            py = 0.0
            for i in range(nseg):
                px += wc[c, i] * cb[i]
                py += wc[c, i] * sb[i]
            py -= cab[c, 0]
            length = np.sqrt(px * px + py * py)
            ux = px / length
            uy = py / length
            t_over_l = tension[c] / length
            k = cab[c, 1]
            cd = cab[c, 3]
            for i in range(nseg):
                gi = grad[c, i]
                if gi == 0.0 and wc[c, i] == 0.0:
                    continue
                jxi = -wc[c, i] * sb[i]
                jyi = wc[c, i] * cb[i]
                for j in range(nseg):
                    gj = grad[c, j]
                    stiff[1 + i, 1 + j] += (k * gi * gj + t_over_l * (
                        jxi * (-wc[c, j] * sb[j]) + jyi * (wc[c, j] * cb[j]) - gi * gj))
                    damp[1 + i, 1 + j] += cd * gi * gj
                # the second derivative of the attachment point: -w_i e(beta_i)
                stiff[1 + i, 1 + i] -= tension[c] * wc[c, i] * (ux * cb[i] + uy * sb[i])
    if par[P_SERVO] > 0.5:
        stiff[0, 0] += par[P_KP]
        damp[0, 0] += par[P_KD]


@kernel
def lu_factor(a, piv):
    """In-place LU with partial pivoting (a small dense system; no LAPACK call overhead)."""
    n = a.shape[0]
    for k in range(n):
        p = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                tmp = a[k, j]
                a[k, j] = a[p, j]
                a[p, j] = tmp
        inv = 1.0 / a[k, k]
        for i in range(k + 1, n):
            a[i, k] *= inv
            f = a[i, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    a[i, j] -= f * a[k, j]


@leaf_kernel
def lu_solve(a, piv, b):
    """Solve ``a x = b`` in place with the LU factors of :func:`lu_factor`."""
    n = a.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= a[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= a[i, j] * b[j]
        b[i] = s / a[i, i]


@kernel
def hub_reference(t, pp_t0, pp_coef, out):
    """Evaluate the piecewise quintic hub reference at ``t``: out = (angle, rate, accel).
    Piece k holds from pp_t0[k] to pp_t0[k + 1] in local time t - pp_t0[k]; before the first
    piece the reference holds the first piece's start value."""
    _hub_reference_row(t, pp_t0, pp_coef, out.reshape((1, 3)), 0)


@leaf_kernel
def _hub_reference_row(t, pp_t0, pp_coef, refs, r):
    """:func:`hub_reference` into row ``r`` of refs (by index: see :func:`applied_forces`)."""
    k = np.searchsorted(pp_t0, t, side="right") - 1
    tau = 0.0
    if k < 0:
        k = 0
    else:
        tau = t - pp_t0[k]
    c0, c1, c2 = pp_coef[k, 0], pp_coef[k, 1], pp_coef[k, 2]
    c3, c4, c5 = pp_coef[k, 3], pp_coef[k, 4], pp_coef[k, 5]
    refs[r, 0] = c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5))))
    refs[r, 1] = c1 + tau * (2.0 * c2 + tau * (3.0 * c3 + tau * (4.0 * c4 + tau * 5.0 * c5)))
    refs[r, 2] = 2.0 * c2 + tau * (6.0 * c3 + tau * (12.0 * c4 + tau * 20.0 * c5))


@kernel
def cable_stretches(q, wc, cab, cb, sb, out):
    """How far each cable is longer than its rest length at state q [m] (> 0: taut), into
    ``out`` (nc); the segments' trig computed once for all cables (cb, sb: work space)."""
    for i in range(cb.shape[0]):
        cb[i] = np.cos(q[1 + i])
        sb[i] = np.sin(q[1 + i])
    _stretches(wc, cab, cb, sb, out)


@leaf_kernel
def _stretches(wc, cab, cb, sb, out):
    """:func:`cable_stretches` from the segments' trig ``cb``, ``sb``."""
    for c in range(cab.shape[0]):
        px = 0.0
        py = 0.0
        for i in range(cb.shape[0]):
            px += wc[c, i] * cb[i]
            py += wc[c, i] * sb[i]
        out[c] = np.sqrt(px * px + (py - cab[c, 0]) ** 2) - cab[c, 2]


@kernel
def cable_events(q, v, wc, cab, cb, sb, out):
    """Each cable's event function at state (q, v) [m], into ``out`` (nc): > 0 exactly when it
    pulls (:func:`applied_forces`), and continuous. Without a damper it is the stretch s; with
    one (tension k s + c s' while that is > 0) it is min(s, s + (c / k) s'): a cable that
    slackens (s' < 0) lets go when its damper's push meets its spring's pull, before s = 0,
    and one that tightens pulls from s = 0 on. The segments' trig goes to cb, sb."""
    cable_stretches(q, wc, cab, cb, sb, out)
    for c in range(cab.shape[0]):
        if cab[c, 3] > 0.0:
            px = 0.0
            py = 0.0
            for i in range(cb.shape[0]):
                px += wc[c, i] * cb[i]
                py += wc[c, i] * sb[i]
            dy = py - cab[c, 0]
            length = np.sqrt(px * px + dy * dy)
            rate = 0.0
            for i in range(cb.shape[0]):
                rate += wc[c, i] * (dy * cb[i] - px * sb[i]) / length * v[1 + i]
            out[c] = min(out[c], out[c] + cab[c, 3] / cab[c, 1] * rate)


@inline_kernel
def _events(q, v, wc, cab, cb, sb, out, damped):
    """:func:`cable_events`, or without a damped cable the stretches themselves (the same
    numbers, without the rates' pass)."""
    if damped:
        cable_events(q, v, wc, cab, cb, sb, out)
    else:
        cable_stretches(q, wc, cab, cb, sb, out)


@leaf_kernel
def _stage_events(vi, grads, stretch, cab, out):
    """:func:`cable_events` at each stage, from the stages' stretches, the cables' gradients
    and the rates of the last residual, into ``out`` (s, nc)."""
    for i in range(out.shape[0]):
        for c in range(cab.shape[0]):
            e = stretch[i, c]
            if cab[c, 3] > 0.0:
                rate = 0.0
                for m in range(grads.shape[2]):
                    rate += grads[i, c, m] * vi[i, 1 + m]
                e = min(e, e + cab[c, 3] / cab[c, 1] * rate)
            out[i, c] = e


@inline_kernel
def _dense_solve(qi, vi, refs, h, sig, servo, ta, ta2, mu, gm, kj, cj, wc, cab, par, work, jac,
                 piv, jac_keys, jac_state, res):
    """res <- J^-1 res with the dense stage system J_ij = M_i d_ij + h a_ij C_i + h^2 (a^2)_ij K_i,
    LU-factorized and cached per (cable states of every stage, h)."""
    s = ta.shape[0]
    n = qi.shape[1]
    masses, grads, tens, stiff, damp, spare = work.masses, work.grads, work.tens, work.stiff, \
        work.damp, work.spare
    slot = -1
    for e in range(jac_keys.shape[0]):
        if jac_keys[e, 0] > 0.0 and jac_keys[e, 1] == sig and jac_keys[e, 2] == h:
            slot = e
            break
    if slot < 0:
        slot = int(jac_state[JS_LU_SLOT])
        jac_state[JS_LU_SLOT] = (slot + 1) % jac_keys.shape[0]
        a = jac[slot]
        for i in range(s):
            dynamics(qi[i], vi[i], refs[i], mu, gm, kj, cj, wc, cab, par, masses[i], spare,
                     grads[i], tens[i])
            tangent(qi[i], kj, cj, wc, cab, grads[i], tens[i], par, stiff, damp)
            for j in range(s):
                for m in range(n):
                    for col in range(n):
                        val = h * ta[i, j] * damp[m, col] + h * h * ta2[i, j] * stiff[m, col]
                        if i == j:
                            val += masses[i, m, col]
                        a[i * n + m, j * n + col] = val
            if not servo:
                for col in range(s * n):
                    a[i * n, col] = 0.0
                a[i * n, i * n] = 1.0
        lu_factor(a, piv[slot])
        jac_keys[slot, 0] = 1.0
        jac_keys[slot, 1] = sig
        jac_keys[slot, 2] = h
        jac_state[JS_FACTORIZATIONS] += 1.0
    lu_solve(jac[slot], piv[slot], res)


@inline_kernel
def _modal_slot(keys, sig0):
    """The modal basis cache's slot for cable state ``sig0``; -1 when it is not cached."""
    for e in range(keys.shape[0]):
        if keys[e, 0] > 0.0 and keys[e, 1] == sig0:
            return e
    return -1


@kernel
def _modal_basis(qi, vi, refs, sig0, servo, mu, gm, kj, cj, wc, cab, par, work, modal,
                 jac_state):
    """The modal basis of cable state ``sig0`` (at stage 1) into the cache's next slot; that
    slot."""
    phi, w2, gam, keys = modal
    n = qi.shape[1]
    off = 0 if servo else 1
    ne = n - off
    slot = int(jac_state[JS_MODAL_SLOT])
    jac_state[JS_MODAL_SLOT] = (slot + 1) % keys.shape[0]
    masses, grads, tens, stiff, damp, spare = work.masses, work.grads, work.tens, work.stiff, \
        work.damp, work.spare
    dynamics(qi[0], vi[0], refs[0], mu, gm, kj, cj, wc, cab, par, masses[0], spare,
             grads[0], tens[0])
    tangent(qi[0], kj, cj, wc, cab, grads[0], tens[0], par, stiff, damp)
    msub = np.ascontiguousarray(masses[0, off:, off:])
    ksub = np.ascontiguousarray(stiff[off:, off:])
    csub = np.ascontiguousarray(damp[off:, off:])
    low_inv = np.linalg.inv(np.linalg.cholesky(msub))
    sym = low_inv @ ksub @ low_inv.T
    sym = 0.5 * (sym + sym.T)
    vals, vecs = np.linalg.eigh(sym)
    basis = low_inv.T @ vecs
    phi[slot, :ne, :ne] = basis
    w2[slot, :ne] = vals
    cb = csub @ basis
    for p in range(ne):
        g = 0.0
        for m in range(ne):
            g += basis[m, p] * cb[m, p]
        gam[slot, p] = g
    keys[slot, 0] = 1.0
    keys[slot, 1] = sig0
    jac_state[JS_FACTORIZATIONS] += 1.0
    return slot


@inline_kernel
def _modal_apply(h, servo, modal, eig_tab, slot, res):
    """res <- J^-1 res for a stage system whose stages share one cable state, in the modes of
    (K, M) at stage 1 (cache slot ``slot``, :func:`_modal_basis`) and the eigenvectors of the
    Butcher matrix a = T diag(lam) T^-1: J^-1 = (T x I) diag_k[(M + h lam_k C + h^2 lam_k^2
    K)^-1] (T^-1 x I), each block diagonal in modal coordinates (damping taken as modal). The
    bases are cached per cable state, so a step of any length costs no factorization."""
    phi, w2, gam, _ = modal
    lam, tt, tinv, zz, yy = eig_tab
    s = lam.shape[0]
    n = phi.shape[1]
    off = 0 if servo else 1
    ne = n - off
    basis = phi[slot]
    for k in range(s):
        if lam[k].imag < 0.0:
            continue  # the conjugate of the pair member already done
        for m in range(ne):
            z = 0.0 + 0.0j
            for j in range(s):
                z += tinv[k, j] * res[j * n + off + m]
            zz[m] = z
        hl = h * lam[k]
        for p in range(ne):
            w = 0.0 + 0.0j
            for m in range(ne):
                w += basis[m, p] * zz[m]
            yy[k, p] = w / (1.0 + hl * gam[slot, p] + hl * hl * w2[slot, p])
    for i in range(s):
        for m in range(ne):
            res[i * n + off + m] = 0.0
    for k in range(s):
        if lam[k].imag < 0.0:
            continue
        # a complex pair's second member is the conjugate: 2 Re(T_ik Y_k) covers both
        weight = 2.0 if lam[k].imag > 0.0 else 1.0
        for m in range(ne):
            y = 0.0 + 0.0j
            for p in range(ne):
                y += basis[m, p] * yy[k, p]
            zz[m] = y
        for i in range(s):
            for m in range(ne):
                res[i * n + off + m] += weight * (tt[i, k] * zz[m]).real
    if not servo:
        for i in range(s):
            res[i * n] = 0.0


@leaf_kernel
def _hub_at_rest(t0, t1, pp_t0, pp_coef):
    """True when the hub reference holds still from t0 to t1: every piece it passes through is
    a constant (before the first piece, the reference holds its start)."""
    first = max(np.searchsorted(pp_t0, t0, side="right") - 1, 0)
    last = max(np.searchsorted(pp_t0, t1, side="right") - 1, 0)
    for k in range(first, last + 1):
        for o in range(1, pp_coef.shape[1]):
            if pp_coef[k, o] != 0.0:
                return False
    return True


@leaf_kernel
def _stage_power(q, v, h, ta, ta2, tc, acc, i, hub_power, grads, stretch, cj, cab, par, refs,
                 servo):
    """dE/dt [W] at stage i of a converged piece of length h from (q, v) with stage
    accelerations ``acc``: the power of everything :func:`energy` does not hold as a
    potential, at the converged stage rates (the Newton iteration's last residual saw the rates
    before its last correction, which may be 1e3 times the tolerance). The hub's torque times
    its rate (the servo's motor here; the prescribed hub's constraint torque from the last
    residual, ``hub_power``), less what the joint dampers and the cables' dampers take (a taut
    cable's tension beyond k * stretch; when its damper would make it push, it goes slack and
    its spring's power leaves with it). ``grads``, ``stretch``: the cables' at the stages, from
    the last residual (the positions' last correction is h^2 smaller)."""
    s = ta.shape[0]
    n = v.shape[0]
    nseg = n - 1
    prev = 0.0
    p = 0.0
    for m in range(n):
        sv = 0.0
        for j in range(s):
            sv += ta[i, j] * acc[j, m]
        rate = v[m] + h * sv
        if m == 0:
            if servo:
                sq = 0.0
                for j in range(s):
                    sq += ta2[i, j] * acc[j, 0]
                angle = q[0] + h * tc[i] * v[0] + h * h * sq
                torque = (par[P_FEED_FORWARD] * refs[i, 2] + par[P_KP] * (refs[i, 0] - angle)
                          + par[P_KD] * (refs[i, 1] - rate))
                p += torque * rate
            else:
                p += hub_power[i]
            continue
        joint = rate - (prev if m > 1 else 0.0)
        p -= cj[m - 1] * joint * joint
        prev = rate
    for c in range(cab.shape[0]):
        if stretch[i, c] > 0.0:
            rate = 0.0
            for m in range(nseg):
                sv = 0.0
                for j in range(s):
                    sv += ta[i, j] * acc[j, 1 + m]
                rate += grads[i, c, m] * (v[1 + m] + h * sv)
            elastic = cab[c, 1] * stretch[i, c]
            tension = max(elastic + cab[c, 3] * rate, 0.0)
            p -= (tension - elastic) * rate
    return p


@leaf_kernel
def _energy_parts(q, v, mu, gm, kj, cab, par, cb, sb, stretch):
    """The energy of state (q, v) as (hub, cross, link, potential) [J]: the kinetic energy
    with the link's rates scaled by a is hub + a cross + a^2 link. ``cb``, ``sb``, ``stretch``:
    cos, sin of beta and the cables' stretches at q (:func:`cable_stretches`).
    T = J phi'^2 / 2 + sum_ij mu_ij cos(beta_i - beta_j) w_i w_j / 2, w_i = phi' + beta_i'."""
    nseg = q.shape[0] - 1
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    for i in range(nseg):
        xc = 0.0
        xs = 0.0
        yc = 0.0
        ys = 0.0
        for j in range(nseg):
            xc += mu[i, j] * cb[j]
            xs += mu[i, j] * sb[j]
            yc += mu[i, j] * cb[j] * v[1 + j]
            ys += mu[i, j] * sb[j] * v[1 + j]
        s0 += cb[i] * xc + sb[i] * xs
        s1 += cb[i] * yc + sb[i] * ys
        s2 += v[1 + i] * (cb[i] * yc + sb[i] * ys)
    v0 = v[0]
    hub = 0.5 * (par[P_HUB_INERTIA] + s0) * v0 * v0
    pot = 0.0
    for j in range(nseg):
        theta = q[1 + j] - (q[j] if j > 0 else 0.0)
        pot += 0.5 * kj[j] * theta * theta
    for c in range(cab.shape[0]):
        if stretch[c] > 0.0:
            pot += 0.5 * cab[c, 1] * stretch[c] * stretch[c]
    if par[P_GRAVITY] != 0.0:
        sphi = np.sin(q[0])
        cphi = np.cos(q[0])
        for i in range(nseg):
            pot += par[P_GRAVITY] * gm[i] * (sphi * cb[i] + cphi * sb[i])
    return hub, v0 * s1, 0.5 * s2, pot


@inline_kernel
def _collocate(q, v, t, h, h_full, acc, ta, ta2, tc, servo, pp_t0, pp_coef, mu, gm, kj, cj, wc,
               cab, par, body, tol, max_iter, work, jac, piv, jac_keys, modal, eig_tab,
               jac_state):
    """Solve one collocation step of length h from (q, v) at t for the stage accelerations
    ``acc`` (warm-started from its contents) by a simplified Newton iteration. Returns True on
    convergence. ``jac_state`` = [next LU slot to replace, iterations, factorizations (LU and
    modal), last eta of the LU solves, next modal slot to replace, last eta of the modal
    solves] (the JS_* indices)."""
    s = ta.shape[0]
    n = q.shape[0]
    nc = cab.shape[0]
    qi, vi, rhs, grads, tens, res, refs, cbs, sbs, gen = (
        work.qi, work.vi, work.rhs, work.grads, work.tens, work.res, work.refs, work.cbs,
        work.sbs, work.gen)
    cmx, cmy, stage_stretch, hub_power = work.cmx, work.cmy, work.stage_stretch, work.hub_power
    nseg = n - 1
    iters = 0
    big_prev = 1.0
    while iters < max_iter:
        iters += 1
        sig = 0
        for i in range(s):
            _hub_reference_row(t + tc[i] * h, pp_t0, pp_coef, refs, i)
            for m in range(n):
                sv = 0.0
                sq = 0.0
                for j in range(s):
                    sv += ta[i, j] * acc[j, m]
                    sq += ta2[i, j] * acc[j, m]
                vi[i, m] = v[m] + h * sv
                qi[i, m] = q[m] + h * tc[i] * v[m] + h * h * sq
            if not servo:
                qi[i, 0] = refs[i, 0]
                vi[i, 0] = refs[i, 1]
                acc[i, 0] = refs[i, 2]
            for m in range(nseg):
                cbs[m] = np.cos(qi[i, 1 + m])
                sbs[m] = np.sin(qi[i, 1 + m])
            applied_forces(qi, vi, refs, i, cbs, sbs, kj, cj, wc, cab, par, rhs, grads, tens,
                          stage_stretch)
            inverse_dynamics(qi, vi, acc, i, cbs, sbs, body, par, gen, cmx, cmy)
            for c in range(nc):
                if tens[i, c] > 0.0:
                    sig |= 1 << (c + i * nc)
            hub_power[i] = gen[0] * vi[i, 0]  # the prescribed hub's constraint power
            for m in range(n):
                res[i * n + m] = gen[m] - rhs[i, m]
            if not servo:
                res[i * n] = 0.0
        # stages that share one cable state: the modal solve, valid for any h (a piece cut at
        # an event is new each time) without a factorization; stages that disagree (a cable
        # switching inside the step): the dense LU of the exact stage system, cached per the
        # stages' states and h. The dense LU on every whole step takes 10-30 % fewer
        # iterations but costs about the same per run (docs/physics.md)
        uniform = True
        sig0 = 0
        for c in range(nc):
            if tens[0, c] > 0.0:
                sig0 |= 1 << c
                if cab[c, 3] > 0.0:
                    # a taut cable's damper couples the modes (c g g^T is not modal): the
                    # modal solve, which keeps only its diagonal, failed to converge with
                    # 10 N s/m
                    uniform = False
            for i in range(1, s):
                if (tens[i, c] > 0.0) != (tens[0, c] > 0.0):
                    uniform = False
        if uniform:
            # the modal solve: its basis computed once per cable state, the rest inlined
            slot = _modal_slot(modal[3], sig0)
            if slot < 0:
                slot = _modal_basis(qi, vi, refs, sig0, servo, mu, gm, kj, cj, wc, cab, par,
                                    work, modal, jac_state)
            _modal_apply(h, servo, modal, eig_tab, slot, res)
        else:
            _dense_solve(qi, vi, refs, h, sig, servo, ta, ta2, mu, gm, kj, cj, wc, cab, par,
                         work, jac, piv, jac_keys, jac_state, res)
        big = 0.0
        for i in range(s):
            for m in range(n):
                acc[i, m] -= res[i * n + m]
                big = max(big, abs(res[i * n + m]))
        if not np.isfinite(big):
            break
        # stop when the correction still to come is below tol, estimated from the contraction
        # rate (Hairer & Wanner, IV.8): eta * |last correction|, eta = rate / (1 - rate); the
        # first iteration has only the last solve's rate, floored (ETA_FLOOR)
        memory = JS_MODAL_ETA if uniform else JS_LU_ETA  # each solver its own contraction
        if iters == 1:
            eta = max(jac_state[memory], ETA_FLOOR) ** 0.8
        else:
            rate = big / big_prev
            eta = rate / (1.0 - rate) if rate < 0.9 else 1e300
            if rate > REFRESH_RATE and big * h * h_full > 100.0 * tol:
                # the cached matrices have drifted from the state: rebuild them next time
                # (not when the corrections are down at round-off, whose ratios are noise)
                jac_keys[:, 0] = 0.0
                modal[3][:, 0] = 0.0
        big_prev = big
        # the correction's effect on the rates (h big) over a whole step, not on the positions
        # (h^2 big): a piece cut at a cable event may be a millionth of a step long, where a
        # position test would pass an acceleration far off, and the rates (the energy) with it
        if eta * big * h * h_full < tol or big * h * h_full < 1e-3 * tol:
            jac_state[memory] = eta
            jac_state[JS_ITERATIONS] += iters
            return True
        if iters >= 4 and big * h * h_full > 100.0 * tol:
            # slow convergence: the cached matrices have drifted from the state; rebuild
            jac_keys[:, 0] = 0.0
            modal[3][:, 0] = 0.0
    jac_state[JS_ITERATIONS] += iters
    return False


@inline_kernel
def _first_crossing(s_start, stage_s, s_end, nc, tc, h, skip, resolved, resolved_tol):
    """The earliest change of state of the ``nc`` cables in a piece of length h, from their
    stretches at the start, at the stages and at the end: (time guessed by the secant, cable,
    time and stretch of the first sample past it), cable -1 when none. A cable that starts on
    its kink (already resolved) and ``skip`` are not looked at. The stages count: a cable
    that goes taut and slack again within the piece (an impulse's fast modes) has the same
    sign at both ends."""
    s = tc.shape[0]
    first = h
    event = -1
    hi = h
    s_hi = 0.0
    for c in range(nc):
        s0 = s_start[c]
        if c == skip or abs(s0) <= STRETCH_TOL or (c == resolved and abs(s0) <= resolved_tol):
            continue
        t_a = 0.0
        s_a = s0
        for i in range(s + 1):
            if i < s:
                t_b = tc[i] * h
                s_b = stage_s[i, c]
            else:
                t_b = h
                s_b = s_end[c]
            if (s_a > 0.0) != (s_b > 0.0):
                guess = t_a + (t_b - t_a) * s_a / (s_a - s_b)
                if guess < first:
                    first = guess
                    event = c
                    hi = t_b
                    s_hi = s_b
                break
            t_a = t_b
            s_a = s_b
    return first, event, hi, s_hi


@inline_kernel
def _piece(q, v, t, h, h_full, acc, trial, q_new, v_new, end_ref, scheme, servo, pp_t0,
           pp_coef, model, tol, max_iter, solver):
    """One collocation step of length h, warm-started from ``acc``; the end state goes to
    (q_new, v_new) and the stage accelerations to ``trial``. Returns False on failure.
    ``scheme``: a :class:`Scheme`; ``model``: a :class:`Model`; ``solver``: a
    :class:`Solver`."""
    ta, ta2, tc, tb, tba = scheme
    mu, gm, kj, cj, wc, cab, par, body = model
    work, jac, piv, jac_keys, modal, eig_tab, jac_state = solver
    s = ta.shape[0]
    n = q.shape[0]
    for i in range(s):
        for m in range(n):
            trial[i, m] = acc[i, m]
    if not _collocate(q, v, t, h, h_full, trial, ta, ta2, tc, servo, pp_t0, pp_coef, mu, gm, kj,
                      cj, wc,
                      cab, par, body, tol, max_iter, work, jac, piv, jac_keys, modal, eig_tab,
                      jac_state):
        return False
    for m in range(n):
        sa = 0.0
        sq = 0.0
        for i in range(s):
            sa += tb[i] * trial[i, m]
            sq += tba[i] * trial[i, m]
        q_new[m] = q[m] + h * v[m] + h * h * sq
        v_new[m] = v[m] + h * sa
    if not servo:
        hub_reference(t + h, pp_t0, pp_coef, end_ref)
        q_new[0] = end_ref[0]
        v_new[0] = end_ref[1]
    return True


@kernel
def _start_outputs(q0, v0, steps, out_every):
    """Output buffers for every ``out_every``-th of ``steps`` states, holding the start, and the
    running state (copies of q0, v0)."""
    n = q0.shape[0]
    nout = steps // out_every + 1
    qs = np.empty((nout, n))
    vs = np.empty((nout, n))
    qs[0] = q0
    vs[0] = v0
    return qs, vs, q0.copy(), v0.copy()


@inline_kernel
def _project(q, v, model, balance, work_done, cb_end, sb_end, e_stretch, s_start, damped):
    """The step's end onto its energy balance (the energy at its start plus the work done on
    the link over it), by scaling the link's rates; ``cb_end``, ``sb_end`` hold the end state's
    trig. A defect larger than PROJECTION_LIMIT of the rates (or a link at rest) restarts the
    balance from the state as it is instead."""
    mu, gm, kj, _, wc, cab, par, _ = model
    n = q.shape[0]
    _stretches(wc, cab, cb_end, sb_end, e_stretch)
    hub, cross, link, pot = _energy_parts(q, v, mu, gm, kj, cab, par, cb_end, sb_end, e_stretch)
    target = balance[B_ENERGY] + work_done
    defect = hub + cross + link + pot - target
    # the link's rates scaled by 1 + x: link x^2 + (2 link + cross) x + defect = 0
    slope = 2.0 * link + cross
    disc = slope * slope - 4.0 * link * defect
    x = -2.0 * defect / (slope + np.sqrt(disc)) if slope > 0.0 and disc >= 0.0 else 1.0
    if abs(x) <= PROJECTION_LIMIT:
        for m in range(1, n):
            v[m] *= 1.0 + x
        if damped:
            # a damper's event function sees the rates: as a call starting here would
            _events(q, v, wc, cab, cb_end, sb_end, s_start, damped)
        balance[B_ENERGY] = target
        balance[B_DEFECT] = max(balance[B_DEFECT], abs(defect) / max(abs(target), 1e-300))
    else:
        # the link (nearly) at rest, or a defect no quadrature error makes: the balance
        # starts again from the state as it is
        balance[B_ENERGY] = hub + cross + link + pot


@kernel
def integrate_irk(q0, v0, k0, dt, steps, out_every, tableau, pp_t0, pp_coef, model, tol,
                  max_iter, project, state):
    """Integrate ``steps`` steps of ``dt`` from (q0, v0) at step k0 (t = k0 dt) with an
    s-stage Gauss collocation method (``tableau``, a :class:`Tableau`) in second-order form,
    for the chain ``model`` (a :class:`Model`); the hub follows the profile (pp_t0, pp_coef).

    Unknowns per step are the stage accelerations A (s, n); stage rates V_i = v + h a_ij A_j and
    positions Q_i = q + h c_i v + h^2 (a^2)_ij A_j, solved by Newton's method with the tangent of
    :func:`tangent`, refactored only when a cable's state, the step or convergence changes.
    A step in which a cable goes slack or taut is split at that instant (secant on the cable's
    stretch), so that each piece sees a smooth force law: this keeps the method's order and its
    energy behaviour through the switching. In prescribed mode the hub follows the reference.
    With ``project``, each step's end is projected onto its energy balance (:func:`_project`;
    docs/physics.md, "Energy").

    ``state`` (a :class:`SolverState`, from :func:`new_solver_state`) carries the solver
    between calls. Returns (qs, vs, status, stats): the state every ``out_every`` steps (the
    start included) and stats = [steps done, Newton iterations, factorizations, event splits]
    of this call.
    """
    mu, gm, kj, cj, wc, cab, par, _ = model
    n = q0.shape[0]
    nc = cab.shape[0]
    servo = par[P_SERVO] > 0.5
    # the scheme and the predictor's weights are written out here, not in kernels of their own:
    # each of those cost the time loop 1-3 % (numba's inlining; measured side by side)
    ta, tb = tableau.a, tableau.b
    s = ta.shape[0]
    ta2 = ta @ ta
    tc = np.zeros(s)
    for i in range(s):
        for j in range(s):
            tc[i] += ta[i, j]
    scheme = Scheme(ta, ta2, tc, tb, tb @ ta)
    qs, vs, q, v = _start_outputs(q0, v0, steps, out_every)
    acc, acc_prev, trial, work, jac_state = state.acc, state.acc_prev, state.trial, state.work, \
        state.jac_state
    flags, balance, last_end = state.flags, state.balance, state.last_end
    hub_power = work.hub_power  # the prescribed hub's power at the stages, from their residual
    stage_s = work.stage_stretch  # the stages' cable stretches, from their last residual
    stage_e = work.stage_events  # and their event functions (cable_events)
    eig_tab = EigenTable(tableau.lam, tableau.tt, tableau.tinv, state.buffers[0],
                         state.buffers[1])
    e_stretch = np.empty(max(nc, 1))  # the end state's stretches, for its energy
    damped = False
    for c in range(nc):
        if cab[c, 3] > 0.0:
            damped = True
    stage_ev = stage_e if damped else stage_s  # without a damper, the stretch is the event
    solver = Solver(work, state.jac, state.piv, state.jac_keys, state.modal, eig_tab, jac_state)
    start_iters = jac_state[JS_ITERATIONS]
    start_facts = jac_state[JS_FACTORIZATIONS]
    q_new = np.empty(n)
    v_new = np.empty(n)
    end_ref = np.empty(3)
    s_start = np.empty(max(nc, 1))
    s_end = np.empty(max(nc, 1))
    cb_end = np.empty(n - 1)
    sb_end = np.empty(n - 1)
    # Lagrange weights from the nodes c - 1 (last step) and c (this step) to c + 1 (next step)
    nodes = np.empty(2 * s)
    for i in range(s):
        nodes[i] = tc[i] - 1.0
        nodes[s + i] = tc[i]
    extrap = np.empty((s, 2 * s))
    for i in range(s):
        x = tc[i] + 1.0
        for j in range(2 * s):
            w = 1.0
            for o in range(2 * s):
                if o != j:
                    w *= (x - nodes[o]) / (nodes[j] - nodes[o])
            extrap[i, j] = w
    last_whole = flags[0] > 0.5
    # the energy balance continues from the last call when this one starts where it ended (a
    # run cut into calls is the same run); otherwise it starts from the state's own energy
    carried = balance[B_CARRIED] > 0.5
    for m in range(n):
        if q[m] != last_end[0, m] or v[m] != last_end[1, m]:
            carried = False
    balance[B_DEFECT] = 0.0
    balanced = carried  # balance[B_ENERGY] is the energy of the state the next step starts from
    status = STATUS_OK
    splits = 0
    done = 0
    for k in range(steps):
        t = (k0 + k) * dt  # from the step count: no drift, whatever the chunking
        if k == 0:
            _events(q, v, wc, cab, cb_end, sb_end, s_start, damped)
        work_done = 0.0
        # only while the hub holds still, when all of the energy is the link's: during a move
        # the prescribed rotation's own (resolved, fourth-order) energy error would be put into
        # the link's vibration. A hold after a move starts its balance from its first state.
        at_rest = project and _hub_at_rest(t, t + dt, pp_t0, pp_coef)
        if at_rest and not balanced:
            _stretches(wc, cab, cb_end, sb_end, e_stretch)
            hub, cross, link, pot = _energy_parts(q, v, mu, gm, kj, cab, par, cb_end, sb_end,
                                                  e_stretch)
            balance[B_ENERGY] = hub + cross + link + pot
        balanced = at_rest
        pieces = 0
        halvings = 0
        resolved = -1
        resolved_tol = 0.0
        # time within the step, from 0 to dt: a piece's length never depends on how large t
        # is (t_end - t differs from dt in the last bits, by an amount that depends on t), so
        # a run is the same whenever it starts
        t_step = t
        t_in = 0.0
        while t_in < dt - 1e-12 * dt:
            t = t_step + t_in
            h = dt - t_in
            # one call site of _piece (inlined), for the whole piece and for each cut of it
            cut = h
            event = -1
            search = -1  # < 0: the whole piece; else the cuts tried so far
            lo = 0.0
            hi = h
            s_lo = 0.0
            s_hi = 0.0
            good = 0.0
            side = 0  # Illinois: halve the end that stayed twice, so the cut converges
            retargets = 0  # searches moved to an earlier cable's change
            while True:
                ok = _piece(q, v, t, cut, dt, acc, trial, q_new, v_new, end_ref, scheme, servo,
                            pp_t0, pp_coef, model, tol, max_iter, solver)
                if search >= 0:
                    # a cut: close enough, or the next one by regula falsi (Illinois)
                    search += 1
                    if not ok:
                        break
                    _events(q_new, v_new, wc, cab, cb_end, sb_end, s_end, damped)
                    if damped:
                        _stage_events(work.vi, work.grads, stage_s, cab, stage_e)
                    # another cable that changed state inside this cut before this one did
                    # (two cables of a pair cross at nearly the same instant, and the secant's
                    # first guesses need not be in order) comes first: its change would be
                    # left inside a piece
                    o_first, other, o_hi, o_s_hi = _first_crossing(
                        s_start, stage_ev, s_end, nc, tc, cut, event, resolved, resolved_tol)
                    s_cut = s_end[event]
                    t_event = cut if (s_cut > 0.0) == (s_lo > 0.0) else \
                        lo + (cut - lo) * s_lo / (s_lo - s_cut)
                    if other >= 0 and o_first < t_event and retargets < nc:
                        retargets += 1
                        event = other
                        lo = 0.0
                        s_lo = s_start[other]
                        hi = o_hi
                        s_hi = o_s_hi
                        side = 0
                        good = max(STRETCH_TOL, EVENT_REL_TOL * abs(s_hi - s_lo))
                        search = 0
                        cut = o_first
                        continue
                    if abs(s_cut) <= good or search >= EVENT_ITERATIONS:
                        break
                    if (s_cut > 0.0) == (s_lo > 0.0):
                        lo = cut
                        s_lo = s_cut
                        if side == -1:
                            s_hi *= 0.5
                        side = -1
                    else:
                        hi = cut
                        s_hi = s_cut
                        if side == 1:
                            s_lo *= 0.5
                        side = 1
                    cut = lo + (hi - lo) * s_lo / (s_lo - s_hi)
                    continue
                if not ok and halvings < PIECE_HALVINGS:
                    # a stage that sits on a cable's kink can make the iteration flip that
                    # cable between taut and slack for ever (a damped cable did, at 10 N s/m):
                    # half the piece moves the stages off it, and the event search then
                    # finds the change inside the half
                    halvings += 1
                    h *= 0.5
                    cut = h
                    continue
                # the whole piece: a cable that goes slack or taut inside it ends the piece at
                # that instant (regula falsi on the stretch), so each piece sees a smooth
                # force law
                first = h
                if ok and pieces < EVENT_PIECES:
                    _events(q_new, v_new, wc, cab, cb_end, sb_end, s_end, damped)
                    if damped:
                        _stage_events(work.vi, work.grads, stage_s, cab, stage_e)
                    first, event, hi, s_hi = _first_crossing(
                        s_start, stage_ev, s_end, nc, tc, h, -1, resolved, resolved_tol)
                if event < 0:
                    break
                pieces += 1
                splits += 1
                s_lo = s_start[event]
                cut = first
                # close enough when what is left of the stretch is a tiny part of its change
                # over the piece: a cut ds off the kink integrates the kinked force law over
                # ds and costs ~k ds^2 / 2 of energy at each switch; with two pairs an
                # impulse makes thousands of switches, so ds must be small indeed
                good = max(STRETCH_TOL, EVENT_REL_TOL * abs(s_hi - s_lo))
                search = 0
            if event >= 0:
                h = cut
                resolved = event
                resolved_tol = good
            else:
                resolved = -1
            if not ok:
                status = STATUS_NOT_FINITE if not np.isfinite(trial).all() \
                    else STATUS_NOT_CONVERGED
                break
            if at_rest:  # the work done only counts while the hub holds still
                piece_power = 0.0
                for i in range(s):
                    piece_power += tb[i] * _stage_power(q, v, h, ta, ta2, tc, trial, i,
                                                        hub_power, work.grads, stage_s, cj,
                                                        cab, par, work.refs, servo)
                work_done += h * piece_power
            for m in range(n):
                q[m] = q_new[m]
                v[m] = v_new[m]
            if event < 0 and pieces < EVENT_PIECES:
                s_start[:] = s_end  # the end state's, computed for the search
            else:
                _events(q, v, wc, cab, cb_end, sb_end, s_start, damped)
            t_in = t_in + h
        if status != STATUS_OK:
            break
        if project and at_rest:
            _project(q, v, model, balance, work_done, cb_end, sb_end, e_stretch, s_start, damped)
        # predict the next step's stage accelerations: the polynomial through this step's and
        # the last step's stage values (degree 2s - 1), when both were whole steps (written out
        # here: as an inlined kernel of its own the loop ran 9 % slower)
        smooth = pieces == 0 and last_whole
        for m in range(n):
            for i in range(s):
                pred = 0.0
                for j in range(s):
                    pred += extrap[i, j] * acc_prev[j, m] + extrap[i, s + j] * trial[j, m]
                acc[i, m] = pred if smooth else trial[i, m]
            for i in range(s):
                acc_prev[i, m] = trial[i, m]
        last_whole = pieces == 0
        flags[0] = 1.0 if last_whole else 0.0
        done = k + 1
        if done % out_every == 0:
            qs[done // out_every] = q
            vs[done // out_every] = v
    for m in range(n):
        last_end[0, m] = q[m]
        last_end[1, m] = v[m]
    balance[B_CARRIED] = 1.0 if status == STATUS_OK and balanced else 0.0
    stats = np.array([done, int(jac_state[JS_ITERATIONS] - start_iters),
                      int(jac_state[JS_FACTORIZATIONS] - start_facts),
                      splits], dtype=np.int64)
    return qs, vs, status, stats


@kernel
def new_solver_state(s, n, nc):
    """Everything the implicit integrator keeps from one call to the next (a
    :class:`SolverState`): the stage accelerations it warm-starts from, its cached
    factorizations and contraction memory. Passing the same state to successive calls makes a
    run independent of how it is cut into calls."""
    nseg = n - 1
    ncab = max(nc, 1)
    work = Work(qi=np.empty((s, n)), vi=np.empty((s, n)), masses=np.empty((s, n, n)),
                rhs=np.empty((s, n)), grads=np.zeros((s, ncab, nseg)), tens=np.zeros((s, ncab)),
                stiff=np.empty((n, n)), damp=np.empty((n, n)), res=np.empty(s * n),
                refs=np.empty((s, 3)), cbs=np.empty(nseg), sbs=np.empty(nseg), gen=np.empty(n),
                spare=np.empty(n), cmx=np.empty(nseg), cmy=np.empty(nseg),
                stage_stretch=np.zeros((s, ncab)), hub_power=np.zeros(s),
                stage_events=np.zeros((s, ncab)))
    modal = (np.zeros((JAC_CACHE, n, n)), np.zeros((JAC_CACHE, n)), np.zeros((JAC_CACHE, n)),
             np.zeros((JAC_CACHE, 2)))
    buffers = (np.zeros(n, dtype=np.complex128), np.zeros((s, n), dtype=np.complex128))
    return SolverState(
        acc=np.zeros((s, n)), acc_prev=np.zeros((s, n)), trial=np.zeros((s, n)), work=work,
        jac=np.empty((JAC_CACHE, s * n, s * n)), piv=np.empty((JAC_CACHE, s * n), dtype=np.int64),
        jac_keys=np.zeros((JAC_CACHE, 3)), modal=modal, buffers=buffers,
        # JS_*: the LU and modal contraction memories start at 1
        jac_state=np.array([0.0, 0.0, 0.0, 1.0, 0.0, 1.0]), flags=np.zeros(1),
        balance=np.zeros(3), last_end=np.zeros((2, n)))


@kernel
def _accel(q, v, ref, mu, gm, kj, cj, wc, cab, par, mass, rhs, grad, tension, a):
    """Accelerations at (q, v); in prescribed mode a[0] is the reference acceleration."""
    n = q.shape[0]
    dynamics(q, v, ref, mu, gm, kj, cj, wc, cab, par, mass, rhs, grad, tension)
    _solve_accel(mass, rhs, ref, par, a, mass, np.empty((n - 1, n - 1)), np.empty(n - 1))


@kernel
def _solve_accel(mass, rhs, ref, par, a, lu, sub, b):
    """a from M a = rhs (prescribed mode: a[0] the reference acceleration, the link's rows
    solved for the rest). ``lu``: where M's factors go in servo mode (``mass`` itself to
    overwrite it); ``sub`` (N, N), ``b`` (N): the prescribed mode's work space. M is symmetric
    positive definite: a Cholesky factorization, half an LU's work."""
    n = mass.shape[0]
    if par[P_SERVO] > 0.5:
        for i in range(n):
            a[i] = rhs[i]
        if lu is not mass:
            lu[:, :] = mass
        cholesky_solve(lu, a)
    else:
        sub[:, :] = mass[1:, 1:]
        for i in range(n - 1):
            b[i] = rhs[1 + i] - mass[1 + i, 0] * ref[2]
        cholesky_solve(sub, b)
        a[0] = ref[2]
        for i in range(n - 1):
            a[1 + i] = b[i]


@leaf_kernel
def cholesky_solve(a, b):
    """b <- a^-1 b for a symmetric positive definite ``a``, factorized in place as U^T U (its
    upper triangle; row operations, which run along contiguous memory)."""
    n = a.shape[0]
    for k in range(n):
        d = np.sqrt(a[k, k])
        a[k, k] = d
        inv = 1.0 / d
        for j in range(k + 1, n):
            a[k, j] *= inv
        for i in range(k + 1, n):
            f = a[k, i]
            if f != 0.0:
                for j in range(i, n):
                    a[i, j] -= f * a[k, j]
    for k in range(n):  # U^T y = b
        yk = b[k] / a[k, k]
        b[k] = yk
        for j in range(k + 1, n):
            b[j] -= a[k, j] * yk
    for i in range(n - 1, -1, -1):  # U x = y
        acc = b[i]
        for j in range(i + 1, n):
            acc -= a[i, j] * b[j]
        b[i] = acc / a[i, i]


@kernel
def integrate_rk4(q0, v0, k0, dt, steps, out_every, pp_t0, pp_coef, mu, gm, kj, cj, wc, cab,
                  par):
    """Classical explicit RK4: the independent fine-step reference for the implicit scheme."""
    n = q0.shape[0]
    nc = cab.shape[0]
    servo = par[P_SERVO] > 0.5
    qs, vs, q, v = _start_outputs(q0, v0, steps, out_every)
    mass = np.empty((n, n))
    rhs = np.empty(n)
    grad = np.zeros((max(nc, 1), n - 1))
    tension = np.zeros(max(nc, 1))
    kv = np.empty((4, n))
    ka = np.empty((4, n))
    qt = np.empty(n)
    vt = np.empty(n)
    ref = np.empty(3)
    weights = np.array([0.0, 0.5, 0.5, 1.0])
    status = STATUS_OK
    done = 0
    for k in range(steps):
        t = (k0 + k) * dt  # from the step count: no drift, whatever the chunking
        for st in range(4):
            for m in range(n):
                if st == 0:
                    qt[m] = q[m]
                    vt[m] = v[m]
                else:
                    qt[m] = q[m] + weights[st] * dt * kv[st - 1, m]
                    vt[m] = v[m] + weights[st] * dt * ka[st - 1, m]
            hub_reference(t + weights[st] * dt, pp_t0, pp_coef, ref)
            if not servo:
                qt[0] = ref[0]
                vt[0] = ref[1]
            kv[st] = vt
            _accel(qt, vt, ref, mu, gm, kj, cj, wc, cab, par, mass, rhs, grad, tension, ka[st])
        for m in range(n):
            q[m] += dt / 6.0 * (kv[0, m] + 2.0 * kv[1, m] + 2.0 * kv[2, m] + kv[3, m])
            v[m] += dt / 6.0 * (ka[0, m] + 2.0 * ka[1, m] + 2.0 * ka[2, m] + ka[3, m])
        if not servo:
            hub_reference(t + dt, pp_t0, pp_coef, ref)
            q[0] = ref[0]
            v[0] = ref[1]
        if not (np.isfinite(q).all() and np.isfinite(v).all()):
            status = STATUS_NOT_FINITE
            break
        done = k + 1
        if done % out_every == 0:
            qs[done // out_every] = q
            vs[done // out_every] = v
    stats = np.array([done, 0, 0, 0], dtype=np.int64)
    return qs, vs, status, stats


@kernel
def outputs(qs, vs, refs, seg_len, seg_mass, tip_mass, mu, gm, kj, cj, wc, cab, par):
    """Derived outputs at each stored state: accelerations, motor torque, cable tensions,
    joint positions in the hub frame and the axial force at each joint (tension > 0)."""
    nt, n = qs.shape
    nseg = n - 1
    nc = cab.shape[0]
    accs = np.empty((nt, n))
    torque = np.empty(nt)
    tensions = np.zeros((nt, nc))
    joints = np.zeros((nt, nseg + 1, 2))
    axial = np.zeros((nt, nseg))
    mass = np.empty((n, n))
    rhs = np.empty(n)
    grad = np.zeros((max(nc, 1), nseg))
    tension = np.zeros(max(nc, 1))
    lu = np.empty((n, n))
    sub = np.empty((nseg, nseg))
    sub_b = np.empty(nseg)
    trig = np.empty((3, nseg))
    stretch = np.empty((1, max(nc, 1)))
    a = np.empty(n)
    com_acc = np.empty((nseg, 2))
    for k in range(nt):
        q = qs[k]
        v = vs[k]
        # one evaluation for the accelerations and the torque: M is kept (factors in lu)
        _dynamics(q, v, refs[k], mu, gm, kj, cj, wc, cab, par, mass, rhs, grad, tension, trig,
                  stretch)
        _solve_accel(mass, rhs, refs[k], par, a, lu, sub, sub_b)
        accs[k] = a
        if par[P_SERVO] > 0.5:
            torque[k] = (par[P_FEED_FORWARD] * refs[k, 2] + par[P_KP] * (refs[k, 0] - q[0])
                         + par[P_KD] * (refs[k, 1] - v[0]))
        else:
            tq = -rhs[0]
            for j in range(n):
                tq += mass[0, j] * a[j]
            torque[k] = tq
        for c in range(nc):
            tensions[k, c] = tension[c]
        # accelerations in hub-frame components (a rotation of the inertial ones)
        ax = 0.0
        ay = 0.0
        x = 0.0
        y = 0.0
        for i in range(nseg):
            cb = np.cos(q[1 + i])
            sb = np.sin(q[1 + i])
            w = v[0] + v[1 + i]
            al = a[0] + a[1 + i]
            ex = -al * sb - w * w * cb
            ey = al * cb - w * w * sb
            com_acc[i, 0] = ax + 0.5 * seg_len * ex
            com_acc[i, 1] = ay + 0.5 * seg_len * ey
            ax += seg_len * ex
            ay += seg_len * ey
            x += seg_len * cb
            y += seg_len * sb
            joints[k, i + 1, 0] = x
            joints[k, i + 1, 1] = y
        gx = -par[P_GRAVITY] * np.sin(q[0])
        gy = -par[P_GRAVITY] * np.cos(q[0])
        # force from the inboard side on everything outboard of joint i, from the tip inwards
        fx = tip_mass * (ax - gx)
        fy = tip_mass * (ay - gy)
        for i in range(nseg - 1, -1, -1):
            fx += seg_mass * (com_acc[i, 0] - gx)
            fy += seg_mass * (com_acc[i, 1] - gy)
            for c in range(nc):
                if wc[c, i] > 0.0 and (i == nseg - 1 or wc[c, i + 1] == 0.0) and tension[c] > 0:
                    # cable c ends on segment i: it pulls its attachment toward its anchor
                    px = 0.0
                    py = 0.0
                    for j in range(i + 1):
                        px += wc[c, j] * np.cos(q[1 + j])
                        py += wc[c, j] * np.sin(q[1 + j])
                    dx = px
                    dy = py - cab[c, 0]
                    ln = np.sqrt(dx * dx + dy * dy)
                    fx += tension[c] * dx / ln
                    fy += tension[c] * dy / ln
            axial[k, i] = -(fx * np.cos(q[1 + i]) + fy * np.sin(q[1 + i]))
    return accs, torque, tensions, joints, axial


@kernel
def energy(q, v, mu, gm, kj, cj, wc, cab, par):
    """Kinetic + bending + cable + gravity energy [J] (the hub's own inertia included): what
    the integrator's energy projection keeps to its balance (:func:`_energy_parts`)."""
    nseg = q.shape[0] - 1
    cb = np.empty(nseg)
    sb = np.empty(nseg)
    stretch = np.empty(max(cab.shape[0], 1))
    cable_stretches(q, wc, cab, cb, sb, stretch)
    hub, cross, link, pot = _energy_parts(q, v, mu, gm, kj, cab, par, cb, sb, stretch)
    return hub + cross + link + pot
