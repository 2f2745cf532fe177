"""What a mobile base model is, and the table the models register in.

A model is one object (a :class:`BaseModel`) in one module of :mod:`common.base`: its
plant's kinematics (:meth:`BaseModel.step`), the offline scheme's controller for it
(:meth:`BaseModel.offline_controller`) and what the rest of the project can do with it
(the online scheme, the compiled path, the physics plant, the scene's body). The
scenario's choices (``base.model``), the command line (``--base``), the agents, the
plants, the compiled path and the figures all read :data:`TABLE`.
"""

from __future__ import annotations

import math
from typing import ClassVar, Protocol

from common.core.registry import Table

__all__ = ["REFUSED", "TABLE", "BaseController", "BaseModel", "base_model", "names", "register"]

REFUSED = 2
"""A driver's verdict on a command it refused whole (0 applied as it came, 1 clamped)."""


class BaseController(Protocol):
    """The offline scheme's base controller: the goal pose in, a command per tick out."""

    def set_goal(self, goal) -> None:
        """The goal pose ``(x m, y m, θ rad)`` (from the plan or the meeting-point query)."""

    def step(self, pose, dt: float) -> tuple[tuple, int]:
        """``(u, phase)`` at ``pose`` for a tick of ``dt`` s: the model's own command
        (:attr:`BaseModel.command`) and the controller's phase."""


class BaseModel:
    """A mobile base model.

    Class attributes:
        name: the choice (``base.model``, ``--base``).
        order: where it is listed among the choices.
        command: the names of its command's components, in order — its own type, carried
            as they are by the messages, the plants, the recorder (``u``) and run.mcap:
            ``("v", "w")`` for a unicycle, ``("vx", "vy", "w")`` for an omnidirectional
            base.
        units: the units of ``command``'s components.
        lateral: it moves sideways (its :meth:`twist` has a ``vy``): the estimators
            predict it under ``(vx, vy, ω)``, not a unicycle's ``(v, ω)``.
        online: the online scheme can drive it (its base law is the input-output
            linearisation of a unicycle's ``(v, ω)``, 5.4-5.8).
        compiled: the compiled kernel (:mod:`common.compiled.fastsim`) runs it — its
            kinematics are the unicycle's and its controller the pose regulation (4.39).
        physics: the MuJoCo plant (``sim.plant = "mujoco"``, a differential drive driven
            through ``(v, ω)``) models it; that plant refuses the others in one line.
        body: the scene's body for it: ``diff-drive`` or ``car``.
        routes: it can follow a route around obstacles (:mod:`common.planning.route`,
            through :meth:`follow`); a model that cannot drives its law through them.
        reverses: its route may drive backwards (Reeds–Shepp curves; else Dubins).
        params: its own parameters, ``{key: Field}`` — its offline controller's gains:
            the scenario's ``[base_control.NAME]`` (``section``: another model's section
            it shares, or None).
    """

    name: ClassVar[str] = ""
    order: ClassVar[int] = 100
    command: ClassVar[tuple[str, ...]] = ("v", "w")
    units: ClassVar[tuple[str, ...]] = ("m/s", "rad/s")
    lateral: ClassVar[bool] = False
    online: ClassVar[bool] = False
    compiled: ClassVar[bool] = False
    physics: ClassVar[bool] = False
    body: ClassVar[str] = "diff-drive"
    routes: ClassVar[bool] = False
    reverses: ClassVar[bool] = False
    params: ClassVar[dict] = {}
    section: ClassVar[str | None] = None

    def zero(self) -> tuple:
        """The command that stops it."""
        return (0.0,) * len(self.command)

    def twist(self, u) -> tuple[float, float, float]:
        """The body twist ``(vx m/s, vy m/s, ωz rad/s)`` the command ``u`` asks for, in
        the base's own frame (a ROS 2 ``Twist``'s ``linear.x``, ``linear.y``,
        ``angular.z``). The default reads ``u = (v, ω, …)``."""
        return (u[0], 0.0, u[1])

    def from_twist(self, vx: float, vy: float, wz: float) -> tuple:
        """The command that realises a body twist (what a ROS 2 base hears on its
        ``cmd_vel``), the components it cannot carry dropped. The default: ``(v, ω)``."""
        return (vx, wz)

    def limit(self, u, prev, limits, dt: float) -> tuple:
        """The command as the base's driver applies it.

        Args:
            u: the command asked (the model's own components).
            prev: the command applied the tick before.
            limits: the driver's :class:`~common.sim.plant.BaseLimits`.
            dt: the tick (s), for the acceleration limit.

        Returns:
            ``u`` within the limits (the default: ``|v| ≤ v_max``, ``|ω| ≤ omega_max``
            on ``u = (v, ω, …)``, the other components as they came), zero when refused.
        """
        v, w, verdict = limits.judge(u[0], u[1], prev[0], dt)
        return self.zero() if verdict == REFUSED else (v, w, *u[2:])

    def turning_radius(self, own, gains, route) -> float:
        """The smallest turning circle of its route (m): ``route.turning_radius`` (the
        scenario's ``[route]``) unless the model has one of its own."""
        return float(route.turning_radius)

    def follow(self, v: float, kappa: float, own, gains, turn: float | None = None) -> tuple:
        """The command that drives along a path: speed ``v`` (m/s) on a curve of
        curvature ``kappa`` (1/m), slowed where the curve asks more than ``omega_max``;
        with ``turn`` (rad), a turn in place towards a heading that far round instead.
        The default is a unicycle's ``(v, ω)``."""
        w_max = gains.omega_max
        if turn is not None:
            return (0.0, min(max(2.0 * turn, -w_max), w_max))
        w = v * kappa
        if abs(w) > w_max:
            v, w = v * w_max / abs(w), math.copysign(w_max, w)
        return (v, w)

    def step(self, pose, u, dt: float):
        """The plant's kinematics over ``dt`` s under the applied command.

        Args:
            pose: ``(x m, y m, θ rad)``.
            u: the applied command (the model's own components, after the driver).
            dt: the step (s).

        Returns:
            The next pose ``(x, y, θ)``.
        """
        raise NotImplementedError

    def offline_controller(self, own, gains, goal) -> BaseController:
        """The offline scheme's controller of this model.

        Args:
            own: its own parameters (:class:`~common.core.fields.Params` of ``params``).
            gains: the offline gains (:class:`~common.control.controllers.OfflineGains`:
                the speed limits, the base's geometry).
            goal: the goal pose ``(x m, y m, θ rad)``.
        """
        raise NotImplementedError


TABLE = Table("base model", "base model", BaseModel, group="rendezvous.base_models",
              section="base_control")  # fmt: skip
"""The base models, by name (:class:`~common.core.registry.Table`)."""

register = TABLE.register
names = TABLE.names
base_model = TABLE.get
