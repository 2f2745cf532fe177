"""The kernels compiled ahead of time: one extension module built from the numba kernels
(:mod:`~common.compiled.step_kernels`, :mod:`~common.compiled.sim_kernels`,
:mod:`~common.compiled.plan_kernels`) with numba's ``pycc``, and loaded without numba.

Why: a process that runs a scheme paid numba's fixed cost before its first tick — its
import (≈ 0.3 s) and the first dispatch of a cached kernel (≈ 0.6 s, numba importing its
own implementations) — for a run whose compiled loop takes 0.02 s. The module built here
loads in ≈ 0.05 s. It is built from the very signatures the JIT compiled (the warm-ups'),
by the same compiler, so its bits are the JIT's (``tests/test_aot.py`` holds them equal);
``make`` builds it after the install (``python -m common.compiled.aot_build``), where a C
compiler is at hand; without one, or when a kernel source changed since (its stamp: the
sources' hash, numba's and Python's versions), the JIT kernels run as before.
``RENDEZVOUS_KERNELS=jit`` chooses the JIT kernels anyway.

A pycc function trusts its arguments' types (a wrong one is read as the declared type, or
crashes the process), so every function of the module is called through a wrapper that
converts each argument to the type it was compiled for, or refuses it (``TypeError``).
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import json
import os
import sys
import sysconfig
from pathlib import Path
from types import SimpleNamespace

import numpy as np

__all__ = ["ENTRIES", "current", "load", "meta_path", "module_path", "stamp"]

MODULE = "_rendezvous_kernels"
ENTRIES = {
    "step_kernels": (
        "arm_state", "online_arm_tick", "online_base_tick", "arm_driver", "arm_integrate",
        "base_driver", "unicycle_integrate", "online_run", "predict_integrator",
        "predict_unicycle",
    ),
    "sim_kernels": ("offline_arm_tick", "pose_regulation_tick", "offline_run"),
    "plan_kernels": ("plan_kernel",),
}  # fmt: skip
"""The functions called from Python, by kernel module: what the module exports."""

_HERE = Path(__file__).parent


def module_path(here: Path | None = None) -> Path:
    """Where the built module lives (beside numba's cache of the same sources)."""
    here = _HERE if here is None else Path(here)
    return here / "__pycache__" / "aot" / (MODULE + sysconfig.get_config_var("EXT_SUFFIX"))


def meta_path(here: Path | None = None) -> Path:
    """The module's stamp and argument types, written last by a build."""
    return module_path(here).with_suffix("").with_suffix(".json")


def stamp(here: Path | None = None) -> str:
    """The sources' hash with numba's and numpy's versions and Python's ABI (``cpython-311``:
    an extension module serves every release of a minor version, so a module built on a
    host serves a container's Python of the same minor): what the module was built from
    (the versions read from the packages' metadata: neither is imported for it)."""
    from importlib.metadata import version

    from common.compiled import SOURCES

    here = _HERE if here is None else Path(here)
    h = hashlib.sha256()
    for f in SOURCES:
        h.update((here / f).read_bytes())
    abi = f"{sys.implementation.cache_tag} {sysconfig.get_config_var('EXT_SUFFIX')}"
    h.update(f"numba {version('numba')} numpy {version('numpy')} python {abi}".encode())
    return h.hexdigest()


def current(folder: Path | None = None, here: Path | None = None) -> bool:
    """Whether ``folder`` (default: where the module lives) holds a module and a stamp that
    is this installation's (:func:`stamp` of the sources in ``here``)."""
    module, meta = module_path(here), meta_path(here)
    if folder is not None:
        module, meta = Path(folder) / module.name, Path(folder) / meta.name
    try:
        return json.loads(meta.read_text()).get("stamp") == stamp(here) and module.is_file()
    except (OSError, ValueError):
        return False


# ---- the argument types, as the module was compiled for them --------------------------


def _converter(spec):
    """A function that returns its argument as ``spec`` (no copy where it already is), or
    raises ``TypeError``."""
    if spec == "f":
        return float
    if spec == "i":
        return _integer
    if spec == "b":
        return bool
    kind, *rest = spec
    if kind == "a":
        dtype, ndim = np.dtype(rest[0]), rest[1]

        def array(x):
            if type(x) is not np.ndarray or x.dtype != dtype or not x.flags.c_contiguous:
                x = np.ascontiguousarray(x, dtype=dtype)
            if x.ndim != ndim:
                raise TypeError(f"expected a {ndim}-d array, got {x.ndim}-d")
            return x

        return array
    items = [_converter(s) for s in rest[0]]
    passed: list = [None]  # the last tuple that was already of its types, item for item

    def tup(x):
        # a set-up's constants (a chain, gains) come every tick as the same tuple of the
        # same arrays: checked once, then let through as they are (a tuple's items
        # cannot be replaced; an array is not retyped in place here)
        if x is passed[0]:
            return x
        if len(x) != len(items):
            raise TypeError(f"expected a tuple of {len(items)}, got {len(x)}")
        out = tuple(c(v) for c, v in zip(items, x, strict=True))
        if type(x) is tuple and all(a is b for a, b in zip(out, x, strict=True)):
            passed[0] = x
            return x
        return out

    return tup


def _integer(x) -> int:
    if isinstance(x, bool | np.bool_):
        return int(x)
    i = int(x)
    if i != x:
        raise TypeError(f"expected an integer, got {x!r}")
    return i


def _checked(fn, specs):
    convert = [_converter(s) for s in specs]
    n = len(convert)

    def call(*args):
        if len(args) != n:
            raise TypeError(f"{fn.__name__}: {n} arguments, got {len(args)}")
        return fn(*[c(a) for c, a in zip(convert, args, strict=True)])

    call.__name__ = call.__qualname__ = fn.__name__
    return call


# ---- loading -------------------------------------------------------------------------


_LOADED: dict = {}


def load(here: Path | None = None):
    """The module's functions, each behind its argument check, as a namespace (the
    attribute names of the kernel modules); None when it is not built, was built from
    other sources or versions, or ``RENDEZVOUS_KERNELS=jit``. Loaded once per process."""
    if os.environ.get("RENDEZVOUS_KERNELS", "").strip().lower() == "jit":
        return None
    path = module_path(here)
    if path not in _LOADED:
        _LOADED[path] = _load(path, here)
    return _LOADED[path]


def _load(path: Path, here):
    try:
        meta = json.loads(meta_path(here).read_text())
        if meta.get("stamp") != stamp(here) or not path.is_file():
            return None
        loader = importlib.machinery.ExtensionFileLoader(MODULE, str(path))
        spec = importlib.util.spec_from_file_location(MODULE, path, loader=loader)
        mod = importlib.util.module_from_spec(spec)
        loader.exec_module(mod)
    except (OSError, ValueError, ImportError, KeyError):
        return None
    funcs = {name: _checked(getattr(mod, name), specs) for name, specs in meta["args"].items()}
    _first_products(funcs)
    return SimpleNamespace(kind="aot", **funcs)


def _first_products(funcs: dict) -> None:
    """The kernels' matrix products (matrix-matrix, matrix-vector) run once here, in the
    loading thread. Numba's helper finds BLAS's functions in scipy's Cython tables on a
    product's first use and keeps them: left to the first use, two of a coordinator's
    threads did it at once, one found the table half-initialised and the process aborted
    ("Specified LAPACK function could not be found", numba's message for any of them)."""
    from common.compiled import blas_table, toy_chain

    blas_table()  # loaded by itself: scipy.linalg's __init__ is not run for it
    q, chain = np.array([0.3, 0.3]), toy_chain()
    funcs["arm_state"](q, chain)
    funcs["online_arm_tick"](q, chain, 0.0, 0.0, np.ones(24), np.zeros(3))
