"""``arm_control.joint_limits = "qp"``: an arm that never leaves its limits (thesis 7.2's
"the joints' limits"). Each tick the chosen law's joint velocity ``q̇_law`` passes through
a velocity-level QP — the way mink and pink do differential IK —

    min ½ ‖J_p (q̇ − q̇_law)‖² + ½ w ‖q̇ − q̇_law‖²

subject to the joints' velocity limits (the URDF's × ``velocity_fraction``), their position
limits as a velocity bound (``q̇ ≤ gain (q_max − margin − q) / dt`` and below), the
acceleration limit ``|q̇ − q̇_prev| ≤ qddot_max dt`` (when > 0), and a velocity damper on
every arm link–obstacle distance ``d`` closer than ``influence`` (coal's distance, witness
point and normal): ``ḋ ≥ −ξ (d − safety) / (influence − safety)``. Unconstrained, the
QP gives ``q̇_law`` back: the law's motion where no limit is near. Solved with proxsuite
(dense, to 1e-10).

Online (the arm leads, the base meets it under its end effector) a second set of dampers
keeps the meeting point clear (``handover``): the disc the base's body sweeps turning in
place, centred at the end effector's floor projection — where the base will stand, come
from whichever way — may not come closer than ``handover`` to any of the arm's links or
any obstacle, with the
same damper between ``handover + influence`` and ``handover``; the law's ``z`` and ``φ``
rates then weigh ``task_weight`` in the cost, so the task is kept and the null space
gives way."""

from __future__ import annotations

import numpy as np

from common.arm.task import TaskState
from common.core.fields import NONNEG, POS, F
from common.world.arm_geometry import signed_distance

__all__ = ["QP_PARAMS", "VelocityQP"]

QP_PARAMS = {
    "velocity_fraction": F(
        "float", 1.0, "joint_limits = qp: the joints' velocity bound, × the URDF's limit", **POS
    ),
    "position_margin": F(
        "float", 0.02, "joint_limits = qp: stay this far inside the URDF's range (rad)", **NONNEG
    ),
    "position_gain": F(
        "float",
        0.5,
        "joint_limits = qp: the share of the distance to a position limit a tick may cover",
        minimum=0.0,
        maximum=1.0,
        exclusive_minimum=True,
    ),
    "qddot_max": F(
        "float", 0.0, "joint_limits = qp: the joints' acceleration bound (rad/s²); 0: none",
        **NONNEG,
    ),
    "influence": F(
        "float", 0.15, "joint_limits = qp: a link's distance to an obstacle the damper acts "
        "within (m)", **POS,
    ),
    "safety": F(
        "float", 0.03, "joint_limits = qp: the distance the damper keeps (m)", **NONNEG
    ),
    "damper": F(
        "float", 0.5, "joint_limits = qp: ξ, how fast a link may approach at the influence "
        "distance (m/s)", **POS,
    ),
    "handover": F(
        "float", 0.05, "joint_limits = qp, online: the clearance the base's body at the end "
        "effector's floor projection (where it meets the arm) keeps to the arm and every "
        "obstacle (m); 0: not damped", **NONNEG,
    ),
    "task_weight": F(
        "float", 100.0, "joint_limits = qp, online with handover > 0: the weight of the "
        "law's z and φ rates in the cost (the task before the null space)", **POS,
    ),
    "regularisation": F(
        "float", 1e-3, "joint_limits = qp: w, the weight of the joint-space term", **POS
    ),
}  # fmt: skip
"""The scenario's ``[arm_control.qp]`` keys."""

_INF = 1e20
_GRID = float(2**30)


def _aligned(a) -> np.ndarray:
    """``a`` copied into a C-contiguous buffer on a 64-byte boundary (proxsuite reads the
    arrays in place; Eigen's vectorised sums start where the data is aligned)."""
    a = np.asarray(a, float)
    raw = np.empty(a.size + 8, float)
    start = (-raw.ctypes.data % 64) // 8
    out = raw[start : start + a.size].reshape(a.shape)
    out[...] = a
    return out


class VelocityQP:
    """The QP of one arm, called once per tick with the law's joint velocity.

    Args:
        arm: the :class:`~common.arm.model.ArmModel`.
        dt: the tick (s).
        params: ``[arm_control.qp]``.
        clearance: the :class:`~common.world.clearance.Clearance` of the scenario's
            obstacles, or None.
        online: the online scheme's arm (the base meets it under its end effector): the
            handover dampers act (``params.handover > 0``; they need ``clearance``).
    """

    def __init__(self, arm, dt: float, params, clearance=None, online: bool = False):
        import proxsuite

        self._solve = proxsuite.proxqp.dense.solve
        self.arm, self.dt, self.p = arm, float(dt), params
        self.world = None  # the handover dampers' robots and obstacles
        if online and params.handover > 0.0 and clearance is not None:
            self.world = clearance.attach(arm)
        self.clearance = clearance if clearance is not None and clearance.shapes else None
        self.prev = np.zeros(arm.n)
        self.ticks = 0
        self.shaped = 0  # ticks where a limit or a damper changed the law's q̇
        self.ee_velocity = np.zeros(3)

    def _box(self, qa) -> tuple[np.ndarray, np.ndarray]:
        p, arm, dt = self.p, self.arm, self.dt
        vmax = arm.velocity_limit * p.velocity_fraction
        lo = np.maximum(-vmax, p.position_gain * (arm.lower + p.position_margin - qa) / dt)
        hi = np.minimum(vmax, p.position_gain * (arm.upper - p.position_margin - qa) / dt)
        hi = np.maximum(hi, lo)  # beyond a limit already: no further out, back at most vmax
        if p.qddot_max > 0.0:
            step = p.qddot_max * dt
            lo_a, hi_a = np.maximum(lo, self.prev - step), np.minimum(hi, self.prev + step)
            ok = lo_a <= hi_a  # where the acceleration bound conflicts, the limits win
            lo, hi = np.where(ok, lo_a, lo), np.where(ok, hi_a, hi)
        return lo, hi

    def _placed(self, q) -> list:
        """Every collision object's transform at ``q``, the joints' Jacobians computed."""
        g = (self.world or self.clearance).geometry
        Ts = g.place(q)
        g.jacobians(q)  # (and the forward kinematics on arm.data the Jacobians below read)
        return Ts

    def _damper(self, d: float, safety: float) -> float:
        return self.p.damper * (d - safety) / self.p.influence

    def _dampers(self, Ts) -> tuple[list, list]:
        """``(rows, bounds)``: ``rows @ q̇ ≤ bounds`` for every link–obstacle pair within
        the influence distance."""
        c, p = self.clearance, self.p
        g = c.geometry
        rows, bounds = [], []
        for k in g.moving:
            for shape, To in c.shapes:
                res = c.coal.DistanceResult()
                d = g.distance(k, Ts[k], shape, To, res)
                if d >= p.influence:
                    continue
                Jw = g.point_jacobian(k, res.getNearestPoint1())  # the link's nearest point
                n = np.asarray(res.normal, float)  # from the link towards the obstacle
                rows.append(n @ Jw)
                bounds.append(p.damper * (d - p.safety) / (p.influence - p.safety))
        return rows, bounds

    def _handover(self, Ts, ts) -> tuple[list, list]:
        """``(rows, bounds)`` of the handover dampers: the disc the base's body sweeps
        turning in place (:attr:`~common.world.clearance.Clearance.turning`) where it
        would meet the arm — at the end effector's floor projection ``p`` — against each
        of the arm's objects and each obstacle, within ``handover + influence``. The
        disc's points move with the projection: ``v = J_xy q̇``."""
        c, p, g = self.world, self.p, self.world.geometry
        T = c.turning_at(ts.p[0], ts.p[1])
        body = np.vstack((ts.J[:2], np.zeros(self.arm.n)))  # the disc's velocity (3 × n)
        reach = p.handover + p.influence
        rows, bounds = [], []
        for k in range(len(Ts)):  # link k (o1) to the disc (o2): ḋ = n · (v_disc − v_link)
            res = c.coal.DistanceResult()
            d = g.distance(k, Ts[k], c.turning, T, res)
            if d < reach:
                n = np.asarray(res.normal, float)
                rows.append(n @ (g.point_jacobian(k, res.getNearestPoint1()) - body))
                bounds.append(self._damper(d, p.handover))
        for shape, To in c.shapes:  # the disc (o1) to the obstacle (o2): ḋ = −n · v_disc
            res = c.coal.DistanceResult()
            d = signed_distance(c.coal, c.turning, T, shape, To, res)
            if d < reach:
                rows.append(np.asarray(res.normal, float) @ body)
                bounds.append(self._damper(d, p.handover))
        return rows, bounds

    def __call__(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """The law's full ``q̇`` at full ``q``, within the limits (full vector)."""
        arm, p = self.arm, self.p
        qa, v = np.asarray(q, float)[arm.idx], np.asarray(qdot, float)[arm.idx]
        lo, hi = self._box(qa)
        kin = arm.kinematics(q)
        Jp = kin.J[:3]
        H = Jp.T @ Jp + p.regularisation * np.eye(arm.n)
        C, u = np.eye(arm.n), hi
        low = lo
        rows, bounds = [], []
        if self.clearance is not None or self.world is not None:
            Ts = self._placed(q)
            if self.clearance is not None:
                rows, bounds = self._dampers(Ts)
            if self.world is not None:
                ts = TaskState(q, kin.p, kin.R, kin.J)
                H = H + p.task_weight * (ts.J_zphi.T @ ts.J_zphi)  # [Jz; Jφ] (4.21)
                more = self._handover(Ts, ts)
                rows, bounds = rows + more[0], bounds + more[1]
        if rows:
            C, u = np.vstack((C, np.reshape(rows, (-1, arm.n)))), np.concatenate((u, bounds))
            low = np.concatenate((low, np.full(len(bounds), -_INF)))
        H, g, C, low, u = (_aligned(x) for x in (H, -H @ v, C, low, u))
        res = self._solve(H, g, None, None, C, low, u, eps_abs=1e-10, eps_rel=0.0)
        # proxsuite's solution differs in its last bits from one process to another (its
        # workspace's alignment): on a grid of 2⁻³⁰ rad/s — 10× its tolerance — the same
        # inputs give the same q̇ in the coordinator, each agent and simulate
        out = np.clip(np.round(np.asarray(res.x, float) * _GRID) / _GRID, lo, hi)
        self.prev = out
        self.ee_velocity = Jp @ out  # the end effector's velocity under it (m/s)
        self.ticks += 1
        self.shaped += int(np.abs(out - v).max() > 1e-9)
        full = np.zeros_like(np.asarray(qdot, float))
        full[arm.idx] = out
        return full
