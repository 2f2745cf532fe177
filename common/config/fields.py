"""A scenario key's description and the shared bounds: :mod:`common.core.fields` (where
the behaviours' tables declare their own parameters without reading the scenario)."""

from common.core.fields import (
    INT_LIMIT,
    LIMIT,
    MAX_STEPS,
    NONNEG,
    POS,
    PROB,
    RELIABILITY,
    SEED_LIMIT,
    F,
    Field,
)

__all__ = ["INT_LIMIT", "LIMIT", "MAX_STEPS", "NONNEG", "POS", "PROB", "RELIABILITY",
           "SEED_LIMIT", "F", "Field"]  # fmt: skip
