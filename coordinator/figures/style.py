"""What every figure module shares: matplotlib on the Agg backend, and the log-axis
helper."""

from __future__ import annotations

import numpy as np

__all__ = ["positive", "pyplot"]


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def positive(x) -> np.ndarray:
    """For a log axis: exact zeros (the start of a run) left out, not a log(0) spike."""
    x = np.abs(np.asarray(x, dtype=float))
    return np.where(x > 0, x, np.nan)
