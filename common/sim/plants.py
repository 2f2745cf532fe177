"""What the robots are stepped by: one table of plants (:data:`TABLE`, ``sim.plant``) —
the thesis's kinematic integration, MuJoCo physics, ROS 2 robots — each saying what it
steps, which clocks it runs under and what it supports.

Adding a plant is one entry (a subclass of :class:`Plant` with ``@register``), or one
from another package through the entry-point group ``rendezvous.plants``: the schema's
``sim.plant``, ``--plant`` of the agents and ``run``, the in-process driver and the
agents' plants all read the table. The ROS 2 plant lives with the ROS 2 side
(:mod:`common.ros2.plant`, imported when the table is first asked).
"""

from __future__ import annotations

from typing import ClassVar

from common.core.errors import ConfigError
from common.core.registry import Table

__all__ = ["TABLE", "Plant", "names", "plant", "register"]


class Plant:
    """A plant of both robots.

    Class attributes:
        name: the name users choose it by (``sim.plant``, ``--plant``).
        order: where it is listed.
        clocks: the clocks it runs under (``sim``: lockstep; ``wall``), its default first.
        in_process: ``simulate`` can step it (a real robot moves by itself: agents only).
        decentralized: it runs the decentralized schemes.
        params: its own parameters, ``{key: Field}`` (``section``: where they live).
        section: the scenario section of its parameters, or None (``[sim.NAME]``).
    """

    name: ClassVar[str] = ""
    order: ClassVar[int] = 100
    clocks: ClassVar[tuple] = ("sim", "wall")
    in_process: ClassVar[bool] = True
    decentralized: ClassVar[bool] = True
    params: ClassVar[dict] = {}
    section: ClassVar[str | None] = None

    def supports(self, model) -> bool:
        """It models a base of ``model`` (a :class:`~common.base.model.BaseModel`)."""
        return True

    def check_base(self, model) -> None:
        """Refuse a base model the plant cannot carry (ConfigError, one line)."""
        if not self.supports(model):
            takes = [n for n, m in _bases() if self.supports(m)]
            raise ConfigError(
                f"sim.plant = {self.name} models a {' or '.join(takes)} base; base.model = "
                f"{model.name} is not one (its command ({', '.join(model.command)}) is not "
                "one this plant carries)"
            )

    def check_clock(self, clock: str | None) -> str:
        """The run's clock: ``clock``, or the plant's default when None.

        Raises:
            ConfigError: a clock it does not run under.
        """
        if clock is None:
            return self.clocks[0]
        if clock not in self.clocks:
            raise ConfigError(f"sim.plant = {self.name} runs on the {' or '.join(self.clocks)} "
                              f"clock, not {clock} (use --clock {self.clocks[0]})")  # fmt: skip
        return clock

    def check(self, sc, arm) -> None:
        """Refuse a bad section of its own before any process starts (ConfigError)."""

    def arm(self, sc, arm, limits, safety):
        """The arm's plant (an ``ArmPlant``) for ``arm`` (the run's
        :class:`~common.arm.model.ArmModel`), clamped to ``limits`` (full-configuration
        bounds, or None) within its driver's ``safety`` (``ArmLimits``)."""
        raise NotImplementedError

    def base(self, sc, model: str, safety):
        """The base's plant (a ``BasePlant``) of base model ``model`` within its driver's
        ``safety`` (``BaseLimits``)."""
        raise NotImplementedError


def _bases():
    from common.base import TABLE as BASES

    return BASES.items()


TABLE = Table("plant", "sim.plant", Plant, group="rendezvous.plants", section="sim",
              lazy={"ros2": "common.ros2.plant:Ros2Plant"})  # fmt: skip
"""The plants, by name (:class:`~common.core.registry.Table`)."""

register = TABLE.register
names = TABLE.names
plant = TABLE.get


def compiled_ticks(sc):
    """The compiled path's drivers and integration of the kinematic plants
    (``sim.compiled``), or None: their Python twins (:mod:`common.sim.plant_ticks`, the
    kernels' bits without loading numba in a robot's process)."""
    if not sc.sim.compiled:
        return None
    from common.sim.plant_ticks import ticks

    return ticks()


@register
class Kinematic(Plant):
    """The thesis's integration: ``q += q̇ dt``, the base model's own kinematics."""

    name = "kinematic"
    order = 1

    def arm(self, sc, arm, limits, safety):
        from common.sim.plant import SimulatedArm

        return SimulatedArm(arm.q0, limits, safety, compiled_ticks(sc))

    def base(self, sc, model, safety):
        from common.sim.plant import SimulatedBase

        return SimulatedBase(sc.base.start, safety, sc.sim.dt, model, compiled_ticks(sc))


@register
class Mujoco(Plant):
    """MuJoCo physics: masses, velocity servos within torque limits, wheels on a floor."""

    name = "mujoco"
    order = 2

    def supports(self, model) -> bool:
        return bool(model.physics)  # the physics plant is a differential drive

    def arm(self, sc, arm, limits, safety):
        from common.sim.physics import MujocoArm

        return MujocoArm(sc, arm, safety)

    def base(self, sc, model, safety):
        from common.sim.physics import MujocoBase

        return MujocoBase(sc, safety, sc.sim.dt)
