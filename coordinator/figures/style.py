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


def save_figure(fig, path, dpi: int = 110) -> None:
    """A matplotlib figure as PNG at ``path``, written whole and never through a planted
    link (:func:`common.io.output.atomic_write`)."""
    from common.io.output import atomic_write

    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=dpi))


def save_image(image, path, **kw) -> None:
    """A PIL image at ``path`` (its format from the suffix), written the same way."""
    from pathlib import Path

    from common.io.output import atomic_write

    fmt = Path(path).suffix.lstrip(".").upper()
    atomic_write(path, lambda f: image.save(f, format=fmt, **kw))
