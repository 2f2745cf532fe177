"""Offline meeting-point planners (thesis 4.2): find ``qf`` with ``ze(qf) = zf``,
``φ(qf) = φd`` that maximises ``H``.

- :func:`plan_redundancy` — the null-space iteration (4.24)–(4.25), with damped
  least squares (4.26) near a singular ``J_zφ``;
- :func:`plan_lagrange` — gradient descent/ascent on the Lagrangian (4.11)–(4.12);
- :func:`plan_global` — beyond the thesis: multi-start SLSQP on the constraint set
  (the thesis's "fmincon" idea), optionally within joint limits.

Each validates its input, iterates, and builds one :class:`~common.planning.plan.PlanResult`
with its full iteration history. Parameters and the termination rule are the frozen
objects of :mod:`common.planning.plan`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from common.arm.model import ArmModel
from common.arm.objectives import Manipulability, Objective
from common.arm.task import AD, TaskTarget, task_state
from common.compiled import fastplan
from common.core.errors import ConfigError
from common.planning.plan import (
    GlobalParams,
    LagrangeParams,
    Outcome,
    PlanHistory,
    PlanResult,
    RedundancyParams,
    Termination,
    check_reachable,
    dls_pinv,
)

__all__ = ["plan_global", "plan_lagrange", "plan_redundancy"]


@dataclass
class _Run:
    """What one iteration run produced (``Q``, ``QD`` are None when not recorded)."""

    q: np.ndarray
    iterations: int
    reason: str
    Q: np.ndarray | None
    QD: np.ndarray | None
    Hs: np.ndarray
    EZ: np.ndarray
    EP: np.ndarray
    kernel: str


def plan_redundancy(
    arm: ArmModel,
    objective: Objective,
    target: TaskTarget,
    params: RedundancyParams = RedundancyParams(),  # noqa: B008 - frozen
    stop: Termination = Termination(),  # noqa: B008 - frozen
    q0=None,
    z_reference=None,
    record: bool = True,
) -> PlanResult:
    """Null-space iteration (4.24)–(4.25).

    ``q̇ = J_zφ⁺ (K e_zφ + [żd, 0]) + k_H (I − J_zφ⁺ J_zφ) ∇H``, ``q ← q + α q̇``.

    ``z_reference``: optional ``(zd, żd)`` arrays of length ``params.steps``: a
    time-varying height reference (the direction-of-approach profile) instead of the
    constant ``z_f`` — the planner run that arm laws 3 and 4 replay. ``params.kernel``:
    ``auto`` uses the compiled kernel (:mod:`common.compiled.fastplan`) for the
    manipulability objective with its exact gradient on a serial revolute chain, and
    the numpy path otherwise; ``numpy`` forces the numpy path; ``compiled`` requires
    the kernel.

    Args:
        arm: the arm; objective: the objective H to maximise.
        target: the meeting point's height ``z_f`` (m) and approach angle ``φd`` (rad).
        params: the planner's parameters (from the scenario: ``*.from_scenario``).
        stop: fixed step count or adaptive (:class:`~common.planning.plan.Termination`).
        q0: the start configuration (rad; None: the arm's q0).
        z_reference: ``(zd m, żd m/s)`` per iteration, or None.
        record: keep the history of every iteration.

    Returns:
        The :class:`~common.planning.plan.PlanResult` (``q_f`` rad, ``p_f`` m, the
        base's goal pose, the constraint errors, H, converged or not, the history).
    """
    check_reachable(arm, target)
    t0 = time.perf_counter()
    q = np.array(arm.q0 if q0 is None else q0, dtype=float)
    zref = _z_reference(z_reference, params, stop)
    fast = _compiled(arm, objective, params.kernel)
    if fast is None and params.kernel == "compiled":
        raise ConfigError(
            "the compiled planner kernel takes the manipulability objective with its exact "
            "gradient on a serial revolute chain with fewer than 6 active joints"
        )
    if fast is not None:
        load_s = fastplan.load()  # once per process: not planning time
        t0 += load_s
        run = fastplan.run_kernel(arm, fast, q, target, params, stop, zref)
        if run is not None:
            iters, reason, q, Q, QD, Hs, EZ, EP = run
            if reason == "steps" and stop.adaptive:
                reason = "max-steps"
            res = _redundancy_result(
                arm, objective, target, params, stop,
                _Run(q, iters, reason, Q, QD, Hs, EZ, EP, "compiled"), t0,
            )  # fmt: skip
            res.info["kernel_load_s"] = load_s
            return res
        if params.kernel == "compiled":
            raise ConfigError("the compiled planner kernel met a singular JᵀJ")
    run = _iterate_redundancy(arm, objective, target, params, stop, q, zref, record)
    return _redundancy_result(arm, objective, target, params, stop, run, t0)


def _z_reference(z_reference, params: RedundancyParams, stop: Termination):
    if z_reference is None:
        return None
    zd, zdd = (np.asarray(a, float) for a in z_reference)
    if stop.adaptive or zd.shape != (params.steps,) or zdd.shape != (params.steps,):
        raise ConfigError("a z reference needs fixed termination and one value per step")
    return zd, zdd


def _compiled(arm: ArmModel, objective: Objective, kernel: str):
    """The chain data for the compiled kernel, or None when it does not apply."""
    if kernel == "numpy" or not fastplan.available():
        return None
    if type(objective) is not Manipulability or objective.gradient != "exact" or arm.n >= 6:
        return None
    return fastplan.chain_data(arm)


def _iterate_redundancy(arm, objective, target, params, stop, q, zref, record) -> _Run:
    """The numpy path of (4.24)–(4.25), the reference of the compiled kernel."""
    Kz, Kphi = (float(k) for k in params.K)
    k_H, idx, nq = params.k_H, arm.idx, q.size
    n_max = stop.cap(params.steps)
    Q = np.empty((n_max + 1, nq)) if record else None
    QD = np.zeros((n_max, nq)) if record else None
    Hs, EZ, EP = np.empty(n_max), np.empty(n_max), np.empty(n_max)
    reason = "steps"
    i = 0
    for i in range(n_max):
        ts = task_state(arm, q)
        H, g = objective.evaluate(arm, ts)
        if zref is None:
            ez, zdd = target.z_f - ts.z, 0.0
        else:
            ez, zdd = zref[0][i] - ts.z, zref[1][i]
        ephi = target.phi_d - ts.phi
        if not (math.isfinite(H) and math.isfinite(ez) and math.isfinite(ephi)):
            reason = "diverged"
            break
        Hs[i], EZ[i], EP[i] = H, ez, ephi
        if record:
            Q[i] = q
        A = ts.J_zphi
        try:
            Ap = dls_pinv(A, params.dls_threshold, params.dls_damping)
        except np.linalg.LinAlgError:
            reason = "singular"
            break
        null_g = g - Ap @ (A @ g)
        if stop.adaptive and (
            abs(ez) < stop.tolerance
            and abs(ephi) < stop.tolerance
            and k_H * np.linalg.norm(null_g) < stop.gradient_tolerance
        ):
            reason = "tolerance"
            break
        qd = Ap @ np.array((Kz * ez + zdd, Kphi * ephi)) + k_H * null_g
        if record:
            QD[i, idx] = qd
        q[idx] += params.alpha * qd
    else:
        i = n_max
        reason = stop.exhausted()
    return _Run(q, i, reason, Q, QD, Hs, EZ, EP, "numpy")


def _redundancy_result(arm, objective, target, params, stop, run: _Run, t0) -> PlanResult:
    ts = task_state(arm, run.q)
    H, _ = objective.evaluate(arm, ts)
    ez, ephi = target.errors(ts)
    tol = stop.tolerance
    converged = bool(
        abs(ez) < tol and abs(ephi) < tol and run.reason not in ("diverged", "singular")
    )
    history = None
    n = run.iterations
    if run.Q is not None:
        run.Q[n] = run.q
        history = PlanHistory(run.Q[: n + 1], run.QD[:n], run.Hs[:n], run.EZ[:n], run.EP[:n])
    info = {"termination": stop.kind, "alpha": params.alpha, "kernel": run.kernel}
    end = Outcome(n, converged, run.reason, time.perf_counter() - t0)
    return PlanResult.at("redundancy", ts, H, target, end, history, info)


def plan_lagrange(
    arm: ArmModel,
    objective: Objective,
    target: TaskTarget,
    params: LagrangeParams = LagrangeParams(),  # noqa: B008 - frozen
    stop: Termination = Termination(),  # noqa: B008 - frozen
    q0=None,
) -> PlanResult:
    """Lagrange multipliers (4.11)–(4.12), Appendix A.1.

    ``L = −H + λᵀ g``, ``g = [k_z(ze − zd); k_a(adᵀae − cos φd)]``;
    ``q ← q − α ∂L/∂q``, ``λ ← λ + α g``. ``k_a`` becomes ``k_a_small_phi`` when
    ``φd < small_phi`` (the thesis's rule).

    Only locally convergent: the run counts as converged only if both constraint
    errors stay below ``tolerance`` over the last ``settle_window`` fraction of the
    iterations (so an oscillation that has not died out is reported, not hidden).

    Args:
        arm: the arm; objective: the objective H to maximise.
        target: the meeting point's height ``z_f`` (m) and approach angle ``φd`` (rad).
        params: the planner's parameters (from the scenario: ``*.from_scenario``).
        stop: fixed step count or adaptive (:class:`~common.planning.plan.Termination`).
        q0: the start configuration (rad; None: the arm's q0).

    Returns:
        The :class:`~common.planning.plan.PlanResult` (``q_f`` rad, ``p_f`` m, the
        base's goal pose, the constraint errors, H, converged or not, the history).
    """
    check_reachable(arm, target)
    t0 = time.perf_counter()
    q = np.array(arm.q0 if q0 is None else q0, dtype=float)
    run, lam, LAM = _iterate_lagrange(arm, objective, target, params, stop, q)
    iters, EZ, EP = run.iterations, run.EZ, run.EP
    run.Q[iters] = run.q
    ts = task_state(arm, run.q)
    H, _ = objective.evaluate(arm, ts)
    ez, ephi = target.errors(ts)
    tol = stop.tolerance
    tail = max(1, int(np.ceil(params.settle_window * iters)))
    settled = iters > 0 and bool(
        np.max(np.abs(EZ[iters - tail : iters])) < tol
        and np.max(np.abs(EP[iters - tail : iters])) < tol
    )
    reason = run.reason
    if reason == "tolerance":
        settled = True
    converged = bool(settled and abs(ez) < tol and abs(ephi) < tol)
    if not converged and reason == "steps":
        reason = "not-settled"
    history = PlanHistory(
        run.Q[: iters + 1], run.QD[:iters], run.Hs[:iters], EZ[:iters], EP[:iters],
        {"lambda": LAM[:iters]},
    )  # fmt: skip
    info = {"termination": stop.kind, "alpha": params.alpha, "lambda_f": lam.tolist()}
    end = Outcome(iters, converged, reason, time.perf_counter() - t0)
    return PlanResult.at("lagrange", ts, H, target, end, history, info)


def _iterate_lagrange(arm, objective, target, params: LagrangeParams, stop, q):
    """Descent on q, ascent on λ; returns the run, the final λ and its history."""
    z_f, phi_d = target.z_f, target.phi_d
    ka = params.k_a_small_phi if phi_d < params.small_phi else params.k_a
    k_z, alpha = params.k_z, params.alpha
    lam = np.array(params.lambda0, dtype=float)
    idx = arm.idx
    cphi = np.cos(phi_d)
    n_max = stop.cap(params.iterations)
    Q = np.empty((n_max + 1, q.size))
    QD = np.zeros((n_max, q.size))
    Hs, EZ, EP = np.empty(n_max), np.empty(n_max), np.empty(n_max)
    LAM = np.empty((n_max, 2))
    reason = "steps"
    i = 0
    for i in range(n_max):
        ts = task_state(arm, q)
        H, gH = objective.evaluate(arm, ts)
        ez, ephi = target.errors(ts)
        Hs[i], EZ[i], EP[i], LAM[i] = H, ez, ephi, lam
        Q[i] = q
        g = np.array((k_z * (ts.z - z_f), ka * (AD @ ts.ae - cphi)))
        grad_g = np.vstack((k_z * ts.Jz, ka * ts.dg2))  # 2 × n
        Lq = -gH + grad_g.T @ lam
        if stop.adaptive and (
            abs(ez) < stop.tolerance
            and abs(ephi) < stop.tolerance
            and np.linalg.norm(Lq) < stop.gradient_tolerance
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
        reason = stop.exhausted()
    return _Run(q, i, reason, Q, QD, Hs, EZ, EP, "numpy"), lam, LAM


class _Slsqp:
    """The SLSQP problem on the active joints: −H, its gradient, the two equality
    constraints and their Jacobian, with the last task state cached."""

    def __init__(self, arm, objective, target, base):
        self.arm, self.objective, self.target, self.base = arm, objective, target, base
        self.cache: dict = {}

    def state(self, x):
        key = x.tobytes()
        if key not in self.cache:
            self.cache.clear()
            ts = task_state(self.arm, self.arm.full(x, self.base))
            self.cache[key] = (ts, self.objective.evaluate(self.arm, ts))
        return self.cache[key]

    def f(self, x):
        return -self.state(x)[1][0]

    def df(self, x):
        return -self.state(x)[1][1]

    def c(self, x):
        ts = self.state(x)[0]
        return np.array([ts.z - self.target.z_f, ts.phi - self.target.phi_d])

    def dc(self, x):
        return self.state(x)[0].J_zphi


def plan_global(
    arm: ArmModel,
    objective: Objective,
    target: TaskTarget,
    params: GlobalParams = GlobalParams(),  # noqa: B008 - frozen
    tolerance: float = 1e-6,
    q0=None,
    local: PlanResult | None = None,
    progress=None,
) -> PlanResult:
    """Best ``H`` found on the constraint set: SLSQP from many starts.

    The starts are the local planner's result (when given), ``q0`` and ``starts``
    configurations drawn uniformly within the joint limits with ``seed``. With
    ``joint_limits`` the search is bounded by them. The result's ``info`` reports how
    far the local planner's ``H`` is from the best found.

    Args:
        arm: the arm; objective: the objective H to maximise.
        target: the meeting point's height ``z_f`` (m) and approach angle ``φd`` (rad).
        params: the planner's parameters (from the scenario: ``*.from_scenario``).
        tolerance: the constraint error counted as met (m, rad).
        q0: a start configuration (rad; None: the arm's q0).
        local: the local planner's result, the first start.
        progress: ``progress(done, total)`` as the starts end.

    Returns:
        The :class:`~common.planning.plan.PlanResult` (``q_f`` rad, ``p_f`` m, the
        base's goal pose, the constraint errors, H, converged or not, the history).
    """
    check_reachable(arm, target)
    t0 = time.perf_counter()
    base = np.array(arm.q0 if q0 is None else q0, dtype=float)
    candidates = _starts(arm, params, base, local)
    best, feasible, evals = _search(arm, objective, target, params, tolerance, base,
                                    candidates, progress)  # fmt: skip
    elapsed = time.perf_counter() - t0
    info = {
        "starts": len(candidates),
        "feasible_starts": feasible,
        "function_evaluations": evals,
        "joint_limits": params.joint_limits,
        "seed": params.seed,
    }
    if best is None:
        ts = task_state(arm, arm.full(candidates[0][1], base))
        H = objective.evaluate(arm, ts)[0]
        end = Outcome(evals, False, "no-feasible-start", elapsed)
        return PlanResult.at("global", ts, H, target, end, None, info)
    x, H, kind = best
    ts = task_state(arm, arm.full(x, base))
    info["best_from"] = kind
    if local is not None:
        info["local_method"] = local.method
        info["local_H"] = local.H
        info["H_gap"] = H - local.H
        info["H_gap_relative"] = (H - local.H) / H if H != 0 else 0.0
    ez, ephi = target.errors(ts)
    end = Outcome(evals, bool(abs(ez) < tolerance and abs(ephi) < tolerance),
                  "best-of-starts", elapsed)  # fmt: skip
    return PlanResult.at("global", ts, H, target, end, None, info)


def _starts(arm, params: GlobalParams, base, local) -> list:
    rng = np.random.default_rng(params.seed)
    candidates = []
    if local is not None:
        candidates.append(("local", local.q_f[arm.idx]))
    candidates.append(("q0", base[arm.idx]))
    for _ in range(params.starts):
        candidates.append(("random", rng.uniform(arm.lower, arm.upper)))
    return candidates


def _search(arm, objective, target, params, tolerance, base, candidates, progress):
    """SLSQP from every start; ``(best (x, H, kind) or None, feasible, evaluations)``."""
    from scipy.optimize import minimize

    problem = _Slsqp(arm, objective, target, base)
    bounds = list(zip(arm.lower, arm.upper, strict=True)) if params.joint_limits else None
    best = None
    feasible = evals = 0
    for k, (kind, x0) in enumerate(candidates):
        x0 = np.clip(x0, arm.lower, arm.upper) if params.joint_limits else x0
        res = minimize(
            problem.f,
            x0,
            jac=problem.df,
            method="SLSQP",
            bounds=bounds,
            constraints=[{"type": "eq", "fun": problem.c, "jac": problem.dc}],
            options={"maxiter": params.max_iterations, "ftol": 1e-12},
        )
        evals += int(res.nfev)
        viol = np.abs(problem.c(res.x)).max()
        if viol < tolerance and np.all(np.isfinite(res.x)):
            feasible += 1
            if best is None or -res.fun > best[1]:
                best = (res.x.copy(), float(-res.fun), kind)
        if progress is not None:
            progress(k + 1, len(candidates))
    return best, feasible, evals
