"""Reordering: a message held back, so that later ones overtake it."""

from __future__ import annotations

from common.net.faults.model import FaultModel, param, register


@register
class Reorder(FaultModel):
    """With probability ``reorder`` a copy waits ``reorder_delay`` s more."""

    name = "reorder"
    order = 4
    params = (
        param(
            "reorder",
            0.0,
            "probability that a message is held back",
            "probability",
            flag=("reorder", 1.0, "hold-back probability (faults.reorder)"),
        ),
        param("reorder_delay", 0.02, "how long a held-back message waits more (s)", "seconds"),
    )
    switches = ("reorder",)

    def delay(self, spec, state, rng, stats) -> float:
        if rng.random() < spec.reorder:
            stats.reordered += 1
            return spec.reorder_delay
        return 0.0
