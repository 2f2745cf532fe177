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
(dense, to 1e-10)."""

from __future__ import annotations

import numpy as np

from common.core.fields import NONNEG, POS, F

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
    """

    def __init__(self, arm, dt: float, params, clearance=None):
        import proxsuite

        self._solve = proxsuite.proxqp.dense.solve
        self.arm, self.dt, self.p = arm, float(dt), params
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

    def _dampers(self, q) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, bounds)``: ``rows @ q̇ ≤ bounds`` for every link–obstacle pair within
        the influence distance."""
        c, p = self.clearance, self.p
        g, arm = c.geometry, self.arm
        Ts = g.place(q)  # (forward kinematics on arm.data: the joints' placements below)
        pin, idx = g.pin, arm.idx
        pin.computeJointJacobians(arm.model, arm.data, q)
        rows, bounds = [], []
        for k in g.moving:
            j = int(g.joints[k])
            for shape, To in c.shapes:
                res = c.coal.DistanceResult()
                d = g.distance(k, Ts[k], shape, To, res)
                if d >= p.influence:
                    continue
                w = np.asarray(res.getNearestPoint1(), float)  # the link's nearest point
                Jj = pin.getJointJacobian(arm.model, arm.data, j, pin.LOCAL_WORLD_ALIGNED)
                r = w - arm.data.oMi[j].translation
                Jw = Jj[:3, idx] - np.cross(r, Jj[3:, idx].T).T  # v(w) = v_j + ω × r
                n = np.asarray(res.normal, float)  # from the link towards the obstacle
                rows.append(n @ Jw)
                bounds.append(p.damper * (d - p.safety) / (p.influence - p.safety))
        return np.array(rows).reshape(-1, self.arm.n), np.array(bounds)

    def __call__(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """The law's full ``q̇`` at full ``q``, within the limits (full vector)."""
        arm, p = self.arm, self.p
        qa, v = np.asarray(q, float)[arm.idx], np.asarray(qdot, float)[arm.idx]
        lo, hi = self._box(qa)
        Jp = arm.kinematics(q).J[:3]
        H = Jp.T @ Jp + p.regularisation * np.eye(arm.n)
        C, u = np.eye(arm.n), hi
        low = lo
        if self.clearance is not None:
            rows, bounds = self._dampers(q)
            if len(rows):
                C, u = np.vstack((C, rows)), np.concatenate((u, bounds))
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
