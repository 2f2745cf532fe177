"""The robots' plants, behind the interface a real robot driver would implement.

A plant takes a velocity command (:meth:`command`), lets time pass (:meth:`advance`:
integration for the simulated robots, a no-op for a driver whose robot moves by
itself) and reports its state (:meth:`read`). The in-process simulation and the
agents drive the very same plants, so a lockstep distributed run is bit-for-bit the
in-process one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

__all__ = [
    "ArmLimits",
    "ArmPlant",
    "BaseLimits",
    "BasePlant",
    "SimulatedArm",
    "SimulatedBase",
    "arm_plant_step",
]


@dataclass
class _Verdicts:
    """How many commands were applied as they came, clamped, or refused."""

    ok: int = 0
    clamped: int = 0
    refused: int = 0

    def to_dict(self) -> dict:
        return dict(self.__dict__)

    def count(self, verdict: int) -> None:
        """Count a compiled driver's verdict (0 ok, 1 clamped, 2 refused)."""
        if verdict == 0:
            self.ok += 1
        elif verdict == 1:
            self.clamped += 1
        else:
            self.refused += 1


@dataclass
class ArmLimits:
    """What the arm's driver enforces whatever it is told (``[safety]``): joint
    velocities within ``qdot_max`` (the URDF's limits × ``safety.qdot_scale``) —
    clamped, and refused whole (zero velocity) beyond ``refuse_factor`` × the limit —
    and, with ``q_bounds``, the joint positions within the URDF's."""

    qdot_max: np.ndarray
    q_bounds: tuple | None
    refuse_factor: float
    counts: _Verdicts = field(default_factory=_Verdicts)

    @classmethod
    def from_scenario(cls, sc, arm) -> ArmLimits:
        s = sc.safety
        bounds = (arm.lower_full, arm.upper_full) if s.joint_positions else None
        return cls(arm.model.velocityLimit * s.qdot_scale, bounds, s.refuse_factor)

    def check(self, qdot: np.ndarray) -> np.ndarray:
        over = np.abs(qdot) / self.qdot_max
        worst = float(np.max(over)) if over.size else 0.0
        if not np.all(np.isfinite(qdot)) or worst > self.refuse_factor:
            self.counts.refused += 1
            return np.zeros_like(qdot)
        if worst > 1.0:
            self.counts.clamped += 1
            return np.clip(qdot, -self.qdot_max, self.qdot_max)
        self.counts.ok += 1
        return qdot


@dataclass
class BaseLimits:
    """What the base's driver enforces (``[safety]``): ``|v| ≤ v_max``, ``|ω| ≤
    omega_max`` (clamped; refused beyond ``refuse_factor`` × a limit) and, when
    ``accel_max > 0``, ``|Δv|/dt ≤ accel_max``."""

    v_max: float
    omega_max: float
    accel_max: float
    refuse_factor: float
    counts: _Verdicts = field(default_factory=_Verdicts)

    @classmethod
    def from_scenario(cls, sc) -> BaseLimits:
        s = sc.safety
        return cls(s.v_max, s.omega_max, s.accel_max, s.refuse_factor)

    def check(self, v: float, w: float, v_prev: float, dt: float) -> tuple[float, float]:
        """``(v, ω)`` as the driver applies them (:meth:`judge` without the verdict)."""
        return self.judge(v, w, v_prev, dt)[:2]

    def judge(self, v: float, w: float, v_prev: float, dt: float) -> tuple[float, float, int]:
        """``(v, ω, verdict)`` as the driver applies them — 0 as they came, 1 clamped,
        2 refused (zero) — and the verdict counted."""
        ratio = max(abs(v) / self.v_max, abs(w) / self.omega_max)
        if not (math.isfinite(v) and math.isfinite(w)) or ratio > self.refuse_factor:
            self.counts.refused += 1
            return 0.0, 0.0, 2
        clamped = ratio > 1.0
        v = min(max(v, -self.v_max), self.v_max)
        w = min(max(w, -self.omega_max), self.omega_max)
        if self.accel_max > 0.0 and abs(v - v_prev) > self.accel_max * dt:
            v = v_prev + math.copysign(self.accel_max * dt, v - v_prev)
            clamped = True
        if clamped:
            self.counts.clamped += 1
        else:
            self.counts.ok += 1
        return v, w, int(clamped)


class ArmPlant(Protocol):
    nq: int

    def command(self, qdot: np.ndarray) -> None: ...
    def advance(self, dt: float) -> None: ...
    def read(self) -> np.ndarray: ...


class BasePlant(Protocol):
    u: tuple  # the command applied (the base model's own components)

    def command(self, u) -> None: ...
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
    """Joint integration ``q += q̇ dt`` (clamped to ``limits`` when given), within the
    driver's ``safety`` limits (:class:`ArmLimits`) when given. With ``ticks`` (the
    compiled path's ``(arm_driver, arm_integrate, …)``: :func:`common.sim.plant_ticks.ticks`,
    the kernels' bits) the driver and the integration are those every compiled run uses."""

    def __init__(self, q0, limits=None, safety: ArmLimits | None = None, ticks=None):
        self.q = np.array(q0, dtype=float)
        self.nq = self.q.size
        self.qdot = np.zeros(self.nq)
        self.safety = safety
        if safety is not None and safety.q_bounds is not None and limits is None:
            limits = safety.q_bounds
        self.limits = limits
        self.ticks = ticks if safety is not None else None
        if self.ticks is not None:
            lo, hi = limits if limits is not None else (self.q, self.q)
            self._bounds = (np.asarray(lo, float), np.asarray(hi, float), limits is not None)

    def command(self, qdot) -> None:
        qdot = np.asarray(qdot, dtype=float)
        if self.ticks is not None:
            self.qdot, verdict = self.ticks[0](qdot, self.safety.qdot_max,
                                               self.safety.refuse_factor)  # fmt: skip
            self.safety.counts.count(verdict)
            return
        self.qdot = qdot if self.safety is None else self.safety.check(qdot)

    def advance(self, dt: float) -> None:
        if self.ticks is not None:
            self.q = self.ticks[1](self.q, self.qdot, dt, *self._bounds)
            return
        self.q = arm_plant_step(self.q, self.qdot, dt, self.limits)

    def read(self) -> np.ndarray:
        return self.q.copy()


class SimulatedBase:
    """The base model's kinematics (:meth:`~common.base.model.BaseModel.step`) under the
    commands its driver applies within its ``[safety]`` limits
    (:meth:`~common.base.model.BaseModel.limit`).

    Args:
        start: the start pose ``(x m, y m, θ rad)``.
        safety: the driver's limits, or None.
        dt: the tick (s), for the acceleration limit.
        model: the base model's name (:mod:`common.base`).
        ticks: the compiled path's driver and kinematics (:mod:`common.sim.plant_ticks`), or None.
    """

    def __init__(self, start, safety: BaseLimits | None = None, dt: float = 0.01,
                 model: str = "unicycle", ticks=None):  # fmt: skip
        from common.base import base_model

        self.pose = tuple(float(x) for x in start)
        self.safety, self.dt = safety, dt
        self.model = base_model(model)
        self.u = self.model.zero()
        # the compiled driver and unicycle (a model with the unicycle's kinematics only)
        self.ticks = ticks if safety is not None and self.model.compiled else None
        if self.ticks is not None:
            s = safety
            self._limits = np.array((s.v_max, s.omega_max, s.accel_max, s.refuse_factor))

    def command(self, u) -> None:
        u = tuple(float(x) for x in u)
        if self.ticks is not None:  # a compiled model's command is (v, ω)
            v, w, verdict = self.ticks[2](u[0], u[1], self.u[0], self._limits, self.dt)
            self.safety.counts.count(verdict)
            u = (v, w)
        elif self.safety is not None:
            u = self.model.limit(u, self.u, self.safety, self.dt)
        self.u = u

    def advance(self, dt: float) -> None:
        if self.ticks is not None:
            self.pose = self.ticks[3](*self.pose, self.u[0], self.u[1], dt)
            return
        self.pose = self.model.step(self.pose, self.u, dt)

    def read(self) -> tuple[float, float, float]:
        return self.pose
