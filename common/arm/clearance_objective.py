"""The objective that keeps the handover off the floor's obstacles (thesis 7.2): the
planner maximises manipulability less a barrier on the clearance the meeting pose would
leave — the base's body at the end effector's floor projection (heading its approach
axis, the offline goal pose) and the arm's links at ``q`` — to every ``[[obstacles]]``,
measured with coal (:class:`~common.world.clearance.Clearance`). Where the thesis's
optimum puts a robot into an obstacle (refused in one line), this objective's lies clear
of it: ``objective.kind = "clearance-barrier"``.

Its gradient is manipulability's exact one where no clearance is within the barrier's
range, else forward differences (coal's distances are not differentiable where the
closest features change); the compiled planner kernel does not take it.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from common.arm.objectives import Barrier, Manipulability, Objective, Penalized
from common.arm.task import wrap_angle
from common.core.fields import NONNEG, POS, F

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
        c = self.clearance.attach(arm)
        goal = (float(ts.p[0]), float(ts.p[1]), math.atan2(ts.ae[1], ts.ae[0]))
        return np.concatenate((c.base(goal), c.arm(ts.q), [c.robots(goal, ts.q)]))

    def _penalty(self, arm, ts):
        if self.clearance is None:
            return 0.0, np.zeros(arm.n)
        b, _ = self.barrier(self.clearances(arm, ts))
        return float(b.sum()), None

    def exact(self, arm, ts):
        """Manipulability's exact gradient where every clearance is beyond the barrier's
        range by more than a difference step can move a link (2 cm: no term acts within
        the step), else forward differences of the whole."""
        if self.clearance is None or self.clearances(arm, ts).min() >= self.barrier.eps + 0.02:
            return Manipulability.exact(self, arm, ts)
        return self.finite_difference(arm, ts)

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
