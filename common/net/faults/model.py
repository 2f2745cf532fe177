"""What a fault model is, and the table the models register in.

A fault model is one object (a :class:`FaultModel`) in one module of
:mod:`common.net.faults`: the parameters it reads (declared with :func:`param`: the
scenario's ``[faults]`` keys, their bounds, the per-link overrides and the command-line
flags are made from them) and what it does to each message that arrives at a link —
how many copies of it go on (:meth:`FaultModel.copies`: 0 loses it) and how much later
each is delivered (:meth:`FaultModel.delay`). A link applies its active models in the
table's order, each drawing from the link's own seeded stream.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from common.core.registry import Table

__all__ = ["KINDS", "TABLE", "FaultModel", "Param", "names", "param", "register"]

KINDS = ("seconds", "probability", "burst")
"""A parameter's kind: ``seconds`` (≥ 0), ``probability`` (in [0, 1]), ``burst`` (≥ 1)."""


@dataclass(frozen=True)
class Param:
    """A fault parameter.

    Attributes:
        name: the ``[faults]`` key (unique across the models).
        default: its value when the scenario does not set it (0 leaves a switch off).
        doc: what it means, with its unit.
        kind: one of :data:`KINDS`.
        flag: ``(name, scale to the key's unit, help)`` of its command-line flag, or None.
    """

    name: str
    default: float
    doc: str
    kind: str
    flag: tuple | None = None


def param(name: str, default: float, doc: str, kind: str, flag: tuple | None = None) -> Param:
    """A fault parameter (:class:`Param`); ``kind`` is checked against :data:`KINDS`."""
    if kind not in KINDS:
        raise ValueError(f"a fault parameter's kind is one of {', '.join(KINDS)}; got {kind!r}")
    return Param(name, float(default), doc, kind, flag)


class FaultModel:
    """A fault model.

    Class attributes:
        name: its name (listed in the docs, the summary's link statistics).
        order: where it stands among the models: its parameters are listed, and it is
            applied to a message, in this order.
        params: the :class:`Param` s it reads (``[faults]`` keys, unique across models).
        switches: the parameters of which one non-zero turns the model on for a link.

    Hooks take the link's :class:`~common.net.faults.link.FaultSpec` ``spec``, the
    model's per-link ``state`` (:meth:`start`), the link's random stream ``rng``
    (``numpy.random.Generator``: draw only when on, always in the same order, so runs
    are reproducible) and its :class:`~common.net.faults.link.FaultStats` ``stats``.
    """

    name: ClassVar[str] = ""
    order: ClassVar[int] = 100
    params: ClassVar[tuple] = ()
    switches: ClassVar[tuple] = ()

    def active(self, spec) -> bool:
        """The model acts on a link with ``spec``."""
        return any(getattr(spec, k) for k in self.switches)

    def check(self, spec) -> None:
        """Refuse a combination of parameters that makes no sense (ConfigError); each
        parameter's own bounds are checked already."""

    def start(self, spec):
        """The model's state on a new link (None when it keeps none)."""
        return None

    def copies(self, spec, state, rng, n: int, t_sent: float, stats) -> int:
        """How many copies of a message sent at ``t_sent`` (s) go on, of the ``n`` the
        models before it let through (0: lost; the link then asks no later model)."""
        return n

    def delay(self, spec, state, rng, stats) -> float:
        """The delay (s) this model adds to one copy (the link sums them, floors at 0)."""
        return 0.0


TABLE = Table("fault model", "fault model", FaultModel, group="rendezvous.fault_models")
"""The fault models, by name (:class:`~common.core.registry.Table`)."""

register = TABLE.register
names = TABLE.names
