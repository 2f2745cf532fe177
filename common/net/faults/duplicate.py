"""Duplication: a message delivered twice."""

from __future__ import annotations

from common.net.faults.model import FaultModel, param, register


@register
class Duplicate(FaultModel):
    """With probability ``duplicate`` a message goes on as two copies, each delayed on
    its own."""

    name = "duplicate"
    order = 3
    params = (
        param(
            "duplicate",
            0.0,
            "probability that a message arrives twice",
            "probability",
            flag=("duplicate", 1.0, "duplication probability (faults.duplicate)"),
        ),
    )
    switches = ("duplicate",)

    def copies(self, spec, state, rng, n, t_sent, stats) -> int:
        if rng.random() < spec.duplicate:
            stats.duplicated += 1
            return 2 * n
        return n
