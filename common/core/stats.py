"""Small statistics helpers shared by the agents and the coordinator."""

from __future__ import annotations

import numpy as np

__all__ = ["percentiles"]


def percentiles(values, ps=(50, 90, 99)) -> dict:
    """``{"p50": ..., "p90": ..., "p99": ..., "max": ..., "n": ...}`` of ``values``
    (``{"n": 0}`` when empty)."""
    if len(values) == 0:
        return {"n": 0}
    a = np.asarray(values, dtype=float)
    out = {f"p{p}": float(np.percentile(a, p)) for p in ps}
    out["max"] = float(a.max())
    out["n"] = int(a.size)
    return out
