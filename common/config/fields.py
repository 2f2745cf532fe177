"""A scenario key's description (:class:`Field`) and the bounds the schema's keys share."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["INT_LIMIT", "LIMIT", "MAX_STEPS", "NONNEG", "POS", "PROB", "RELIABILITY",
           "SEED_LIMIT", "F", "Field"]  # fmt: skip


@dataclass(frozen=True)
class Field:
    """One scenario key: ``kind`` is float, int, bool, str, floats, ints, vec3s or mount."""

    kind: str
    default: Any
    doc: str
    choices: tuple | None = None
    length: int | None = None
    minimum: float | None = None
    exclusive_minimum: bool = False
    # the largest value (lists and tables of numbers: the largest magnitude of an entry);
    # None: LIMIT (floats) or INT_LIMIT (integers), the bound of every scenario number
    maximum: float | None = None


def F(kind, default, doc, **kw):
    return Field(kind, default, doc, **kw)


RELIABILITY = ("reliable", "best_effort")
POS = {"minimum": 0.0, "exclusive_minimum": True}
NONNEG = {"minimum": 0.0}
PROB = {"minimum": 0.0, "maximum": 1.0}
# No quantity of a scenario is physical beyond these (in its unit: m, rad, s, 1/s, ...);
# a key with a tighter bound says so with ``maximum``.
LIMIT = 1e6
INT_LIMIT = 1_000_000
SEED_LIMIT = 2**32 - 1
# the most control steps one run may take (sim.duration / sim.dt): what a run records
# grows with them — measured ≈ 3 kB of memory a step at the peak (writing its outputs)
# and ≈ 0.7 kB on disk, so 10^6 steps ≈ 3 GB and 0.7 GB at most
MAX_STEPS = 1_000_000
