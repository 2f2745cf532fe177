"""Law 3 (4.23): the redundancy planner's iteration run in time with zd(t)."""

from __future__ import annotations

from typing import ClassVar

from common.control.laws.law import ArmLaw, LawInput, register
from common.core.fields import NONNEG, F


@register
class Redundancy(ArmLaw):
    name = "redundancy"
    order = 3
    replays_plan = True
    params: ClassVar[dict] = {
        "K": F("floats", [2.0, 2.0], "gains on the [z, φ] errors (1/s)", length=2),
        "k_H": F("float", 2.0, "gain on the gradient of H", **NONNEG),
    }

    def qdot(self, x: LawInput):
        from common.control.arm_laws import law_redundancy

        p = x.params
        H, g = x.objective.evaluate(x.arm, x.ts)
        return law_redundancy(x.ts, g, x.zd, x.zdd, x.gains.phi_d, p.K, p.k_H), H
