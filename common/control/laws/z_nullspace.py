"""Law 2 (4.33): the height on the task, the rest towards qf in its null space."""

from __future__ import annotations

from common.control.laws.law import ArmLaw, LawInput, register


@register
class ZNullspace(ArmLaw):
    name = "z-nullspace"
    order = 2
    kernel_mode = 2

    def qdot(self, x: LawInput):
        from common.control.arm_laws import law_z_nullspace

        p = x.gains
        return law_z_nullspace(x.ts, x.qa, x.qa_f, x.zd, x.zdd, p.k_z, p.k_q), None
