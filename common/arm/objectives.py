"""Objectives ``H(q)`` maximised on the constraint set (thesis 4.1.3, SPEC 2).

Each objective gives its value and its gradient with respect to the active joints,
either **exact** (from the closed-form derivative of the geometric Jacobian, see
:meth:`ArmModel.jacobian_derivative`) or by the thesis's forward differences
(``gradH.m``, step ``h = 0.002``), selected by ``gradient="exact" |
"finite-difference"``.

Variants:

- ``manipulability``: ``μ = sqrt(det(JᵀJ))`` for n < 6, ``sqrt(det(JJᵀ))`` for n ≥ 6 (4.5);
- ``joint-limit-barrier``: ``μ − Σ b(min(qM − q, q − qm))``, ``b(s) = k/s`` for
  ``s < ε``, else 0 (4.6);
- ``joint-limit-penalty``: ``μ − kJ·Σ (qM − qm)/((qM − q)(q − qm))``;
- ``obstacle-barrier``: ``μ − Σ_i Σ_j b(‖o_j − p_i(q)‖)`` over the joint origins and the
  end effector ``p_i`` and obstacle centres ``o_j``;
- ``task-manipulability``: ``sqrt(det(J_zφ J_zφᵀ))``.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from common.arm.model import ArmModel
from common.arm.task import TaskState, task_state
from common.core.errors import ConfigError
from common.core.fields import NONNEG, POS, F
from common.core.registry import GRADIENTS, Table

__all__ = [
    "OBJECTIVES",
    "Barrier",
    "JointLimitBarrier",
    "JointLimitPenalty",
    "Manipulability",
    "Objective",
    "ObstacleBarrier",
    "Penalized",
    "TaskManipulability",
    "make_objective",
    "manipulability",
    "manipulability_gradient",
]


_SINGULAR_MU = 1e-6
"""Below this μ the Cholesky route loses accuracy; μ and its gradient come from the SVD."""


def _dpotrf(*args, **kw):
    """LAPACK's Cholesky factorisation (scipy's), imported on the first call: scipy.linalg
    costs 0.4–0.6 s at import, which every process paid at start-up, also those (the CLI's
    errors, the agents' start) that never evaluate an objective."""
    _bind_lapack()
    return _dpotrf(*args, **kw)


def _dpotrs(*args, **kw):
    """LAPACK's Cholesky solve (scipy's), imported on the first call (:func:`_dpotrf`)."""
    _bind_lapack()
    return _dpotrs(*args, **kw)


def _bind_lapack() -> None:
    global _dpotrf, _dpotrs
    from scipy.linalg.lapack import dpotrf, dpotrs

    _dpotrf, _dpotrs = dpotrf, dpotrs


def _gram_cholesky(J: np.ndarray):
    """Cholesky factor of ``JᵀJ`` (n < m) or ``JJᵀ`` and μ = Π diag, or None near singular."""
    G = J.T @ J if J.shape[1] < J.shape[0] else J @ J.T
    c, info = _dpotrf(G, lower=1)
    if info != 0:
        return None
    mu = math.prod(c.diagonal().tolist())  # sqrt(det G) = Π diag(chol)
    return (mu, c) if mu > _SINGULAR_MU else None


def manipulability(J: np.ndarray) -> float:
    """The manipulability μ (4.5).

    Args:
        J: a Jacobian (rows × joints).

    Returns:
        ``sqrt(det(JᵀJ))`` if J has fewer columns than rows, else ``sqrt(det(JJᵀ))``.
    """
    fac = _gram_cholesky(J)
    if fac is not None:
        return fac[0]
    return math.prod(np.linalg.svd(J, compute_uv=False).tolist())


def _manip_grad_svd(J: np.ndarray, dJ: np.ndarray) -> tuple[float, np.ndarray]:
    """μ and its gradient, valid at singular J: ``Σ_i (Π_{j≠i} σ_j) u_iᵀ ∂J v_i``."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    others = np.array([math.prod(np.delete(s, i).tolist()) for i in range(s.size)])
    proj = np.einsum("ri,krc,ic->ki", U, dJ, Vt)  # u_iᵀ ∂J/∂q_k v_i
    return math.prod(s.tolist()), proj @ others


def manipulability_gradient(J: np.ndarray, dJ: np.ndarray) -> tuple[float, np.ndarray]:
    """μ and its gradient ``∂μ/∂q_k = μ tr(J⁺ ∂J/∂q_k)``.

    Args:
        J: the Jacobian (rows × joints).
        dJ: its derivative tensor, ``dJ[k] = ∂J/∂q_k`` (per rad).

    Returns:
        ``(μ, ∂μ/∂q)`` (the gradient per rad, one entry per joint of J).
    """
    fac = _gram_cholesky(J)
    if fac is None:
        return _manip_grad_svd(J, dJ)
    mu, c = fac
    if J.shape[1] < J.shape[0]:
        X, _ = _dpotrs(c, J.T, lower=1)  # (JᵀJ)⁻¹Jᵀ = J⁺
    else:
        X = _dpotrs(c, J, lower=1)[0].T  # Jᵀ(JJᵀ)⁻¹ = J⁺
    return mu, mu * np.einsum("ir,kri->k", X, dJ)


def _cross_map() -> np.ndarray:
    """The fixed linear map that takes the stacked outer products ``J_i ⊗ W_i``
    (36 per column) to ``[Jv_i × Wv_i + ω_i × Wω_i; ω_i × Wv_i]`` (6 per column)."""
    eps = np.zeros((3, 3, 3))
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        eps[i, j, k], eps[i, k, j] = 1.0, -1.0
    L = np.zeros((6, 6, 6))
    L[:3, :3, :3] = eps  # Jv × Wv
    L[:3, 3:, 3:] = eps  # ω × Wω
    L[3:, 3:, :3] = eps  # ω × Wv
    return L.reshape(6, 36)


_CROSS_MAP = _cross_map()
_TAIL: dict[int, np.ndarray] = {}


def _manip_grad_chain(J: np.ndarray) -> tuple[float, np.ndarray | None]:
    """μ of a 6 × n Jacobian (n < 6) and its exact gradient in O(n), without the tensor.

    With ``W = J⁺ᵀ`` and, per column i, ``c_i = Jv_i × Wv_i + ω_i × Wω_i`` and
    ``d_i = ω_i × Wv_i``: ``∂μ/∂q_k = μ (ω_k · Σ_{i≥k} c_i − Jv_k · Σ_{i<k} d_i)``
    (the trace formula ``μ tr(J⁺ ∂J/∂q_k)`` with the chain's Jacobian derivative).
    Returns ``(μ, None)`` near a singularity (μ < 1e-6). Written for speed:
    it is the planners' inner loop.
    """
    n = J.shape[1]
    fac = _gram_cholesky(J)
    if fac is None:
        return manipulability(J), None
    det_sqrt, c = fac
    X, _ = _dpotrs(c, J.T, lower=1)  # X = G⁻¹ Jᵀ = J⁺ (n × 6)
    W = X.T
    cd = _CROSS_MAP @ (J[:, None, :] * W[None, :, :]).reshape(36, n)
    tail = _TAIL.get(n)
    if tail is None:
        tail = _TAIL.setdefault(n, np.tril(np.ones((n, n))))  # [i, k] = 1 if i ≥ k
    T = cd @ tail  # Σ_{i≥k}
    Y = np.empty_like(J)
    Y[:3] = T[3:] - cd[3:].sum(axis=1)[:, None]  # −Σ_{i<k} d_i
    Y[3:] = T[:3]
    return det_sqrt, det_sqrt * (J * Y).sum(axis=0)


class Objective:
    """Base class: an objective ``H(q)`` to maximise.

    Args:
        gradient ({"exact", "finite-difference"}): How :meth:`evaluate` computes the gradient.
        fd_step (float, rad): Forward-difference step (thesis: 0.002).
    """

    name = "objective"
    order = 100
    # its own parameters, {key: Field}: the scenario's [objective.NAME], passed to the
    # constructor by key (the table of objectives, OBJECTIVES)
    params: ClassVar[dict] = {}

    def __init__(self, gradient: str = "exact", fd_step: float = 0.002):
        if gradient not in GRADIENTS:
            raise ConfigError(f"objective.gradient must be one of {GRADIENTS}, got {gradient!r}")
        if not fd_step > 0:
            raise ConfigError(f"objective.fd_step must be > 0, got {fd_step}")
        self.gradient = gradient
        self.fd_step = float(fd_step)

    # subclasses implement these two
    def value(self, arm: ArmModel, ts: TaskState) -> float:
        raise NotImplementedError

    def exact(self, arm: ArmModel, ts: TaskState) -> tuple[float, np.ndarray]:
        raise NotImplementedError

    def finite_difference(self, arm: ArmModel, ts: TaskState) -> tuple[float, np.ndarray]:
        """Forward differences over the active joints, as the thesis's ``gradH.m``."""
        H0 = self.value(arm, ts)
        g = np.empty(arm.n)
        for k, j in enumerate(arm.idx):
            qk = ts.q.copy()
            qk[j] += self.fd_step
            g[k] = (self.value(arm, task_state(arm, qk)) - H0) / self.fd_step
        return H0, g

    def evaluate(self, arm: ArmModel, ts: TaskState) -> tuple[float, np.ndarray]:
        """``H`` and ``∂H/∂q_active`` with the configured gradient."""
        if self.gradient == "exact":
            return self.exact(arm, ts)
        return self.finite_difference(arm, ts)

    def describe(self) -> dict:
        """What this objective is, for a run's summary: kind, gradient, its parameters."""
        return {"kind": self.name, "gradient": self.gradient}


class Manipulability(Objective):
    """``μ(q)`` of the full geometric Jacobian (4.5)."""

    name = "manipulability"
    order = 1

    def value(self, arm, ts):
        return manipulability(ts.J)

    def exact(self, arm, ts):
        J = ts.J
        if J.shape[1] < J.shape[0]:
            mu, g = _manip_grad_chain(J)
            if g is not None:
                return mu, g
        return manipulability_gradient(J, arm.jacobian_derivative(J))


class Barrier:
    """``b(s) = k/s`` for ``s < ε``, else 0 (4.6), and its derivative.

    ``k/s`` is infinite at ``s = 0`` and meaningless beyond (a joint past its limit, or
    a point inside an obstacle), where a discrete step can land: below
    ``s0 = floor·ε`` the barrier continues along its tangent at ``s0`` (value
    ``k/s0 − (k/s0²)(s − s0)``, slope ``−k/s0²``), so it stays finite and C¹.
    """

    def __init__(self, k: float, eps: float, floor: float = 0.1):
        if not k >= 0:
            raise ConfigError(f"barrier k must be >= 0, got {k}")
        if not eps > 0:
            raise ConfigError(f"barrier epsilon must be > 0, got {eps}")
        if not 0 < floor <= 1:
            raise ConfigError(f"barrier floor must be in (0, 1], got {floor}")
        self.k, self.eps = float(k), float(eps)
        self.s0 = float(floor) * self.eps

    def __call__(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.asarray(s, float)
        k, s0 = self.k, self.s0
        inside = s < self.eps
        tangent = s < s0
        safe = np.where(inside & ~tangent, s, 1.0)
        val = np.where(inside, k / safe, 0.0)
        der = np.where(inside, -k / safe**2, 0.0)
        val = np.where(tangent, k / s0 - (k / s0**2) * (s - s0), val)
        der = np.where(tangent, -k / s0**2, der)
        return val, der


class Penalized(Manipulability):
    """``μ − P(q)``: manipulability less a penalty; subclasses give ``_penalty(arm, ts)``
    → ``(P, ∂P/∂q_active)``."""

    def _penalty(self, arm: ArmModel, ts: TaskState) -> tuple[float, np.ndarray]:
        raise NotImplementedError

    def value(self, arm, ts):
        return manipulability(ts.J) - self._penalty(arm, ts)[0]

    def exact(self, arm, ts):
        mu, g = super().exact(arm, ts)
        P, dP = self._penalty(arm, ts)
        return mu - P, g - dP


class JointLimitBarrier(Penalized):
    """``μ − Σ b(min(qM − q, q − qm))`` (4.6).

    Args:
        k (float): Barrier gain (units of μ · rad).
        eps (float, rad): Distance to a limit below which the barrier acts.
    """

    name = "joint-limit-barrier"
    order = 2
    params: ClassVar[dict] = {
        "k": F("float", 1e-3, "barrier gain k of b(s) = k/s (units of μ · rad)", **NONNEG),
        "eps": F("float", 0.1, "range ε of the barrier: distance to a limit (rad)", **POS),
    }

    def __init__(self, k: float = 1e-3, eps: float = 0.1, **kw):
        super().__init__(**kw)
        self.barrier = Barrier(k, eps)

    def _penalty(self, arm, ts):
        qa = ts.q[arm.idx]
        up, lo = arm.upper - qa, qa - arm.lower
        s = np.minimum(up, lo)
        b, db = self.barrier(s)
        ds_dq = np.where(up <= lo, -1.0, 1.0)
        return float(b.sum()), db * ds_dq

    def describe(self):
        return {**super().describe(), "k": self.barrier.k, "eps": self.barrier.eps}


class JointLimitPenalty(Penalized):
    """``μ − kJ · HJ``, ``HJ = Σ (qM − qm) / ((qM − q)(q − qm))``.

    Args:
        k_J (float): Weight of the joint-range penalty (units of μ · rad).
    """

    name = "joint-limit-penalty"
    order = 3
    params: ClassVar[dict] = {
        "k_J": F(
            "float", 1e-3, "weight of the joint-range penalty HJ (units of μ · rad)", **NONNEG
        ),
    }

    def __init__(self, k_J: float = 1e-3, **kw):
        super().__init__(**kw)
        if not k_J >= 0:
            raise ConfigError(f"objective.joint-limit-penalty.k_J must be >= 0, got {k_J}")
        self.k_J = float(k_J)

    def _penalty(self, arm, ts):
        qa = ts.q[arm.idx]
        rng = arm.upper - arm.lower
        f = (arm.upper - qa) * (qa - arm.lower)
        HJ = np.sum(rng / f)
        dHJ = -rng * (arm.upper + arm.lower - 2.0 * qa) / f**2
        return self.k_J * float(HJ), self.k_J * dHJ

    def describe(self):
        return {**super().describe(), "k_J": self.k_J}


class ObstacleBarrier(Penalized):
    """``μ − Σ_i Σ_j b(‖o_j − p_i(q)‖)`` over joint origins and the end effector.

    Args:
        obstacles (sequence of [x, y, z], metres): Obstacle centres in the world frame.
        k (float): Barrier gain (units of μ · m).
        eps (float, metres): Distance below which an obstacle repels.
    """

    name = "obstacle-barrier"
    order = 4
    params: ClassVar[dict] = {
        "obstacles": F("vec3s", [], "obstacle centres [[x, y, z], ...] (m, world)", maximum=1000.0),
        "k": F("float", 1e-3, "barrier gain k of b(s) = k/s (units of μ · m)", **NONNEG),
        "eps": F("float", 0.15, "range ε of the barrier: distance to an obstacle (m)", **POS),
    }

    def __init__(self, obstacles=(), k: float = 1e-3, eps: float = 0.15, **kw):
        super().__init__(**kw)
        self.obstacles = np.asarray(obstacles, float).reshape(-1, 3)
        self.barrier = Barrier(k, eps)

    def _points(self, arm, ts):
        pts, jac = arm.joint_points(ts.q)
        pts = np.vstack((pts, ts.p))
        jac = np.concatenate((jac, ts.J[None, :3]), axis=0)
        return pts, jac

    def _penalty(self, arm, ts):
        if self.obstacles.size == 0:
            return 0.0, np.zeros(arm.n)
        pts, jac = self._points(arm, ts)
        diff = pts[:, None, :] - self.obstacles[None, :, :]  # (P, O, 3)
        dist = np.linalg.norm(diff, axis=2)
        b, db = self.barrier(dist)
        unit = diff / np.maximum(dist, 1e-12)[:, :, None]
        # d dist / dq = unit · Jp_i
        ddist = np.einsum("poc,pcn->pon", unit, jac)
        return float(b.sum()), np.einsum("po,pon->n", db, ddist)

    def describe(self):
        return {
            **super().describe(),
            "obstacles": self.obstacles.tolist(),
            "k": self.barrier.k,
            "eps": self.barrier.eps,
        }


class TaskManipulability(Objective):
    """``sqrt(det(J_zφ J_zφᵀ))``: manipulability of the task Jacobian (4.21)."""

    name = "task-manipulability"
    order = 5

    def value(self, arm, ts):
        return manipulability(ts.J_zphi)

    def exact(self, arm, ts):
        J = ts.J
        dJ = arm.jacobian_derivative(J)  # (k, 6, i)
        ax, ay, _ = ts.ae
        r = ts.r
        w = J[3:]  # (3, n)
        # ∂ae/∂q_k = ω_k × ae
        dae = np.cross(w.T, ts.ae)  # (k, 3)
        dwx, dwy = dJ[:, 3, :], dJ[:, 4, :]  # (k, i)
        dr = (ax * dae[:, 0] + ay * dae[:, 1]) / r  # (k,)
        s = ay * w[0] - ax * w[1]  # (i,)
        ds = dae[:, 1, None] * w[0][None, :] + ay * dwx - dae[:, 0, None] * w[1][None, :] - ax * dwy
        dJphi = ds / r - (s / r**2)[None, :] * dr[:, None]
        dJzphi = np.stack((dJ[:, 2, :], dJphi), axis=1)  # (k, 2, i)
        return manipulability_gradient(ts.J_zphi, dJzphi)


_LAZY = {"clearance-barrier": "common.arm.clearance_objective:ClearanceBarrier"}  # it needs coal
OBJECTIVES = Table("objective", "objective.kind", Objective, group="rendezvous.objectives",
                   section="objective", classes=True, lazy=_LAZY)  # fmt: skip
"""The objectives, by name: classes (:class:`~common.core.registry.Table`); one is
built from its own parameters (:func:`make_objective`)."""
for _cls in (Manipulability, JointLimitBarrier, JointLimitPenalty, ObstacleBarrier,
             TaskManipulability):  # fmt: skip
    OBJECTIVES.register(_cls)
del _cls


def make_objective(kind: str, gradient: str = "exact", fd_step: float = 0.002, **params):
    """Build an objective by name.

    Args:
        kind: a name of :data:`OBJECTIVES`.
        gradient: ``exact`` or ``finite-difference``.
        fd_step: the forward-difference step (rad).
        **params: the objective's own keyword arguments (e.g. ``k``, ``eps``).

    Returns:
        The :class:`Objective`.
    """
    cls = OBJECTIVES.get(kind)  # a ConfigError naming the choices when unknown
    return cls(gradient=gradient, fd_step=fd_step, **params)
