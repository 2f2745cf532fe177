"""What each robot says on the wire: its command type in, its state out, around its
plant (:mod:`common.sim.plant`, whose drivers enforce the safety limits)."""

from __future__ import annotations

import numpy as np

from common.net.messages import ArmCommand, ArmState, BaseCommand, BaseState, now_ns
from common.sim.plant import ArmPlant, BasePlant
from common.sim.robots import measured

__all__ = ["ArmAdapter", "BaseAdapter"]


def _close(plant) -> None:
    close = getattr(plant, "close", None)  # a ROS 2 robot: zero published, the node left
    if close is not None:
        close()


def _safety(plant) -> dict:
    safety = getattr(plant, "safety", None)
    return {} if safety is None else safety.counts.to_dict()


class ArmAdapter:
    """Messages of the arm: ArmCommand in, ArmState out."""

    role = "arm"
    command_type = ArmCommand

    def __init__(self, plant: ArmPlant):
        self.plant = plant
        self.nq = plant.nq
        self.applied = np.zeros(self.nq)

    def set(self, qdot) -> None:
        self.plant.command(np.asarray(qdot, dtype=float))
        self.applied = self.plant.qdot  # what the driver let through

    def zero(self) -> None:
        self.applied = np.zeros(self.nq)
        self.plant.command(self.applied)

    def state(self, seq: int, tick: int) -> ArmState:
        return ArmState(
            "arm",
            seq,
            tick,
            now_ns(),
            tuple(self.plant.read().tolist()),
            tuple(self.applied.tolist()),
        )

    def safety(self) -> dict:
        return _safety(self.plant)

    def close(self) -> None:
        """Let go of the robot (a ROS 2 robot: zero published and delivered)."""
        _close(self.plant)

    def physics(self) -> dict:
        return measured(self.plant)


class BaseAdapter:
    """Messages of the base: BaseCommand in, BaseState out, each carrying the command in
    the base model's own components (``u``).

    Args:
        plant: the base's plant.
        model: its :class:`~common.base.model.BaseModel`.
    """

    role = "base"
    command_type = BaseCommand

    def __init__(self, plant: BasePlant, model):
        self.plant, self.model = plant, model
        self.nq = len(model.command)  # the components a command must have
        self.u = model.zero()
        self.phase = 1

    def set(self, values) -> None:
        """Apply ``u`` (the first ``len(model.command)`` values) and, where the
        coordinator said it (one value more), its phase (reported back in the base's
        state, for those who watch)."""
        u = tuple(float(x) for x in values[: self.nq])
        if len(values) > self.nq:
            self.phase = int(values[self.nq])
        self.plant.command(u)
        self.u = self.plant.u

    def zero(self) -> None:
        self.u = self.model.zero()
        self.plant.command(self.u)

    def state(self, seq: int, tick: int) -> BaseState:
        pose = tuple(self.plant.read())
        return BaseState("base", seq, tick, now_ns(), pose, self.u, self.phase)

    def safety(self) -> dict:
        return _safety(self.plant)

    def close(self) -> None:
        """Let go of the robot (a ROS 2 robot: zero published and delivered)."""
        _close(self.plant)

    def physics(self) -> dict:
        return measured(self.plant)
