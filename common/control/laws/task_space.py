"""Law 1 (4.31): task-space tracking of the planned point with the damped J1."""

from __future__ import annotations

from typing import ClassVar

from common.control.laws.law import ArmLaw, LawInput, register
from common.core.fields import NONNEG, F


@register
class TaskSpace(ArmLaw):
    name = "task-space"
    order = 1
    kernel_mode = 1
    # also the task-space hold of every law and of the online scheme's phase 2
    params: ClassVar[dict] = {
        "K": F(
            "floats",
            [2.0, 2.0, 15.0, 2.0],
            "gains on the [x, y, z, φ] errors (1/s); also every law's and the online "
            "scheme's task-space hold",
            length=4,
        ),
        "damping": F("float", 5e-4, "damping k² of J1 (4.31)", **NONNEG),
    }

    def qdot(self, x: LawInput):
        from common.control.arm_laws import law_task_space

        p = x.params
        return law_task_space(x.ts, x.plan.p_f, x.zd, x.zdd, x.gains.phi_d, p.K,
                              p.damping), None  # fmt: skip
