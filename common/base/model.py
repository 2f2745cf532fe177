"""What a mobile base model is, and the table the models register in.

A model is one object (a :class:`BaseModel`) in one module of :mod:`common.base`: its
plant's kinematics (:meth:`BaseModel.step`), the offline scheme's controller for it
(:meth:`BaseModel.offline_controller`) and what the rest of the project can do with it
(the online scheme, the compiled path, the physics plant, the scene's body). The
scenario's choices (``base.model``), the command line (``--base``), the agents, the
plants, the compiled path and the figures all read :data:`TABLE`.
"""

from __future__ import annotations

from typing import ClassVar, Protocol

from common.core.registry import Table

__all__ = ["TABLE", "BaseController", "BaseModel", "base_model", "names", "register"]


class BaseController(Protocol):
    """The offline scheme's base controller: the goal pose in, a command per tick out."""

    def set_goal(self, goal) -> None:
        """The goal pose ``(x m, y m, θ rad)`` (from the plan or the meeting-point query)."""

    def step(self, pose, dt: float) -> tuple[float, float, int, float]:
        """``(v m/s, ω rad/s, phase, steering ψ rad)`` at ``pose`` for a tick of ``dt`` s."""


class BaseModel:
    """A mobile base model.

    Class attributes:
        name: the choice (``base.model``, ``--base``).
        order: where it is listed among the choices.
        online: the online scheme can drive it (its base law is the input-output
            linearisation of a unicycle's ``(v, ω)``, 5.4-5.8).
        compiled: the compiled kernel (:mod:`common.compiled.fastsim`) runs it — its
            kinematics are the unicycle's and its controller the pose regulation (4.39).
        physics: the MuJoCo plant (``sim.plant = "mujoco"``) models it.
        body: the scene's body for it: ``diff-drive`` or ``car``.
        params: its own parameters, ``{key: Field}`` — its offline controller's gains:
            the scenario's ``[base_control.NAME]`` (``section``: another model's section
            it shares, or None).
    """

    name: ClassVar[str] = ""
    order: ClassVar[int] = 100
    online: ClassVar[bool] = False
    compiled: ClassVar[bool] = False
    physics: ClassVar[bool] = False
    body: ClassVar[str] = "diff-drive"
    params: ClassVar[dict] = {}
    section: ClassVar[str | None] = None

    def step(self, pose, v: float, w: float, steer: float, dt: float):
        """The plant's kinematics over ``dt`` s under the applied command.

        Args:
            pose: ``(x m, y m, θ rad)``.
            v: the applied linear speed (m/s).
            w: the applied angular speed (rad/s), after the driver's limits.
            steer: the applied steering angle (rad; 0 for a model without one).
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
