"""The objective that keeps the handover off the floor's obstacles (thesis 7.2): the
planner maximises manipulability less a barrier on the clearance the meeting pose would
leave — the base's body at the end effector's floor projection (heading its approach
axis, the offline goal pose) and the arm's links at ``q`` — to every ``[[obstacles]]``,
measured with coal (:class:`~common.world.clearance.Clearance`). Where the thesis's
optimum puts a robot into an obstacle (refused in one line), this objective's lies clear
of it: ``objective.kind = "clearance-barrier"``.

Its gradient is exact: manipulability's, less the barrier's through each clearance's
closest pair (coal's witness points and normal, moved by the joints; tested against
differences); the compiled planner kernel does not take it.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from common.arm.objectives import Barrier, Manipulability, Objective, Penalized
from common.arm.task import wrap_angle
from common.core.fields import NONNEG, POS, F
from common.world.arm_geometry import signed_distance

__all__ = ["ClearanceBarrier", "HeadingWindow"]


class ClearanceBarrier(Penalized):
    """``μ − Σ_o b(c_base,o(q)) − Σ_o b(c_arm,o(q)) − b(c_arm,base(q))``, ``b(s) = k/s``
    below ``ε`` (4.6's
    barrier on a clearance in metres, continued along its tangent below ε/10 — inside an
    obstacle — so a step that lands there is pushed out, not lost).

    Args:
        k: the barrier's gain (units of μ · m); eps: the clearance below which it acts (m).
        clearance: the scenario's :class:`~common.world.clearance.Clearance` (the factory
            passes it: ``world``).
    """

    name = "clearance-barrier"
    order = 5
    world = True  # built with the scenario's obstacles and the base's body
    params: ClassVar[dict] = {
        "k": F("float", 1e-3, "barrier gain k of b(s) = k/s (units of μ · m)", **NONNEG),
        "eps": F("float", 0.25, "range ε of the barrier: a robot's clearance (m)", **POS),
    }

    def __init__(self, k: float = 1e-3, eps: float = 0.25, clearance=None, **kw):
        super().__init__(**kw)
        self.barrier = Barrier(k, eps)
        self.clearance = clearance if clearance is not None and clearance.shapes else None

    def clearances(self, arm, ts) -> np.ndarray:
        """The base's and the arm's clearance to each obstacle at the handover ``ts``, and
        the arm's to the base's body (the base must not stand in the arm's pedestal)."""
        return self._clearances(arm, ts, False)[0]

    def _clearances(self, arm, ts, rates: bool):
        """:meth:`clearances` and, with ``rates``, each one's gradient over the active
        joints (rows): the closest pair's witness points moved by the joints — the arm's
        point by its Jacobian, the body's (at the end effector's floor projection ``p``,
        heading ``θ``) by ``v(w) = J_xy q̇ + θ̇ ẑ × (w − p)``, ``θ̇ = J_θ q̇`` (4.29)."""
        c = self.clearance.attach(arm)
        g, coal = c.geometry, c.coal
        px, py = float(ts.p[0]), float(ts.p[1])
        goal = (px, py, math.atan2(ts.ae[1], ts.ae[0]))
        T, Ts = c.chassis_at_pose(goal), g.place(ts.q)
        n_ob = len(c.shapes)
        vals = np.full(2 * n_ob + 1, math.inf)
        rows = np.zeros((2 * n_ob + 1, arm.n)) if rates else None
        if rates:
            g.jacobians(ts.q)
            Jth = ts.Jtheta

        def body(w) -> np.ndarray:  # the body's point w: its velocity Jacobian (3 × n)
            w = np.asarray(w, float)
            return np.vstack((ts.J[0] - (w[1] - py) * Jth, ts.J[1] + (w[0] - px) * Jth,
                              np.zeros(arm.n)))  # fmt: skip

        for i, (shape, To) in enumerate(c.shapes):  # the body (o1) to obstacle i: −n · v(w1)
            res = coal.DistanceResult()
            vals[i] = signed_distance(coal, c.chassis, T, shape, To, res)
            if rates:
                rows[i] = -np.asarray(res.normal, float) @ body(res.getNearestPoint1())
        for k in range(len(Ts)):
            for i, (shape, To) in enumerate(c.shapes):  # link k (o1) to obstacle i
                res = coal.DistanceResult()
                d = g.distance(k, Ts[k], shape, To, res)
                if d < vals[n_ob + i]:
                    vals[n_ob + i] = d
                    if rates:
                        n = np.asarray(res.normal, float)
                        rows[n_ob + i] = -n @ g.point_jacobian(k, res.getNearestPoint1())
            res = coal.DistanceResult()  # link k (o1) to the body (o2): n · (v(w2) − v(w1))
            d = g.distance(k, Ts[k], c.chassis, T, res)
            if d < vals[-1]:
                vals[-1] = d
                if rates:
                    n = np.asarray(res.normal, float)
                    rel = body(res.getNearestPoint2()) - g.point_jacobian(k, res.getNearestPoint1())
                    rows[-1] = n @ rel
        return vals, rows

    def _penalty(self, arm, ts, rates: bool = False):
        if self.clearance is None:
            return 0.0, np.zeros(arm.n)
        s, ds = self._clearances(arm, ts, rates)
        b, db = self.barrier(s)
        return float(b.sum()), (db @ ds if rates else None)

    def exact(self, arm, ts):
        """Manipulability's exact gradient less the barrier's: ``b'(s) ∇s`` of each
        clearance from its closest pair (where the closest features change, the one of
        the closest pair; a difference quotient would straddle the change)."""
        mu, g = Manipulability.exact(self, arm, ts)
        P, dP = self._penalty(arm, ts, True)
        return mu - P, g - dP

    def describe(self):
        return {**super().describe(), "k": self.barrier.k, "eps": self.barrier.eps}


class HeadingWindow(Objective):
    """Any objective less a barrier on the meeting pose's heading ``θ = atan2(aey, aex)``
    (the base's final heading, 7.2's "stricter constraints on the robots' final
    orientation"): ``H − b(θ − θ_min) − b(θ_max − θ)`` with its exact gradient
    (``∂θ/∂q`` of 4.29) — ``task.heading_window``.

    Args:
        inner: the objective it restricts; window: ``(θ_min, θ_max)`` (rad);
        k, eps: the barrier's gain and range (rad).
    """

    def __init__(self, inner: Objective, window, k: float = 1e-3, eps: float = 0.2):
        super().__init__(gradient=inner.gradient, fd_step=inner.fd_step)
        self.inner, self.name = inner, inner.name
        lo, hi = (float(w) for w in window)
        self.centre, self.half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        self.window = (lo, hi)
        self.barrier = Barrier(k, eps)

    def _penalty(self, ts) -> tuple[float, np.ndarray]:
        d = wrap_angle(ts.theta - self.centre)
        b, db = self.barrier(np.array((d + self.half, self.half - d)))
        return float(b.sum()), (db[0] - db[1]) * ts.Jtheta

    def value(self, arm, ts):
        return self.inner.value(arm, ts) - self._penalty(ts)[0]

    def evaluate(self, arm, ts):
        H, g = self.inner.evaluate(arm, ts)
        P, dP = self._penalty(ts)
        return H - P, g - dP

    def describe(self):
        return {**self.inner.describe(), "heading_window": list(self.window)}
