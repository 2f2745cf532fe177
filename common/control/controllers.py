"""The schemes' controllers (what a central unit, or each robot for its half, runs):
both robots' states at tick ``i`` in, both commands out. Gains are read once from the
scenario into frozen parameter objects.

- :class:`OfflineController`: plan ``qf`` once, then drive both robots to it;
- :class:`OnlineController`: no meeting point in advance (thesis chapter 5).

Each has an arm half (``arm_step``) and a base half (``base_step``); ``step`` runs both
as the central unit does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from common.arm.model import ArmModel
from common.arm.objectives import Objective
from common.arm.task import task_state, wrap_angle
from common.base import base_model
from common.base.control import io_linearisation, rotate_in_place, unwrap_near
from common.control.arm_laws import law_redundancy, law_task_space
from common.control.laws import LawInput, arm_law
from common.core.errors import ConfigError
from common.core.fields import Params
from common.core.registry import VARIANTS
from common.planning.plan import PlanResult

__all__ = [
    "Command",
    "EndEffectorInfo",
    "OfflineController",
    "OfflineGains",
    "OnlineController",
    "OnlineGains",
    "Timing",
]


def _clip(x: float, lim: float) -> float:
    return min(max(x, -lim), lim)


@dataclass
class Command:
    """Both robots' commands for one tick: the arm's full joint velocity, the base's
    command ``u`` in its model's own components (:attr:`~common.base.model.BaseModel.
    command`: ``(v, ω)`` for a unicycle, ``(v, ω, ψ)`` for the car), and the scheme's
    phase."""

    qdot: np.ndarray
    u: tuple
    phase: int = 1
    H: float | None = None  # the objective at the commanded q, when the law computed it


@dataclass(frozen=True)
class OfflineGains:
    """The offline scheme's gains: φd, every arm law's own parameters (``laws``: name →
    :class:`~common.core.fields.Params`, each from its ``[arm_control.NAME]``) and the
    base's (``base_control.*``)."""

    phi_d: float
    z_f: float
    laws: dict
    v_max: float
    omega_max: float
    wheelbase: float
    safety: Params  # the drivers' [safety] limits, which the compiled ticks fold in
    base: Params = field(default_factory=Params)  # the model's own, [base_control.MODEL]

    @property
    def task_K(self) -> tuple:
        """The task-space law's gains: also the hold of every law (its ``K``)."""
        return self.laws["task-space"].K

    @property
    def task_damping(self) -> float:
        return self.laws["task-space"].damping


@dataclass(frozen=True)
class OnlineGains:
    """The online scheme's gains (``online.*``, the task-space hold of ``arm_control``)."""

    phi_d: float
    K: tuple  # (k_z, k_o)
    k_H: float
    b: float
    k_y: float
    k_theta: float
    r_min: float
    switch_qdot: float
    switch_distance: float
    task_K: tuple
    task_damping: float
    v_max: float
    omega_max: float
    z_f: float
    safety: Params  # the drivers' [safety] limits, which the compiled ticks fold in


@dataclass(frozen=True)
class Timing:
    """A run's ticks: the step ``dt`` (s), how many (``n_steps``), and whether the
    compiled ticks run where they apply (``sim.compiled``)."""

    dt: float
    n_steps: int
    compiled: bool = True


class OfflineController:
    """Offline scheme: plan ``qf`` once, then drive both robots to it independently.

    The arm's half (:meth:`arm_step`) and the base's half (:meth:`base_step`) share
    nothing at run time but the plan: in the decentralized mode each robot runs its own.
    """

    t_switch = None  # the offline scheme has no phase switch

    def __init__(
        self, arm: ArmModel, objective: Objective, law: str, plan: PlanResult, base: str,
        profile, gains: OfflineGains, timing: Timing, base_ctl=None,
    ):  # fmt: skip
        """Args:
            arm: the arm model.
            objective: the objective H the laws optimise.
            law: the arm law's name (:mod:`common.control.laws`).
            plan: the meeting point and, for laws that replay it, the run to follow
                (:func:`plan_offline` makes it); the controller does not plan.
            base: the base model's name (:mod:`common.base`).
            profile: the approach profile ``(zd, żd)`` per tick (m, m/s).
            gains: the offline gains; timing: the run's ticks.
            base_ctl: the base's controller when not the model's own law (a route
                around obstacles: :class:`~common.planning.route.RouteFollower`).

        Raises:
            ConfigError: an unknown law or base model (the message names the choices).
        """
        self.law_obj = arm_law(law)
        self.arm, self.objective, self.law = arm, objective, law
        self.timing, self.dt, self.n_steps = timing, timing.dt, timing.n_steps
        self.zd, self.zdd = profile
        self.plan: PlanResult = plan
        self.qa_f = self.plan.q_f[arm.idx]
        self.gains = gains
        self.base_model = base
        self.goal = np.asarray(self.plan.base_goal, dtype=float)
        self.base_ctl = base_ctl or base_model(base).offline_controller(
            self.gains.base, self.gains, self.goal
        )
        self.route = getattr(base_ctl, "route", None)  # the planned path, if it follows one
        # the compiled ticks (sim.compiled, laws 1 and 2): common.compiled.fastsim.OfflineKernel
        self.kernel = None
        if timing.compiled and self.law_obj.kernel_mode is not None:
            from common.compiled.fastsim import OfflineKernel

            self.kernel = OfflineKernel.maybe(self)

    def set_goal(self, goal) -> None:
        """The base's goal pose ``(x m, y m, θ rad)`` (from the plan, or from the
        meeting-point queryable)."""
        self.goal = np.asarray(goal, dtype=float)
        self.base_ctl.set_goal(self.goal)

    shield = None  # joint_limits = qp: the VelocityQP every q̇ of the law passes through

    def arm_step(self, i: int, q: np.ndarray, ts=None):
        """The arm's law at tick ``i``: ``(full q̇, H or None)`` — through the QP of
        ``joint_limits = qp`` when there is one (:mod:`common.control.qp`)."""
        qdot, H = self._arm_law(i, q, ts)
        if self.shield is not None:
            qdot = self.shield(q, qdot)
        return qdot, H

    def _arm_law(self, i: int, q: np.ndarray, ts=None):
        arm, law = self.arm, self.law_obj
        if self.kernel is not None:
            ok, qd, H = self.kernel.arm(q, self.zd[i], self.zdd[i])
            if ok:
                qdot = np.zeros_like(q)
                qdot[arm.idx] = qd
                return qdot, H
        if ts is None and law.needs_task_state:
            ts = task_state(arm, q)
        x = LawInput(i, q, q[arm.idx], ts, self.zd[i], self.zdd[i], self.gains, self.plan,
                     self.qa_f, self.objective, arm, self.gains.laws[self.law])  # fmt: skip
        qd, H = law.qdot(x)
        qdot = np.zeros_like(q)
        qdot[arm.idx] = qd
        return qdot, H

    def base_step(self, pose) -> tuple[tuple, int]:
        """The base model's controller (:meth:`~common.base.model.BaseModel.offline_controller`):
        ``(u, phase)``, ``u`` in the model's own components."""
        if self.kernel is not None and self.kernel.base is not None:
            return self.kernel.base(self.base_ctl, pose), 1
        return self.base_ctl.step(pose, self.dt)

    def step(self, i: int, q: np.ndarray, pose, ts=None) -> Command:
        """Both commands at tick ``i`` from the arm's ``q`` and the base's pose
        (``ts``: the task state at ``q`` when the caller has it already)."""
        qdot, H = self.arm_step(i, q, ts)
        u, phase = self.base_step(pose)
        return Command(qdot, u, phase, H)


@dataclass
class EndEffectorInfo:
    """What the online arm tells the base each tick (the decentralized message)."""

    px: float
    py: float
    theta: float  # atan2(aey, aex), wrapped
    vx: float  # Jp q̇
    vy: float
    theta_dot: float  # θ̇d (4.29)
    qdot_norm: float
    commanded: bool  # r >= r_min: θd is defined


class OnlineController:
    """Online scheme (thesis chapter 5, Appendix A.3): no meeting point in advance.

    The arm leads with law (4.23) and the profile ``zd(t)``; the base tracks the end
    effector's floor projection by input–output linearisation (phase 1), then, once
    ``‖q̇‖ < switch_qdot`` and ``‖yd − y‖ < switch_distance`` (latched), rotates in
    place to ``θd`` (phase 2).

    Variants:

    - ``thesis``: as Appendix A.3. After the switch the base no longer translates
      while the arm keeps optimising H in its null space, so the end effector drifts
      away from the base (≈ 2 cm by t = 30 s on the thesis scenario), and ``θd`` is
      taken as 0 (not left free) when ``r`` is small.
    - ``improved``: at the switch both robots agree on the meeting point: the current
      end-effector xy. In phase 2 the arm holds it with the task-space law on
      ``[x, y, z, φ]`` (square for 4 joints: no null space left to drift in), the base
      rotates in place by the shortest way to ``θd`` (wrapped error), and ``θd`` is left
      uncommanded (ω = 0) when ``r < r_min``.

    :meth:`arm_step` is the arm's half (it knows of the base only whether it switched and
    where it holds), :meth:`base_step` the base's half (it knows of the arm only an
    :class:`EndEffectorInfo`); :meth:`step` runs both as the central unit does.
    """

    def __init__(self, arm: ArmModel, objective: Objective, variant: str, profile,
                 gains: OnlineGains, timing: Timing):  # fmt: skip
        if variant not in VARIANTS:
            raise ConfigError(
                f"online variant must be one of {', '.join(VARIANTS)}; got {variant!r}"
            )
        self.arm, self.objective, self.variant = arm, objective, variant
        self.improved = variant == "improved"
        self.timing, self.dt, self.n_steps = timing, timing.dt, timing.n_steps
        self.zd, self.zdd = profile
        self.theta_d_prev = 0.0
        self.switched = False
        self.t_switch: float | None = None
        self.hold_xy: np.ndarray | None = None
        self.gains = gains
        # the compiled ticks (sim.compiled, the default): common.compiled.fastsim.OnlineKernel
        self.kernel = None
        if timing.compiled:
            from common.compiled.fastsim import OnlineKernel

            self.kernel = OnlineKernel.maybe(arm, objective, gains, self.dt)

    shield = None  # joint_limits = qp: the VelocityQP every q̇ of the law passes through
    router = None  # with obstacles: the OnlineRoute the base's law tracks around them

    def arm_step(self, i: int, q: np.ndarray, ts, hold_xy=None):
        """The arm's law at tick ``i`` (``ts``: the task state at ``q``, or None to compute
        it where needed); ``hold_xy``: the agreed meeting point once the base switched
        (improved variant). Returns ``(full q̇, H or None, info)`` — through the QP of
        ``joint_limits = qp`` when there is one, the base told the end effector's velocity
        under it."""
        qdot, H, info = self._arm_law(i, q, ts, hold_xy)
        if self.shield is not None:
            qdot = self.shield(q, qdot)
            vx, vy, _ = self.shield.ee_velocity.tolist()
            info = EndEffectorInfo(info.px, info.py, info.theta, vx, vy, info.theta_dot,
                                   float(np.linalg.norm(qdot)), info.commanded)  # fmt: skip
        return qdot, H, info

    def _arm_law(self, i: int, q: np.ndarray, ts, hold_xy=None):
        p = self.gains
        H = None
        if self.kernel is not None:
            hold = hold_xy if self.improved else None
            ok, qd, H, px, py, th, vx, vy, tdot, nrm, r = self.kernel.arm(
                q, self.zd[i], self.zdd[i], hold
            )
            if ok:
                qdot = np.zeros_like(q)
                qdot[self.arm.idx] = qd
                return qdot, H, EndEffectorInfo(px, py, th, vx, vy, tdot, nrm, r >= p.r_min)
        if ts is None:
            ts = task_state(self.arm, q)
        if self.improved and hold_xy is not None:
            qd = law_task_space(
                ts, hold_xy, self.zd[i], self.zdd[i], p.phi_d, p.task_K, p.task_damping
            )
        else:
            H, g = self.objective.evaluate(self.arm, ts)
            qd = law_redundancy(ts, g, self.zd[i], self.zdd[i], p.phi_d, p.K, p.k_H)
        vx, vy = (ts.J[:2] @ qd).tolist()
        info = EndEffectorInfo(
            float(ts.p[0]),
            float(ts.p[1]),
            math.atan2(ts.ae[1], ts.ae[0]),
            vx,
            vy,
            float(ts.Jtheta @ qd),
            float(np.linalg.norm(qd)),
            ts.r >= p.r_min,
        )
        qdot = np.zeros_like(q)
        qdot[self.arm.idx] = qd
        return qdot, H, info

    def base_step(self, i: int, pose, ee: EndEffectorInfo) -> tuple[float, float, int]:
        """The base's controller from what it knows of the end effector: ``(v, ω, phase)``."""
        p = self.gains
        yd, yd_dot = (ee.px, ee.py), (ee.vx, ee.vy)
        if self.router is not None and not self.switched:
            around = self.router.target(pose, yd)  # a point on a route around obstacles
            if around is not None:
                yd, yd_dot = around
        if self.kernel is not None and self.router is None:
            v, w, self.theta_d_prev, switched = self.kernel.base(
                pose, ee, self.theta_d_prev, self.switched, self.improved
            )
            if switched and not self.switched:
                self.switched, self.t_switch = True, i * self.dt
                self.hold_xy = np.array((ee.px, ee.py))
            return v, w, 2 if self.switched else 1
        td = unwrap_near(ee.theta, self.theta_d_prev)
        if ee.commanded:
            theta_d = td
        else:  # thesis: tdang = 0 makes θd = 0; improved: keep the last, leave it free
            theta_d = self.theta_d_prev if self.improved else 0.0
        self.theta_d_prev = theta_d
        v, w = io_linearisation(pose, yd, yd_dot, p.b, p.k_y)
        th = pose[2]
        dist = math.hypot(
            ee.px - pose[0] - p.b * math.cos(th), ee.py - pose[1] - p.b * math.sin(th)
        )
        if not self.switched and ee.qdot_norm < p.switch_qdot and dist < p.switch_distance:
            self.switched = True
            self.t_switch = i * self.dt
            self.hold_xy = np.array((ee.px, ee.py))
        if self.switched:
            theta_d_dot = ee.theta_dot if ee.commanded else 0.0
            if not self.improved:
                v, w = 0.0, rotate_in_place(th, theta_d, theta_d_dot, p.k_theta)
            elif ee.commanded:  # the shortest way round, by the wrapped heading error
                v, w = 0.0, rotate_in_place(0.0, wrap_angle(theta_d - th), theta_d_dot, p.k_theta)
            else:
                v, w = 0.0, 0.0
        return _clip(v, p.v_max), _clip(w, p.omega_max), 2 if self.switched else 1

    def step(self, i: int, q: np.ndarray, pose, ts=None) -> Command:
        """Both commands at tick ``i`` (``ts``: the task state at ``q``, if known; the
        compiled ticks need none)."""
        qdot, H, ee = self.arm_step(i, q, ts, self.hold_xy if self.switched else None)
        v, w, phase = self.base_step(i, pose, ee)
        return Command(qdot, (v, w), phase, H=H)
