"""Compiled kernels of the finite-segment chain: dynamics, the implicit integrator, outputs.

Coordinates q = [phi, beta_1 .. beta_N]: the hub angle and each segment's angle in the hub frame
(beta_i = alpha_i - phi, alpha_i the absolute angle). Joint angles are theta = D beta
(theta_1 = beta_1, theta_i = beta_i - beta_(i-1)). With these, the mass matrix depends on beta
only through cos(beta_i - beta_j), and the bending springs and the cables (anchored on the hub)
do not depend on phi at all.

Everything here is numba-compiled (cache=True) and allocation-free in the time loop; the Python
side (flm_sim.chain) builds the arrays and interprets the results. Parameter packing:

- ``mu`` (N, N): L^2 times the mass outboard of each pair of segments (see chain.py).
- ``gm`` (N): gravity weights L*(m/2 + outboard mass); ``kj``, ``cj`` (N): joint spring, damper.
- ``wc`` (nc, N): where each cable attaches, as a length along each segment; ``cab`` (nc, 4):
  anchor y on the hub, axial stiffness k, rest length L0, damping.
- ``par``: [hub inertia, gravity, kp, kd, feed-forward inertia, servo (0/1)].
- ``ref`` (3): the hub reference angle, rate and acceleration at the evaluation time.
"""

from __future__ import annotations

import numpy as np
from numba import njit

P_HUB_INERTIA = 0
P_GRAVITY = 1
P_KP = 2
P_KD = 3
P_FEED_FORWARD = 4
P_SERVO = 5

STATUS_OK = 0
STATUS_NOT_CONVERGED = 1
STATUS_NOT_FINITE = 2


@njit(cache=True)
def dynamics(q, v, ref, mu, gm, kj, cj, wc, cab, par, mass, rhs, grad, tension):
    """Fill the mass matrix and rhs = Q - c (generalized forces less velocity terms) at (q, v).

    ``grad`` (nc, N) receives d(length)/d(beta) of each cable and ``tension`` (nc) its tension
    (zero when slack: a cable never pushes). In servo mode rhs[0] includes the motor torque.
    """
    n = q.shape[0]
    nseg = n - 1
    phi = q[0]
    cphi = np.cos(phi)
    sphi = np.sin(phi)
    cb = np.empty(nseg)
    sb = np.empty(nseg)
    w2 = np.empty(nseg)
    for i in range(nseg):
        cb[i] = np.cos(q[1 + i])
        sb[i] = np.sin(q[1 + i])
        w = v[0] + v[1 + i]
        w2[i] = w * w
    total = 0.0
    rhs0 = 0.0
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
        # velocity term c_i = sum_j mu_ij sin(beta_i - beta_j) (phi' + beta_j')^2
        ci = sb[i] * sc - cb[i] * ss
        # in-plane gravity along -y of base_link acts on the absolute angle alpha_i
        qa = -par[P_GRAVITY] * gm[i] * (cphi * cb[i] - sphi * sb[i])
        rhs[1 + i] = qa - ci
        rhs0 += qa - ci
    mass[0, 0] = par[P_HUB_INERTIA] + total
    # bending springs and joint dampers act on theta = D beta
    for j in range(nseg):
        theta = q[1 + j] - (q[j] if j > 0 else 0.0)
        dtheta = v[1 + j] - (v[j] if j > 0 else 0.0)
        tau = kj[j] * theta + cj[j] * dtheta
        rhs[1 + j] -= tau
        if j > 0:
            rhs[j] += tau
    # tension-only cables between the hub anchors and the link
    for c in range(cab.shape[0]):
        px = 0.0
        py = 0.0
        for i in range(nseg):
            px += wc[c, i] * cb[i]
            py += wc[c, i] * sb[i]
        dx = px
        dy = py - cab[c, 0]
        length = np.sqrt(dx * dx + dy * dy)
        ux = dx / length
        uy = dy / length
        rate = 0.0
        for i in range(nseg):
            g = wc[c, i] * (uy * cb[i] - ux * sb[i])
            grad[c, i] = g
            rate += g * v[1 + i]
        t = cab[c, 1] * (length - cab[c, 2])
        if t > 0.0:
            t += cab[c, 3] * rate
            t = max(t, 0.0)
        else:
            t = 0.0
        tension[c] = t
        if t > 0.0:
            for i in range(nseg):
                rhs[1 + i] -= t * grad[c, i]
    if par[P_SERVO] > 0.5:
        rhs0 += (par[P_FEED_FORWARD] * ref[2] + par[P_KP] * (ref[0] - q[0])
                 + par[P_KD] * (ref[1] - v[0]))
    rhs[0] = rhs0


@njit(cache=True)
def tangent(kj, cj, cab, grad, tension, par, stiff, damp):
    """Stiffness and damping matrices (n, n) of the bending springs, the taut cables and the
    servo loop: the Jacobian of -rhs with respect to q and v, less the small geometric and
    inertial terms (the Newton iteration corrects for those)."""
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
    for c in range(cab.shape[0]):
        if tension[c] > 0.0:
            for i in range(nseg):
                gi = grad[c, i]
                for j in range(nseg):
                    stiff[1 + i, 1 + j] += cab[c, 1] * gi * grad[c, j]
                    damp[1 + i, 1 + j] += cab[c, 3] * gi * grad[c, j]
    if par[P_SERVO] > 0.5:
        stiff[0, 0] += par[P_KP]
        damp[0, 0] += par[P_KD]


@njit(cache=True)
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


@njit(cache=True)
def lu_solve(a, piv, b):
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


@njit(cache=True)
def integrate_irk(q0, v0, refs, refs_end, dt, out_every, ta, tb, mu, gm, kj, cj, wc, cab, par,
                  tol, max_iter):
    """Integrate with an s-stage collocation (Gauss) Runge-Kutta method in second-order form.

    Unknowns per step are the stage accelerations A (s, n); stage rates V_i = v + dt a_ij A_j and
    positions Q_i = q + dt c_i v + dt^2 (a^2)_ij A_j. Newton's method with the tangent of
    :func:`tangent`, refactored only when a cable's state changes or convergence slows.

    ``refs`` (steps, s, 3): hub reference at each stage time; ``refs_end`` (steps, 3): at the end
    of each step. In prescribed mode the hub row is replaced by the reference exactly.
    Returns (qs, vs, status, stats) with the state every ``out_every`` steps (step 0 included)
    and stats = [steps done, Newton iterations, factorizations].
    """
    steps = refs.shape[0]
    s = ta.shape[0]
    n = q0.shape[0]
    nc = cab.shape[0]
    nseg = n - 1
    servo = par[P_SERVO] > 0.5
    ta2 = ta @ ta
    tc = np.zeros(s)
    for i in range(s):
        for j in range(s):
            tc[i] += ta[i, j]
    tba = tb @ ta
    nout = steps // out_every + 1
    qs = np.empty((nout, n))
    vs = np.empty((nout, n))
    q = q0.copy()
    v = v0.copy()
    qs[0] = q
    vs[0] = v
    acc = np.zeros((s, n))
    acc_prev = np.zeros((s, n))
    qi = np.empty((s, n))
    vi = np.empty((s, n))
    masses = np.empty((s, n, n))
    rhs = np.empty((s, n))
    grads = np.zeros((s, max(nc, 1), nseg))
    tens = np.zeros((s, max(nc, 1)))
    stiff = np.empty((n, n))
    damp = np.empty((n, n))
    jac = np.empty((s * n, s * n))
    piv = np.empty(s * n, dtype=np.int64)
    res = np.empty(s * n)
    jac_sig = -1
    stale = True
    iters_total = 0
    factorizations = 0
    status = STATUS_OK
    done = 0
    for k in range(steps):
        iters = 0
        converged = False
        while iters < max_iter:
            iters += 1
            sig = 0
            for i in range(s):
                for m in range(n):
                    sv = 0.0
                    sq = 0.0
                    for j in range(s):
                        sv += ta[i, j] * acc[j, m]
                        sq += ta2[i, j] * acc[j, m]
                    vi[i, m] = v[m] + dt * sv
                    qi[i, m] = q[m] + dt * tc[i] * v[m] + dt * dt * sq
                if not servo:
                    qi[i, 0] = refs[k, i, 0]
                    vi[i, 0] = refs[k, i, 1]
                    acc[i, 0] = refs[k, i, 2]
                dynamics(qi[i], vi[i], refs[k, i], mu, gm, kj, cj, wc, cab[:nc], par,
                         masses[i], rhs[i], grads[i], tens[i])
                for c in range(nc):
                    if tens[i, c] > 0.0:
                        sig |= 1 << (c + i * nc)
                for m in range(n):
                    r = -rhs[i, m]
                    for j in range(n):
                        r += masses[i, m, j] * acc[i, j]
                    res[i * n + m] = r
                if not servo:
                    res[i * n] = 0.0
            if stale or sig != jac_sig:
                for i in range(s):
                    tangent(kj, cj, cab[:nc], grads[i], tens[i], par, stiff, damp)
                    for j in range(s):
                        for m in range(n):
                            for l in range(n):
                                val = dt * ta[i, j] * damp[m, l] + dt * dt * ta2[i, j] * stiff[m, l]
                                if i == j:
                                    val += masses[i, m, l]
                                jac[i * n + m, j * n + l] = val
                    if not servo:
                        for col in range(s * n):
                            jac[i * n, col] = 0.0
                        jac[i * n, i * n] = 1.0
                lu_factor(jac, piv)
                factorizations += 1
                jac_sig = sig
                stale = False
            lu_solve(jac, piv, res)
            big = 0.0
            for i in range(s):
                for m in range(n):
                    acc[i, m] -= res[i * n + m]
                    big = max(big, abs(res[i * n + m]))
            if not np.isfinite(big):
                break
            if big * dt * dt < tol:
                converged = True
                break
            if iters >= 4:
                stale = True
        iters_total += iters
        if not converged:
            status = STATUS_NOT_FINITE if not np.isfinite(acc).all() else STATUS_NOT_CONVERGED
            break
        for m in range(n):
            sa = 0.0
            sq = 0.0
            for i in range(s):
                sa += tb[i] * acc[i, m]
                sq += tba[i] * acc[i, m]
            q[m] += dt * v[m] + dt * dt * sq
            v[m] += dt * sa
        if not servo:
            q[0] = refs_end[k, 0]
            v[0] = refs_end[k, 1]
        # predict the next step's stage accelerations by linear extrapolation
        for i in range(s):
            for m in range(n):
                a_now = acc[i, m]
                if k > 0:
                    acc[i, m] = 2.0 * a_now - acc_prev[i, m]
                acc_prev[i, m] = a_now
        done = k + 1
        if done % out_every == 0:
            qs[done // out_every] = q
            vs[done // out_every] = v
    stats = np.array([done, iters_total, factorizations], dtype=np.int64)
    return qs, vs, status, stats


@njit(cache=True)
def _accel(q, v, ref, mu, gm, kj, cj, wc, cab, par, mass, rhs, grad, tension, a, piv):
    """Accelerations at (q, v); in prescribed mode a[0] is the reference acceleration."""
    n = q.shape[0]
    dynamics(q, v, ref, mu, gm, kj, cj, wc, cab, par, mass, rhs, grad, tension)
    if par[P_SERVO] > 0.5:
        for i in range(n):
            a[i] = rhs[i]
        lu_factor(mass, piv)
        lu_solve(mass, piv, a)
    else:
        sub = mass[1:, 1:].copy()
        b = np.empty(n - 1)
        for i in range(n - 1):
            b[i] = rhs[1 + i] - mass[1 + i, 0] * ref[2]
        lu_factor(sub, piv[: n - 1])
        lu_solve(sub, piv[: n - 1], b)
        a[0] = ref[2]
        for i in range(n - 1):
            a[1 + i] = b[i]


@njit(cache=True)
def integrate_rk4(q0, v0, refs, dt, out_every, mu, gm, kj, cj, wc, cab, par):
    """Classical explicit RK4: the independent fine-step reference for the implicit scheme.
    ``refs`` (steps, 3, 3): hub reference at t, t + dt/2 and t + dt."""
    steps = refs.shape[0]
    n = q0.shape[0]
    nc = cab.shape[0]
    servo = par[P_SERVO] > 0.5
    nout = steps // out_every + 1
    qs = np.empty((nout, n))
    vs = np.empty((nout, n))
    q = q0.copy()
    v = v0.copy()
    qs[0] = q
    vs[0] = v
    mass = np.empty((n, n))
    rhs = np.empty(n)
    grad = np.zeros((max(nc, 1), n - 1))
    tension = np.zeros(max(nc, 1))
    piv = np.empty(n, dtype=np.int64)
    k1v = np.empty(n)
    k2v = np.empty(n)
    k3v = np.empty(n)
    k4v = np.empty(n)
    k1a = np.empty(n)
    k2a = np.empty(n)
    k3a = np.empty(n)
    k4a = np.empty(n)
    qt = np.empty(n)
    vt = np.empty(n)
    status = STATUS_OK
    done = 0
    for k in range(steps):
        if not servo:
            q[0] = refs[k, 0, 0]
            v[0] = refs[k, 0, 1]
        k1v[:] = v
        _accel(q, v, refs[k, 0], mu, gm, kj, cj, wc, cab[:nc], par, mass, rhs, grad, tension,
               k1a, piv)
        for m in range(n):
            qt[m] = q[m] + 0.5 * dt * k1v[m]
            vt[m] = v[m] + 0.5 * dt * k1a[m]
        k2v[:] = vt
        _accel(qt, vt, refs[k, 1], mu, gm, kj, cj, wc, cab[:nc], par, mass, rhs, grad, tension,
               k2a, piv)
        for m in range(n):
            qt[m] = q[m] + 0.5 * dt * k2v[m]
            vt[m] = v[m] + 0.5 * dt * k2a[m]
        k3v[:] = vt
        _accel(qt, vt, refs[k, 1], mu, gm, kj, cj, wc, cab[:nc], par, mass, rhs, grad, tension,
               k3a, piv)
        for m in range(n):
            qt[m] = q[m] + dt * k3v[m]
            vt[m] = v[m] + dt * k3a[m]
        k4v[:] = vt
        _accel(qt, vt, refs[k, 2], mu, gm, kj, cj, wc, cab[:nc], par, mass, rhs, grad, tension,
               k4a, piv)
        for m in range(n):
            q[m] += dt / 6.0 * (k1v[m] + 2.0 * k2v[m] + 2.0 * k3v[m] + k4v[m])
            v[m] += dt / 6.0 * (k1a[m] + 2.0 * k2a[m] + 2.0 * k3a[m] + k4a[m])
        if not servo:
            q[0] = refs[k, 2, 0]
            v[0] = refs[k, 2, 1]
        if not (np.isfinite(q).all() and np.isfinite(v).all()):
            status = STATUS_NOT_FINITE
            break
        done = k + 1
        if done % out_every == 0:
            qs[done // out_every] = q
            vs[done // out_every] = v
    stats = np.array([done, 0, 0], dtype=np.int64)
    return qs, vs, status, stats


@njit(cache=True)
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
    piv = np.empty(n, dtype=np.int64)
    a = np.empty(n)
    com_acc = np.empty((nseg, 2))
    for k in range(nt):
        q = qs[k]
        v = vs[k]
        _accel(q, v, refs[k], mu, gm, kj, cj, wc, cab[:nc], par, mass, rhs, grad, tension, a,
               piv)
        accs[k] = a
        dynamics(q, v, refs[k], mu, gm, kj, cj, wc, cab[:nc], par, mass, rhs, grad, tension)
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


@njit(cache=True)
def energy(q, v, mu, gm, kj, cj, wc, cab, par):
    """Kinetic + bending + cable + gravity energy [J] (the hub's own inertia included)."""
    n = q.shape[0]
    nseg = n - 1
    nc = cab.shape[0]
    mass = np.empty((n, n))
    rhs = np.empty(n)
    grad = np.zeros((max(nc, 1), nseg))
    tension = np.zeros(max(nc, 1))
    zero = np.zeros(3)
    dynamics(q, v, zero, mu, gm, kj, cj, wc, cab[:nc], par, mass, rhs, grad, tension)
    e = 0.0
    for i in range(n):
        for j in range(n):
            e += 0.5 * v[i] * mass[i, j] * v[j]
    for j in range(nseg):
        theta = q[1 + j] - (q[j] if j > 0 else 0.0)
        e += 0.5 * kj[j] * theta * theta
    for c in range(nc):
        px = 0.0
        py = 0.0
        for i in range(nseg):
            px += wc[c, i] * np.cos(q[1 + i])
            py += wc[c, i] * np.sin(q[1 + i])
        stretch = np.sqrt(px * px + (py - cab[c, 0]) ** 2) - cab[c, 2]
        if stretch > 0.0:
            e += 0.5 * cab[c, 1] * stretch * stretch
    for i in range(nseg):
        e += par[P_GRAVITY] * gm[i] * np.sin(q[0] + q[1 + i])
    return e
