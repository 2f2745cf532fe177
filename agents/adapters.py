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
    """Messages of the base: BaseCommand in, BaseState out."""

    role = "base"
    command_type = BaseCommand
    nq = None

    def __init__(self, plant: BasePlant):
        self.plant = plant
        self.v = self.w = self.steer = 0.0
        self.phase = 1

    def set(self, values) -> None:
        """Apply ``(v, ω, steer)`` and, where the coordinator said it, its phase (reported
        back in the base's state, for those who watch)."""
        v, w, steer = (float(x) for x in values[:3])
        if len(values) > 3:
            self.phase = int(values[3])
        self.plant.command(v, w, steer)
        self.v, self.w, self.steer = self.plant.v, self.plant.w, self.plant.steer

    def zero(self) -> None:
        self.v = self.w = self.steer = 0.0
        self.plant.command(0.0, 0.0, 0.0)

    def state(self, seq: int, tick: int) -> BaseState:
        pose = tuple(self.plant.read())
        return BaseState("base", seq, tick, now_ns(), pose, self.v, self.w, self.steer, self.phase)

    def safety(self) -> dict:
        return _safety(self.plant)

    def close(self) -> None:
        """Let go of the robot (a ROS 2 robot: zero published and delivered)."""
        _close(self.plant)

    def physics(self) -> dict:
        return measured(self.plant)
