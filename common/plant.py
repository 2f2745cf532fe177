"""The robots' plants, behind the interface a real robot driver would implement.

A plant takes a velocity command (:meth:`command`), lets time pass (:meth:`advance`:
integration for the simulated robots, a no-op for a driver whose robot moves by
itself) and reports its state (:meth:`read`). The in-process simulation and the
agents drive the very same plants, so a lockstep distributed run is bit-for-bit the
in-process one.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from common.base.models import unicycle_step

__all__ = ["ArmPlant", "BasePlant", "SimulatedArm", "SimulatedBase", "arm_plant_step"]


class ArmPlant(Protocol):
    nq: int

    def command(self, qdot: np.ndarray) -> None: ...
    def advance(self, dt: float) -> None: ...
    def read(self) -> np.ndarray: ...


class BasePlant(Protocol):
    def command(self, v: float, w: float, steer: float = 0.0) -> None: ...
    def advance(self, dt: float) -> None: ...
    def read(self) -> tuple[float, float, float]: ...


def arm_plant_step(q: np.ndarray, qdot: np.ndarray, dt: float, limits=None) -> np.ndarray:
    """Joint integration ``q += q̇ dt``; with ``limits = (lower, upper)`` (full
    configuration bounds) the result is clamped to them, as the thesis's commented-out
    code would."""
    q = q + qdot * dt
    if limits is not None:
        np.clip(q, limits[0], limits[1], out=q)
    return q


class SimulatedArm:
    """Joint integration ``q += q̇ dt`` (clamped to ``limits`` when given)."""

    def __init__(self, q0, limits=None):
        self.q = np.array(q0, dtype=float)
        self.nq = self.q.size
        self.qdot = np.zeros(self.nq)
        self.limits = limits

    def command(self, qdot) -> None:
        self.qdot = np.asarray(qdot, dtype=float)

    def advance(self, dt: float) -> None:
        self.q = arm_plant_step(self.q, self.qdot, dt, self.limits)

    def read(self) -> np.ndarray:
        return self.q.copy()


class SimulatedBase:
    """The base driven through ``(v, ω)`` with the thesis's midpoint heading rule: the
    unicycle, the differential drive (whose wheel speeds give ``v, ω`` by 3.8) and the
    car (its steering angle ``ψ`` arrives with ``ω = v tan ψ / l``)."""

    def __init__(self, start):
        self.pose = tuple(float(x) for x in start)
        self.v = self.w = self.steer = 0.0

    def command(self, v: float, w: float, steer: float = 0.0) -> None:
        self.v, self.w, self.steer = float(v), float(w), float(steer)

    def advance(self, dt: float) -> None:
        self.pose = unicycle_step(self.pose, self.v, self.w, dt)

    def read(self) -> tuple[float, float, float]:
        return self.pose
