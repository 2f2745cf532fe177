"""The rear-wheel-drive car (thesis 4.40): speed ``u1`` and steering angle ``ψ`` in,
``θ̇ = u1 tan ψ / l`` (``base.wheelbase`` l), parked offline by the two-phase law of
4.3.3 (:class:`~common.base.control.CarParking`). Offline only: the online scheme's base
law is a unicycle's."""

from __future__ import annotations

import math
from typing import ClassVar

from common.base.kinematics import unicycle_step
from common.base.model import BaseModel, register
from common.core.fields import NONNEG, POS, F

__all__ = ["Car", "CarController"]


class CarController:
    """The offline controller of the car: :class:`~common.base.control.CarParking` to the
    goal (restarted when the goal changes), its speed within ``base_control.v_max``.

    Args:
        own: the car's own parameters (``[base_control.car]``).
        gains: the offline gains (``v_max``, ``wheelbase``).
        goal: the goal pose ``(x m, y m, θ rad)``.
    """

    def __init__(self, own, gains, goal):
        self.gains = gains
        self._args = (own.speed, own.k, own.eps, gains.wheelbase, own.steer_max,
                      own.redecide)  # fmt: skip
        self.set_goal(goal)

    def set_goal(self, goal) -> None:
        from common.base.control import CarParking

        self.parking = CarParking(goal, *self._args)

    def step(self, pose, dt: float) -> tuple[tuple[float, float, float], int]:
        p = self.gains
        u1, psi = self.parking.step(pose, dt)
        u1 = min(max(u1, -p.v_max), p.v_max)
        return (u1, u1 * math.tan(psi) / p.wheelbase, psi), self.parking.phase


@register
class Car(BaseModel):
    """``ẋ = u1 cos θ, ẏ = u1 sin θ, θ̇ = u1 tan ψ / l`` (4.40); the driver receives
    ``(u1, ω, ψ)`` with ``ω = u1 tan ψ / l``."""

    name = "car"
    order = 3
    command: ClassVar[tuple] = ("v", "w", "steer")
    units: ClassVar[tuple] = ("m/s", "rad/s", "rad")
    body = "car"
    routes = True
    reverses = True  # Reeds–Shepp curves: it parks forwards and backwards
    params: ClassVar[dict] = {
        "speed": F("float", 0.5, "phase 1 speed |V1| (m/s)", **POS),
        "k": F("floats", [4.0, 3.0, 1.0], "gains k1, k2, k3 (4.42–4.43)", length=3),
        "eps": F("floats", [0.003, 0.005], "phase switch ε1 (m), ε2 (rad)", length=2),
        "steer_max": F("float", 0.7, "steering limit |ψ| (rad)", **POS),
        "redecide": F(
            "float",
            0.0,
            "re-decide the driving direction after this distance (m); 0: never",
            **NONNEG,
        ),
    }

    def from_twist(self, vx, vy, wz):
        # a Twist carries no steering angle: a car's driver (an Ackermann controller)
        # derives it from (v, ω) and its own wheelbase
        return (vx, wz, 0.0)

    def turning_radius(self, own, gains, route):
        return gains.wheelbase / math.tan(own.steer_max)

    def follow(self, v, kappa, own, gains, turn=None):
        if turn is not None:  # a car cannot turn in place: it stops
            return self.zero()
        wheelbase = gains.wheelbase
        psi = min(max(math.atan(wheelbase * kappa), -own.steer_max), own.steer_max)
        v = min(max(v, -gains.v_max), gains.v_max)
        return (v, v * math.tan(psi) / wheelbase, psi)

    def step(self, pose, u, dt):
        # ω as the driver applied it: u1 tan ψ / l, or less where [safety] limited it
        return unicycle_step(pose, u[0], u[1], dt)

    def offline_controller(self, own, gains, goal):
        return CarController(own, gains, goal)
