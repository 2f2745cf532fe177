"""An omnidirectional base of a third party — a mecanum platform such as KUKA's KMR: its
command is its body twist ``(vx, vy, ω)``, it moves sideways as readily as ahead, and it
drives to the meeting pose along the straight line while it turns to the goal heading.

One file and one registration (the entry point ``omni = omnibase:Omni`` in the group
``rendezvous.base_models``); nothing inside the project names it.
"""

from __future__ import annotations

import math
from typing import ClassVar

from common.base import BaseModel
from common.base.kinematics import planar_step
from common.core.fields import POS, F


def _wrap(a: float) -> float:
    return math.remainder(a, math.tau)


class OmniRegulator:
    """The offline controller: a world velocity ``k (goal − p)`` within ``v_max`` and
    ``ω = k_θ wrap(θ_goal − θ)`` within ``ω_max``, turned into the body frame at the
    heading the plant integrates with (the midpoint ``θ + ω dt/2``) — so the base's
    position moves exactly along the world velocity. ``V = ½|e|² + ½e_θ²`` decreases
    strictly (``V̇ = −k|e|² − k_θ e_θ²`` unsaturated).

    Args:
        own: ``[base_control.omni]`` (``k``, ``k_theta``).
        gains: the offline gains (``v_max``, ``omega_max``).
        goal: the goal pose ``(x m, y m, θ rad)``.
    """

    def __init__(self, own, gains, goal):
        self.own, self.gains = own, gains
        self.set_goal(goal)

    def set_goal(self, goal) -> None:
        self.goal = tuple(float(g) for g in goal)

    def step(self, pose, dt: float):
        (x, y, th), (gx, gy, gth) = pose, self.goal
        vxw, vyw = self.own.k * (gx - x), self.own.k * (gy - y)
        speed = math.hypot(vxw, vyw)
        if speed > self.gains.v_max:
            vxw, vyw = vxw * self.gains.v_max / speed, vyw * self.gains.v_max / speed
        w_max = self.gains.omega_max
        w = min(max(self.own.k_theta * _wrap(gth - th), -w_max), w_max)
        h = th + 0.5 * w * dt
        c, s = math.cos(h), math.sin(h)
        return (c * vxw + s * vyw, -s * vxw + c * vyw, w), 1


class Omni(BaseModel):
    """``ẋ = vx cos θ − vy sin θ``, ``ẏ = vx sin θ + vy cos θ``, ``θ̇ = ω``."""

    name = "omni"
    order = 10
    command: ClassVar[tuple] = ("vx", "vy", "w")
    units: ClassVar[tuple] = ("m/s", "m/s", "rad/s")
    lateral = True
    params: ClassVar[dict] = {
        "k": F("float", 0.8, "position gain (1/s)", **POS),
        "k_theta": F("float", 1.5, "heading gain (1/s)", **POS),
    }

    def twist(self, u):
        return (u[0], u[1], u[2])

    def from_twist(self, vx, vy, wz):
        return (vx, vy, wz)

    def limit(self, u, prev, limits, dt):
        """The planar speed ``|(vx, vy)| ≤ v_max`` (scaled, its direction kept), ``|ω| ≤
        omega_max``; refused whole beyond ``refuse_factor`` × a limit; with ``accel_max``
        the change of the planar velocity at most ``accel_max·dt``."""
        vx, vy, w = u
        speed = math.hypot(vx, vy)
        ratio = max(speed / limits.v_max, abs(w) / limits.omega_max)
        if not all(map(math.isfinite, u)) or ratio > limits.refuse_factor:
            limits.counts.refused += 1
            return self.zero()
        clamped = ratio > 1.0
        if speed > limits.v_max:
            vx, vy = vx * limits.v_max / speed, vy * limits.v_max / speed
        w = min(max(w, -limits.omega_max), limits.omega_max)
        dvx, dvy = vx - prev[0], vy - prev[1]
        dv, most = math.hypot(dvx, dvy), limits.accel_max * dt
        if limits.accel_max > 0.0 and dv > most:
            vx, vy = prev[0] + dvx * most / dv, prev[1] + dvy * most / dv
            clamped = True
        if clamped:
            limits.counts.clamped += 1
        else:
            limits.counts.ok += 1
        return (vx, vy, w)

    def step(self, pose, u, dt):
        return planar_step(pose, u[0], u[1], u[2], dt)

    def offline_controller(self, own, gains, goal):
        return OmniRegulator(own, gains, goal)
