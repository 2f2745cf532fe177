"""A fixed delay of every message plus a uniform jitter."""

from __future__ import annotations

from common.net.faults.model import FaultModel, param, register


@register
class Delay(FaultModel):
    """Delay ``delay + U(−jitter, +jitter)`` (s); the link floors the sum at 0."""

    name = "delay"
    order = 1
    params = (
        param(
            "delay",
            0.0,
            "fixed delay of every link (s)",
            "seconds",
            flag=("delay-ms", 1e-3, "fixed delay of every link (faults.delay)"),
        ),
        param(
            "jitter",
            0.0,
            "uniform jitter ±(s) on the delay",
            "seconds",
            flag=("jitter-ms", 1e-3, "uniform ± jitter of every link (faults.jitter)"),
        ),
    )
    switches = ("delay", "jitter")

    def delay(self, spec, state, rng, stats) -> float:
        d = spec.delay
        if spec.jitter > 0.0:
            d += spec.jitter * (2.0 * rng.random() - 1.0)
        return d
