"""Seeded network fault models, one per link (a publisher→subscriber stream).

A :class:`FaultyLink` sits at the receiving end of a stream: every message that arrives
is offered to it with the time it was sent, and the link decides — from its own seeded
random stream, in arrival order, so runs are reproducible — whether it is dropped
(Bernoulli or bursty Gilbert–Elliott), duplicated, delayed (fixed delay plus uniform
jitter) or additionally held back (reordering). :meth:`FaultyLink.ready` releases the
messages whose delivery time has come. Time is whatever the caller's clock says:
simulated seconds under the ``sim`` clock, real seconds under ``wall``. The clock itself
is never faulted.
"""

from __future__ import annotations

import heapq
import itertools
import math
import zlib
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from common.core.errors import ConfigError
from common.core.stats import percentiles

__all__ = ["LINKS", "FaultSpec", "FaultyLink", "fault_parameters", "link_seed"]

LINKS = ("arm_state", "base_state", "arm_cmd", "base_cmd", "ee_state", "base_phase")
"""The streams faults can be put on: each robot's state to whoever consumes it, the
commands to each agent, and (decentralized) the arm's end-effector state to the base
and the base's phase to the arm."""


def _fault(default: float, doc: str, kind: str, flag: tuple | None = None):
    """A fault parameter: its default, meaning, kind (``seconds`` ≥ 0, ``probability`` in
    [0, 1], ``burst`` ≥ 1) and its command-line flag ``(name, scale to the key's unit,
    help)``, if it has one."""
    return field(default=default, metadata={"doc": doc, "kind": kind, "flag": flag})


def fault_parameters() -> list:
    """``[(name, default, doc, kind, flag)]`` of every fault parameter, in order."""
    return [(f.name, f.default, f.metadata["doc"], f.metadata["kind"], f.metadata["flag"])
            for f in fields(FaultSpec)]  # fmt: skip


@dataclass(frozen=True)
class FaultSpec:
    """Faults of one link (seconds, probabilities in [0, 1]).

    ``drop`` is the long-run loss rate; with ``burst`` > 1 the losses come in bursts of
    mean length ``burst`` (Gilbert–Elliott: bad→good with probability 1/burst, good→bad
    chosen so that the loss rate stays ``drop``); ``burst = 1`` is Bernoulli loss.
    ``duplicate``: probability that a message is delivered twice; ``reorder``:
    probability that it is held back by ``reorder_delay`` more (so later ones overtake
    it). Delay of a delivered message: ``delay + U(−jitter, +jitter)``, at least 0.
    """

    # each fault parameter is declared once, here: the scenario's [faults] keys, their
    # bounds, the per-link overrides and the command-line flags are read from these
    delay: float = _fault(
        0.0,
        "fixed delay of every link (s)",
        "seconds",
        flag=("delay-ms", 1e-3, "fixed delay of every link (faults.delay)"),
    )
    jitter: float = _fault(
        0.0,
        "uniform jitter ±(s) on the delay",
        "seconds",
        flag=("jitter-ms", 1e-3, "uniform ± jitter of every link (faults.jitter)"),
    )
    drop: float = _fault(
        0.0,
        "long-run loss rate of every link",
        "probability",
        flag=("drop", 1.0, "loss rate of every link (faults.drop)"),
    )
    burst: float = _fault(
        1.0,
        "mean length of loss bursts (1: Bernoulli)",
        "burst",
        flag=("burst", 1.0, "mean loss burst length, Gilbert-Elliott (faults.burst)"),
    )
    duplicate: float = _fault(
        0.0,
        "probability that a message arrives twice",
        "probability",
        flag=("duplicate", 1.0, "duplication probability (faults.duplicate)"),
    )
    reorder: float = _fault(
        0.0,
        "probability that a message is held back",
        "probability",
        flag=("reorder", 1.0, "hold-back probability (faults.reorder)"),
    )
    reorder_delay: float = _fault(0.02, "how long a held-back message waits more (s)", "seconds")

    def __post_init__(self):
        for f in fields(self):
            v, kind = getattr(self, f.name), f.metadata["kind"]
            if kind == "seconds" and not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"faults.{f.name} must be >= 0 s, got {v}")
            if kind == "probability" and not 0.0 <= v <= 1.0:
                raise ConfigError(f"faults.{f.name} must be in [0, 1], got {v}")
        if self.drop >= 1.0 and self.burst > 1.0:
            raise ConfigError("faults.drop = 1 with bursts is a dead link: use drop = 1 alone")
        if not self.burst >= 1.0:
            raise ConfigError(f"faults.burst (mean burst length) must be >= 1, got {self.burst}")

    @property
    def active(self) -> bool:
        return any((self.delay, self.jitter, self.drop, self.duplicate, self.reorder))

    def to_dict(self) -> dict:
        return asdict(self)


def link_seed(seed: int, link: str, pair: str = "") -> int:
    """A per-link seed derived from the run's seed (stable across processes)."""
    return (int(seed) * 1_000_003 + zlib.crc32(f"{pair}/{link}".encode())) % (2**63)


@dataclass
class FaultStats:
    offered: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    delivered: int = 0
    delays: list = field(default_factory=list)

    def to_dict(self) -> dict:
        d = {k: v for k, v in self.__dict__.items() if k != "delays"}
        d["drop_rate"] = self.dropped / self.offered if self.offered else 0.0
        d["delay_s"] = percentiles(self.delays)
        return d


class FaultyLink:
    """One faulted stream, seeded; see the module doc."""

    def __init__(self, spec: FaultSpec, seed: int):
        self.spec = spec
        self.rng = np.random.default_rng(seed)
        self.bad = False  # Gilbert–Elliott channel state
        self.heap: list = []
        self.counter = itertools.count()
        self.stats = FaultStats()
        b = spec.burst
        self.p_bg = 1.0 / b
        self.p_gb = spec.drop * self.p_bg / (1.0 - spec.drop) if spec.drop < 1.0 else 1.0

    def _lost(self) -> bool:
        s = self.spec
        if s.drop <= 0.0:
            return False
        if s.burst <= 1.0:
            return bool(self.rng.random() < s.drop)
        # Gilbert–Elliott: transition, then lose everything in the bad state
        if self.bad:
            self.bad = not (self.rng.random() < self.p_bg)
        else:
            self.bad = bool(self.rng.random() < self.p_gb)
        return self.bad

    def _delay(self) -> float:
        s = self.spec
        d = s.delay
        if s.jitter > 0.0:
            d += s.jitter * (2.0 * self.rng.random() - 1.0)
        if s.reorder > 0.0 and self.rng.random() < s.reorder:
            d += s.reorder_delay
            self.stats.reordered += 1
        return max(d, 0.0)

    def offer(self, msg, t_sent: float) -> None:
        """A message sent at ``t_sent`` arrives at the link."""
        self.stats.offered += 1
        if not self.spec.active:
            heapq.heappush(self.heap, (t_sent, next(self.counter), msg))
            return
        if self._lost():
            self.stats.dropped += 1
            return
        copies = 1
        if self.spec.duplicate > 0.0 and self.rng.random() < self.spec.duplicate:
            copies = 2
            self.stats.duplicated += 1
        for _ in range(copies):
            d = self._delay()
            self.stats.delays.append(d)
            heapq.heappush(self.heap, (t_sent + d, next(self.counter), msg))

    def ready(self, now: float) -> list:
        """Messages whose delivery time is ``<= now``, in delivery order."""
        out = []
        eps = 1e-9  # delivery exactly on a tick belongs to that tick
        while self.heap and self.heap[0][0] <= now + eps:
            out.append(heapq.heappop(self.heap)[2])
        self.stats.delivered += len(out)
        return out
