"""Everything a run of a scenario needs, validated and built once — the same way in one
process (:func:`common.assembly.run.simulate`), in the coordinator and in each agent —
and handed down as one :class:`~common.control.run.Setup`."""

from __future__ import annotations

from common.arm.objectives import JointLimitBarrier, Objective
from common.assembly.factory import (
    approach_profile,
    arm_from_scenario,
    camera_setup,
    joint_bounds,
    objective_from_scenario,
    offline_gains,
    online_gains,
    plan_offline,
    timing,
)
from common.assembly.feasibility import check_plan
from common.assembly.network import network_config
from common.assembly.routing import online_router, route_follower
from common.assembly.spec import RunSpec
from common.config.scenario import Scenario
from common.control.controllers import OfflineController, OnlineController
from common.control.run import Setup
from common.core.errors import ConfigError
from common.core.registry import JOINT_LIMITS
from common.perception.sensing import sensing_mode

__all__ = ["RunSpec", "Setup", "setup", "started_from"]


def _objective_for_limits(sc: Scenario, mode: str) -> Objective:
    """The scenario's objective; with ``barrier`` joint-limit handling, manipulability
    becomes the joint-limit barrier objective (4.6) with the scenario's barrier gains."""
    if mode not in JOINT_LIMITS:
        raise ConfigError(f"arm_control.joint_limits must be one of {', '.join(JOINT_LIMITS)}")
    if mode == "barrier" and sc.objective.kind == "manipulability":
        return objective_from_scenario(sc, JointLimitBarrier.name)  # with its own k, ε
    return objective_from_scenario(sc)


def setup(
    sc: Scenario,
    spec: RunSpec | str,
    arm_law: str | None = None,
    base_model: str | None = None,
    planner: str | None = None,
    variant: str = "thesis",
) -> Setup:
    """Build the arm, objective, plan and controller of a run.

    Args:
        sc: the scenario.
        spec: what the run is (:class:`RunSpec`), or a scheme's name with the options
            of :meth:`RunSpec.of` (arm law, base model, planner, online variant; None:
            the scenario's).

    Returns:
        The validated :class:`Setup`.

    Raises:
        ConfigError: a choice that is unknown or does not apply to the scheme.
        InfeasibleError: the planner cannot reach the target.
    """
    if isinstance(spec, str):
        spec = RunSpec.of(sc, spec, arm_law, base_model, planner, variant)
    arm = arm_from_scenario(sc)
    limits_mode = sc.arm_control.joint_limits
    objective = _objective_for_limits(sc, limits_mode)
    limits = joint_bounds(sc, arm)
    profile = approach_profile(sc, arm)  # once, for the plan and the controller
    ticks = timing(sc)
    sensing, cameras = sensing_mode(spec.sensing), camera_setup(sc)
    if spec.scheme == "offline":
        plan = plan_offline(sc, arm, objective, spec.arm_law, spec.planner, profile)
        check_plan(sc, arm, plan)  # into an obstacle, out of the window: one line, no output
        gains = offline_gains(sc, spec.base_model)
        route = route_follower(sc, arm, spec.base_model, gains, plan.base_goal, ticks)
        ctl = OfflineController(arm, objective, spec.arm_law, plan, spec.base_model, profile,
                                gains, ticks, base_ctl=route)  # fmt: skip
    else:
        ctl = OnlineController(arm, objective, spec.variant, profile, online_gains(sc), ticks)
        ctl.router = online_router(sc, arm, ticks)  # with obstacles: routes around them
        ctl.gains = sensing.adjust_gains(cameras, ctl.gains)
    if limits_mode == "qp":  # every q̇ of the law through the velocity QP
        from common.control.qp import VelocityQP
        from common.sim.judge import clearance_of

        qp = sc.params("arm_control.qp")
        online = spec.scheme == "online"  # the base meets the arm under its end effector
        ctl.shield = VelocityQP(arm, ticks.dt, qp, clearance_of(sc, arm)[1], online)
    return Setup(sc, spec, arm, objective, ctl, limits_mode, limits, network_config(sc),
                 sensing, (sc.base.wheel_radius, sc.base.track), cameras)  # fmt: skip


START_TOLERANCE = 1e-3
"""How far (rad, m) robots may stand off a scenario's start and still start from it:
beyond what a plant's start can differ by (a physics base settling on the floor)."""


def started_from(sc: Scenario, q, pose, why: str = "resumed") -> Scenario | None:
    """The scenario re-planned from where the robots stand — its start (the arm's q0,
    the base's pose) replaced, so time-indexed references (the arm laws that replay a
    plan, the approach profile) begin there instead of commanding back to the old start —
    or None when they stand at its start (within :data:`START_TOLERANCE`). How a
    coordinator taking over and an autonomous pair resuming begin again.

    Args:
        sc: the scenario.
        q: where the arm stands (rad, all its joints).
        pose: where the base stands, ``(x m, y m, θ rad)``.
        why: said in the new scenario's source (``taken over``, ``resumed``).

    Returns:
        The scenario started from there, or None.
    """
    import numpy as np

    from common.config.scenario import scenario_from_dict

    q, pose = np.asarray(q, float), np.asarray(pose, float)
    tol = START_TOLERANCE
    if np.allclose(q, sc.arm.q0, atol=tol) and np.allclose(pose, sc.base.start, atol=tol):
        return None
    data = sc.to_dict()
    data["arm"]["q0"] = [float(x) for x in q]
    data["base"]["start"] = [float(x) for x in pose]
    return scenario_from_dict(data, f"{sc.source} ({why})")
