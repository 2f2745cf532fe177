"""The robots an agent drives, behind the interface a real robot driver would implement.

A plant takes a velocity command (:meth:`command`), lets time pass (:meth:`advance`:
integration for the simulated robots, a no-op for a driver whose robot moves by
itself) and reports its state (:meth:`read`). The simulated plants integrate with the
same functions as the in-process simulation, so a lockstep distributed run is
bit-for-bit the same.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from common.sim import arm_plant_step, base_plant_step

__all__ = ["ArmPlant", "BasePlant", "SimulatedArm", "SimulatedBase"]


class ArmPlant(Protocol):
    nq: int

    def command(self, qdot: np.ndarray) -> None: ...
    def advance(self, dt: float) -> None: ...
    def read(self) -> np.ndarray: ...


class BasePlant(Protocol):
    def command(self, v: float, w: float, steer: float = 0.0) -> None: ...
    def advance(self, dt: float) -> None: ...
    def read(self) -> tuple[float, float, float]: ...


class SimulatedArm:
    """Joint integration ``q += q̇ dt`` (clamped to ``limits`` when given)."""

    def __init__(self, q0, limits=None):
        self.q = np.array(q0, dtype=float)
        self.nq = self.q.size
        self.qdot = np.zeros(self.nq)
        self.limits = limits

    def command(self, qdot):
        self.qdot = np.asarray(qdot, dtype=float)

    def advance(self, dt):
        self.q = arm_plant_step(self.q, self.qdot, dt, self.limits)

    def read(self):
        return self.q.copy()


class SimulatedBase:
    """Unicycle / differential drive / car driven through ``(v, ω)`` (the car's steering
    angle arrives with its ``ω = v tan ψ / l``), midpoint heading rule."""

    def __init__(self, start):
        self.pose = tuple(float(x) for x in start)
        self.v = self.w = self.steer = 0.0

    def command(self, v, w, steer=0.0):
        self.v, self.w, self.steer = float(v), float(w), float(steer)

    def advance(self, dt):
        self.pose = base_plant_step(self.pose, self.v, self.w, dt)

    def read(self):
        return self.pose
