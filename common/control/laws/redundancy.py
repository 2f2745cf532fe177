"""Law 3 (4.23): the redundancy planner's iteration run in time with zd(t)."""

from __future__ import annotations

from common.control.laws.law import ArmLaw, LawInput, register


@register
class Redundancy(ArmLaw):
    name = "redundancy"
    order = 3
    replays_plan = True

    def qdot(self, x: LawInput):
        from common.control.arm_laws import law_redundancy

        p = x.gains
        H, g = x.objective.evaluate(x.arm, x.ts)
        return law_redundancy(x.ts, g, x.zd, x.zdd, p.phi_d, p.K, p.k_H), H
