"""The numba-compiled online run of :mod:`common.compiled.fastsim` (imported only when first
needed; top-level functions so that numba's on-disk cache works). Same equations and
order as the numpy path: :class:`~common.control.controllers.OnlineController`, the kinematic
plants of :mod:`common.sim.plant` within their ``[safety]`` limits, the
:class:`~common.sim.recorder.Recorder`."""

import math

import numba
import numpy as np

from common.compiled.plan_kernels import kin, mu_grad, task_rows, toy_chain

_njit = numba.njit(cache=True, fastmath=False, nogil=True)

# gains: indices into the packed array (see fastsim.pack)
(
    PHI_D,
    KZ,
    KO,
    KH,
    B,
    KY,
    KTH,
    RMIN,
    SW_QD,
    SW_D,
    TK0,
    TK1,
    TK2,
    TK3,
    TDAMP,
    VMAX,
    OMAX,
    DT,
    ZF,
    AREF,
    SVMAX,
    SOMAX,
    SACC,
    BREF,
) = range(24)


@_njit
def _wrap(a):
    """``common.arm.task.wrap_angle`` of a float: (−π, π]."""
    two_pi = 2.0 * math.pi
    w = np.fmod(a, two_pi)  # exact; then the nearest multiple, as math.remainder
    if w > math.pi:
        w -= two_pi
    elif w < -math.pi:
        w += two_pi
    return math.pi if w <= -math.pi else w


@_njit
def _clip(x, lim):
    return min(max(x, -lim), lim)


@_njit
def _solve4(M, u):
    """``M x = u`` for a 4 × 4 ``M`` by Gaussian elimination with partial pivoting;
    False when singular."""
    A = M.copy()
    x = u.copy()
    for c in range(4):
        p = c
        for r in range(c + 1, 4):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if A[p, c] == 0.0:
            return False, x
        if p != c:
            for k in range(4):
                A[c, k], A[p, k] = A[p, k], A[c, k]
            x[c], x[p] = x[p], x[c]
        for r in range(c + 1, 4):
            f = A[r, c] / A[c, c]
            for k in range(c, 4):
                A[r, k] -= f * A[c, k]
            x[r] -= f * x[c]
    for c in range(3, -1, -1):
        s = x[c]
        for k in range(c + 1, 4):
            s -= A[c, k] * x[k]
        x[c] = s / A[c, c]
    return True, x


@_njit
def _task_space(J, A1, p, z, phi, hold_x, hold_y, zd, zdd, g):
    """Law 1 on ``[x, y, z, φ]`` towards the agreed point (the improved variant's
    phase 2); ``A1``: the φ row of ``J_zφ``."""
    n = J.shape[1]
    A = np.zeros((4, n))
    for k in range(n):
        A[0, k], A[1, k], A[2, k], A[3, k] = J[0, k], J[1, k], J[2, k], A1[k]
    u = np.array(
        (
            g[TK0] * (hold_x - p[0]),
            g[TK1] * (hold_y - p[1]),
            g[TK2] * (zd - z) + zdd,
            g[TK3] * (g[PHI_D] - phi),
        )
    )
    M = A @ A.T
    for k in range(4):
        M[k, k] += g[TDAMP]
    ok, x = _solve4(M, u)
    return ok, A.T @ x


@_njit
def _redundancy(A0, A1, grad, z, phi, zd, zdd, g):
    """Law 3 (4.23) with the undamped 2 × n pseudo-inverse."""
    n = A0.size
    a = b = c = 0.0
    for k in range(n):
        a += A0[k] * A0[k]
        b += A0[k] * A1[k]
        c += A1[k] * A1[k]
    det = a * c - b * b
    qd = np.zeros(n)
    if det == 0.0 or not math.isfinite(det):
        return False, qd
    i00, i01, i11 = c / det, -b / det, a / det
    u0, u1 = g[KZ] * (zd - z) + zdd, g[KO] * (g[PHI_D] - phi)
    Ag0 = Ag1 = 0.0
    for k in range(n):
        Ag0 += A0[k] * grad[k]
        Ag1 += A1[k] * grad[k]
    for k in range(n):
        ap0 = A0[k] * i00 + A1[k] * i01
        ap1 = A0[k] * i01 + A1[k] * i11
        qd[k] = (ap0 * u0 + ap1 * u1) + g[KH] * (grad[k] - (ap0 * Ag0 + ap1 * Ag1))
    return True, qd


@_njit
def _arm_safety(qdot, qdot_max, refuse):
    """:meth:`common.sim.plant.ArmLimits.check`."""
    worst = 0.0
    finite = True
    for k in range(qdot.size):
        if not math.isfinite(qdot[k]):
            finite = False
        worst = max(worst, abs(qdot[k]) / qdot_max[k])
    if not finite or worst > refuse:
        return np.zeros_like(qdot)
    if worst > 1.0:
        out = qdot.copy()
        for k in range(qdot.size):
            out[k] = min(max(qdot[k], -qdot_max[k]), qdot_max[k])
        return out
    return qdot


@_njit
def _base_safety(v, w, v_prev, g):
    """:meth:`common.sim.plant.BaseLimits.check`."""
    ratio = max(abs(v) / g[SVMAX], abs(w) / g[SOMAX])
    if not (math.isfinite(v) and math.isfinite(w)) or ratio > g[BREF]:
        return 0.0, 0.0
    v = min(max(v, -g[SVMAX]), g[SVMAX])
    w = min(max(w, -g[SOMAX]), g[SOMAX])
    acc = g[SACC] * g[DT]
    if g[SACC] > 0.0 and abs(v - v_prev) > acc:
        v = v_prev + math.copysign(acc, v - v_prev)
    return v, w


@_njit
def _advance(q, qdot, x, y, th, v, w, v_applied, qdot_max, bounds, clamp, g):
    """Both kinematic plants one tick on, within their drivers' limits
    (:class:`~common.sim.plant.SimulatedArm`, :class:`~common.sim.plant.SimulatedBase`)."""
    qdot = _arm_safety(qdot, qdot_max, g[AREF])
    q = q + qdot * g[DT]
    if clamp:
        for k in range(q.size):
            q[k] = min(max(q[k], bounds[0][k]), bounds[1][k])
    va, wa = _base_safety(v, w, v_applied, g)
    h = th + 0.5 * wa * g[DT]
    return q, x + va * math.cos(h) * g[DT], y + va * math.sin(h) * g[DT], th + wa * g[DT], va


@_njit
def _online_base(x, y, th, ee, theta_d_prev, switched, improved, g):
    """:meth:`~common.control.controllers.OnlineController.base_step` without the switch test:
    ``ee = (px, py, θ, vx, vy, θ̇d, commanded)``; returns ``(v, ω, θd)``."""
    px, py, theta, vx, vy, theta_dot, commanded = ee
    td = theta_d_prev + _wrap(theta - theta_d_prev)
    if commanded:
        theta_d = td
    else:
        theta_d = theta_d_prev if improved else 0.0
    c, s = math.cos(th), math.sin(th)
    ux = vx + g[KY] * (px - (x + g[B] * c))
    uy = vy + g[KY] * (py - (y + g[B] * s))
    v, w = c * ux + s * uy, (-s * ux + c * uy) / g[B]
    if switched:
        tdd = theta_dot if commanded else 0.0
        if not improved:
            v, w = 0.0, tdd + g[KTH] * (theta_d - th)
        elif commanded:
            v, w = 0.0, tdd + g[KTH] * (_wrap(theta_d - th) - 0.0)
        else:
            v, w = 0.0, 0.0
    return _clip(v, g[VMAX]), _clip(w, g[OMAX]), theta_d


@_njit
def _ee_rates(J, qd, ax, ay, az, r):
    """What the arm tells the base of its motion (EndEffectorInfo): ``Jp q̇`` in xy, θ̇d
    = Jθ q̇ (4.29: ``(ωz − aez (ae · ω)) / r²``, zero at r = 0) and ‖q̇‖."""
    vx = vy = theta_dot = nrm2 = 0.0
    for k in range(qd.size):
        vx += J[0, k] * qd[k]
        vy += J[1, k] * qd[k]
        nrm2 += qd[k] * qd[k]
    if r != 0.0:
        for k in range(qd.size):
            aw = ax * J[3, k] + ay * J[4, k] + az * J[5, k]
            theta_dot += ((J[5, k] - az * aw) / (r * r)) * qd[k]
    return vx, vy, theta_dot, math.sqrt(nrm2)


@_njit
def _record_state(i, q, pose, p, R, out, zref, g, last):
    Q, PE, AE, BASE, ZE, PHE = out[0], out[2], out[3], out[5], out[8], out[9]
    ax, ay, az = R[0, 2], R[1, 2], R[2, 2]
    r = math.hypot(ax, ay)
    z, phi = p[2], math.atan2(r, -az)
    Q[i] = q
    for k in range(3):
        PE[i, k] = p[k]
        BASE[i, k] = pose[k]
    AE[i, 0], AE[i, 1], AE[i, 2] = ax, ay, az
    ZE[i] = (g[ZF] if last else zref[0][i]) - z
    PHE[i] = g[PHI_D] - phi
    return ax, ay, az, r, z, phi


@_njit
def online_run(q0, pose0, chain, zref, g, flags, qdot_max, bounds, out):
    """The whole online run of ``n = flags[0]`` ticks into ``out = (Q, QD, PE, AE, H,
    BASE, V, W, ZE, PHE, PHASE)``; returns ``(code, switch tick or −1, hold x, hold y,
    θd)``: code 0 done, 1 a singular task Jacobian (the caller re-runs the numpy path,
    which raises as it does)."""
    placements, axes, ee, idx = chain
    n_steps, improved, clamp = flags[0], flags[1] != 0, flags[2] != 0
    zd_arr, zdd_arr = zref
    QD, H, V, W, PHASE = out[1], out[4], out[6], out[7], out[10]
    n = idx.size
    q = q0.copy()
    x, y, th = pose0[0], pose0[1], pose0[2]
    v_applied = 0.0
    J = np.zeros((6, n))
    p = np.zeros(3)
    R = np.zeros((3, 3))
    grad = np.zeros(n)
    switched, k_switch, hold_x, hold_y, theta_d_prev = False, -1, 0.0, 0.0, 0.0
    pose = np.zeros(3)
    for i in range(n_steps + 1):
        pose[0], pose[1], pose[2] = x, y, th
        kin(q, placements, axes, ee, idx, J, p, R)
        ax, ay, az, r, z, phi = _record_state(i, q, pose, p, R, out, zref, g, i == n_steps)
        mu = mu_grad(J, grad)
        if i == n_steps:
            H[i] = mu
            PHASE[i] = PHASE[i - 1] if i > 0 else 1
            break
        A0, A1 = task_rows(J, ax, ay, r)
        zd, zdd = zd_arr[i], zdd_arr[i]
        if improved and switched:
            ok, qd = _task_space(J, A1, p, z, phi, hold_x, hold_y, zd, zdd, g)
        else:
            ok, qd = _redundancy(A0, A1, grad, z, phi, zd, zdd, g)
        if not ok or mu < 0.0:
            return 1, k_switch, hold_x, hold_y, theta_d_prev
        H[i] = mu
        # what the arm tells the base (EndEffectorInfo)
        vx, vy, theta_dot, nrm = _ee_rates(J, qd, ax, ay, az, r)
        px, py = p[0], p[1]
        # the base's controller (OnlineController.base_step): the switch, then the law
        dist = math.hypot(px - x - g[B] * math.cos(th), py - y - g[B] * math.sin(th))
        if not switched and nrm < g[SW_QD] and dist < g[SW_D]:
            switched, k_switch, hold_x, hold_y = True, i, px, py
        info = (px, py, math.atan2(ay, ax), vx, vy, theta_dot, r >= g[RMIN])
        v, w, theta_d_prev = _online_base(x, y, th, info, theta_d_prev, switched, improved, g)
        qdot = np.zeros(q.size)
        for k in range(n):
            qdot[idx[k]] = qd[k]
        QD[i] = qdot
        V[i], W[i], PHASE[i] = v, w, 2 if switched else 1
        # the plants, within their drivers' limits
        q, x, y, th, v_applied = _advance(
            q, qdot, x, y, th, v, w, v_applied, qdot_max, bounds, clamp, g
        )
    return 0, k_switch, hold_x, hold_y, theta_d_prev


@_njit
def _sincos_over(gm):
    if abs(gm) < 1e-6:
        return 1.0 - (2.0 / 3.0) * gm * gm
    return math.sin(gm) * math.cos(gm) / gm


@_njit
def offline_run(q0, pose0, chain, zref, g, flags, qdot_max, bounds, target, out):
    """The whole offline run (laws 1 and 2, unicycle pose regulation 4.39) of ``n =
    flags[0]`` ticks into ``out`` (as :func:`online_run`); ``flags = [n, law (1
    task-space, 2 z-nullspace), clamp]``; ``target = (qa_f, p_f, goal, base gains [k1,
    k2, k3, ω max, arrive_xy, arrive_heading, k_z, k_q])``. Returns ``(code, arrived)``."""
    placements, axes, ee, idx = chain
    n_steps, law, clamp = flags[0], flags[1], flags[2] != 0
    qa_f, p_f, goal, bg = target
    zd_arr, zdd_arr = zref
    QD, H, V, W, PHASE = out[1], out[4], out[6], out[7], out[10]
    n = idx.size
    q = q0.copy()
    x, y, th = pose0[0], pose0[1], pose0[2]
    v_applied, atan_prev, arrived = 0.0, 0.0, False
    J = np.zeros((6, n))
    p = np.zeros(3)
    R = np.zeros((3, 3))
    grad = np.zeros(n)
    pose = np.zeros(3)
    for i in range(n_steps + 1):
        pose[0], pose[1], pose[2] = x, y, th
        kin(q, placements, axes, ee, idx, J, p, R)
        ax, ay, _, r, z, phi = _record_state(i, q, pose, p, R, out, zref, g, i == n_steps)
        mu = mu_grad(J, grad)
        if mu < 0.0:
            return 1, arrived
        H[i] = mu
        if i == n_steps:
            PHASE[i] = PHASE[i - 1] if i > 0 else 1
            break
        zd, zdd = zd_arr[i], zdd_arr[i]
        if law == 1:
            _, A1 = task_rows(J, ax, ay, r)
            ok, qd = _task_space(J, A1, p, z, phi, p_f[0], p_f[1], zd, zdd, g)
            if not ok:
                return 1, arrived
        else:  # law 2 (4.33): Jz⁺ (żd + kz ez) + kq (I − Jz⁺Jz)(qf − q)
            n2 = 0.0
            for k in range(n):
                n2 += J[2, k] * J[2, k]
            qd = np.zeros(n)
            null = np.zeros(n)
            dot = 0.0
            for k in range(n):
                null[k] = bg[7] * (qa_f[k] - q[idx[k]])
                dot += J[2, k] * null[k]
            for k in range(n):
                jp = J[2, k] / n2 if n2 > 0.0 else 0.0
                qd[k] = jp * (zdd + bg[6] * (zd - z)) + null[k] - jp * dot
        # the base: pose regulation (4.39), |ω| saturated, latched at the goal
        if not arrived and bg[4] > 0.0:
            near = math.hypot(x - goal[0], y - goal[1]) < bg[4]
            arrived = near and abs(_wrap(th - goal[2])) < bg[5]
        if arrived:
            v, w = 0.0, 0.0
        else:
            ex, ey = x - goal[0], y - goal[1]
            rho = math.hypot(ex, ey)
            a = atan_prev + _wrap(math.atan2(ey, ex) - atan_prev)
            gm = a - th + math.pi
            delta = gm + th - goal[2]
            v = bg[0] * rho * math.cos(gm)
            w = _clip(bg[1] * gm + bg[0] * _sincos_over(gm) * (gm + bg[2] * delta), bg[3])
            atan_prev = a
        qdot = np.zeros(q.size)
        for k in range(n):
            qdot[idx[k]] = qd[k]
        QD[i] = qdot
        V[i], W[i], PHASE[i] = v, w, 1
        q, x, y, th, v_applied = _advance(
            q, qdot, x, y, th, v, w, v_applied, qdot_max, bounds, clamp, g
        )
    return 0, arrived


@_njit
def online_arm_step(q, chain, zd, zdd, g, hold):
    """One tick of the online arm (OnlineController.arm_step) at full ``q``: ``hold =
    (on, x, y)`` the agreed point once switched (improved variant). Returns ``(ok, qd
    (active), H or −1, px, py, θ, vx, vy, θ̇d, ‖q̇‖, r)``; ok False: the numpy path
    decides (singular, or JᵀJ not positive)."""
    placements, axes, ee, idx = chain
    n = idx.size
    J = np.zeros((6, n))
    p = np.zeros(3)
    R = np.zeros((3, 3))
    grad = np.zeros(n)
    kin(q, placements, axes, ee, idx, J, p, R)
    ax, ay, az = R[0, 2], R[1, 2], R[2, 2]
    r = math.hypot(ax, ay)
    z, phi = p[2], math.atan2(r, -az)
    A0, A1 = task_rows(J, ax, ay, r)
    H = -1.0
    if hold[0] != 0.0:
        ok, qd = _task_space(J, A1, p, z, phi, hold[1], hold[2], zd, zdd, g)
    else:
        H = mu_grad(J, grad)
        ok, qd = _redundancy(A0, A1, grad, z, phi, zd, zdd, g)
        ok = ok and H >= 0.0
    vx, vy, theta_dot, nrm = _ee_rates(J, qd, ax, ay, az, r)
    return (ok, qd, H, p[0], p[1], math.atan2(ay, ax), vx, vy, theta_dot, nrm, r)


def warm_up() -> None:
    """Compile (or load from the cache) the signature the simulation uses."""
    q, chain = np.zeros(2), toy_chain()
    n = 2
    z = np.zeros(n)
    out = (
        np.zeros((n + 1, 2)),
        np.zeros((n + 1, 2)),
        np.zeros((n + 1, 3)),
        np.zeros((n + 1, 3)),
        np.zeros(n + 1),
        np.zeros((n + 1, 3)),
        np.zeros(n + 1),
        np.zeros(n + 1),
        np.zeros(n + 1),
        np.zeros(n + 1),
        np.ones(n + 1, dtype=np.int64),
    )
    g = np.ones(24)
    online_run(
        q + 0.3,
        np.zeros(3),
        chain,
        (z, z),
        g,
        np.array([n, 1, 0], dtype=np.int64),
        np.ones(2),
        (np.zeros(2), np.ones(2)),
        out,
    )
