"""What the meeting-point planners take and give: their parameters as frozen objects
built once from the scenario, the termination rule, and one result type.

- :class:`Termination` — ``fixed`` (the thesis's step count) or ``adaptive`` (stop at
  tolerance, capped by ``max_steps``);
- :class:`RedundancyParams`, :class:`LagrangeParams`, :class:`GlobalParams` — the gains
  of each planner, built from its own section (:mod:`common.planning.methods`);
- :class:`PlanResult` with its :class:`PlanHistory`, built by :meth:`PlanResult.at`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from common.arm.model import ArmModel
from common.arm.task import TaskState, TaskTarget
from common.core.errors import ConfigError, InfeasibleError
from common.core.registry import KERNELS, TERMINATIONS

__all__ = [
    "GlobalParams",
    "LagrangeParams",
    "Outcome",
    "PlanHistory",
    "PlanResult",
    "RedundancyParams",
    "Termination",
    "check_reachable",
    "dls_pinv",
]


@dataclass(frozen=True)
class Termination:
    """When a local planner stops: ``fixed`` runs its step count; ``adaptive`` stops
    once both constraint errors are below ``tolerance`` and the (projected) gradient is
    below ``gradient_tolerance``, or at ``max_steps``."""

    kind: str = "fixed"
    tolerance: float = 1e-6
    gradient_tolerance: float = 1e-4
    max_steps: int = 20000

    def __post_init__(self):
        if self.kind not in TERMINATIONS:
            raise ConfigError(f"termination must be one of {TERMINATIONS}, got {self.kind!r}")

    @property
    def adaptive(self) -> bool:
        return self.kind == "adaptive"

    def cap(self, steps: int) -> int:
        """The iteration cap for a planner whose fixed step count is ``steps``."""
        return self.max_steps if self.adaptive else steps

    def exhausted(self) -> str:
        """The reason given when the cap is reached."""
        return "max-steps" if self.adaptive else "steps"


@dataclass(frozen=True)
class RedundancyParams:
    """The null-space iteration (4.24)–(4.26): gains ``K`` on the z and φ errors (1/s),
    ``k_H`` on the gradient of H, step ``alpha``, the fixed ``steps``, damped least
    squares below the smallest singular value ``dls_threshold`` (up to ``dls_damping``),
    and the ``kernel`` (``auto`` | ``numpy`` | ``compiled``)."""

    K: tuple = (2.0, 2.0)
    k_H: float = 2.0
    alpha: float = 0.01
    steps: int = 1800
    dls_threshold: float = 0.0
    dls_damping: float = 0.0
    kernel: str = "auto"

    def __post_init__(self):
        if self.alpha <= 0 or self.steps < 1:
            raise ConfigError("planner alpha must be > 0 and steps >= 1")
        if self.kernel not in KERNELS:
            raise ConfigError(
                f"planner kernel must be auto, numpy or compiled; got {self.kernel!r}"
            )

    def replace(self, **changes) -> RedundancyParams:
        return replace(self, **changes)


@dataclass(frozen=True)
class LagrangeParams:
    """Lagrange multipliers (4.11)–(4.12), Appendix A.1."""

    alpha: float = 0.03
    iterations: int = 3000
    lambda0: tuple = (0.1, -0.1)
    k_z: float = 1.0
    k_a: float = 1.0
    k_a_small_phi: float = 7.0
    small_phi: float = 0.1
    settle_window: float = 0.05

    def __post_init__(self):
        if len(self.lambda0) != 2:
            raise ConfigError("planner.lagrange.lambda0 needs 2 values")


@dataclass(frozen=True)
class GlobalParams:
    """Multi-start SLSQP: ``starts`` seeded random starts, within joint limits or not."""

    starts: int = 16
    seed: int = 0
    joint_limits: bool = True
    max_iterations: int = 200
    local: str = "redundancy"

    def __post_init__(self):
        if self.starts < 0:
            raise ConfigError("planner.global.starts must be >= 0")


@dataclass
class PlanHistory:
    """Per-iteration record of a planner run.

    ``q[i]`` is the full configuration *before* update ``i`` (``q[-1]`` the final one);
    ``qdot[i]`` the full joint velocity applied at update ``i`` (the planner's
    ``q̇``; with ``α = dt`` this is the joint trajectory that arm law 4 tracks);
    ``H``, ``z_error``, ``phi_error`` are evaluated at ``q[i]``.
    """

    q: np.ndarray
    qdot: np.ndarray
    H: np.ndarray
    z_error: np.ndarray
    phi_error: np.ndarray
    extra: dict = field(default_factory=dict)


class Outcome(NamedTuple):
    """How a planner run ended."""

    iterations: int
    converged: bool
    reason: str
    elapsed_s: float


@dataclass
class PlanResult:
    """The meeting configuration found by a planner and how it was found."""

    method: str
    q_f: np.ndarray
    p_f: np.ndarray
    R_f: np.ndarray
    H: float
    z_error: float
    phi_error: float
    iterations: int
    converged: bool
    reason: str
    elapsed_s: float
    history: PlanHistory | None = None
    info: dict = field(default_factory=dict)

    @classmethod
    def at(cls, method: str, ts: TaskState, H: float, target: TaskTarget, end: Outcome,
           history: PlanHistory | None = None, info: dict | None = None) -> PlanResult:  # fmt: skip
        """The result at the final task state ``ts``, its errors against ``target``."""
        ez, ephi = target.errors(ts)
        return cls(
            method, ts.q, ts.p, ts.R, float(H), float(ez), float(ephi), end.iterations,
            end.converged, end.reason, end.elapsed_s, history, info or {},
        )  # fmt: skip

    @property
    def a_f(self) -> np.ndarray:
        return self.R_f[:, 2]

    @property
    def base_goal(self) -> np.ndarray:
        """The mobile base's goal pose ``[pfx, pfy, atan2(afy, afx)]``."""
        return np.array([self.p_f[0], self.p_f[1], np.arctan2(self.a_f[1], self.a_f[0])])

    def to_dict(self) -> dict:
        d = {
            "method": self.method,
            "q_f": self.q_f.tolist(),
            "p_f": self.p_f.tolist(),
            "a_f": self.a_f.tolist(),
            "base_goal": self.base_goal.tolist(),
            "H": self.H,
            "z_error": self.z_error,
            "phi_error": self.phi_error,
            "iterations": self.iterations,
            "converged": self.converged,
            "reason": self.reason,
            "elapsed_s": self.elapsed_s,
        }
        d.update(self.info)
        return d


def dls_pinv(A: np.ndarray, threshold: float = 0.0, damping: float = 0.0) -> np.ndarray:
    """Right pseudo-inverse of a wide matrix, damped near singularity (4.26).

    ``Aᵀ(AAᵀ + k²I)⁻¹`` with ``k² = (1 − (σ/σ0)²) k_max²`` when the smallest singular
    value ``σ`` is below ``σ0 = threshold`` (no damping, the exact pseudo-inverse,
    otherwise). ``threshold = 0`` gives the thesis's undamped inverse.

    Args:
        A: a wide matrix (rows ≤ columns).
        threshold: ``σ0``; damping: ``k_max`` (A's units).

    Returns:
        The right pseudo-inverse (columns × rows).

    Raises:
        numpy.linalg.LinAlgError: undamped and singular.
    """
    G = A @ A.T
    if A.shape[0] == 2:  # the planners' case: closed form, no LAPACK call
        (a, b), (_, c) = G.tolist()
        if threshold > 0.0 and damping > 0.0:
            smin2 = 0.5 * (a + c) - math.sqrt(0.25 * (a - c) ** 2 + b * b)
            t2 = threshold * threshold
            if smin2 < t2:
                k2 = (1.0 - max(smin2, 0.0) / t2) * damping * damping
                a, c = a + k2, c + k2
        det = a * c - b * b
        if det == 0.0 or not math.isfinite(det):
            raise np.linalg.LinAlgError("singular task Jacobian")
        return A.T @ np.array(((c / det, -b / det), (-b / det, a / det)))
    if threshold > 0.0 and damping > 0.0:
        smin2 = float(np.linalg.eigvalsh(G)[0])
        t2 = threshold * threshold
        if smin2 < t2:
            G = G + (1.0 - max(smin2, 0.0) / t2) * damping * damping * np.eye(G.shape[0])
    return np.linalg.solve(G, A).T


def _arm_reach(arm: ArmModel) -> float:
    model = arm.model
    reach = sum(
        np.linalg.norm(model.jointPlacements[j].translation) for j in range(2, model.njoints)
    )
    reach += np.linalg.norm(model.frames[arm.frame_id].placement.translation)
    return float(reach)


def check_reachable(arm: ArmModel, target: TaskTarget) -> None:
    """Reject targets no configuration can reach, before iterating.

    Args:
        arm: the arm.
        target: the meeting point's height ``z_f`` (m) and approach angle ``φd`` (rad).

    Raises:
        InfeasibleError: ``z_f`` is farther from the shoulder (the second joint's origin)
            than the chain's total length, or ``φd`` is outside [0, π].
    """
    z_f, phi_d = target.z_f, target.phi_d
    if not 0.0 <= phi_d <= np.pi:
        raise InfeasibleError(f"task.phi_d = {phi_d:.4g} rad is outside [0, π]")
    import pinocchio as pin

    pin.forwardKinematics(arm.model, arm.data, arm.q0)
    shoulder = arm.data.oMi[min(2, arm.model.njoints - 1)].translation
    reach = _arm_reach(arm)
    if abs(z_f - shoulder[2]) > reach:
        raise InfeasibleError(
            f"task.z_f = {z_f:.4g} m is out of reach: the shoulder is at z = {shoulder[2]:.3f} m "
            f"and the arm reaches at most {reach:.3f} m from it"
        )
