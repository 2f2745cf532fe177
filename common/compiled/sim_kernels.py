"""The offline scheme's compiled ticks and whole run (numba; :mod:`common.compiled.fastsim`
imports it when first needed): laws 1 and 2 after the plan
(:func:`offline_arm_tick`), the unicycle's pose regulation (4.39,
:func:`pose_regulation_tick`), and :func:`offline_run`, a compiled loop over them and the
drivers, plants and recorder's rows of :mod:`common.compiled.step_kernels`. Same
equations and order as the numpy path (:class:`~common.control.controllers.OfflineController`)."""

import math

import numba
import numpy as np

from common.compiled import toy_chain
from common.compiled.plan_kernels import mu_grad, task_rows
from common.compiled.step_kernels import (
    clip_abs,
    full_qdot,
    kinematics_tick,
    online_run,
    plants_tick,
    record_row,
    task_space_tick,
    wrap_angle,
)

_njit = numba.njit(cache=True, fastmath=False, nogil=True)


@_njit
def _sincos_over(gm):
    if abs(gm) < 1e-6:
        return 1.0 - (2.0 / 3.0) * gm * gm
    return math.sin(gm) * math.cos(gm) / gm


@_njit
def offline_arm_tick(q, chain, law, zd, zdd, g, qa_f, p_f, bg):
    """One tick of the offline arm (OfflineController.arm_step, laws 1 and 2) at full
    ``q``: law 1 (task space, towards the plan's ``p_f``) or law 2 (4.33: ``Jz⁺ (żd + kz
    ez) + kq (I − Jz⁺Jz)(qf − q)``); ``bg`` the base gains of :func:`offline_run`.
    Returns ``(ok, q̇ (active joints), H)``."""
    idx = chain[3]
    n = idx.size
    J, p, R, grad = kinematics_tick(q, chain)
    ax, ay, az = R[0, 2], R[1, 2], R[2, 2]
    r = math.hypot(ax, ay)
    z, phi = p[2], math.atan2(r, -az)
    mu = mu_grad(J, grad)
    if law == 1:
        _, A1 = task_rows(J, ax, ay, r)
        ok, qd = task_space_tick(J, A1, p, z, phi, p_f[0], p_f[1], zd, zdd, g)
        return ok and mu >= 0.0, qd, mu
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
    return mu >= 0.0, qd, mu


@_njit
def pose_regulation_tick(pose, goal, atan_prev, arrived, bg):
    """The unicycle's pose regulation (4.39) one tick (PoseRegulator.step): ``|ω|``
    saturated, latched at the goal. Returns ``(v, ω, atan_prev, arrived)``."""
    x, y, th = pose[0], pose[1], pose[2]
    if not arrived and bg[4] > 0.0:
        near = math.hypot(x - goal[0], y - goal[1]) < bg[4]
        arrived = near and abs(wrap_angle(th - goal[2])) < bg[5]
    if arrived:
        return 0.0, 0.0, atan_prev, True
    ex, ey = x - goal[0], y - goal[1]
    rho = math.hypot(ex, ey)
    a = atan_prev + wrap_angle(math.atan2(ey, ex) - atan_prev)
    gm = a - th + math.pi
    delta = gm + th - goal[2]
    v = bg[0] * rho * math.cos(gm)
    w = clip_abs(bg[1] * gm + bg[0] * _sincos_over(gm) * (gm + bg[2] * delta), bg[3])
    return v, w, a, False


@_njit
def offline_run(q0, pose0, chain, zref, g, flags, drivers, bounds, target, out):
    """The whole offline run of ``n = flags[0]`` ticks, a loop over the ticks above and
    the drivers and plants of :mod:`~common.compiled.step_kernels`, into ``out`` (as
    :func:`~common.compiled.step_kernels.online_run`); ``flags = [n, law (1 task-space, 2
    z-nullspace), clamp]``; ``target = (qa_f, p_f, goal, base gains [k1, k2, k3, ω max,
    arrive_xy, arrive_heading, k_z, k_q])``. Returns ``(code, arrived, atan_prev,
    verdicts)``."""
    n_steps, law, clamp = flags[0], flags[1], flags[2] != 0
    qa_f, p_f, goal, bg = target
    zd_arr, zdd_arr = zref
    QD, H, V, W, PHASE = out[1], out[4], out[6], out[7], out[10]
    idx = chain[3]
    q = q0.copy()
    pose = pose0.copy()
    v_prev, atan_prev, arrived = 0.0, 0.0, False
    verdicts = np.zeros(6, dtype=np.int64)
    for i in range(n_steps + 1):
        if record_row(i, i == n_steps, q, pose, chain, zd_arr, g, out):
            break
        ok, qd, h = offline_arm_tick(q, chain, law, zd_arr[i], zdd_arr[i], g, qa_f, p_f, bg)
        if not ok:
            return 1, arrived, atan_prev, verdicts
        H[i] = h
        v, w, atan_prev, arrived = pose_regulation_tick(pose, goal, atan_prev, arrived, bg)
        qdot = full_qdot(qd, idx, q.size)
        QD[i], V[i], W[i], PHASE[i] = qdot, v, w, 1
        q, v_prev = plants_tick(i, q, pose, qdot, v, w, v_prev, drivers, bounds, clamp, g,
                                verdicts, out)  # fmt: skip
    return 0, arrived, atan_prev, verdicts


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
        np.zeros((n + 1, 2)),
        np.zeros(n + 1),
        np.zeros(n + 1),
    )
    g = np.ones(24)
    online_run(
        q + 0.3,
        np.zeros(3),
        chain,
        (z, z),
        g,
        np.array([n, 1, 0], dtype=np.int64),
        (np.ones(2), np.ones(4)),
        (np.zeros(2), np.ones(2)),
        out,
    )


def compile_all() -> None:
    """Compile every kernel's signature once (a fresh installation's first load), so that
    each process — the coordinator, an agent, an estimator's — finds its own ticks in the
    cache instead of compiling them on its first tick."""
    from common.compiled import step_kernels as s

    warm_up()
    q, chain = np.zeros(2) + 0.3, toy_chain()
    g, hold, pose = np.ones(24), np.zeros(3), np.zeros(3)
    s.arm_state(q, chain)
    s.online_arm_tick(q, chain, 0.0, 0.0, g, hold)
    s.online_base_tick(pose, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, True), 0.0, False, True, g)
    s.arm_driver(q, np.ones(2), 1.0)
    s.arm_integrate(q, q, 0.01, np.zeros(2), np.ones(2), True)
    s.base_driver(0.0, 0.0, 0.0, np.ones(4), 0.01)
    s.unicycle_integrate(0.0, 0.0, 0.0, 0.0, 0.0, 0.01)
    ct, cu = np.zeros(2), np.zeros((2, 2))
    s.predict_integrator(q, 0.0, 0, 1, 0.01, ct, cu)
    s.predict_unicycle(pose, 0.0, 0, 1, 0.01, ct, cu)
    bg = np.ones(8)
    offline_arm_tick(q, chain, 1, 0.0, 0.0, g, q, pose, bg)
    pose_regulation_tick(pose, pose + 1.0, 0.0, False, bg)
    n = 2
    out = tuple(np.zeros(shape) for shape in (
        (n + 1, 2), (n + 1, 2), (n + 1, 3), (n + 1, 3), n + 1, (n + 1, 3), n + 1, n + 1,
        n + 1, n + 1))  # fmt: skip
    out = (*out, np.ones(n + 1, dtype=np.int64), np.zeros((n + 1, 2)), np.zeros(n + 1),
           np.zeros(n + 1))  # fmt: skip
    offline_run(q, pose, chain, (np.zeros(n), np.zeros(n)), g,
                np.array([n, 1, 0], dtype=np.int64), (np.ones(2), np.ones(4)),
                (np.zeros(2), np.ones(2)), (q, pose[:2], pose, bg), out)  # fmt: skip
