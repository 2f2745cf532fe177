"""The kernels compiled ahead of time (common/compiled/aot.py): the JIT kernels' bits, every
argument checked, loaded only when current, and a one-off run without numba."""

from __future__ import annotations

import copy
import json
import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from common.assembly.run import simulate
from common.compiled import SOURCES, aot, fastplan, fastsim, toy_chain
from common.config.scenario import load_scenario

BUILT = aot.load()
needs_module = pytest.mark.skipif(
    BUILT is None,
    reason="the kernels are not compiled ahead of time here (make builds them where a C "
    "compiler is at hand; RENDEZVOUS_KERNELS=jit chooses the JIT)",
)


def _same(a, b, where: str) -> None:
    """``a`` and ``b`` equal bit for bit, through tuples and arrays."""
    if isinstance(a, tuple):
        assert isinstance(b, tuple) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, where
        assert a.tobytes() == b.tobytes(), where
    else:
        assert type(a) is type(b) or {type(a), type(b)} <= {int, float, bool}, where
        assert a == b or (a != a and b != b), (where, a, b)


def _jit(name):
    import importlib

    for mod, names in aot.ENTRIES.items():
        if name in names:
            return getattr(importlib.import_module(f"common.compiled.{mod}"), name)
    raise KeyError(name)


@needs_module
def test_every_entry_gives_the_jit_kernels_bits_on_the_arguments_of_real_runs(monkeypatch):
    """Every call the runs below make into the module (whole runs, the tick-by-tick loop,
    the estimators' predictions, the planner) recorded, then made again into the JIT kernel
    and into the module: the same results and the same arrays written, bit for bit."""
    fastsim.load()
    assert fastsim.loaded_kind() == "aot"
    calls = defaultdict(list)

    def spy(name, fn):
        def call(*args):
            if len(calls[name]) < 3:
                calls[name].append(copy.deepcopy(args))
            return fn(*args)

        return call

    ns = fastsim._RUN["steps"]
    for name in vars(BUILT):
        if name != "kind":
            monkeypatch.setattr(ns, name, spy(name, getattr(ns, name)))
    monkeypatch.setitem(fastsim._RUN, "online", ns.online_run)
    monkeypatch.setitem(fastsim._RUN, "offline", ns.offline_run)
    monkeypatch.setitem(fastsim._RUN, "offline_ticks", (ns.offline_arm_tick,
                                                        ns.pose_regulation_tick))  # fmt: skip
    monkeypatch.setattr(fastplan, "_KERNEL", ns.plan_kernel)
    short = ["sim.duration=3"]
    simulate(load_scenario("thesis-online", overrides=short), "online", variant="improved")
    simulate(load_scenario("thesis-offline", overrides=short), "offline")
    net = [*short, 'network.estimator="kf"', "faults.delay=0.1"]  # the central unit's
    simulate(load_scenario("thesis-online", overrides=net), "online", variant="improved")
    net.append('network.mode="decentralized"')
    simulate(load_scenario("thesis-offline", overrides=net), "offline")
    pose, g = np.zeros(3), np.ones(24)
    ns.arm_driver(np.full(7, 0.3), np.ones(7), 1.5)
    ns.arm_integrate(np.full(7, 0.3), np.full(7, -0.2), 0.01, -np.ones(7), np.ones(7), True)
    ns.base_driver(0.4, -0.3, 0.1, np.array([0.5, 1.0, 0.8, 1.5]), 0.01)
    ns.unicycle_integrate(1.0, -2.0, 0.3, 0.4, -0.2, 0.01)
    ns.online_base_tick(pose, (0.5, 0.1, 0.2, 0.0, 0.1, 0.0, 0.2, True), 0.0, False, True, g)
    missing = {n for n in vars(BUILT) if n != "kind"} - set(calls)
    assert not missing, f"no call recorded into {missing}"
    for name, recorded in calls.items():
        for k, args in enumerate(recorded):
            a, b = copy.deepcopy(args), copy.deepcopy(args)
            _same(_jit(name)(*a), getattr(BUILT, name)(*b), f"{name} call {k}")
            _same(a, b, f"{name} call {k}: the arrays it wrote")


@needs_module
def test_an_argument_of_another_type_is_converted_or_refused_never_misread():
    """A pycc function reads an argument as the type it was compiled for: the wrapper
    converts what can be (a strided or integer array, a list) and refuses the rest."""
    q, chain = np.array([0.3, 0.4]), toy_chain()
    want = BUILT.arm_state(q, chain)
    strided = np.zeros((2, 2))
    strided[:, 0] = q
    _same(BUILT.arm_state(strided[:, 0], chain), want, "strided")
    _same(BUILT.arm_state([0.3, 0.4], chain), want, "a list")
    with pytest.raises(TypeError, match="1-d"):
        BUILT.arm_state(np.zeros((2, 2)), chain)
    with pytest.raises(TypeError, match="tuple of 4"):
        BUILT.arm_state(q, chain[:3])
    with pytest.raises(TypeError, match="2 arguments"):
        BUILT.arm_state(q)
    with pytest.raises(TypeError):
        BUILT.arm_state(q, None)
    with pytest.raises(TypeError, match="integer"):
        BUILT.predict_integrator(q, 0.0, 0.5, 1, 0.01, np.zeros(2), np.zeros((2, 2)))


@needs_module
def test_the_module_is_loaded_only_where_it_was_built_from_the_same_sources(tmp_path,
                                                                           monkeypatch):  # fmt: skip
    """A copy of the kernels' folder with the built module loads it; a kernel source edited
    since, a missing stamp or RENDEZVOUS_KERNELS=jit leave the JIT kernels."""
    here = tmp_path / "compiled"
    (here / "__pycache__" / "aot").mkdir(parents=True)
    for f in SOURCES:
        shutil.copy(aot._HERE / f, here / f)
    built = aot.module_path()
    shutil.copy(built, aot.module_path(here))
    meta = built.with_suffix("").with_suffix(".json")
    shutil.copy(meta, aot.module_path(here).with_suffix("").with_suffix(".json"))
    assert aot.load(here) is not None
    monkeypatch.setenv("RENDEZVOUS_KERNELS", "jit")
    assert aot.load(here) is None
    monkeypatch.delenv("RENDEZVOUS_KERNELS")
    aot._LOADED.clear()
    (here / "step_kernels.py").write_text((here / "step_kernels.py").read_text() + "\n# edited\n")
    assert aot.load(here) is None
    aot._LOADED.clear()
    stamp_file = aot.module_path(here).with_suffix("").with_suffix(".json")
    stamp_file.write_text(json.dumps({"args": {}}))
    assert aot.load(here) is None


@needs_module
def test_a_one_off_run_does_not_import_numba_and_gives_the_jit_trajectory(tmp_path):
    """``rendezvous simulate`` with the module built: numba never imported, and the
    trajectory of a process that runs the JIT kernels (RENDEZVOUS_KERNELS=jit)."""
    script = (
        "import sys; from coordinator.cli import main; "
        "code = main(sys.argv[1:]); print('numba' in sys.modules); raise SystemExit(code)"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k != "RENDEZVOUS_KERNELS"}
    outs = {}
    for kind in ("aot", "jit"):
        e = dict(env, RENDEZVOUS_KERNELS=kind)
        out = tmp_path / kind
        p = subprocess.run(
            [sys.executable, "-c", script, "simulate", "online", "--variant", "improved",
             "--no-plots", "--out", str(out)],
            capture_output=True, text=True, env=e, timeout=300,
        )  # fmt: skip
        assert p.returncode == 0, p.stderr
        outs[kind] = p.stdout.strip().splitlines()[-1]
    assert outs == {"aot": "False", "jit": "True"}
    a, b = (np.load(tmp_path / k / "trajectory.npz") for k in ("aot", "jit"))
    for name in a.files:
        assert a[name].tobytes() == b[name].tobytes(), name


def test_an_image_takes_the_hosts_module_only_with_its_own_stamp(tmp_path, capsys):
    """aot_build --adopt (the image's build, which has no C compiler): the host's module is
    taken into an install of the same sources (its stamp theirs), refused — numba's
    kernels warmed instead — when the stamp is another's."""
    from common.compiled import aot_build

    if aot.load() is None:
        pytest.skip("no current module compiled ahead of time here (make builds it)")
    here = tmp_path / "install"
    here.mkdir()
    for f in SOURCES:
        shutil.copyfile(Path(aot.__file__).parent / f, here / f)
    host = tmp_path / "wheelhouse"
    host.mkdir()
    shutil.copyfile(aot.module_path(), host / aot.module_path().name)
    shutil.copyfile(aot.meta_path(), host / aot.meta_path().name)
    assert aot_build.adopt(host, here) is True
    assert aot.module_path(here).read_bytes() == aot.module_path().read_bytes()
    assert json.loads(aot.meta_path(here).read_text())["stamp"] == aot.stamp(here)
    warmed = []
    aot_build._warm_cache, kept = (lambda: warmed.append(1)), aot_build._warm_cache
    try:
        meta = json.loads((host / aot.meta_path().name).read_text())
        (host / aot.meta_path().name).write_text(json.dumps({**meta, "stamp": "another"}))
        other = tmp_path / "other"
        shutil.copytree(here, other / "x")
        aot.meta_path(other / "x").unlink()
        assert aot_build.adopt(host, other / "x") is False and warmed == [1]
        assert not aot.meta_path(other / "x").exists()
    finally:
        aot_build._warm_cache = kept
    assert "no current module" in capsys.readouterr().err
