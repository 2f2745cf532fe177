"""Deterministic in-process simulation of the offline and online schemes (the baseline
the distributed agents must reproduce).

The split follows the future processes: a *controller* (what the coordinator runs)
maps both robots' states at tick ``i`` to both commands; the *plants* (what the agents
own) integrate the commands with the thesis's discretisation. Fixed step ``dt``,
simulated time, no wall clock.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from common.arm.approach import ApproachProfile
from common.arm.control import (
    ARM_LAWS,
    law_joint_tracking,
    law_redundancy,
    law_task_space,
    law_z_nullspace,
)
from common.arm.model import ArmModel
from common.arm.objectives import Objective
from common.arm.planners import PlanResult, plan_redundancy
from common.arm.task import task_state, wrap_angle
from common.base.control import (
    CarParking,
    io_linearisation,
    pose_regulation,
    rotate_in_place,
    unwrap_near,
)
from common.base.models import diff_drive_wheels, unicycle_step
from common.errors import ConfigError
from common.factory import arm_from_scenario, objective_from_scenario, plan_from_scenario
from common.scenario import Scenario

__all__ = [
    "BASE_MODELS",
    "OfflineController",
    "OnlineController",
    "Recorder",
    "Setup",
    "SimResult",
    "arm_plant_step",
    "base_plant_step",
    "setup",
    "simulate",
    "summarize",
]

BASE_MODELS = ("unicycle", "diff-drive", "car")
VARIANTS = ("thesis", "improved")


JOINT_LIMITS = ("none", "clamp", "barrier")


def arm_plant_step(q: np.ndarray, qdot: np.ndarray, dt: float, limits=None) -> np.ndarray:
    """Joint integration ``q += q̇ dt``; with ``limits = (lower, upper)`` (full
    configuration bounds) the result is clamped to them, as the thesis's commented-out
    code would."""
    q = q + qdot * dt
    if limits is not None:
        np.clip(q, limits[0], limits[1], out=q)
    return q


def _objective_for_limits(sc: Scenario, mode: str) -> Objective:
    """The scenario's objective; with ``barrier`` joint-limit handling, manipulability
    becomes the joint-limit barrier objective (4.6) with the scenario's barrier gains."""
    if mode not in JOINT_LIMITS:
        raise ConfigError(f"arm_control.joint_limits must be one of {', '.join(JOINT_LIMITS)}")
    if mode == "barrier" and sc.objective.kind == "manipulability":
        from common.arm.objectives import JointLimitBarrier

        o = sc.objective
        return JointLimitBarrier(
            k=o.barrier_k, eps=o.barrier_eps, gradient=o.gradient, fd_step=o.fd_step
        )
    return objective_from_scenario(sc)


def base_plant_step(pose, v: float, w: float, dt: float):
    """Midpoint step of the base driven through ``(v, ω)``: the unicycle, the differential
    drive (whose wheel speeds give ``v, ω`` by 3.8) and the car (``ω = v tan ψ / l``)."""
    return unicycle_step(pose, v, w, dt)


def _clip(x: float, lim: float) -> float:
    return min(max(x, -lim), lim)


@dataclass
class Command:
    """Both robots' commands for one tick: the arm's full joint velocity, the base's
    ``(v, ω)`` (for the car also its steering angle), and the scheme's phase."""

    qdot: np.ndarray
    v: float
    w: float
    phase: int = 1
    steer: float = 0.0
    H: float | None = None  # the objective at the commanded q, when the law computed it
    info: dict = field(default_factory=dict)


class OfflineController:
    """Offline scheme: plan ``qf`` once, then drive both robots to it independently.

    The arm's half (:meth:`arm_step`) and the base's half (:meth:`base_step`) share
    nothing at run time but the plan: in the decentralized mode each robot runs its own.
    """

    def __init__(
        self, sc: Scenario, arm: ArmModel, objective: Objective, law: str, planner: str, base: str
    ):
        if law not in ARM_LAWS:
            raise ConfigError(f"arm law must be one of {', '.join(ARM_LAWS)}; got {law!r}")
        self.sc, self.arm, self.objective, self.law = sc, arm, objective, law
        self.dt = sc.sim.dt
        self.n_steps = round(sc.sim.duration / self.dt)
        z_in = task_state(arm, arm.q0).z
        ap = sc.approach
        self.profile = ApproachProfile.make(z_in, sc.task.z_f, ap.lift, ap.T)
        self.zd, self.zdd = self.profile.sample(self.n_steps, self.dt)
        if law in ("redundancy", "joint-tracking"):
            # laws 3 and 4 replay the redundancy planner run in time with zd(t), α = dt
            r = sc.planner.redundancy
            self.plan: PlanResult = plan_redundancy(
                arm, objective, sc.task.z_f, sc.task.phi_d,
                K=sc.arm_control.K, k_H=sc.arm_control.k_H, alpha=self.dt,
                steps=self.n_steps, z_reference=(self.zd, self.zdd),
                dls_threshold=r.dls_threshold, dls_damping=r.dls_damping, kernel=r.kernel,
                tolerance=max(sc.planner.tolerance, 1e-4),
            )  # fmt: skip
        else:
            self.plan = plan_from_scenario(sc, arm, objective, planner)
        self.qa_f = self.plan.q_f[arm.idx]
        self.atan_prev = 0.0
        bc, ac = sc.base_control, sc.arm_control
        # scenario values read once (attribute access on a Scenario is not free)
        self.p = {
            "phi_d": sc.task.phi_d,
            "task_K": ac.task_K,
            "task_damping": ac.task_damping,
            "k_z": ac.k_z,
            "k_q": ac.k_q,
            "K": ac.K,
            "k_H": ac.k_H,
            "K_q": ac.K_q,
            "k": bc.k,
            "v_max": bc.v_max,
            "omega_max": bc.omega_max,
            "wheelbase": sc.base.wheelbase,
        }
        self.base_model = base
        self.goal = None
        self.car = None
        self.set_goal(self.plan.base_goal)

    def set_goal(self, goal) -> None:
        """The base's goal pose (from the plan, or from the meeting-point queryable)."""
        self.goal = np.asarray(goal, dtype=float)
        if self.base_model == "car":
            bc = self.sc.base_control
            self.car = CarParking(
                self.goal,
                bc.car_speed,
                bc.car_k,
                bc.car_eps,
                self.sc.base.wheelbase,
                bc.car_steer_max,
                bc.car_redecide,
            )

    def arm_step(self, i: int, q: np.ndarray, ts=None):
        """The arm's law at tick ``i``: ``(full q̇, H or None)``."""
        arm, p = self.arm, self.p
        zd, zdd = self.zd[i], self.zdd[i]
        qa = q[arm.idx]
        if ts is None and self.law != "joint-tracking":
            ts = task_state(arm, q)
        H = None
        if self.law == "task-space":
            qd = law_task_space(
                ts, self.plan.p_f, zd, zdd, p["phi_d"], p["task_K"], p["task_damping"]
            )
        elif self.law == "z-nullspace":
            qd = law_z_nullspace(ts, qa, self.qa_f, zd, zdd, p["k_z"], p["k_q"])
        elif self.law == "redundancy":
            H, g = self.objective.evaluate(arm, ts)
            qd = law_redundancy(ts, g, zd, zdd, p["phi_d"], p["K"], p["k_H"])
        else:
            h = self.plan.history
            qd = law_joint_tracking(qa, h.q[i, arm.idx], h.qdot[i, arm.idx], p["K_q"])
        qdot = np.zeros_like(q)
        qdot[arm.idx] = qd
        return qdot, H

    def base_step(self, pose) -> tuple[float, float, int, float]:
        """The base's controller: ``(v, ω, phase, steering)``."""
        p = self.p
        if self.car is not None:
            u1, psi = self.car.step(pose, self.dt)
            u1 = _clip(u1, p["v_max"])
            return u1, u1 * math.tan(psi) / p["wheelbase"], self.car.phase, psi
        v, w, self.atan_prev = pose_regulation(pose, self.goal, p["k"], self.atan_prev)
        return v, _clip(w, p["omega_max"]), 1, 0.0  # the thesis's offline code saturates ω only

    def step(self, i: int, q: np.ndarray, pose, ts=None) -> Command:
        """Both commands at tick ``i`` from the arm's ``q`` and the base's pose
        (``ts``: the task state at ``q`` when the caller has it already)."""
        qdot, H = self.arm_step(i, q, ts)
        v, w, phase, steer = self.base_step(pose)
        return Command(qdot, v, w, phase, steer, H)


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

    def __init__(self, sc: Scenario, arm: ArmModel, objective: Objective, variant: str):
        if variant not in VARIANTS:
            raise ConfigError(
                f"online variant must be one of {', '.join(VARIANTS)}; got {variant!r}"
            )
        self.sc, self.arm, self.objective, self.variant = sc, arm, objective, variant
        self.improved = variant == "improved"
        self.dt = sc.sim.dt
        self.n_steps = round(sc.sim.duration / self.dt)
        z_in = task_state(arm, arm.q0).z
        self.profile = ApproachProfile.make(z_in, sc.task.z_f, sc.approach.lift, sc.approach.T)
        self.zd, self.zdd = self.profile.sample(self.n_steps, self.dt)
        self.theta_d_prev = 0.0
        self.switched = False
        self.t_switch: float | None = None
        self.hold_xy: np.ndarray | None = None
        # scenario values read once (attribute access on a Scenario is not free)
        on, ac, bc = sc.online, sc.arm_control, sc.base_control
        self.phi_d = sc.task.phi_d
        self.K = (on.k_z, on.k_o)
        self.k_H = on.k_H
        self.b, self.k_y, self.k_theta, self.r_min = on.b, on.k_y, on.k_theta, on.r_min
        self.switch_qdot, self.switch_distance = on.switch_qdot, on.switch_distance
        self.task_K, self.task_damping = ac.task_K, ac.task_damping
        self.v_max, self.omega_max = bc.v_max, bc.omega_max

    def arm_step(self, i: int, q: np.ndarray, ts, hold_xy=None):
        """The arm's law at tick ``i``; ``hold_xy``: the agreed meeting point once the
        base switched (improved variant). Returns ``(full q̇, H or None, info)``."""
        H = None
        if self.improved and hold_xy is not None:
            qd = law_task_space(
                ts, hold_xy, self.zd[i], self.zdd[i], self.phi_d, self.task_K, self.task_damping
            )
        else:
            H, g = self.objective.evaluate(self.arm, ts)
            qd = law_redundancy(ts, g, self.zd[i], self.zdd[i], self.phi_d, self.K, self.k_H)
        vx, vy = (ts.J[:2] @ qd).tolist()
        info = EndEffectorInfo(
            float(ts.p[0]),
            float(ts.p[1]),
            math.atan2(ts.ae[1], ts.ae[0]),
            vx,
            vy,
            float(ts.Jtheta @ qd),
            float(np.linalg.norm(qd)),
            ts.r >= self.r_min,
        )
        qdot = np.zeros_like(q)
        qdot[self.arm.idx] = qd
        return qdot, H, info

    def base_step(self, i: int, pose, ee: EndEffectorInfo) -> tuple[float, float, int]:
        """The base's controller from what it knows of the end effector: ``(v, ω, phase)``."""
        td = unwrap_near(ee.theta, self.theta_d_prev)
        if ee.commanded:
            theta_d = td
        else:  # thesis: tdang = 0 makes θd = 0; improved: keep the last, leave it free
            theta_d = self.theta_d_prev if self.improved else 0.0
        self.theta_d_prev = theta_d
        v, w = io_linearisation(pose, (ee.px, ee.py), (ee.vx, ee.vy), self.b, self.k_y)
        th = pose[2]
        dist = math.hypot(
            ee.px - pose[0] - self.b * math.cos(th), ee.py - pose[1] - self.b * math.sin(th)
        )
        if not self.switched and ee.qdot_norm < self.switch_qdot and dist < self.switch_distance:
            self.switched = True
            self.t_switch = i * self.dt
            self.hold_xy = np.array((ee.px, ee.py))
        if self.switched:
            theta_d_dot = ee.theta_dot if ee.commanded else 0.0
            if not self.improved:
                v, w = 0.0, rotate_in_place(th, theta_d, theta_d_dot, self.k_theta)
            elif ee.commanded:  # the shortest way round, by the wrapped heading error
                v, w = (
                    0.0,
                    rotate_in_place(0.0, wrap_angle(theta_d - th), theta_d_dot, self.k_theta),
                )
            else:
                v, w = 0.0, 0.0
        return _clip(v, self.v_max), _clip(w, self.omega_max), 2 if self.switched else 1

    def step(self, i: int, q: np.ndarray, pose, ts=None) -> Command:
        """Both commands at tick ``i`` (``ts``: the task state at ``q``, if known)."""
        if ts is None:
            ts = task_state(self.arm, q)
        qdot, H, ee = self.arm_step(i, q, ts, self.hold_xy if self.switched else None)
        v, w, phase = self.base_step(i, pose, ee)
        return Command(qdot, v, w, phase, H=H)


@dataclass
class SimResult:
    scheme: str
    trajectory: dict
    summary: dict
    plan: PlanResult | None = None


@dataclass
class Setup:
    """Everything a run of a scenario needs, built the same way in one process
    (:func:`simulate`) and in the distributed coordinator."""

    sc: Scenario
    scheme: str
    arm: ArmModel
    objective: Objective
    controller: OfflineController | OnlineController
    arm_law: str
    base_model: str
    variant: str
    limits_mode: str
    limits: tuple | None  # (lower, upper) full-configuration bounds for the arm plant

    @property
    def plan(self) -> PlanResult | None:
        return getattr(self.controller, "plan", None)


def setup(
    sc: Scenario,
    scheme: str,
    arm_law: str | None = None,
    base_model: str | None = None,
    planner: str | None = None,
    variant: str = "thesis",
) -> Setup:
    """Validate the options and build the arm, objective and controller of a run."""
    arm = arm_from_scenario(sc)
    limits_mode = sc.arm_control.joint_limits
    objective = _objective_for_limits(sc, limits_mode)
    # a null-space barrier cannot override the task: "barrier" clamps in the plant too
    limits = (arm.lower_full, arm.upper_full) if limits_mode != "none" else None
    base_model = base_model or sc.base.model
    if base_model not in BASE_MODELS:
        raise ConfigError(f"base model must be one of {', '.join(BASE_MODELS)}; got {base_model!r}")
    arm_law = arm_law or sc.arm_control.law
    if variant not in VARIANTS:
        raise ConfigError(f"online variant must be one of {', '.join(VARIANTS)}; got {variant!r}")
    if scheme == "offline":
        ctl = OfflineController(
            sc, arm, objective, arm_law, planner or sc.planner.method, base_model
        )
    elif scheme == "online":
        if base_model == "car":
            raise ConfigError(
                "the online scheme drives a unicycle or a differential drive, not a car"
            )
        ctl = OnlineController(sc, arm, objective, variant)
    else:
        raise ConfigError(f"scheme must be offline or online; got {scheme!r}")
    return Setup(sc, scheme, arm, objective, ctl, arm_law, base_model, variant, limits_mode, limits)


class Recorder:
    """The trajectory of a run, one row per tick, filled identically by the in-process
    simulation and by the coordinator of a distributed run."""

    def __init__(self, st: Setup):
        self.st = st
        n, nq = st.controller.n_steps, st.arm.nq
        self.n = n
        dt = st.controller.dt
        self.T = {
            "t": np.arange(n + 1) * dt,
            "q": np.empty((n + 1, nq)),
            "qdot": np.zeros((n + 1, nq)),
            "p_e": np.empty((n + 1, 3)),
            "a_e": np.empty((n + 1, 3)),
            "H": np.empty(n + 1),
            "base": np.empty((n + 1, 3)),
            "v": np.zeros(n + 1),
            "omega": np.zeros(n + 1),
            "wheels": np.zeros((n + 1, 2)),
            "steer": np.zeros(n + 1),
            "z_error": np.empty(n + 1),
            "phi_error": np.empty(n + 1),
            "phase": np.ones(n + 1, dtype=int),
        }
        self.z_f, self.phi_d = st.sc.task.z_f, st.sc.task.phi_d
        self.radius, self.track = st.sc.base.wheel_radius, st.sc.base.track
        self.rows = 0

    def state(self, i: int, q: np.ndarray, pose):
        """Record both robots' states at tick ``i``; returns the task state at ``q``."""
        st, T = self.st, self.T
        ts = task_state(st.arm, q)
        T["q"][i], T["p_e"][i], T["a_e"][i] = q, ts.p, ts.ae
        T["base"][i] = pose
        T["z_error"][i] = (st.controller.zd[i] if i < self.n else self.z_f) - ts.z
        T["phi_error"][i] = self.phi_d - ts.phi
        if i == self.n:
            T["H"][i] = st.objective.value(st.arm, ts)
            T["phase"][i] = T["phase"][i - 1] if i > 0 else 1
        self.rows = i + 1
        return ts

    def command(self, i: int, cmd: Command, ts) -> None:
        """Record the commands computed at tick ``i``."""
        T, st = self.T, self.st
        T["H"][i] = cmd.H if cmd.H is not None else st.objective.value(st.arm, ts)
        T["qdot"][i], T["v"][i], T["omega"][i], T["phase"][i] = cmd.qdot, cmd.v, cmd.w, cmd.phase
        T["steer"][i] = cmd.steer
        T["wheels"][i] = diff_drive_wheels(cmd.v, cmd.w, self.radius, self.track)

    def trajectory(self) -> dict:
        """The rows recorded so far (all of them after a complete run)."""
        return {k: v[: self.rows] for k, v in self.T.items()}


def rendezvous_metrics(st: Setup, T: dict) -> dict:
    """Time to rendezvous, transient tracking error, control effort, and whether the run
    oscillated or diverged, from a trajectory.

    - time to rendezvous: the first time after which the base stays within
      ``success.meet_xy`` (beyond the offset ``b`` online) and ``success.meet_heading``
      of its target (online: the end effector; offline: the planned goal pose);
    - transient tracking error: RMS and max of the distance from the tracked point to
      its target, from the first time it comes within 5 cm (online: until the switch);
    - control effort: ∫(v² + ω²) dt of the base and ∫‖q̇‖² dt of the arm;
    - oscillated: the base entered its tolerance band three times or more;
    - diverged: a non-finite state, or the base ending farther than it started.
    """
    sc, ok = st.sc, st.sc.success
    t, base, pe, ae = T["t"], T["base"], T["p_e"], T["a_e"]
    dt = st.controller.dt
    if st.scheme == "online":
        b = sc.online.b
        d = np.hypot(base[:, 0] - pe[:, 0], base[:, 1] - pe[:, 1]) - b
        head = np.angle(np.exp(1j * (np.arctan2(ae[:, 1], ae[:, 0]) - base[:, 2])))
        free = np.hypot(ae[:, 0], ae[:, 1]) < sc.online.r_min
        head = np.where(free, 0.0, head)
        y = base[:, :2] + b * np.c_[np.cos(base[:, 2]), np.sin(base[:, 2])]
        track = np.hypot(y[:, 0] - pe[:, 0], y[:, 1] - pe[:, 1])
        t_sw = getattr(st.controller, "t_switch", None)
        end = len(t) if t_sw is None else round(t_sw / dt) + 1
    else:
        g = st.plan.base_goal
        d = np.hypot(base[:, 0] - g[0], base[:, 1] - g[1])
        head = np.angle(np.exp(1j * (base[:, 2] - g[2])))
        track = d
        end = len(t)
    inside = (d <= ok.meet_xy) & (np.abs(head) <= ok.meet_heading)
    if inside[-1]:
        outside = np.flatnonzero(~inside)
        ttr = float(t[outside[-1] + 1]) if outside.size else float(t[0])
    else:
        ttr = None
    near = np.flatnonzero(track[:end] <= 0.05)
    window = track[near[0] : end] if near.size else np.array([])
    entries = int(np.sum(inside[1:] & ~inside[:-1]) + (1 if inside[0] else 0))
    finite = bool(np.all(np.isfinite(base)) and np.all(np.isfinite(T["q"])))
    return {
        "met": bool(inside[-1]),
        "time_to_rendezvous": ttr,
        "tracking_error": {
            "rms": float(np.sqrt(np.mean(window**2))) if window.size else None,
            "max": float(window.max()) if window.size else None,
            "from": float(t[near[0]]) if near.size else None,
        },
        "control_effort": {
            "base": float(np.sum(T["v"] ** 2 + T["omega"] ** 2) * dt),
            "arm": float(np.sum(T["qdot"] ** 2) * dt),
        },
        "oscillated": entries >= 3,
        "band_entries": entries,
        "diverged": (not finite) or bool(d[-1] > d[0] + 1e-9),
        "final_xy_error": float(d[-1]),
        "final_heading_error": float(head[-1]),
    }


def summarize(st: Setup, T: dict, elapsed: float) -> dict:
    """The summary of a (complete or partial) trajectory."""
    sc, scheme = st.sc, st.scheme
    q, pose = T["q"][-1], tuple(float(x) for x in T["base"][-1])
    p_end, a_end = T["p_e"][-1], T["a_e"][-1]
    heading_target = math.atan2(a_end[1], a_end[0])
    xy = float(math.hypot(p_end[0] - pose[0], p_end[1] - pose[1]))
    heading_error = float(wrap_angle(heading_target - pose[2]))
    plan = st.plan
    q_error = float(np.linalg.norm(plan.q_f - q)) if plan is not None else None
    ok = sc.success
    arm_ok = (
        abs(sc.task.z_f - p_end[2]) < ok.arm_tolerance
        and abs(T["phi_error"][-1]) < ok.arm_tolerance
    )
    if scheme == "online":
        heading_free = math.hypot(a_end[0], a_end[1]) < sc.online.r_min
        success = bool(
            arm_ok
            and xy <= sc.online.b + ok.xy_tolerance
            and (heading_free or abs(heading_error) <= ok.heading_tolerance)
        )
    else:
        g = plan.base_goal
        success = bool(
            arm_ok
            and math.hypot(pose[0] - g[0], pose[1] - g[1]) <= ok.offline_xy_tolerance
            and abs(wrap_angle(pose[2] - g[2])) <= ok.heading_tolerance
        )
    summary = {
        "scheme": scheme,
        "variant": st.variant if scheme == "online" else None,
        "arm_law": st.arm_law if scheme == "offline" else "redundancy",
        "joint_limits": st.limits_mode,
        "objective": st.objective.params(),
        "base_model": st.base_model,
        "scenario": sc.source,
        "t_final": float(T["t"][-1]),
        "steps": len(T["t"]) - 1,
        "arm": {
            "q_final": q.tolist(),
            "p_final": p_end.tolist(),
            "a_final": a_end.tolist(),
            "z_error": float(sc.task.z_f - p_end[2]),
            "phi_error": float(T["phi_error"][-1]),
            "q_error": q_error,
            "H_final": float(T["H"][-1]),
        },
        "base": {"pose_final": list(pose)},
        "rendezvous": {
            "xy_distance": xy,
            "heading_error": heading_error,
            "t_switch": getattr(st.controller, "t_switch", None),
            "success": success,
        },
        "elapsed_s": elapsed,
    }
    if len(T["t"]) > 1:
        summary["metrics"] = rendezvous_metrics(st, T)
    if plan is not None:
        summary["plan"] = {k: v for k, v in plan.to_dict().items() if k != "elapsed_s"}
        g = plan.base_goal
        summary["base"]["goal"] = g.tolist()
        summary["base"]["goal_error"] = {
            "xy": float(math.hypot(pose[0] - g[0], pose[1] - g[1])),
            "heading": float(wrap_angle(pose[2] - g[2])),
        }
    return summary


def simulate(
    sc: Scenario,
    scheme: str,
    arm_law: str | None = None,
    base_model: str | None = None,
    planner: str | None = None,
    variant: str = "thesis",
) -> SimResult:
    """Run a whole scenario in one process and return its trajectory and summary."""
    t0 = time.perf_counter()
    st = setup(sc, scheme, arm_law, base_model, planner, variant)
    from common.network import network_config, simulate_networked

    cfg = network_config(sc)
    if not cfg.plain:
        return simulate_networked(st, cfg)
    ctl, rec = st.controller, Recorder(st)
    dt = ctl.dt
    q = st.arm.q0.copy()
    pose = tuple(float(x) for x in sc.base.start)
    for i in range(rec.n + 1):
        ts = rec.state(i, q, pose)
        if i == rec.n:
            break
        cmd = ctl.step(i, q, pose, ts)
        rec.command(i, cmd, ts)
        q = arm_plant_step(q, cmd.qdot, dt, st.limits)
        pose = base_plant_step(pose, cmd.v, cmd.w, dt)
    T = rec.trajectory()
    return SimResult(scheme, T, summarize(st, T, time.perf_counter() - t0), st.plan)
