"""What a receiver does with the states it hears late: one table of estimators
(:data:`TABLE`), each with its own parameters (the scenario's ``[network.NAME]``) and
the filters it makes for the arm's joints, the base's pose and the end effector.

Adding an estimator is one entry here (a subclass of :class:`Estimator` with
``@register``) or one from another package through the entry-point group
``rendezvous.estimators``. This module imports no math at module level; the filters
(:mod:`common.control.estimation`, filterpy) are imported when one is made.
"""

from __future__ import annotations

from typing import ClassVar

from common.core.fields import POS, F, Params
from common.core.registry import Table

__all__ = ["TABLE", "Estimator", "estimator", "names", "register"]


class Estimator:
    """An estimator of the robots' states from delayed messages.

    Class attributes:
        name: the name users choose it by (``network.estimator``, ``--estimator``).
        order: where it is listed.
        predicts: it predicts through the delay (a run with it is not a plain one).
        params: its own parameters, ``{key: Field}``: the scenario's ``[network.NAME]``.

    Each hook takes the estimator's own parameters ``own``
    (:class:`~common.core.fields.Params`) and the step ``dt`` (s); ``compiled``: the
    compiled prediction where the estimator has one.
    """

    name: ClassVar[str] = ""
    order: ClassVar[int] = 100
    predicts: ClassVar[bool] = True
    params: ClassVar[dict] = {}

    def arm(self, own: Params, nq: int, dt: float, compiled: bool = False):
        """The filter of the arm's ``nq`` joint positions under commanded velocities."""
        raise NotImplementedError

    def base(self, own: Params, dt: float, compiled: bool = False, lateral: bool = False):
        """The filter of the base's pose ``[x, y, θ]`` under commanded ``(v, ω)`` — with
        ``lateral`` (a base that moves sideways, asked only for one) under its body
        twist ``(vx, vy, ω)``."""
        raise NotImplementedError

    def end_effector(self, own: Params, dt: float):
        """The filter of the end effector's ``[x, y, θ, ẋ, ẏ, θ̇]`` (decentralized base)."""
        raise NotImplementedError


TABLE = Table("estimator", "network.estimator", Estimator, group="rendezvous.estimators",
              section="network")  # fmt: skip
"""The estimators, by name (:class:`~common.core.registry.Table`)."""

register = TABLE.register
names = TABLE.names
estimator = TABLE.get


@register
class HoldLastMessage(Estimator):
    """The newest message as it is: no prediction (the thesis's receiver)."""

    name = "none"
    order = 1
    predicts = False

    def arm(self, own, nq, dt, compiled=False):
        from common.control.estimation import HoldLast

        return HoldLast(dt)

    def base(self, own, dt, compiled=False, lateral=False):
        return self.arm(own, 3, dt)

    def end_effector(self, own, dt):
        return self.arm(own, 6, dt)


@register
class Kalman(Estimator):
    """Kalman prediction to now: a KF of the joints, an EKF of the unicycle's pose, a
    constant-velocity KF of the end effector."""

    name = "kf"
    order = 2
    params: ClassVar[dict] = {
        "q_arm": F("float", 1e-6, "process noise of the arm's joints per step (rad²)", **POS),
        "q_base": F("float", 1e-6, "process noise of the base's pose per step", **POS),
        "q_ee": F("float", 1e-2, "acceleration noise of the end effector per step", **POS),
    }

    def arm(self, own, nq, dt, compiled=False):
        from common.control.estimation import IntegratorKF

        return IntegratorKF(nq, dt, own.q_arm, compiled=compiled)

    def base(self, own, dt, compiled=False, lateral=False):
        from common.control.estimation import UnicycleEKF

        return UnicycleEKF(dt, own.q_base, compiled=compiled, lateral=lateral)

    def end_effector(self, own, dt):
        from common.control.estimation import ConstantVelocityKF

        return ConstantVelocityKF(dt, own.q_ee)
