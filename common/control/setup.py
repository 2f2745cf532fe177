"""Everything a run of a scenario needs, validated and built once, the same way in one
process (:func:`common.sim.simulate.simulate`), in the coordinator and in each agent."""

from __future__ import annotations

from dataclasses import dataclass

from common.arm.factory import arm_from_scenario, objective_from_scenario
from common.arm.model import ArmModel
from common.arm.objectives import JointLimitBarrier, Objective
from common.config.scenario import Scenario
from common.control.controllers import OfflineController, OnlineController
from common.core.errors import ConfigError
from common.core.registry import BASE_MODELS, JOINT_LIMITS, VARIANTS
from common.net.netconfig import NetworkConfig, network_config
from common.planning.plan import PlanResult

__all__ = ["Setup", "setup"]


@dataclass
class Setup:
    """A validated run: the scenario, the scheme and its options, the arm, objective and
    controller, the arm plant's joint limits and the network."""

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
    network: NetworkConfig
    planner: str

    @property
    def plan(self) -> PlanResult | None:
        return self.controller.plan if isinstance(self.controller, OfflineController) else None

    @property
    def online(self) -> bool:
        return self.scheme == "online"


def _objective_for_limits(sc: Scenario, mode: str) -> Objective:
    """The scenario's objective; with ``barrier`` joint-limit handling, manipulability
    becomes the joint-limit barrier objective (4.6) with the scenario's barrier gains."""
    if mode not in JOINT_LIMITS:
        raise ConfigError(f"arm_control.joint_limits must be one of {', '.join(JOINT_LIMITS)}")
    if mode == "barrier" and sc.objective.kind == "manipulability":
        o = sc.objective
        return JointLimitBarrier(
            k=o.barrier_k, eps=o.barrier_eps, gradient=o.gradient, fd_step=o.fd_step
        )
    return objective_from_scenario(sc)


def setup(
    sc: Scenario,
    scheme: str,
    arm_law: str | None = None,
    base_model: str | None = None,
    planner: str | None = None,
    variant: str = "thesis",
) -> Setup:
    """Validate the options and build the arm, objective and controller of a run. An
    option that does not apply to the scheme is refused, not ignored."""
    if scheme == "online":
        given = [n for n, v in (("--arm-law", arm_law), ("--planner", planner)) if v]
        if given:
            raise ConfigError(
                f"{' and '.join(given)}: for the offline scheme; the online scheme has its own "
                "arm law (4.46) and no meeting-point planner"
            )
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
    planner = planner or sc.planner.method
    if scheme == "offline":
        ctl = OfflineController(sc, arm, objective, arm_law, planner, base_model)
    elif scheme == "online":
        if base_model == "car":
            raise ConfigError(
                "the online scheme drives a unicycle or a differential drive, not a car"
            )
        ctl = OnlineController(sc, arm, objective, variant)
        if sc.network.sensing == "camera":  # the switch's distance test on what is seen
            from dataclasses import replace

            ctl.gains = replace(ctl.gains, switch_distance=sc.camera.switch_distance)
    else:
        raise ConfigError(f"scheme must be offline or online; got {scheme!r}")
    if sc.network.sensing == "camera" and (
        scheme != "online" or sc.network.mode != "decentralized"
    ):
        raise ConfigError(
            "network.sensing = camera is for the decentralized online scheme "
            "(--mode decentralized, online)"
        )
    return Setup(
        sc, scheme, arm, objective, ctl, arm_law, base_model, variant, limits_mode, limits,
        network_config(sc), planner,
    )  # fmt: skip
