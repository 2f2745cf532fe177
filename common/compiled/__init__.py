"""Every numba kernel (the redundancy planner, the in-process runs) and the code that
decides where a kernel applies.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

SOURCES = ("plan_kernels.py", "step_kernels.py", "sim_kernels.py")


def clear_stale_cache(here: Path | None = None) -> None:
    """numba keys a kernel's cache by its own file only: a kernel calling one of another
    module would keep running the old callee after an edit. The sources' hash, kept
    beside the cache, clears every kernel's cache when any of them changed. Called before
    any kernel loads — the planner's too: when only the simulation's load called it, a
    fresh installation compiled the planner kernel, then the first simulation load (no
    stamp yet) wiped its cache, and every later process compiled it again (≈ 10 s each,
    in an image built with its kernels too). ``here``: the kernels' folder (default this
    package's)."""
    import hashlib

    here = Path(__file__).parent if here is None else Path(here)
    digest = hashlib.sha256(b"".join((here / f).read_bytes() for f in SOURCES)).hexdigest()
    cache = here / "__pycache__"
    stamp = cache / "kernels.sha256"
    try:
        if stamp.read_text() == digest:
            return
    except OSError:
        pass
    try:
        for f in SOURCES:
            for old in cache.glob(f"{f[:-3]}.*.nb[ic]"):
                old.unlink()
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:  # a read-only install: numba keeps its cache elsewhere
        pass


def toy_chain() -> tuple:
    """A two-joint chain ``(placements, axes, ee, idx)`` of the kernels' argument types:
    what the warm-ups compile (or load) the signatures with."""
    pl = np.stack([np.eye(4), np.eye(4)])
    pl[1, 2, 3] = 0.5
    ax = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    ee = np.eye(4)
    ee[2, 3] = 0.5
    return pl, ax, ee, np.array([0, 1], dtype=np.int64)
