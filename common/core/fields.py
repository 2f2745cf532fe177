"""A scenario key's description (:class:`Field`: what a behaviour declares of each of its
parameters, and what the schema is made of) and the bounds the keys share."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["INT_LIMIT", "LIMIT", "MAX_STEPS", "NONNEG", "POS", "PROB", "RELIABILITY",
           "SEED_LIMIT", "F", "Field", "Params"]  # fmt: skip


@dataclass(frozen=True)
class Field:
    """One scenario key: ``kind`` is float, int, bool, str, floats, ints, vec3s, mount or
    obstacles (a list of tables, :mod:`common.world.obstacles`)."""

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


class Params(Mapping):
    """One behaviour's own parameters, read-only: ``p.K`` or ``p["K"]`` (lists become
    tuples). What a table's entry receives of its scenario section."""

    __slots__ = ("_values",)

    def __init__(self, values=None, **kw):
        d = {**(values or {}), **kw}
        object.__setattr__(
            self, "_values", {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        )

    def __getattr__(self, name):
        if name.startswith("_"):  # not a parameter (and _values before it is set)
            raise AttributeError(name)
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(name) from None

    def __reduce__(self):  # pickled as its values (a camera worker's process gets one)
        return (Params, (self._values,))

    def __setattr__(self, name, value):
        raise AttributeError("a behaviour's parameters are read-only")

    def __getitem__(self, name):
        return self._values[name]

    def __iter__(self):
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __eq__(self, other) -> bool:
        return isinstance(other, Mapping) and dict(self._values) == dict(other)

    def __hash__(self) -> int:
        return hash(tuple(sorted(self._values.items(), key=lambda kv: kv[0])))

    def __repr__(self) -> str:
        return f"Params({self._values!r})"

    def replace(self, **changes) -> Params:
        """A copy with ``changes``."""
        return Params(self._values, **changes)

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in self._values.items()}
