"""Arm control laws (thesis 4.3.1, 5.1); each maps the task state to active-joint
velocities ``q̇``. Pure functions: state in, command out.

1. ``task-space`` (4.31): ``q̇ = J1ᵀ(J1 J1ᵀ + k² I)⁻¹ (K e1 + ẋ1d)`` on ``[x, y, z, φ]``
   (the appendix's 4-row form, damping ``k² = 0.0005``);
2. ``z-nullspace`` (4.33): ``q̇ = Jz⁺(żd + kz ez) + kq (I − Jz⁺Jz)(qf − q)``;
3. ``redundancy`` (4.23): ``q̇ = J_zφ⁺ (K e_zφ + [żd, 0]) + kH (I − J_zφ⁺J_zφ) ∇H``;
4. ``joint-tracking`` (4.37): ``q̇ = q̇d + Kq (qd − q)`` along a recorded planner run.
"""

from __future__ import annotations

import numpy as np

from common.arm.task import TaskState
from common.planning.plan import dls_pinv

__all__ = [
    "law_joint_tracking",
    "law_redundancy",
    "law_task_space",
    "law_z_nullspace",
]


def law_task_space(ts: TaskState, p_f, zd: float, zdd: float, phi_d: float, K, damping: float):
    """Law 1 (4.31): the damped task-space inverse on ``[xe, ye, ze, φ]``, ``ze`` following
    ``zd(t)``.

    Args:
        ts: the task state at the current configuration.
        p_f: the planned end-effector position (m); its x and y are held.
        zd: the height reference (m); zdd: its rate (m/s).
        phi_d: the approach angle from straight down (rad).
        K: the four gains on the x, y, z and φ errors (1/s).
        damping: ``k²`` of ``J1ᵀ(J1 J1ᵀ + k² I)⁻¹`` (the thesis: 0.0005).

    Returns:
        The active joints' velocities (rad/s).
    """
    A = np.vstack((ts.J[:3], ts.Jphi))
    e = np.array((p_f[0] - ts.p[0], p_f[1] - ts.p[1], zd - ts.z, phi_d - ts.phi))
    u = np.asarray(K, float) * e
    u[2] += zdd
    return A.T @ np.linalg.solve(A @ A.T + damping * np.eye(4), u)


def law_z_nullspace(ts: TaskState, qa, qa_f, zd: float, zdd: float, k_z: float, k_q: float):
    """Law 2 (4.33): track ``zd(t)`` with ``Jz⁺``; move towards ``qf`` in the null space
    of ``Jz``.

    Args:
        ts: the task state at the current configuration.
        qa: the active joints' configuration (rad); qa_f: the planned one (rad).
        zd: the height reference (m); zdd: its rate (m/s).
        k_z: the gain on the height error (1/s); k_q: the null-space gain (1/s).

    Returns:
        The active joints' velocities (rad/s).
    """
    Jz = ts.Jz
    n2 = float(Jz @ Jz)
    Jp = Jz / n2 if n2 > 0.0 else np.zeros_like(Jz)  # pinv of a row
    null = k_q * (np.asarray(qa_f) - qa)
    return Jp * (zdd + k_z * (zd - ts.z)) + null - Jp * (Jz @ null)


def law_redundancy(
    ts: TaskState, grad_H, zd, zdd, phi_d, K, k_H, dls_threshold=0.0, dls_damping=0.0
):
    """Law 3 (4.23): the planner's null-space law run in time with ``zd(t)``.

    Args:
        ts: the task state at the current configuration.
        grad_H: ``∂H/∂q`` of the active joints (units of H per rad).
        zd: the height reference (m); zdd: its rate (m/s).
        phi_d: the approach angle (rad).
        K: the gains on the z and φ errors (1/s); k_H: the gain on ∇H.
        dls_threshold, dls_damping: the damped inverse near singularity (4.26;
            0, 0: the thesis's exact pseudo-inverse).

    Returns:
        The active joints' velocities (rad/s).
    """
    A = ts.J_zphi
    Ap = dls_pinv(A, dls_threshold, dls_damping)
    u = np.array((K[0] * (zd - ts.z) + zdd, K[1] * (phi_d - ts.phi)))
    return Ap @ u + k_H * (grad_H - Ap @ (A @ grad_H))


def law_joint_tracking(qa, qa_d, qa_dot_d, K_q: float):
    """Law 4 (4.37): ``q̇ = q̇d + Kq (qd − q)``, along a recorded planner run.

    Args:
        qa: the active joints' configuration (rad).
        qa_d: the reference configuration at this tick (rad); qa_dot_d: its rate (rad/s).
        K_q: the gain on the joint error (1/s).

    Returns:
        The active joints' velocities (rad/s).
    """
    return np.asarray(qa_dot_d) + K_q * (np.asarray(qa_d) - qa)
