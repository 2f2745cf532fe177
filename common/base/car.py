"""The rear-wheel-drive car (thesis 4.40): speed ``u1`` and steering angle ``ψ`` in,
``θ̇ = u1 tan ψ / l`` (``base.wheelbase`` l), parked offline by the two-phase law of
4.3.3 (:class:`~common.base.control.CarParking`). Offline only: the online scheme's base
law is a unicycle's."""

from __future__ import annotations

import math

from common.base.kinematics import unicycle_step
from common.base.model import BaseModel, register

__all__ = ["Car", "CarController"]


class CarController:
    """The offline controller of the car: :class:`~common.base.control.CarParking` to the
    goal (restarted when the goal changes), its speed within ``base_control.v_max``.

    Args:
        sc: the scenario (``base_control.car_*``, ``base.wheelbase``).
        gains: the offline gains (``v_max``, ``wheelbase``).
        goal: the goal pose ``(x m, y m, θ rad)``.
    """

    def __init__(self, sc, gains, goal):
        bc = sc.base_control
        self.gains = gains
        self._args = (bc.car_speed, bc.car_k, bc.car_eps, sc.base.wheelbase,
                      bc.car_steer_max, bc.car_redecide)  # fmt: skip
        self.set_goal(goal)

    def set_goal(self, goal) -> None:
        from common.base.control import CarParking

        self.parking = CarParking(goal, *self._args)

    def step(self, pose, dt: float) -> tuple[float, float, int, float]:
        p = self.gains
        u1, psi = self.parking.step(pose, dt)
        u1 = min(max(u1, -p.v_max), p.v_max)
        return u1, u1 * math.tan(psi) / p.wheelbase, self.parking.phase, psi


@register
class Car(BaseModel):
    """``ẋ = u1 cos θ, ẏ = u1 sin θ, θ̇ = u1 tan ψ / l`` (4.40); the driver receives
    ``(u1, ω, ψ)`` with ``ω = u1 tan ψ / l``."""

    name = "car"
    order = 3
    body = "car"

    def step(self, sc, pose, v, w, steer, dt):
        # ω as the driver applied it: u1 tan ψ / l, or less where [safety] limited it
        return unicycle_step(pose, v, w, dt)

    def offline_controller(self, sc, gains, goal):
        return CarController(sc, gains, goal)
