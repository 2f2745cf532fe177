"""The summary of a run — its final errors, success, metrics, and (filled in by the
driver) the network, the distributed run's clock and transport, a failure, the files
written — as typed results with one :meth:`RunSummary.to_dict` that is the JSON of
``--json`` and ``summary.json``."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from common.arm.task import wrap_angle
from common.control.run import Setup
from common.planning.route import route_report
from common.sim.judge import judge_clearance, judge_limits, judge_robots
from common.sim.recorder import Trajectory

__all__ = ["ArmResult", "BaseResult", "Metrics", "RendezvousResult", "RunSummary", "summarize"]


@dataclass
class ArmResult:
    q_final: list
    p_final: list
    a_final: list
    z_error: float
    phi_error: float
    q_error: float | None  # ‖qf − q‖ offline; None online
    H_final: float


@dataclass
class BaseResult:
    pose_final: list
    goal: list | None = None  # offline: the planned goal pose
    goal_error: dict | None = None  # offline: {"xy", "heading"}

    def to_dict(self) -> dict:
        d: dict = {"pose_final": self.pose_final}
        if self.goal is not None:
            d["goal"], d["goal_error"] = self.goal, self.goal_error
        return d


@dataclass
class RendezvousResult:
    xy_distance: float
    heading_error: float
    t_switch: float | None
    success: bool
    # which of the success tolerances failed, each with the measured value and the bound
    # (empty on success)
    why_not: list = field(default_factory=list)


@dataclass
class Metrics:
    """Time to rendezvous, transient tracking error, control effort and the run's
    character (see :func:`rendezvous_metrics`); ``stalled`` is set where commands pass a
    network with a watchdog."""

    met: bool
    time_to_rendezvous: float | None
    tracking_error: dict  # {"rms", "max", "from"}
    control_effort: dict  # {"base", "arm"}
    oscillated: bool
    band_entries: int
    diverged: bool
    final_xy_error: float
    final_heading_error: float
    stalled: bool | None = None

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        if self.stalled is None:
            del d["stalled"]
        return d


@dataclass
class RunSummary:
    scheme: str
    variant: str | None
    arm_law: str
    joint_limits: str
    objective: dict
    base_model: str
    scenario: str
    t_final: float
    steps: int
    arm: ArmResult
    base: BaseResult
    rendezvous: RendezvousResult
    elapsed_s: float
    metrics: Metrics | None = None
    plan: dict | None = None
    # set by the drivers and the writers
    distributed: dict | None = None
    transport: dict | None = None
    network: dict | None = None
    physics: dict | None = None  # the physics plant: peak torques, wheel slip
    failure: dict | None = None
    plots: list | None = None
    files: dict | None = field(default=None)
    incomplete: dict | None = None  # files a full disk kept from the run folder, and why
    clearance: dict | None = None  # with obstacles: each one's closest approach (common.sim.judge)
    route: dict | None = None  # the base's planned path around obstacles (common.assembly.routing)
    limits: dict | None = None  # the joints' largest fractions of their limits (common.sim.judge)
    robots: dict | None = None  # how close the arm came to the base's body (common.sim.judge)
    # the camera's frames (sensing = camera), written beside the summary, not in it
    camera_frames: list | None = field(default=None, repr=False)
    # the camera frames kept for run.mcap (common.io.camera_record.shot), in process only
    camera_shots: list | None = field(default=None, repr=False)

    def fail(self, failure: dict) -> None:
        """The run could not complete: record why; it is not a success."""
        self.failure = failure
        self.rendezvous.success = False
        self.rendezvous.why_not.insert(0, f"the run did not complete: {failure.get('reason')}")

    @classmethod
    def from_dict(cls, d: dict) -> RunSummary:
        """The summary read back from its JSON (a run folder's ``summary.json``)."""
        base = d["base"]
        metrics = d.get("metrics")
        return cls(
            **{k: d[k] for k in ("scheme", "variant", "arm_law", "joint_limits", "objective",
                                 "base_model", "scenario", "t_final", "steps", "elapsed_s")},
            arm=ArmResult(**d["arm"]),
            base=BaseResult(base["pose_final"], base.get("goal"), base.get("goal_error")),
            rendezvous=RendezvousResult(**d["rendezvous"]),
            metrics=Metrics(**metrics) if metrics is not None else None,
            **{k: d.get(k) for k in ("plan", "distributed", "transport", "network", "physics",
                                     "failure", "plots", "files", "incomplete", "clearance",
                                     "route", "limits", "robots")},
        )  # fmt: skip

    def to_dict(self) -> dict:
        d = {
            "scheme": self.scheme,
            "variant": self.variant,
            "arm_law": self.arm_law,
            "joint_limits": self.joint_limits,
            "objective": self.objective,
            "base_model": self.base_model,
            "scenario": self.scenario,
            "t_final": self.t_final,
            "steps": self.steps,
            "arm": dict(self.arm.__dict__),
            "base": self.base.to_dict(),
            "rendezvous": dict(self.rendezvous.__dict__),
            "elapsed_s": self.elapsed_s,
        }
        if self.metrics is not None:
            d["metrics"] = self.metrics.to_dict()
        for key in ("limits", "robots", "clearance", "route", "plan", "distributed",
                    "transport", "network", "physics", "failure", "plots", "files",
                    "incomplete"):  # fmt: skip
            value = getattr(self, key)
            if value is not None:
                d[key] = value
        return d


def physics_report(arm: dict, base: dict) -> dict | None:
    """The summary's ``physics`` from what the plants measured (their ``physics()``;
    empty for the kinematic ones, then None): each joint's peak torque against its
    limit, the wheels' peak torque and slip."""
    report = {}
    if arm:
        peak, limit = np.asarray(arm["torque_peak"]), np.asarray(arm["torque_limit"])
        report["arm_torque_peak"] = peak.tolist()
        report["arm_torque_limit"] = limit.tolist()
        report["arm_torque_ratio_max"] = float((peak / limit).max())
    if base:
        report["wheel_torque_peak"] = base["torque_peak"]
        report["wheel_slip_peak"] = base["slip_peak"]
        if "obstacle_contact_steps" in base:  # the contacts MuJoCo saw, by obstacle
            report["base_obstacle_contact_steps"] = base["obstacle_contact_steps"]
    return report or None


def _targets(st: Setup, T: Trajectory):
    """Per tick: the base's xy distance beyond its offset and its heading error to its
    target, the tracked point's distance to its target, and where tracking ends."""
    sc = st.sc
    base, pe, ae = T.base, T.p_e, T.a_e
    if st.online:
        b = sc.online.b
        d = np.hypot(base[:, 0] - pe[:, 0], base[:, 1] - pe[:, 1]) - b
        head = np.angle(np.exp(1j * (np.arctan2(ae[:, 1], ae[:, 0]) - base[:, 2])))
        free = np.hypot(ae[:, 0], ae[:, 1]) < sc.online.r_min
        head = np.where(free, 0.0, head)
        y = base[:, :2] + b * np.c_[np.cos(base[:, 2]), np.sin(base[:, 2])]
        track = np.hypot(y[:, 0] - pe[:, 0], y[:, 1] - pe[:, 1])
        t_sw = st.controller.t_switch
        end = len(T) if t_sw is None else round(t_sw / st.controller.dt) + 1
        return d, head, track, end
    g = st.plan.base_goal
    d = np.hypot(base[:, 0] - g[0], base[:, 1] - g[1])
    head = np.angle(np.exp(1j * (base[:, 2] - g[2])))
    return d, head, d, len(T)


def rendezvous_metrics(st: Setup, T: Trajectory) -> Metrics:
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
    ok, t, dt = st.sc.success, T.t, st.controller.dt
    d, head, track, end = _targets(st, T)
    inside = (d <= ok.meet_xy) & (np.abs(head) <= ok.meet_heading)
    if inside[-1]:
        outside = np.flatnonzero(~inside)
        ttr = float(t[outside[-1] + 1]) if outside.size else float(t[0])
    else:
        ttr = None
    near = np.flatnonzero(track[:end] <= 0.05)
    window = track[near[0] : end] if near.size else np.array([])
    entries = int(np.sum(inside[1:] & ~inside[:-1]) + (1 if inside[0] else 0))
    finite = bool(np.all(np.isfinite(T.base)) and np.all(np.isfinite(T.q)))
    return Metrics(
        met=not _success(st, T),
        time_to_rendezvous=ttr,
        tracking_error={
            "rms": float(np.sqrt(np.mean(window**2))) if window.size else None,
            "max": float(window.max()) if window.size else None,
            "from": float(t[near[0]]) if near.size else None,
        },
        control_effort={
            "base": float(np.sum(T.v**2 + T.vy**2 + T.omega**2) * dt),
            "arm": float(np.sum(T.qdot**2) * dt),
        },
        oscillated=entries >= 3,
        band_entries=entries,
        diverged=(not finite) or bool(d[-1] > d[0] + 1e-9),
        final_xy_error=float(d[-1]),
        final_heading_error=float(head[-1]),
    )


def _success(st: Setup, T: Trajectory) -> list:
    """The run's one verdict, ``met``, as the criteria that failed at its end, each one
    phrase with the measured value and its bound (empty: met). The same for the console,
    summary.json (``rendezvous.success`` and ``metrics.met``), sweeps and benchmarks:

    - the arm at its task: z and φ errors within ``success.arm_tolerance``;
    - online: the base within ``success.meet_xy`` beyond the offset ``b`` of the end
      effector, and its heading within ``success.meet_heading`` of the approach axis (free
      when that axis is near vertical);
    - offline: the base within ``success.meet_xy`` and ``success.meet_heading`` of its
      planned goal pose."""
    sc, ok = st.sc, st.sc.success
    why = []
    z_err, phi_err = abs(sc.task.z_f - T.p_e[-1][2]), abs(T.phi_error[-1])
    if not z_err <= ok.arm_tolerance:
        why.append(f"arm z error {z_err:.2e} m > {ok.arm_tolerance:g} (success.arm_tolerance)")
    if not phi_err <= ok.arm_tolerance:
        why.append(f"arm φ error {phi_err:.2e} rad > {ok.arm_tolerance:g} (success.arm_tolerance)")
    d, head, _, _ = _targets(st, T)
    d, h = float(d[-1]), abs(float(head[-1]))
    if st.online:
        b = sc.online.b
        if not d <= ok.meet_xy:
            bound = (b + ok.meet_xy) * 1e3
            why.append(f"base–end-effector xy {(d + b) * 1e3:.2f} mm > {bound:.2f} mm "
                       "(online.b + success.meet_xy)")  # fmt: skip
        if not h <= ok.meet_heading:
            why.append(f"heading error {h:.2e} rad > {ok.meet_heading:g} (success.meet_heading)")
        return why
    if not d <= ok.meet_xy:
        why.append(f"base to its goal {d * 1e3:.2f} mm > {ok.meet_xy * 1e3:.2f} mm "
                   "(success.meet_xy)")  # fmt: skip
    if not h <= ok.meet_heading:
        why.append(f"base heading to its goal {h:.2e} rad > {ok.meet_heading:g} "
                   "(success.meet_heading)")  # fmt: skip
    return why


def summarize(st: Setup, T: Trajectory, elapsed: float) -> RunSummary:
    """The summary of a (complete or partial) trajectory.

    Args:
        st: the run's set-up.
        T: its trajectory (the rows recorded so far).
        elapsed: the wall time it took (s).

    Returns:
        The :class:`RunSummary` (its ``to_dict()`` is the run's JSON).
    """
    sc = st.sc
    q, pose = T.q[-1], tuple(float(x) for x in T.base[-1])
    p_end, a_end = T.p_e[-1], T.a_e[-1]
    heading_target = math.atan2(a_end[1], a_end[0])
    xy = float(math.hypot(p_end[0] - pose[0], p_end[1] - pose[1]))
    heading_error = float(wrap_angle(heading_target - pose[2]))
    plan = st.plan
    base = BaseResult(list(pose))
    clearance, touched = judge_clearance(st, T)
    limits, exceeded = judge_limits(st, T) if len(T) > 1 else (None, [])
    robots, collided = judge_robots(st, T)
    touched += exceeded + collided
    why_not = _success(st, T) + touched
    if plan is not None:
        g = plan.base_goal
        base.goal = g.tolist()
        base.goal_error = {
            "xy": float(math.hypot(pose[0] - g[0], pose[1] - g[1])),
            "heading": float(wrap_angle(pose[2] - g[2])),
        }
    summary = RunSummary(
        scheme=st.scheme,
        variant=st.variant if st.online else None,
        arm_law=st.arm_law if not st.online else "redundancy",
        joint_limits=st.limits_mode,
        objective=st.objective.describe(),
        base_model=st.base_model,
        scenario=sc.source,
        t_final=float(T.t[-1]),
        steps=len(T) - 1,
        arm=ArmResult(
            q_final=q.tolist(),
            p_final=p_end.tolist(),
            a_final=a_end.tolist(),
            z_error=float(sc.task.z_f - p_end[2]),
            phi_error=float(T.phi_error[-1]),
            q_error=float(np.linalg.norm(plan.q_f - q)) if plan is not None else None,
            H_final=float(T.H[-1]),
        ),
        base=base,
        rendezvous=RendezvousResult(
            xy,
            heading_error,
            st.controller.t_switch,
            not why_not,
            why_not,
        ),
        elapsed_s=elapsed,
        metrics=rendezvous_metrics(st, T) if len(T) > 1 else None,
        plan=(
            {k: v for k, v in plan.to_dict().items() if k != "elapsed_s"}
            if plan is not None
            else None
        ),
        clearance=clearance,
        route=route_report(st.controller),
        limits=limits,
        robots=robots,
    )
    if touched and summary.metrics is not None:  # one verdict: not met where it touched
        summary.metrics.met = False
    return summary
