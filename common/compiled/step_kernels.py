"""Each robot's tick, compiled (numba): what every driver of the online scheme calls —
the in-process simulation tick by tick, the coordinator, the agents' kinematic plants —
and the whole online run, a compiled loop over these same functions
(:func:`online_run`). One code path, so a distributed lockstep run equals ``simulate``
bit for bit with the compiled default (``sim.compiled = true``); the numpy path
(:class:`~common.control.controllers.OnlineController`, :mod:`common.sim.plant`) stays the
readable reference, tested against these to rounding.

The ticks:

- :func:`arm_state` — the recorder's row at ``q``: end-effector position, approach axis,
  φ and H (manipulability).
- :func:`online_arm_tick` — law (4.23), or the improved variant's hold, and what the arm
  tells the base (:class:`~common.control.controllers.EndEffectorInfo`).
- :func:`online_base_tick` — the switch test and the base's law (I/O linearisation, then
  the rotation in place).
- :func:`arm_driver`, :func:`arm_integrate` — the arm's driver (``[safety]``) and the
  kinematic plant; :func:`base_driver`, :func:`unicycle_integrate` — the base's.

Top-level functions in one module, so that numba's on-disk cache (keyed by this file)
holds them together; :func:`common.compiled.fastsim.load` clears the cache when any kernel
source changed.
"""

import math

import numba
import numpy as np

from common.compiled.plan_kernels import kin, mu_grad, task_rows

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
def wrap_angle(a):
    """``common.arm.task.wrap_angle`` of a float: (−π, π]."""
    two_pi = 2.0 * math.pi
    w = np.fmod(a, two_pi)  # exact; then the nearest multiple, as math.remainder
    if w > math.pi:
        w -= two_pi
    elif w < -math.pi:
        w += two_pi
    return math.pi if w <= -math.pi else w


@_njit
def clip_abs(x, lim):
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
def task_space_tick(J, A1, p, z, phi, hold_x, hold_y, zd, zdd, g):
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
def _online_base(x, y, th, ee, theta_d_prev, switched, improved, g):
    """:meth:`~common.control.controllers.OnlineController.base_step` without the switch test:
    ``ee = (px, py, θ, vx, vy, θ̇d, commanded)``; returns ``(v, ω, θd)``."""
    px, py, theta, vx, vy, theta_dot, commanded = ee
    td = theta_d_prev + wrap_angle(theta - theta_d_prev)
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
            v, w = 0.0, tdd + g[KTH] * (wrap_angle(theta_d - th) - 0.0)
        else:
            v, w = 0.0, 0.0
    return clip_abs(v, g[VMAX]), clip_abs(w, g[OMAX]), theta_d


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


OK, CLAMPED, REFUSED = 0, 1, 2
"""A driver's verdicts (:class:`common.sim.plant._Verdicts`)."""


@_njit
def kinematics_tick(q, chain):
    """``(J, p, R, a buffer for H's gradient)`` at full ``q``."""
    placements, axes, ee, idx = chain
    n = idx.size
    J = np.zeros((6, n))
    p = np.zeros(3)
    R = np.zeros((3, 3))
    kin(q, placements, axes, ee, idx, J, p, R)
    return J, p, R, np.zeros(n)


@_njit
def arm_state(q, chain):
    """The recorder's row at full ``q``: ``(p (3), aₑ (3), φ, H)`` — H the manipulability,
    −1 where ``J Jᵀ`` is not positive."""
    J, p, R, grad = kinematics_tick(q, chain)
    ae = np.array((R[0, 2], R[1, 2], R[2, 2]))
    phi = math.atan2(math.hypot(ae[0], ae[1]), -ae[2])
    return p, ae, phi, mu_grad(J, grad)


@_njit
def online_arm_tick(q, chain, zd, zdd, g, hold):
    """One tick of the online arm (OnlineController.arm_step) at full ``q``: ``hold =
    (on, x, y)`` the agreed point once switched (improved variant). Returns ``(ok, q̇
    (active joints), H, px, py, θ, vx, vy, θ̇d, ‖q̇‖, r)``; ok False: singular (the task
    Jacobian, or ``J Jᵀ`` not positive) — the caller decides."""
    J, p, R, grad = kinematics_tick(q, chain)
    ax, ay, az = R[0, 2], R[1, 2], R[2, 2]
    r = math.hypot(ax, ay)
    z, phi = p[2], math.atan2(r, -az)
    A0, A1 = task_rows(J, ax, ay, r)
    H = mu_grad(J, grad)
    if hold[0] != 0.0:
        ok, qd = task_space_tick(J, A1, p, z, phi, hold[1], hold[2], zd, zdd, g)
    else:
        ok, qd = _redundancy(A0, A1, grad, z, phi, zd, zdd, g)
    ok = ok and H >= 0.0
    vx, vy, theta_dot, nrm = _ee_rates(J, qd, ax, ay, az, r)
    return (ok, qd, H, p[0], p[1], math.atan2(ay, ax), vx, vy, theta_dot, nrm, r)


@_njit
def online_base_tick(pose, ee, theta_d_prev, switched, improved, g):
    """The online base's tick (OnlineController.base_step) at ``pose = (x, y, θ)`` from
    ``ee = (px, py, θ, vx, vy, θ̇d, ‖q̇‖, commanded)``: ``(v, ω, θd, switched)`` — the
    switch latched once ``‖q̇‖`` and the distance to the point ahead are both small."""
    x, y, th = pose[0], pose[1], pose[2]
    px, py, theta, vx, vy, theta_dot, nrm, commanded = ee
    if not switched:
        dist = math.hypot(px - x - g[B] * math.cos(th), py - y - g[B] * math.sin(th))
        switched = nrm < g[SW_QD] and dist < g[SW_D]
    info = (px, py, theta, vx, vy, theta_dot, commanded)
    v, w, theta_d = _online_base(x, y, th, info, theta_d_prev, switched, improved, g)
    return v, w, theta_d, switched


@_njit
def arm_driver(qdot, qdot_max, refuse):
    """What the arm's driver lets through (:meth:`common.sim.plant.ArmLimits.check`):
    ``(q̇ applied, verdict)`` — clamped to ``qdot_max``, zero beyond ``refuse`` × it."""
    worst = 0.0
    finite = True
    for k in range(qdot.size):
        if not math.isfinite(qdot[k]):
            finite = False
        worst = max(worst, abs(qdot[k]) / qdot_max[k])
    if not finite or worst > refuse:
        return np.zeros_like(qdot), REFUSED
    if worst > 1.0:
        out = qdot.copy()
        for k in range(qdot.size):
            out[k] = min(max(qdot[k], -qdot_max[k]), qdot_max[k])
        return out, CLAMPED
    return qdot.copy(), OK


@_njit
def arm_integrate(q, qdot, dt, lower, upper, clamp):
    """The kinematic arm one tick on: ``q + q̇ dt``, clamped to ``[lower, upper]``."""
    out = q + qdot * dt
    if clamp:
        for k in range(out.size):
            out[k] = min(max(out[k], lower[k]), upper[k])
    return out


@_njit
def base_driver(v, w, v_prev, limits, dt):
    """What the base's driver lets through (:meth:`common.sim.plant.BaseLimits.check`),
    ``limits = (v max, ω max, accel max, refuse factor)``: ``(v, ω, verdict)``."""
    v_max, w_max, accel, refuse = limits[0], limits[1], limits[2], limits[3]
    ratio = max(abs(v) / v_max, abs(w) / w_max)
    if not (math.isfinite(v) and math.isfinite(w)) or ratio > refuse:
        return 0.0, 0.0, REFUSED
    clamped = ratio > 1.0
    v = min(max(v, -v_max), v_max)
    w = min(max(w, -w_max), w_max)
    if accel > 0.0 and abs(v - v_prev) > accel * dt:
        v = v_prev + math.copysign(accel * dt, v - v_prev)
        clamped = True
    return v, w, CLAMPED if clamped else OK


@_njit
def unicycle_integrate(x, y, th, v, w, dt):
    """The unicycle one tick on, at the midpoint heading
    (:class:`~common.base.unicycle.Unicycle`)."""
    h = th + 0.5 * w * dt
    return x + v * math.cos(h) * dt, y + v * math.sin(h) * dt, th + w * dt


@_njit
def record_row(i, last, q, pose, chain, zd, g, out) -> bool:
    """Row ``i`` of a whole run's states (``out``'s Q, PE, AE, BASE, ZE, PHE), as the
    recorder writes it; the last row also gets H and the phase. Returns ``last``."""
    p, ae, phi, mu = arm_state(q, chain)
    out[0][i], out[2][i], out[3][i], out[5][i] = q, p, ae, pose
    out[8][i] = (g[ZF] if last else zd[i]) - p[2]
    out[9][i] = g[PHI_D] - phi
    if last:
        out[4][i] = mu
        out[10][i] = out[10][i - 1] if i > 0 else 1
    return last


@_njit
def full_qdot(qd, idx, nq):
    """The active joints' ``qd`` as a full ``nq`` vector (zero elsewhere)."""
    qdot = np.zeros(nq)
    for k in range(idx.size):
        qdot[idx[k]] = qd[k]
    return qdot


@_njit
def plants_tick(i, q, pose, qdot, v, w, v_prev, drivers, bounds, clamp, g, verdicts, out):
    """Tick ``i`` of a whole run's plants: both drivers' verdicts counted, what they let
    through recorded (``out``'s QDA, VA, WA), the kinematic plants a tick on (``pose``
    in place). Returns ``(q, v applied)``."""
    qdot_max, base_limits = drivers
    dt = g[DT]
    qa, verdict = arm_driver(qdot, qdot_max, g[AREF])
    verdicts[verdict] += 1
    va, wa, verdict = base_driver(v, w, v_prev, base_limits, dt)
    verdicts[3 + verdict] += 1
    out[11][i], out[12][i], out[13][i] = qa, va, wa
    pose[0], pose[1], pose[2] = unicycle_integrate(pose[0], pose[1], pose[2], va, wa, dt)
    return arm_integrate(q, qa, dt, bounds[0], bounds[1], clamp), va


@_njit
def _hold(improved, switched, hx, hy):
    out = np.zeros(3)
    if improved and switched:
        out[0], out[1], out[2] = 1.0, hx, hy
    return out


@_njit
def online_run(q0, pose0, chain, zref, g, flags, drivers, bounds, out):
    """The whole online run of ``n = flags[0]`` ticks, a loop over the ticks above, into
    ``out = (Q, QD, PE, AE, H, BASE, V, W, ZE, PHE, PHASE, QDA, VA, WA)``; ``drivers =
    (q̇ max, base limits)``. Returns ``(code, switch tick or −1, hold x, hold y, θd,
    verdicts [arm ok, clamped, refused, base ok, clamped, refused])``: code 0 done, 1 a
    singular tick (the caller runs the ticks one by one, which decides as they do)."""
    n_steps, improved, clamp = flags[0], flags[1] != 0, flags[2] != 0
    zd_arr, zdd_arr = zref
    QD, H, V, W, PHASE = out[1], out[4], out[6], out[7], out[10]
    idx = chain[3]
    q = q0.copy()
    pose = pose0.copy()
    v_prev = 0.0
    switched, k_switch, hold_x, hold_y, theta_d = False, -1, 0.0, 0.0, 0.0
    verdicts = np.zeros(6, dtype=np.int64)
    for i in range(n_steps + 1):
        if record_row(i, i == n_steps, q, pose, chain, zd_arr, g, out):
            break
        hold = _hold(improved, switched, hold_x, hold_y)
        ok, qd, h, px, py, th, vx, vy, tdot, nrm, r = online_arm_tick(
            q, chain, zd_arr[i], zdd_arr[i], g, hold
        )
        if not ok:
            return 1, k_switch, hold_x, hold_y, theta_d, verdicts
        H[i] = h
        ee = (px, py, th, vx, vy, tdot, nrm, r >= g[RMIN])
        v, w, theta_d, now = online_base_tick(pose, ee, theta_d, switched, improved, g)
        if now and not switched:
            switched, k_switch, hold_x, hold_y = True, i, px, py
        qdot = full_qdot(qd, idx, q.size)
        QD[i], V[i], W[i], PHASE[i] = qdot, v, w, 2 if switched else 1
        q, v_prev = plants_tick(i, q, pose, qdot, v, w, v_prev, drivers, bounds, clamp, g,
                                verdicts, out)  # fmt: skip
    return 0, k_switch, hold_x, hold_y, theta_d, verdicts


@_njit
def _control_at(ct, t):
    """The index of the control in force at ``t`` (−1: none yet), as
    ``common.control.estimation._Controls.at``."""
    return np.searchsorted(ct, t + 1e-12, side="right") - 1


@_njit
def predict_integrator(x, t0, k0, k1, dt, ct, cu):
    """The integrator's state ``x`` (at step ``k0`` after ``t0``) predicted to step
    ``k1`` under the controls ``cu`` starting at times ``ct``: ``x + u dt`` a step at a
    time (the estimators' prediction through the delay,
    :class:`common.control.estimation.IntegratorKF`)."""
    zero = np.zeros(x.size)
    for k in range(k0, k1):
        i = _control_at(ct, t0 + k * dt)
        x = x + (cu[i] if i >= 0 else zero) * dt
    return x


@_njit
def predict_unicycle(x, t0, k0, k1, dt, ct, cu):
    """The unicycle's pose predicted as :func:`predict_integrator`, under ``(v, ω)``
    controls (:class:`common.control.estimation.UnicycleEKF`)."""
    x = x.copy()
    for k in range(k0, k1):
        i = _control_at(ct, t0 + k * dt)
        v, w = (cu[i, 0], cu[i, 1]) if i >= 0 else (0.0, 0.0)
        x[0], x[1], x[2] = unicycle_integrate(x[0], x[1], x[2], v, w, dt)
    return x
