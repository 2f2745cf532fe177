"""What an arm law is, and the table the laws register in."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from common.core.registry import Table

__all__ = ["TABLE", "ArmLaw", "LawInput", "arm_law", "names", "register"]


@dataclass(frozen=True)
class LawInput:
    """Everything an offline arm law may read at tick ``i``.

    Attributes:
        i: the tick.
        q: the full configuration (rad).
        qa: the active joints' configuration (rad).
        ts: the task state at ``q`` (None for a law with ``needs_task_state`` false).
        zd: the height profile zd(t) at tick ``i`` (m); ``zdd`` its rate (m/s).
        gains: the offline gains (:class:`~common.control.controllers.OfflineGains`).
        plan: the meeting-point plan (:class:`~common.planning.plan.PlanResult`).
        qa_f: the planned final configuration of the active joints (rad).
        objective: the objective H (:class:`~common.arm.objectives.Objective`).
        arm: the arm (:class:`~common.arm.model.ArmModel`).
        params: the law's own parameters (:class:`~common.core.fields.Params` of its
            ``params``, from its section ``[arm_control.NAME]``).
    """

    i: int
    q: Any
    qa: Any
    ts: Any
    zd: float
    zdd: float
    gains: Any
    plan: Any
    qa_f: Any
    objective: Any
    arm: Any
    params: Any = None


class ArmLaw:
    """An offline arm law: the active joints' velocities from what it reads.

    Class attributes:
        name: the name users choose it by (``--arm-law``, ``arm_control.law``).
        order: where it is listed among the choices (the thesis's laws 1-4: 1-4).
        replays_plan: the law runs the redundancy planner in time (with zd(t), α = dt)
            and follows that run, instead of the plan of ``planner.method``.
        needs_task_state: the law reads the task state (z, φ and their Jacobians).
        kernel_mode: the compiled kernel's number of this law, or None where the kernel
            does not run it (the numpy path then runs it).
        params: its own parameters, ``{key: Field}``: the scenario's
            ``[arm_control.NAME]`` (and ``--set arm_control.NAME.KEY=…``).
    """

    name: ClassVar[str] = ""
    order: ClassVar[int] = 100  # where it is listed (the thesis's laws: their number)
    replays_plan: ClassVar[bool] = False
    needs_task_state: ClassVar[bool] = True
    kernel_mode: ClassVar[int | None] = None
    params: ClassVar[dict] = {}

    def qdot(self, x: LawInput):
        """``(q̇ of the active joints (rad/s), H or None)``."""
        raise NotImplementedError


TABLE = Table("arm law", "arm law", ArmLaw, group="rendezvous.arm_laws", section="arm_control")
"""The arm laws, by name (:class:`~common.core.registry.Table`)."""

register = TABLE.register
names = TABLE.names
arm_law = TABLE.get
