"""A faulted link (a publisher→subscriber stream) and its parameters.

A :class:`FaultyLink` sits at the receiving end of a stream: every message that arrives
is offered to it with the time it was sent, and the link decides — by the fault models
of :mod:`common.net.faults` acting on it, in their order, from its own seeded random
stream, in arrival order, so runs are reproducible — whether it is dropped (Bernoulli
or bursty Gilbert–Elliott), duplicated, delayed (fixed delay plus uniform jitter) or
additionally held back (reordering). :meth:`FaultyLink.ready` releases the
messages whose delivery time has come. Time is whatever the caller's clock says:
simulated seconds under the ``sim`` clock, real seconds under ``wall``. The clock itself
is never faulted.
"""

from __future__ import annotations

import functools
import heapq
import itertools
import math
import zlib
from dataclasses import asdict, dataclass, field, fields, make_dataclass

import numpy as np

from common.core.errors import ConfigError
from common.core.stats import percentiles
from common.net.faults.model import TABLE

__all__ = ["LINKS", "FaultStats", "FaultyLink", "fault_parameters", "fault_spec", "link_seed"]

LINKS = ("arm_state", "base_state", "arm_cmd", "base_cmd", "ee_state", "base_phase")
"""The streams faults can be put on: each robot's state to whoever consumes it, the
commands to each agent, and (decentralized) the arm's end-effector state to the base
and the base's phase to the arm."""


def fault_parameters() -> list:
    """Every fault parameter, the models' in their order (:mod:`common.net.faults.model`).

    Returns:
        ``[(name, default, doc, kind, flag)]``: the ``[faults]`` key, its default, its
        meaning with its unit, its kind (:data:`~common.net.faults.model.KINDS`) and its
        command-line flag ``(name, scale to the key's unit, help)`` or None.
    """
    return [(f.name, f.default, f.metadata["doc"], f.metadata["kind"], f.metadata["flag"])
            for f in fields(fault_spec())]  # fmt: skip


def _check(self) -> None:
    for f in fields(self):
        v, kind = getattr(self, f.name), f.metadata["kind"]
        if kind == "seconds" and not (math.isfinite(v) and v >= 0):
            raise ConfigError(f"faults.{f.name} must be >= 0 s, got {v}")
        if kind == "probability" and not 0.0 <= v <= 1.0:
            raise ConfigError(f"faults.{f.name} must be in [0, 1], got {v}")
        if kind == "burst" and not v >= 1.0:
            raise ConfigError(f"faults.{f.name} (mean burst length) must be >= 1, got {v}")
    for model in TABLE.entries.values():
        model.check(self)


def _spec_class():
    """The frozen dataclass of one link's fault parameters: a field per parameter of
    every registered model, in the models' order."""
    specs, owner = [], {}
    for name, model in TABLE.items():
        for p in model.params:
            key = p.name
            if key in owner:
                raise ValueError(f"fault parameter {key!r} of {name!r} is {owner[key]!r}'s already")
            owner[key] = name
            meta = {"doc": p.doc, "kind": p.kind, "flag": p.flag, "model": name}
            specs.append((key, float, field(default=p.default, metadata=meta)))
    cls = make_dataclass(
        "FaultSpec", specs, frozen=True,
        namespace={
            "__doc__": FAULT_SPEC_DOC,
            "__post_init__": _check,
            "active": property(lambda self: any(m.active(self) for m in TABLE.entries.values())),
            "to_dict": lambda self: asdict(self),
        },
    )  # fmt: skip
    cls.__module__ = __name__
    return cls


FAULT_SPEC_DOC = """Faults of one link: a field per parameter of every fault model (seconds,
probabilities in [0, 1]; :func:`fault_parameters` lists them with their meaning), checked
on construction (ConfigError). ``active``: some model acts on the link."""


@functools.cache
def fault_spec() -> type:
    """The class of one link's faults, made the first time it is asked for.

    Returns:
        A frozen dataclass with a field per parameter of every fault model, installed ones
        included (the table loads them then).
    """
    return _spec_class()


def __getattr__(name: str):
    if name == "FaultSpec":
        return fault_spec()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def link_seed(seed: int, link: str, pair: str = "") -> int:
    """A link's seed, derived from the run's (stable across processes and runs).

    Args:
        seed: the run's ``network.seed``; link: the link's name; pair: the pair's id.

    Returns:
        A seed in [0, 2⁶³).
    """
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
    """One faulted stream, seeded; see the module doc.

    Args:
        spec: the link's faults (:data:`FaultSpec`).
        seed: the seed of its random stream (:func:`link_seed`).
    """

    def __init__(self, spec, seed: int):
        self.spec = spec
        self.rng = np.random.default_rng(seed)
        self.heap: list = []
        self.counter = itertools.count()
        self.stats = FaultStats()
        # the models acting on this link, in order, each with its state on it
        self.stages = [(m, m.start(spec)) for _, m in TABLE.items() if m.active(spec)]

    def offer(self, msg, t_sent: float) -> None:
        """A message sent at ``t_sent`` (s) arrives at the link."""
        self.stats.offered += 1
        if not self.stages:
            heapq.heappush(self.heap, (t_sent, next(self.counter), msg))
            return
        spec, rng, stats = self.spec, self.rng, self.stats
        copies = 1
        for model, state in self.stages:
            copies = model.copies(spec, state, rng, copies, t_sent, stats)
            if copies == 0:
                stats.dropped += 1
                return
        for _ in range(copies):
            d = 0.0
            for model, state in self.stages:
                d += model.delay(spec, state, rng, stats)
            d = max(d, 0.0)
            stats.delays.append(d)
            heapq.heappush(self.heap, (t_sent + d, next(self.counter), msg))

    def ready(self, now: float) -> list:
        """Messages whose delivery time is ``<= now``, in delivery order."""
        out = []
        eps = 1e-9  # delivery exactly on a tick belongs to that tick
        while self.heap and self.heap[0][0] <= now + eps:
            out.append(heapq.heappop(self.heap)[2])
        self.stats.delivered += len(out)
        return out
