"""The robots a scenario asks for — an entry of the plants' table (:mod:`common.sim.plants`,
``sim.plant``) — each within its driver's limits: the same for the in-process simulation
and for the agents."""

from __future__ import annotations

from common.sim.plant import ArmLimits, BaseLimits
from common.sim.plants import plant

__all__ = ["clock_for", "make_arm_plant", "make_base_plant", "measured"]


def make_arm_plant(sc, arm, limits=None):
    """The arm's plant of a scenario (an entry of the plants' table, ``sim.plant``) for
    ``arm``, clamped to ``limits`` (or None), within its driver's limits."""
    return plant(sc.sim.plant).arm(sc, arm, limits, ArmLimits.from_scenario(sc, arm))


def make_base_plant(sc, model: str | None = None):
    """The base's plant of a scenario (``sim.plant``) for base model ``model`` (the
    scenario's ``base.model`` by default), within its driver's limits.

    Raises:
        ConfigError: the plant does not model this base.
    """
    from common.base import base_model

    model = model or sc.base.model
    p = plant(sc.sim.plant)
    p.check_base(base_model(model))
    return p.base(sc, model, BaseLimits.from_scenario(sc))


def measured(plant) -> dict:
    """What a plant measured of its physics (empty for a kinematic plant)."""
    report = getattr(plant, "physics", None)
    return report() if report is not None else {}


def clock_for(sc, clock: str | None) -> str:
    """The run's clock: as asked, or the default of the plant (wall for ROS 2 robots).

    Raises:
        ConfigError: a clock the plant does not run under.
    """
    return plant(sc.sim.plant).check_clock(clock)
