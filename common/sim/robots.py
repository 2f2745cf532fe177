"""The robots a scenario asks for: the kinematic plants of :mod:`common.sim.plant`, the
physics plants of :mod:`common.sim.physics` or the ROS 2 robots of
:mod:`common.ros2.plants` (``sim.plant``; the agents only), each within its driver's
limits — the same for the in-process simulation and for the agents."""

from __future__ import annotations

from common.sim.plant import ArmLimits, BaseLimits, SimulatedArm, SimulatedBase

__all__ = ["clock_for", "make_arm_plant", "make_base_plant", "measured"]


def make_arm_plant(sc, arm, limits=None):
    """The arm's plant of a scenario (``sim.plant``), within its driver's limits."""
    safety = ArmLimits.from_scenario(sc, arm)
    if sc.sim.plant == "ros2":
        from common.ros2.plants import ros_arm

        return ros_arm(sc, arm, safety)
    if sc.sim.plant == "mujoco":
        from common.sim.physics import MujocoArm

        return MujocoArm(sc, safety)
    return SimulatedArm(arm.q0, limits, safety, _ticks(sc))


def make_base_plant(sc, model: str | None = None):
    """The base's plant of a scenario (``sim.plant``) for base model ``model`` (the
    scenario's ``base.model`` by default), within its driver's limits.

    Raises:
        ConfigError: the physics plant does not model this base.
    """
    from common.base import base_model

    model = model or sc.base.model
    base_model(model).check_plant(sc.sim.plant)
    safety = BaseLimits.from_scenario(sc)
    if sc.sim.plant == "ros2":
        from common.ros2.plants import ros_base

        return ros_base(sc, safety)
    if sc.sim.plant == "mujoco":
        from common.sim.physics import MujocoBase

        return MujocoBase(sc, safety, sc.sim.dt)
    return SimulatedBase(sc.base.start, safety, sc.sim.dt, model, sc, _ticks(sc))


def _ticks(sc):
    """The compiled drivers and integration of the kinematic plants (``sim.compiled``),
    or None."""
    if not sc.sim.compiled:
        return None
    from common.compiled.fastsim import plant_ticks

    return plant_ticks()


def measured(plant) -> dict:
    """What a plant measured of its physics (empty for a kinematic plant)."""
    report = getattr(plant, "physics", None)
    return report() if report is not None else {}


def clock_for(sc, clock: str | None) -> str:
    """The run's clock: as asked, or the default of the plant (wall for ROS 2 robots).

    Raises:
        ConfigError: the lockstep clock for ROS 2 robots.
    """
    from common.core.errors import ConfigError

    if sc.sim.plant == "ros2":
        if clock == "sim":
            raise ConfigError(
                "sim.plant = ros2 runs on the wall clock only: a ROS 2 robot moves in real "
                "time by itself, so a lockstep tick cannot hold it between two commands "
                "(use --clock wall)"
            )
        return "wall"
    return clock or "sim"
