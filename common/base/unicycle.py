"""The unicycle (thesis 3.7): ``(v, ω)`` in, the midpoint heading rule, steered offline
by the polar pose regulation (4.39)."""

from __future__ import annotations

import math
from typing import ClassVar

from common.base.kinematics import unicycle_step
from common.base.model import BaseModel, register
from common.core.fields import NONNEG, POS, F

__all__ = ["PoseRegulator", "Unicycle"]


class PoseRegulator:
    """The offline base controller of a unicycle: the pose regulation (4.39) with the
    thesis's ``|ω| ≤ ω_max`` (``base_control.omega_max``; ``v`` is not saturated, as in
    the thesis's code) and, with ``base_control.arrive_xy > 0``, a latched stop at the
    goal (the polar law is singular there).

    Args:
        own: the unicycle's own parameters (``k``, ``arrive_xy``, ``arrive_heading``).
        gains: the offline gains (``omega_max``).
        goal: the goal pose ``(x m, y m, θ rad)``.
    """

    def __init__(self, own, gains, goal):
        # the law's module imports the task's math: once here, not on every tick
        from common.arm.task import wrap_angle
        from common.base.control import pose_regulation

        self._law, self._wrap = pose_regulation, wrap_angle
        self.own, self.gains = own, gains
        self.goal = tuple(goal)
        self.atan_prev = 0.0  # the unwrapped bearing of the previous tick
        self.arrived = False

    def set_goal(self, goal) -> None:
        self.goal = tuple(goal)

    def _at_goal(self, pose) -> bool:
        p, g = self.own, self.goal
        near = math.hypot(pose[0] - g[0], pose[1] - g[1]) < p.arrive_xy
        return near and abs(self._wrap(pose[2] - g[2])) < p.arrive_heading

    def step(self, pose, dt: float) -> tuple[tuple[float, float], int]:
        p, w_max = self.own, self.gains.omega_max
        if self.arrived or (p.arrive_xy > 0.0 and self._at_goal(pose)):
            self.arrived = True
            return (0.0, 0.0), 1
        v, w, self.atan_prev = self._law(pose, self.goal, p.k, self.atan_prev)
        return (v, min(max(w, -w_max), w_max)), 1


@register
class Unicycle(BaseModel):
    """``ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω`` (3.7), integrated by the thesis's midpoint
    heading rule."""

    name = "unicycle"
    order = 1
    online = True
    compiled = True
    physics = True  # the physics plant is a differential drive, driven through (v, ω)
    routes = True  # Dubins curves, followed forwards (it turns in place where it must)
    params: ClassVar[dict] = {
        "k": F("floats", [0.8, 2.5, 3.0], "pose regulation gains k1, k2, k3 (4.39)", length=3),
        "arrive_xy": F(
            "float",
            0.0,
            "offline: stop (latched) once within this distance of the goal and "
            "arrive_heading of its heading (m); 0: never, as the thesis — on a physical "
            "base the polar law's angles flip at the goal and it spins away",
            **NONNEG,
        ),
        "arrive_heading": F("float", 0.005, "the heading band of arrive_xy (rad)", **POS),
    }

    def step(self, pose, u, dt):
        return unicycle_step(pose, u[0], u[1], dt)

    def offline_controller(self, own, gains, goal):
        return PoseRegulator(own, gains, goal)
