"""Law 2 (4.33): the height on the task, the rest towards qf in its null space."""

from __future__ import annotations

from typing import ClassVar

from common.control.laws.law import ArmLaw, LawInput, register
from common.core.fields import NONNEG, F


@register
class ZNullspace(ArmLaw):
    name = "z-nullspace"
    order = 2
    kernel_mode = 2
    params: ClassVar[dict] = {
        "k_z": F("float", 7.0, "gain on the z error (1/s)", **NONNEG),
        "k_q": F("float", 5.0, "null-space gain towards qf (1/s)", **NONNEG),
    }

    def qdot(self, x: LawInput):
        from common.control.arm_laws import law_z_nullspace

        p = x.params
        return law_z_nullspace(x.ts, x.qa, x.qa_f, x.zd, x.zdd, p.k_z, p.k_q), None
