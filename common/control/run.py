"""A run as the drivers take it: every behaviour built, typed, once
(:func:`common.assembly.setup.setup` makes it from a scenario)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from common.arm.model import ArmModel
from common.arm.objectives import Objective
from common.control.controllers import OfflineController, OnlineController
from common.net.netconfig import NetworkConfig
from common.planning.plan import PlanResult

__all__ = ["Setup"]


@dataclass
class Setup:
    """A validated run: the scenario, what the run is (:class:`RunSpec`), the arm,
    objective and controller, the arm plant's joint limits and the network."""

    sc: Any  # the scenario it was built from (common.config.scenario.Scenario)
    spec: Any  # what the run is (common.assembly.spec.RunSpec)
    arm: ArmModel
    objective: Objective
    controller: OfflineController | OnlineController
    limits_mode: str
    limits: tuple | None  # (lower, upper) full-configuration bounds for the arm plant
    network: NetworkConfig
    sensing: Any = None  # the sensing mode (common.perception.sensing's entry)
    wheels: tuple = (0.05, 0.3)  # the differential drive's (wheel radius, track) (m)
    camera: Any = None  # the camera set-up (common.perception.camera_view.CameraSetup)

    @property
    def plan(self) -> PlanResult | None:
        return self.controller.plan if isinstance(self.controller, OfflineController) else None

    @property
    def online(self) -> bool:
        return self.spec.online

    @property
    def scheme(self) -> str:
        return self.spec.scheme

    @property
    def arm_law(self) -> str:
        return self.spec.arm_law

    @property
    def base_model(self) -> str:
        return self.spec.base_model

    @property
    def base(self):
        """The base model (:class:`~common.base.model.BaseModel`) of ``base_model``."""
        from common.base import base_model

        return base_model(self.spec.base_model)

    @property
    def variant(self) -> str:
        return self.spec.variant

    @property
    def planner(self) -> str:
        return self.spec.planner
