"""Message loss: Bernoulli, or in bursts (Gilbert–Elliott)."""

from __future__ import annotations

from common.net.faults.model import FaultModel, param, register


class _Channel:
    """The Gilbert–Elliott channel of one link: its state and transition probabilities."""

    def __init__(self, spec):
        self.bad = False
        self.p_bg = 1.0 / spec.burst
        self.p_gb = spec.drop * self.p_bg / (1.0 - spec.drop) if spec.drop < 1.0 else 1.0


@register
class Loss(FaultModel):
    """``drop`` is the long-run loss rate; with ``burst`` > 1 the losses come in bursts
    of mean length ``burst`` (bad→good with probability 1/burst, good→bad chosen so that
    the loss rate stays ``drop``); ``burst = 1`` is Bernoulli loss."""

    name = "loss"
    order = 2
    params = (
        param(
            "drop",
            0.0,
            "long-run loss rate of every link",
            "probability",
            flag=("drop", 1.0, "loss rate of every link (faults.drop)"),
        ),
        param(
            "burst",
            1.0,
            "mean length of loss bursts (1: Bernoulli)",
            "burst",
            flag=("burst", 1.0, "mean loss burst length, Gilbert-Elliott (faults.burst)"),
        ),
    )
    switches = ("drop",)

    def check(self, spec) -> None:
        if spec.drop >= 1.0 and spec.burst > 1.0:
            from common.core.errors import ConfigError

            raise ConfigError("faults.drop = 1 with bursts is a dead link: use drop = 1 alone")

    def start(self, spec):
        return _Channel(spec)

    def copies(self, spec, state, rng, n, t_sent, stats) -> int:
        if spec.burst <= 1.0:
            return 0 if rng.random() < spec.drop else n
        # Gilbert–Elliott: transition, then lose everything in the bad state
        if state.bad:
            state.bad = not (rng.random() < state.p_bg)
        else:
            state.bad = bool(rng.random() < state.p_gb)
        return 0 if state.bad else n
