"""Law 4 (4.37): joint-space tracking of the redundancy run's recorded qd(t), q̇d(t)."""

from __future__ import annotations

from typing import ClassVar

from common.control.laws.law import ArmLaw, LawInput, register
from common.core.fields import NONNEG, F


@register
class JointTracking(ArmLaw):
    name = "joint-tracking"
    order = 4
    replays_plan = True
    needs_task_state = False
    params: ClassVar[dict] = {"K_q": F("float", 20.0, "joint tracking gain (1/s)", **NONNEG)}

    def qdot(self, x: LawInput):
        from common.control.arm_laws import law_joint_tracking

        h, idx = x.plan.history, x.arm.idx
        return law_joint_tracking(x.qa, h.q[x.i, idx], h.qdot[x.i, idx], x.params.K_q), None
