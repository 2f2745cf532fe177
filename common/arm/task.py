"""Task quantities of the rendezvous problem and their Jacobians (thesis 4.2–4.3).

With ``ae`` the approach axis (third column of the end-effector rotation),
``ad = [0, 0, -1]`` and ``r = sqrt(aex² + aey²)``:

- ``z``: end-effector height, ``dz/dq = Jz`` (4.14);
- ``φ = atan2(r, −aez)``: angle between ``ae`` and ``ad``,
  ``dφ/dq = adᵀ S(ae) Jo / r`` (4.20);
- ``θ = atan2(aey, aex)``: heading of ``ae``'s floor projection,
  ``dθ/dq = adᵀ S(ae) S(ae) Jo / r²`` (4.29);
- ``J_zφ = [Jz; dφ/dq]`` (4.21) and ``J1 = [Jp; Jz; dφ/dq; dθ/dq]`` (4.30);
- the Lagrange constraints ``g1 = ze − zd`` and ``g2 = adᵀ ae − cos φd`` with
  ``dg1/dq = Jz`` (4.14) and ``dg2/dq = −adᵀ S(ae) Jo`` (4.18).

Every Jacobian here is with respect to the active joints and is checked against
finite differences by one generic test (``tests/test_task.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.arm.model import ArmModel

__all__ = [
    "AD",
    "TASKS",
    "TaskState",
    "TaskTarget",
    "task_state",
    "wrap_angle",
]

AD = np.array([0.0, 0.0, -1.0])
"""The desired approach direction ``ad`` (straight down)."""


def wrap_angle(a):
    """Wrap angles to (−π, π].

    Args:
        a: an angle or an array of angles (rad).

    Returns:
        The same angles (rad), wrapped; a float for a float.
    """
    if isinstance(a, float | int):
        w = math.remainder(a, 2.0 * math.pi)
        return math.pi if w <= -math.pi else w
    w = np.mod(np.asarray(a, float) + np.pi, 2.0 * np.pi) - np.pi
    w = np.where(w == -np.pi, np.pi, w)
    return float(w) if np.ndim(w) == 0 else w


class TaskState:
    """Everything the planners and arm laws read at one configuration.

    Attributes: ``q`` (full configuration), ``p``, ``R`` (end-effector position and
    rotation, world), ``J`` (6 × n geometric Jacobian ``[linear; angular]``), ``ae``
    (approach axis ``R[:, 2]``), ``r = sin φ``, the scalars ``z``, ``phi`` and the
    rows ``Jz``, ``Jphi``; ``theta``, ``Jtheta``, ``J_zphi``, ``J1`` are derived on
    demand.
    """

    __slots__ = ("J", "J_zphi", "Jphi", "Jz", "R", "ae", "p", "phi", "q", "r", "z")

    def __init__(self, q, p, R, J):
        self.q, self.p, self.R, self.J = q, p, R, J
        ae = R[:, 2]
        self.ae = ae
        ax, ay, az = ae.tolist()
        r = math.hypot(ax, ay)
        self.r = r
        self.z = float(p[2])
        self.phi = math.atan2(r, -az)
        # J_zφ = [Jz; Jφ] (4.21), with Jφ = adᵀ S(ae) Jo / r = (ay wx − ax wy) / r;
        # φ is not differentiable at r = 0 (its row is left zero there)
        A = np.zeros((2, J.shape[1]))
        A[0] = J[2]
        if r > 0.0:
            A[1] = (ay / r) * J[3] - (ax / r) * J[4]
        self.J_zphi = A
        self.Jz = A[0]
        self.Jphi = A[1]

    @property
    def theta(self) -> float:
        return math.atan2(self.ae[1], self.ae[0])

    @property
    def Jtheta(self) -> np.ndarray:
        """``adᵀ S(ae) S(ae) Jo / r²`` (4.29) = ``(ωz − aez (ae · ω)) / r²``."""
        if self.r == 0.0:
            return np.zeros(self.J.shape[1])
        w = self.J[3:]
        return (w[2] - self.ae[2] * (self.ae @ w)) / (self.r * self.r)

    @property
    def J1(self) -> np.ndarray:
        """``[Jp; Jz; Jφ; Jθ]`` (4.30), 5 × n, for ``x1 = [xe ye ze φ θ]``."""
        return np.vstack((self.J[:3], self.Jphi, self.Jtheta))

    @property
    def x1(self) -> np.ndarray:
        return np.array([self.p[0], self.p[1], self.p[2], self.phi, self.theta])

    @property
    def dg2(self) -> np.ndarray:
        """``d(adᵀ ae)/dq = −adᵀ S(ae) Jo`` (4.18)."""
        return -self.r * self.Jphi


@dataclass(frozen=True)
class TaskTarget:
    """The meeting configuration's task: end-effector height ``z_f`` (m) and approach
    angle ``φd`` from straight down (rad)."""

    z_f: float
    phi_d: float

    def errors(self, ts: TaskState, z_ref: float | None = None) -> tuple[float, float]:
        """``(z_ref − z, φd − φ)`` with ``z_ref = z_f`` unless given."""
        return (self.z_f if z_ref is None else z_ref) - ts.z, self.phi_d - ts.phi


def task_state(arm: ArmModel, q) -> TaskState:
    """The task quantities at a configuration.

    Args:
        arm: the arm.
        q: the full configuration (rad).

    Returns:
        The :class:`TaskState`: position (m), rotation, Jacobian, approach axis, z (m),
        φ (rad) and their Jacobian rows.
    """
    q = np.asarray(q, dtype=float)
    p, R, J = arm.kinematics(q)
    return TaskState(q, p, R, J)


def _g2(ts: TaskState) -> np.ndarray:
    return np.array([AD @ ts.ae])


# name -> (value of the task state, its Jacobian with respect to the active joints)
TASKS = {
    "z": (lambda ts: np.array([ts.z]), lambda ts: ts.Jz[None, :]),
    "phi": (lambda ts: np.array([ts.phi]), lambda ts: ts.Jphi[None, :]),
    "theta": (lambda ts: np.array([ts.theta]), lambda ts: ts.Jtheta[None, :]),
    "z_phi": (lambda ts: np.array([ts.z, ts.phi]), lambda ts: ts.J_zphi),
    "x1": (lambda ts: ts.x1, lambda ts: ts.J1),
    "position": (lambda ts: ts.p, lambda ts: ts.J[:3]),
    "approach_axis": (lambda ts: ts.ae, lambda ts: np.cross(ts.J[3:].T, ts.ae).T),
    "g2": (_g2, lambda ts: ts.dg2[None, :]),
}
"""Every task quantity with its analytic Jacobian, for the generic derivative test."""
