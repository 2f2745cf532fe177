"""Law 1 (4.31): task-space tracking of the planned point with the damped J1."""

from __future__ import annotations

from common.control.laws.law import ArmLaw, LawInput, register


@register
class TaskSpace(ArmLaw):
    name = "task-space"
    order = 1
    kernel_mode = 1

    def qdot(self, x: LawInput):
        from common.control.arm_laws import law_task_space

        p = x.gains
        return law_task_space(x.ts, x.plan.p_f, x.zd, x.zdd, p.phi_d, p.task_K,
                              p.task_damping), None  # fmt: skip
