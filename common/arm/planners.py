"""Offline meeting-point planners (thesis 4.2): find ``qf`` with ``ze(qf) = zf``,
``φ(qf) = φd`` that maximises ``H``.

- :func:`plan_redundancy` — the null-space iteration (4.24)–(4.25), with damped
  least squares (4.26) near a singular ``J_zφ``;
- :func:`plan_lagrange` — gradient descent/ascent on the Lagrangian (4.11)–(4.12);
- :func:`plan_global` — beyond the thesis: multi-start SLSQP on the constraint set
  (the thesis's "fmincon" idea), optionally within joint limits.

Each returns a :class:`PlanResult` with its full iteration history. Two terminations:
``fixed`` runs the thesis's step count; ``adaptive`` stops once both constraint errors
are below ``tolerance`` and the null-space-projected gradient is below
``gradient_tolerance`` (or at ``max_steps``), and says why it stopped.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from common.arm import fastplan
from common.arm.model import ArmModel
from common.arm.objectives import Objective
from common.arm.task import AD, TaskState, task_state
from common.errors import ConfigError, InfeasibleError

__all__ = [
    "PLANNERS",
    "TERMINATIONS",
    "PlanHistory",
    "PlanResult",
    "check_reachable",
    "dls_pinv",
    "plan_global",
    "plan_lagrange",
    "plan_redundancy",
]

TERMINATIONS = ("fixed", "adaptive")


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
    otherwise). ``threshold = 0`` gives the thesis's undamped inverse. Raises
    ``numpy.linalg.LinAlgError`` when undamped and singular.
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


def check_reachable(arm: ArmModel, z_f: float, phi_d: float) -> None:
    """Reject targets no configuration can reach, before iterating.

    Raises :class:`InfeasibleError` when ``z_f`` is farther from the shoulder (the
    second joint's origin) than the chain's total length, or ``φd`` is outside [0, π].
    """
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


def _errors(ts: TaskState, z_ref: float, phi_d: float) -> tuple[float, float]:
    return z_ref - ts.z, phi_d - ts.phi


def plan_redundancy(
    arm: ArmModel,
    objective: Objective,
    z_f: float,
    phi_d: float,
    q0=None,
    K=(2.0, 2.0),
    k_H: float = 2.0,
    alpha: float = 0.01,
    steps: int = 1800,
    termination: str = "fixed",
    tolerance: float = 1e-6,
    gradient_tolerance: float = 1e-4,
    max_steps: int = 20000,
    dls_threshold: float = 0.0,
    dls_damping: float = 0.0,
    z_reference=None,
    record: bool = True,
    kernel: str = "auto",
) -> PlanResult:
    """Null-space iteration (4.24)–(4.25).

    ``q̇ = J_zφ⁺ (K e_zφ + [żd, 0]) + k_H (I − J_zφ⁺ J_zφ) ∇H``, ``q ← q + α q̇``.

    Parameters
    ----------
    K : (2,) gains on the z (1/s) and φ (1/s) errors.
    k_H : gain on the objective's gradient.
    alpha : step (s when read as a time step; thesis ``α = dt = 0.01``).
    steps : iterations for ``termination="fixed"`` (thesis: 1800).
    z_reference : optional ``(zd, żd)`` arrays of length ``steps``: a time-varying
        height reference (the direction-of-approach profile) instead of the constant
        ``z_f`` — the planner run that arm laws 3 and 4 replay.
    dls_threshold, dls_damping : damped least squares near singular ``J_zφ`` (4.26).
    kernel : ``auto`` uses the compiled kernel (:mod:`common.arm.fastplan`) for the
        manipulability objective with its exact gradient on a serial revolute chain, and
        the numpy path otherwise; ``numpy`` forces the numpy path; ``compiled`` requires
        the kernel.
    """
    if termination not in TERMINATIONS:
        raise ConfigError(f"termination must be one of {TERMINATIONS}, got {termination!r}")
    if alpha <= 0 or steps < 1:
        raise ConfigError("planner alpha must be > 0 and steps >= 1")
    Kz, Kphi = (float(k) for k in K)
    check_reachable(arm, z_f, phi_d)
    t0 = time.perf_counter()
    q = np.array(arm.q0 if q0 is None else q0, dtype=float)
    idx = arm.idx
    n_max = steps if termination == "fixed" else max_steps
    if z_reference is not None:
        zd_arr, zdd_arr = (np.asarray(a, float) for a in z_reference)
        if termination != "fixed" or zd_arr.shape != (steps,) or zdd_arr.shape != (steps,):
            raise ConfigError("a z reference needs fixed termination and one value per step")
    nq = q.size
    if kernel not in ("auto", "numpy", "compiled"):
        raise ConfigError(f"planner kernel must be auto, numpy or compiled; got {kernel!r}")
    fast = _compiled(arm, objective, kernel)
    if fast is None and kernel == "compiled":
        raise ConfigError(
            "the compiled planner kernel takes the manipulability objective with its exact "
            "gradient on a serial revolute chain with fewer than 6 active joints"
        )
    if fast is not None:
        load_s = fastplan.load()  # once per process: not planning time
        t0 += load_s
        out = fastplan.run_kernel(
            arm, fast, q, z_f, phi_d, (Kz, Kphi), k_H, alpha, n_max,
            termination == "adaptive", tolerance, gradient_tolerance,
            dls_threshold, dls_damping, z_reference if z_reference is None else (zd_arr, zdd_arr),
        )  # fmt: skip
        if out is not None:
            iters, reason, q, Q, QD, Hs, EZ, EP = out
            if reason == "steps" and termination == "adaptive":
                reason = "max-steps"
            res = _finish_redundancy(
                arm, objective, z_f, phi_d, q, iters, reason, t0, tolerance, termination,
                alpha, record, Q, QD, Hs, EZ, EP, "compiled",
            )  # fmt: skip
            res.info["kernel_load_s"] = load_s
            return res
        if kernel == "compiled":
            raise ConfigError("the compiled planner kernel met a singular JᵀJ")
    if record:
        Q = np.empty((n_max + 1, nq))
        QD = np.zeros((n_max, nq))
    Hs = np.empty(n_max)
    EZ = np.empty(n_max)
    EP = np.empty(n_max)
    reason = "steps"
    i = 0
    for i in range(n_max):
        ts = task_state(arm, q)
        H, g = objective.evaluate(arm, ts)
        if z_reference is None:
            ez, zdd = z_f - ts.z, 0.0
        else:
            ez, zdd = zd_arr[i] - ts.z, zdd_arr[i]
        ephi = phi_d - ts.phi
        if not (math.isfinite(H) and math.isfinite(ez) and math.isfinite(ephi)):
            reason = "diverged"
            break
        Hs[i], EZ[i], EP[i] = H, ez, ephi
        if record:
            Q[i] = q
        A = ts.J_zphi
        try:
            Ap = dls_pinv(A, dls_threshold, dls_damping)
        except np.linalg.LinAlgError:
            reason = "singular"
            break
        null_g = g - Ap @ (A @ g)
        if termination == "adaptive" and (
            abs(ez) < tolerance
            and abs(ephi) < tolerance
            and k_H * np.linalg.norm(null_g) < gradient_tolerance
        ):
            reason = "tolerance"
            break
        qd = Ap @ np.array((Kz * ez + zdd, Kphi * ephi)) + k_H * null_g
        if record:
            QD[i, idx] = qd
        q[idx] += alpha * qd
    else:
        i = n_max
        reason = "steps" if termination == "fixed" else "max-steps"
    if not record:
        Q = QD = None
    return _finish_redundancy(
        arm, objective, z_f, phi_d, q, i, reason, t0, tolerance, termination, alpha, record,
        Q, QD, Hs, EZ, EP, "numpy",
    )  # fmt: skip


def _compiled(arm: ArmModel, objective: Objective, kernel: str):
    """The chain data for the compiled kernel, or None when it does not apply."""
    from common.arm.objectives import Manipulability

    if kernel == "numpy" or not fastplan.available():
        return None
    if type(objective) is not Manipulability or objective.gradient != "exact" or arm.n >= 6:
        return None
    return fastplan.chain_data(arm)


def _finish_redundancy(
    arm, objective, z_f, phi_d, q, iters, reason, t0, tolerance, termination, alpha, record,
    Q, QD, Hs, EZ, EP, kernel,
) -> PlanResult:  # fmt: skip
    ts = task_state(arm, q)
    H, _ = objective.evaluate(arm, ts)
    ez, ephi = _errors(ts, z_f, phi_d)
    elapsed = time.perf_counter() - t0
    converged = bool(
        abs(ez) < tolerance and abs(ephi) < tolerance and reason not in ("diverged", "singular")
    )
    history = None
    if record:
        Q[iters] = q
        history = PlanHistory(Q[: iters + 1], QD[:iters], Hs[:iters], EZ[:iters], EP[:iters])
    return PlanResult(
        method="redundancy",
        q_f=q,
        p_f=ts.p,
        R_f=ts.R,
        H=float(H),
        z_error=float(ez),
        phi_error=float(ephi),
        iterations=iters,
        converged=converged,
        reason=reason,
        elapsed_s=elapsed,
        history=history,
        info={"termination": termination, "alpha": alpha, "kernel": kernel},
    )


def plan_lagrange(
    arm: ArmModel,
    objective: Objective,
    z_f: float,
    phi_d: float,
    q0=None,
    alpha: float = 0.03,
    iterations: int = 3000,
    lambda0=(0.1, -0.1),
    k_z: float = 1.0,
    k_a: float = 1.0,
    k_a_small_phi: float = 7.0,
    small_phi: float = 0.1,
    termination: str = "fixed",
    tolerance: float = 1e-6,
    gradient_tolerance: float = 1e-4,
    max_steps: int = 20000,
    settle_window: float = 0.05,
) -> PlanResult:
    """Lagrange multipliers (4.11)–(4.12), Appendix A.1.

    ``L = −H + λᵀ g``, ``g = [k_z(ze − zd); k_a(adᵀae − cos φd)]``;
    ``q ← q − α ∂L/∂q``, ``λ ← λ + α g``. ``k_a`` becomes ``k_a_small_phi`` when
    ``φd < small_phi`` (the thesis's rule).

    Only locally convergent: the run counts as converged only if both constraint
    errors stay below ``tolerance`` over the last ``settle_window`` fraction of the
    iterations (so an oscillation that has not died out is reported, not hidden).
    """
    if termination not in TERMINATIONS:
        raise ConfigError(f"termination must be one of {TERMINATIONS}, got {termination!r}")
    check_reachable(arm, z_f, phi_d)
    t0 = time.perf_counter()
    ka = k_a_small_phi if phi_d < small_phi else k_a
    q = np.array(arm.q0 if q0 is None else q0, dtype=float)
    lam = np.array(lambda0, dtype=float)
    if lam.shape != (2,):
        raise ConfigError("planner.lagrange.lambda0 needs 2 values")
    idx = arm.idx
    cphi = np.cos(phi_d)
    n_max = iterations if termination == "fixed" else max_steps
    Q = np.empty((n_max + 1, q.size))
    QD = np.zeros((n_max, q.size))
    Hs, EZ, EP = np.empty(n_max), np.empty(n_max), np.empty(n_max)
    LAM = np.empty((n_max, 2))
    reason = "steps"
    i = 0
    for i in range(n_max):
        ts = task_state(arm, q)
        H, gH = objective.evaluate(arm, ts)
        ez, ephi = _errors(ts, z_f, phi_d)
        Hs[i], EZ[i], EP[i], LAM[i] = H, ez, ephi, lam
        Q[i] = q
        g = np.array((k_z * (ts.z - z_f), ka * (AD @ ts.ae - cphi)))
        grad_g = np.vstack((k_z * ts.Jz, ka * ts.dg2))  # 2 × n
        Lq = -gH + grad_g.T @ lam
        if termination == "adaptive" and (
            abs(ez) < tolerance
            and abs(ephi) < tolerance
            and np.linalg.norm(Lq) < gradient_tolerance
        ):
            reason = "tolerance"
            break
        if not (np.all(np.isfinite(Lq)) and np.all(np.isfinite(g))):
            reason = "diverged"
            break
        QD[i, idx] = -Lq
        q[idx] -= alpha * Lq
        lam += alpha * g
    else:
        i = n_max
        reason = "steps" if termination == "fixed" else "max-steps"
    iters = i
    Q[iters] = q
    ts = task_state(arm, q)
    H, _ = objective.evaluate(arm, ts)
    ez, ephi = _errors(ts, z_f, phi_d)
    elapsed = time.perf_counter() - t0
    tail = max(1, int(np.ceil(settle_window * iters)))
    settled = iters > 0 and bool(
        np.max(np.abs(EZ[iters - tail : iters])) < tolerance
        and np.max(np.abs(EP[iters - tail : iters])) < tolerance
    )
    if reason == "tolerance":
        settled = True
    converged = bool(settled and abs(ez) < tolerance and abs(ephi) < tolerance)
    if not converged and reason == "steps":
        reason = "not-settled"
    history = PlanHistory(
        Q[: iters + 1], QD[:iters], Hs[:iters], EZ[:iters], EP[:iters], {"lambda": LAM[:iters]}
    )
    return PlanResult(
        method="lagrange",
        q_f=q,
        p_f=ts.p,
        R_f=ts.R,
        H=float(H),
        z_error=float(ez),
        phi_error=float(ephi),
        iterations=iters,
        converged=converged,
        reason=reason,
        elapsed_s=elapsed,
        history=history,
        info={"termination": termination, "alpha": alpha, "lambda_f": lam.tolist()},
    )


def plan_global(
    arm: ArmModel,
    objective: Objective,
    z_f: float,
    phi_d: float,
    q0=None,
    starts: int = 16,
    seed: int = 0,
    joint_limits: bool = True,
    max_iterations: int = 200,
    tolerance: float = 1e-6,
    local: PlanResult | None = None,
    progress=None,
) -> PlanResult:
    """Best ``H`` found on the constraint set: SLSQP from many starts.

    The starts are the local planner's result (when given), ``q0`` and ``starts``
    configurations drawn uniformly within the joint limits with ``seed``. With
    ``joint_limits`` the search is bounded by them. The result's ``info`` reports how
    far the local planner's ``H`` is from the best found.
    """
    from scipy.optimize import minimize

    if starts < 0:
        raise ConfigError("planner.global.starts must be >= 0")
    check_reachable(arm, z_f, phi_d)
    t0 = time.perf_counter()
    base = np.array(arm.q0 if q0 is None else q0, dtype=float)
    idx = arm.idx
    rng = np.random.default_rng(seed)
    candidates = []
    if local is not None:
        candidates.append(("local", local.q_f[idx]))
    candidates.append(("q0", base[idx]))
    for _ in range(starts):
        candidates.append(("random", rng.uniform(arm.lower, arm.upper)))
    bounds = list(zip(arm.lower, arm.upper, strict=True)) if joint_limits else None

    cache: dict = {}

    def state(x):
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            ts = task_state(arm, arm.full(x, base))
            cache[key] = (ts, objective.evaluate(arm, ts))
        return cache[key]

    def f(x):
        return -state(x)[1][0]

    def df(x):
        return -state(x)[1][1]

    def c(x):
        ts = state(x)[0]
        return np.array([ts.z - z_f, ts.phi - phi_d])

    def dc(x):
        return state(x)[0].J_zphi

    best = None
    feasible = 0
    evals = 0
    for k, (kind, x0) in enumerate(candidates):
        x0 = np.clip(x0, arm.lower, arm.upper) if joint_limits else x0
        res = minimize(
            f,
            x0,
            jac=df,
            method="SLSQP",
            bounds=bounds,
            constraints=[{"type": "eq", "fun": c, "jac": dc}],
            options={"maxiter": max_iterations, "ftol": 1e-12},
        )
        evals += int(res.nfev)
        viol = np.abs(c(res.x)).max()
        ok = viol < tolerance and np.all(np.isfinite(res.x))
        if ok:
            feasible += 1
            if best is None or -res.fun > best[1]:
                best = (res.x.copy(), float(-res.fun), kind)
        if progress is not None:
            progress(k + 1, len(candidates))
    elapsed = time.perf_counter() - t0
    info = {
        "starts": len(candidates),
        "feasible_starts": feasible,
        "function_evaluations": evals,
        "joint_limits": joint_limits,
        "seed": seed,
    }
    if best is None:
        x = candidates[0][1]
        ts = task_state(arm, arm.full(x, base))
        H = objective.evaluate(arm, ts)[0]
        return PlanResult(
            "global", ts.q, ts.p, ts.R, float(H), z_f - ts.z, phi_d - ts.phi, evals,
            False, "no-feasible-start", elapsed, None, info,
        )  # fmt: skip
    x, H, kind = best
    ts = task_state(arm, arm.full(x, base))
    info["best_from"] = kind
    if local is not None:
        info["local_method"] = local.method
        info["local_H"] = local.H
        info["H_gap"] = H - local.H
        info["H_gap_relative"] = (H - local.H) / H if H != 0 else 0.0
    ez, ephi = _errors(ts, z_f, phi_d)
    return PlanResult(
        method="global",
        q_f=ts.q,
        p_f=ts.p,
        R_f=ts.R,
        H=float(H),
        z_error=float(ez),
        phi_error=float(ephi),
        iterations=evals,
        converged=bool(abs(ez) < tolerance and abs(ephi) < tolerance),
        reason="best-of-starts",
        elapsed_s=elapsed,
        history=None,
        info=info,
    )


PLANNERS = ("redundancy", "lagrange", "global")
