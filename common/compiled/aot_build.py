"""Build the kernels' ahead-of-time module (:mod:`common.compiled.aot`):
``python -m common.compiled.aot_build`` (``make`` runs it). The JIT kernels are warmed up
first (their cache, and the one signature of every entry the module exports), then numba's
``pycc`` compiles those very functions with those signatures."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common.compiled import aot, fastplan, fastsim, sim_kernels

__all__ = ["build", "main"]


def _spec(ty):
    """A numba type as JSON: ``["a", dtype, ndim]``, ``["t", [...]]``, ``"f"``, ``"i"``,
    ``"b"``."""
    from numba.core import types

    if isinstance(ty, types.Array):
        if ty.layout != "C":
            raise TypeError(f"{ty}: only C-contiguous arrays are exported")
        return ["a", str(ty.dtype), ty.ndim]
    if isinstance(ty, types.BaseTuple):
        return ["t", [_spec(t) for t in ty.types]]
    if isinstance(ty, types.Boolean):
        return "b"
    if isinstance(ty, types.Integer):
        return "i"
    if isinstance(ty, types.Float):
        return "f"
    raise TypeError(f"{ty}: not an argument type the module exports")


def _warm_cache() -> None:
    """The JIT kernels compiled into numba's cache by another process: one that compiles
    them registers each callee's signature too (``online_base_tick`` as ``online_run``
    calls it, besides the one Python calls), while one that loads them from the cache
    holds only the signatures its own calls load — the entries' from Python."""
    code = "from common.compiled import fastplan, fastsim; fastsim.load(); fastplan.load()"
    env = dict(os.environ, RENDEZVOUS_KERNELS="jit")
    subprocess.run([sys.executable, "-c", code], env=env, check=True)


def _signatures() -> dict:
    """Every entry's compiled signature, from the JIT kernels after their warm-ups (loaded
    from the cache :func:`_warm_cache` filled)."""
    import importlib

    if fastsim.loaded_kind() == "aot":
        raise RuntimeError("build the module in a process that has not loaded it")
    before = os.environ.get("RENDEZVOUS_KERNELS")
    os.environ["RENDEZVOUS_KERNELS"] = "jit"  # the JIT kernels, whatever is built
    try:
        fastsim.load()
        sim_kernels.compile_all()
        fastplan.load()
    finally:
        if before is None:
            del os.environ["RENDEZVOUS_KERNELS"]
        else:
            os.environ["RENDEZVOUS_KERNELS"] = before
    out = {}
    for mod_name, names in aot.ENTRIES.items():
        mod = importlib.import_module(f"common.compiled.{mod_name}")
        for name in names:
            d = getattr(mod, name)
            if len(d.signatures) != 1:
                raise RuntimeError(f"{name}: {len(d.signatures)} signatures, expected one")
            out[name] = (d, d.overloads[d.signatures[0]].signature)
    return out


def build(here: Path | None = None, say=None) -> Path | None:
    """Build the module unless it is current; its path, or None when it was current.
    Raises on failure (no C compiler: ``distutils``' error); nothing half-written stays."""
    say = say or (lambda line: print(line, file=sys.stderr, flush=True))
    if aot.current(here=here):
        return None
    path, meta_path = aot.module_path(here), aot.meta_path(here)
    stamp = aot.stamp(here)
    say(
        "rendezvous: compiling the kernels ahead of time (numba pycc), once per kernel "
        "change, ≈ 15 s (a minute where numba compiles them first) ..."
    )
    t0 = time.perf_counter()
    from numba.pycc import CC

    _warm_cache()
    sigs = _signatures()
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        cc = CC(aot.MODULE)
        cc.output_dir = tmp
        cc.verbose = False
        for name, (d, sig) in sigs.items():
            cc.export(name, sig)(d.py_func)
        cc.compile()
        built = Path(tmp) / path.name
        meta = {
            "stamp": stamp,
            "args": {name: [_spec(a) for a in sig.args] for name, (_, sig) in sigs.items()},
        }
        os.replace(built, path)
    tmp_meta = meta_path.with_suffix(".json.tmp")
    tmp_meta.write_text(json.dumps(meta))
    os.replace(tmp_meta, meta_path)  # last: a module without it is not loaded
    say(f"rendezvous: kernels compiled ahead of time in {time.perf_counter() - t0:.0f} s: {path}")
    return path


def adopt(src: Path, here: Path | None = None, say=None) -> bool:
    """Take the module (and its stamp) another installation of the same sources built —
    the host's, for the project's image, which has no C compiler — when its stamp is this
    installation's and a fresh process loads it; else warm the JIT kernels' cache here, as
    before the module existed. True when the module was taken."""
    say = say or (lambda line: print(line, file=sys.stderr, flush=True))
    src = Path(src)
    path, meta = aot.module_path(here), aot.meta_path(here)
    if aot.current(src, here):
        path.parent.mkdir(parents=True, exist_ok=True)
        for f in (path, meta):  # the stamp last: a module without it is not loaded
            part = f.with_name(f.name + ".part")  # a new file: a loaded module is not touched
            shutil.copyfile(src / f.name, part)
            os.replace(part, f)
        probe = "from common.compiled import fastsim; fastsim.load(); print(fastsim.loaded_kind())"
        p = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
        if p.returncode == 0 and p.stdout.strip() == "aot":
            say(f"rendezvous: the kernels compiled ahead of time taken from {src}")
            return True
        path.unlink(missing_ok=True)
        meta.unlink(missing_ok=True)
        say(f"rendezvous: the module from {src} does not load here: {p.stderr.strip()[-200:]}")
    else:
        say(f"rendezvous: no current module in {src} (another source or version)")
    _warm_cache()
    return False


def main(argv=None) -> int:
    """``python -m common.compiled.aot_build``: build the module if it is not current; a machine
    without a C compiler keeps the JIT kernels (said in one line, exit 0). ``--adopt DIR``:
    take the module another installation built into DIR (:func:`adopt`)."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--adopt"] and len(argv) == 2:
        adopt(Path(argv[1]))
        return 0
    if argv:
        print("usage: python -m common.compiled.aot_build [--adopt DIR]", file=sys.stderr)
        return 2
    try:
        build()
    except Exception as exc:  # no compiler, a read-only install: the JIT kernels stay
        text = str(exc).strip() or type(exc).__name__
        first = text.splitlines()[0].split(". ")[0].rstrip(".")  # its first sentence
        print(f"rendezvous: the JIT kernels stay (no ahead-of-time build: {first})",
              file=sys.stderr)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
