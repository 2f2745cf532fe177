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


BLAS_TABLE = "scipy.linalg.cython_blas"


def blas_table():
    """scipy's Cython table of BLAS's functions (``scipy.linalg.cython_blas``), where
    numba's helper finds the ones the kernels' matrix products call: its extension module
    loaded by itself into ``sys.modules`` — importing it the usual way runs
    ``scipy.linalg``'s ``__init__`` first, about 0.2 s of a one-off run (its submodules,
    numpy's f2py, its docstrings' processing) for nothing the kernels use. Falls back to
    the plain import where the module cannot be loaded so (another scipy layout). A later
    ``import scipy.linalg`` works as ever and finds this table (``from scipy.linalg import
    cython_blas`` too); only the package's attribute ``scipy.linalg.cython_blas`` is unset."""
    import importlib.machinery
    import importlib.util
    import sys

    if BLAS_TABLE in sys.modules:
        return sys.modules[BLAS_TABLE]
    try:
        scipy = importlib.util.find_spec("scipy")
        folder = Path(scipy.origin).parent / "linalg"
        path = next(folder / f"cython_blas{ext}" for ext in importlib.machinery.EXTENSION_SUFFIXES
                    if (folder / f"cython_blas{ext}").is_file())  # fmt: skip
        loader = importlib.machinery.ExtensionFileLoader(BLAS_TABLE, str(path))
        spec = importlib.util.spec_from_file_location(BLAS_TABLE, path, loader=loader)
        module = importlib.util.module_from_spec(spec)
        loader.exec_module(module)
        module.__pyx_capi__  # noqa: B018 - what numba's helper reads: present, or fall back
    except Exception:  # any other layout: the usual import
        import scipy.linalg.cython_blas as module

        return module
    sys.modules[BLAS_TABLE] = module
    return module
