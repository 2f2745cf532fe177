"""Build the math objects a scenario describes: the arm (once per run), the objective, a
plan — each behaviour from its own section of the scenario."""

from __future__ import annotations

from pathlib import Path

from common.arm.model import ArmModel, mount_of
from common.arm.objectives import OBJECTIVES, Objective, make_objective
from common.arm.task import TaskTarget, task_state
from common.base import TABLE as BASES
from common.control.controllers import OfflineGains, OnlineGains, Timing
from common.control.laws import TABLE as LAWS
from common.control.laws import arm_law
from common.core.errors import ConfigError, ModelError
from common.core.fields import Params
from common.perception.camera_view import CameraSetup
from common.planning.approach import ApproachProfile
from common.planning.methods import TABLE as PLANNERS
from common.planning.methods import PlanJob
from common.planning.plan import PlanResult, RedundancyParams, Termination
from common.planning.planners import plan_redundancy

__all__ = [
    "approach_profile",
    "arm_from_scenario",
    "camera_setup",
    "joint_bounds",
    "objective_from_scenario",
    "offline_gains",
    "online_gains",
    "plan_from_scenario",
    "plan_offline",
    "stop_rule",
    "task_target",
    "timing",
]


def arm_from_scenario(sc, base_dir: Path | None = None) -> ArmModel:
    """The arm of a scenario.

    Args:
        sc: the scenario (``[arm]``: URDF, end-effector frame, mount, active joints, q0).
        base_dir: the folder a relative ``arm.urdf`` resolves against.

    Returns:
        The :class:`~common.arm.model.ArmModel`.

    Raises:
        ConfigError: the URDF, frame or joints do not make an arm.
    """
    a = sc.arm
    urdf = None
    if a.urdf:
        urdf = Path(a.urdf)
        if not urdf.is_absolute() and base_dir is not None:
            urdf = base_dir / urdf
    try:
        arm = ArmModel(
            urdf=urdf,
            ee_frame=a.ee_frame,
            mount=mount_of(sc.get("arm.mount")),
            active_joints=a.active_joints,
            q0=a.q0,
        )
    except ModelError as exc:
        raise ConfigError(f"arm: {exc}") from None
    return arm


def joint_bounds(sc, arm: ArmModel) -> tuple | None:
    """The bounds an arm plant clamps to.

    Args:
        sc: the scenario (``arm_control.joint_limits``); arm: its arm.

    Returns:
        The full-configuration bounds ``(lower, upper)`` (rad) when
        ``arm_control.joint_limits`` is clamp, or barrier (which a null-space objective
        cannot make hold on its own); None for ``none``.
    """
    return (arm.lower_full, arm.upper_full) if sc.arm_control.joint_limits != "none" else None


def objective_from_scenario(sc, kind: str | None = None) -> Objective:
    """The scenario's objective: its class from the table ``OBJECTIVES``, built from its
    own section ``[objective.KIND]``.

    Args:
        sc: the scenario; kind: the objective (None: ``objective.kind``).

    Returns:
        The :class:`~common.arm.objectives.Objective` with its gradient mode.
    """
    o = sc.objective
    kind = kind or o.kind
    cls = OBJECTIVES.get(kind)  # a ConfigError naming the choices when unknown
    kw = dict(sc.params(OBJECTIVES.section_of(kind))) if cls.params else {}
    if getattr(cls, "world", False):  # it measures the handover against the obstacles
        from common.sim.judge import clearance_of

        kw["clearance"] = clearance_of(sc)[1]
    objective = make_objective(kind, gradient=o.gradient, fd_step=o.fd_step, **kw)
    window = sc.task.heading_window
    if window:  # the meeting pose's heading held in a window (7.2)
        from common.arm.clearance_objective import HeadingWindow

        objective = HeadingWindow(objective, window, sc.task.heading_k, sc.task.heading_eps)
    return objective


def plan_from_scenario(
    sc,
    arm: ArmModel | None = None,
    objective: Objective | None = None,
    method: str | None = None,
    termination: str | None = None,
    progress=None,
    kernel: str | None = None,
) -> PlanResult:
    """Run the scenario's meeting-point planner (an entry of the planners' table, with
    its own section ``[planner.NAME]``).

    Args:
        sc: the scenario.
        arm, objective: made from the scenario when None.
        method: a planner's name (None: ``planner.method``).
        termination: ``fixed`` or ``adaptive`` (None: ``planner.termination``).
        progress: ``progress(done, total)``, called as the global planner's starts end.
        kernel: ``auto``, ``numpy`` or ``compiled`` for the redundancy planner.

    Returns:
        The :class:`~common.planning.plan.PlanResult`: ``q_f``, ``p_f``, the base's goal,
        the constraint errors, ``H`` and the history.
    """
    arm = arm if arm is not None else arm_from_scenario(sc)
    objective = objective if objective is not None else objective_from_scenario(sc)
    chosen = PLANNERS.get(method or sc.planner.method)  # a ConfigError naming the choices
    own = {n: sc.params(PLANNERS.section_of(n)) for n, p in PLANNERS.items() if p.params}
    job = PlanJob(arm, objective, task_target(sc),
                  stop_rule(sc, termination), own, progress, kernel)  # fmt: skip
    return chosen.plan(job, own.get(chosen.name, Params()))


def plan_offline(
    sc, arm: ArmModel, objective: Objective, law: str, planner: str, profile=None
) -> PlanResult:
    """The offline scheme's plan for arm law ``law``.

    Laws that replay the planner (3 and 4) get the redundancy planner run in time with
    zd(t) and α = dt; the others the plan of ``planner``.

    Args:
        sc: the scenario; arm: the arm; objective: the objective H.
        law: the arm law's name; planner: the meeting-point planner's name.
        profile: ``(zd, żd)`` from :func:`approach_profile`, when the caller has it.

    Returns:
        The :class:`~common.planning.plan.PlanResult` (``q_f``, ``p_f``, ``base_goal``).
    """
    if arm_law(law).replays_plan:
        dt = sc.sim.dt
        n_steps = round(sc.sim.duration / dt)
        zd, zdd = profile if profile is not None else approach_profile(sc, arm)
        law3 = sc.params(LAWS.section_of("redundancy"))  # laws 3 and 4 replay law 3's run
        own = sc.params(PLANNERS.section_of("redundancy"))
        params = RedundancyParams(**own).replace(
            K=tuple(law3.K), k_H=law3.k_H, alpha=dt, steps=n_steps
        )
        stop = Termination("fixed", max(sc.planner.tolerance, 1e-4))
        return plan_redundancy(arm, objective, task_target(sc), params, stop, z_reference=(zd, zdd))
    return plan_from_scenario(sc, arm, objective, planner)


def timing(sc) -> Timing:
    """The run's ticks.

    Args:
        sc: the scenario (``sim.dt``, ``sim.duration``, ``sim.compiled``).

    Returns:
        The :class:`~common.control.controllers.Timing`.
    """
    dt = sc.sim.dt
    return Timing(dt, round(sc.sim.duration / dt), bool(sc.sim.compiled))


def approach_profile(sc, arm: ArmModel):
    """The approach profile of the scenario's run, sampled at every tick.

    Args:
        sc: the scenario (``[approach]``, ``task.z_f``, ``sim.*``); arm: its arm.

    Returns:
        ``(zd, żd)``: arrays of ``round(sim.duration / sim.dt) + 1`` heights (m) and
        rates (m/s), from the arm's start height to ``task.z_f``.
    """
    dt = sc.sim.dt
    z_in = task_state(arm, arm.q0).z
    ap = sc.approach
    return ApproachProfile.make(z_in, sc.task.z_f, ap.lift, ap.T).sample(
        round(sc.sim.duration / dt), dt
    )


def offline_gains(sc, base: str | None = None) -> OfflineGains:
    """The offline scheme's gains.

    Args:
        sc: the scenario; base: the base model (None: ``base.model``).

    Returns:
        The :class:`~common.control.controllers.OfflineGains`: every arm law's own
        section, the base model's own, the speed limits, the drivers' ``[safety]``.
    """
    bc = sc.base_control
    laws = {n: sc.params(LAWS.section_of(n)) for n in LAWS.names()}
    model = BASES.get(base or sc.base.model)
    own = sc.params(BASES.section_of(model.name)) if model.params else Params()
    return OfflineGains(sc.task.phi_d, sc.task.z_f, laws, bc.v_max, bc.omega_max,
                        sc.base.wheelbase, sc.params("safety"), own)  # fmt: skip


def online_gains(sc) -> OnlineGains:
    """The online scheme's gains.

    Args:
        sc: the scenario (``online.*``, the task-space law's hold, ``base_control``).

    Returns:
        The :class:`~common.control.controllers.OnlineGains`.
    """
    on, bc, hold = sc.online, sc.base_control, sc.params(LAWS.section_of("task-space"))
    return OnlineGains(
        sc.task.phi_d, (on.k_z, on.k_o), on.k_H, on.b, on.k_y, on.k_theta, on.r_min,
        on.switch_qdot, on.switch_distance, tuple(hold.K), hold.damping,
        bc.v_max, bc.omega_max, sc.task.z_f, sc.params("safety"),
    )  # fmt: skip


def task_target(sc) -> TaskTarget:
    """The meeting configuration's task of a scenario.

    Args:
        sc: the scenario (``task.z_f``, ``task.phi_d``).

    Returns:
        The :class:`~common.arm.task.TaskTarget`.
    """
    return TaskTarget(sc.task.z_f, sc.task.phi_d)


def stop_rule(sc, kind: str | None = None) -> Termination:
    """When a local planner stops.

    Args:
        sc: the scenario (``[planner]``'s shared keys); kind: ``fixed`` or ``adaptive``
            (None: ``planner.termination``).

    Returns:
        The :class:`~common.planning.plan.Termination`.
    """
    p = sc.planner
    return Termination(kind or p.termination, p.tolerance, p.gradient_tolerance, p.max_steps)


def camera_setup(sc) -> CameraSetup:
    """What the base's cameras and their view need of a scenario.

    Args:
        sc: the scenario (``[camera]``, ``network.seed``, the mount, ``network.kf.q_ee``,
            ``online.switch_qdot``, ``online.r_min``).

    Returns:
        The :class:`~common.perception.camera_view.CameraSetup` (the MuJoCo scene with
        the cameras is made when its ``scene()`` is called, in the process that renders).
    """
    from functools import partial

    from common.perception.camera import camera_bodies
    from common.sim.scene import Scene

    cam = sc.params("camera")
    mount = mount_of(sc.get("arm.mount")).translation[:2]
    return CameraSetup(cam, int(sc.network.seed), (float(mount[0]), float(mount[1])),
                       sc.get("network.kf.q_ee"), sc.online.switch_qdot, sc.online.r_min,
                       partial(Scene, sc, cameras=camera_bodies(cam)))  # fmt: skip
