"""Seeded network faults: one :class:`~common.net.faults.link.FaultyLink` per stream,
applying the fault models of one table (:data:`TABLE`) — delay and jitter, loss
(Bernoulli or in bursts), duplication, reordering — one module each.

Adding a fault model is one new module here (a subclass of
:class:`~common.net.faults.model.FaultModel` with ``@register``, declaring its
parameters) plus its import below: its parameters become ``[faults]`` keys, per-link
overrides and (with a ``flag``) command-line options. A model from outside the package
registers through the entry-point group ``rendezvous.fault_models``. :data:`FaultSpec`,
the class of a link's parameters, is made of the models' parameters when it is first
asked for (:func:`fault_spec`), after the table has loaded the installed models.
"""

from __future__ import annotations

# the project's fault models (in their ``order``), one line each; importing registers
from common.net.faults import delay, duplicate, loss, reorder  # noqa: F401
from common.net.faults.link import (
    LINKS,
    FaultStats,
    FaultyLink,
    fault_parameters,
    fault_spec,
    link_seed,
)
from common.net.faults.model import TABLE, FaultModel, Param, param, register

__all__ = [
    "LINKS",
    "TABLE",
    "FaultModel",
    "FaultSpec",
    "FaultStats",
    "FaultyLink",
    "Param",
    "fault_parameters",
    "fault_spec",
    "link_seed",
    "param",
    "register",
]


def __getattr__(name: str):
    if name == "FaultSpec":  # made when first asked (the table's plugins load then)
        return fault_spec()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
