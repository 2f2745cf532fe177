"""The compiled runs (common.compiled.fastsim) against the numpy path, their reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.assembly.run import simulate
from common.assembly.setup import setup
from common.compiled import fastsim
from common.config.scenario import load_scenario

pytest.importorskip("numba", reason="the compiled kernel needs numba")

ARM = ("q", "qdot", "qdot_applied", "p_e", "a_e", "H", "z_error", "phi_error")


def _run(overrides, variant, compiled):
    sc = load_scenario(
        "thesis-online", overrides=[*overrides, f"sim.compiled={str(compiled).lower()}"]
    )
    return simulate(sc, "online", variant=variant)


def _diff(a, b, key) -> np.ndarray:
    d = np.abs(np.asarray(getattr(a, key), float) - np.asarray(getattr(b, key), float))
    return d.reshape(len(d), -1).max(axis=1)


@pytest.fixture(scope="module")
def envelope():
    """How much the numpy path itself moves when the base starts 1e-15 m elsewhere: the
    base's saturated, chattering turn (t ≈ 3.7–4.3 s) amplifies it ≈ 10⁶ times."""
    ref = _run([], "improved", False)
    start = list(load_scenario("thesis-online").base.start)
    start[1] += 1e-15
    moved = _run([f"base.start=[{start[0]!r}, {start[1]!r}, {start[2]!r}]"], "improved", False)
    return {k: _diff(ref.trajectory, moved.trajectory, k)
            for k in ("base", "v", "omega", "u", "wheels", "v_applied", "omega_applied")}  # fmt: skip


@pytest.mark.parametrize("variant", ["thesis", "improved"])
@pytest.mark.parametrize(
    "extra", [[], ['arm_control.joint_limits="clamp"'], ['base.model="diff-drive"']]
)
def test_the_compiled_run_equals_the_numpy_path(variant, extra, envelope):
    fast, ref = _run(extra, variant, True), _run(extra, variant, False)
    for key in ARM:  # the arm: rounding only
        assert _diff(fast.trajectory, ref.trajectory, key).max() <= 1e-12, key
    for key in ("t", "phase"):
        np.testing.assert_array_equal(getattr(fast.trajectory, key), getattr(ref.trajectory, key))
    for key in ("base", "v", "omega", "u", "wheels", "v_applied", "omega_applied"):
        d = _diff(fast.trajectory, ref.trajectory, key)
        # no more than what the reference does with a 1e-15 m change of its start
        assert np.all(d <= 10 * envelope[key] + 1e-12), (key, float(d.max()))
        assert d[-1] <= 1e-12, key  # and the end is the same to rounding
    fs, rs = fast.summary, ref.summary
    assert fs.rendezvous.t_switch == rs.rendezvous.t_switch
    assert fs.rendezvous.success == rs.rendezvous.success
    assert abs(fs.rendezvous.xy_distance - rs.rendezvous.xy_distance) <= 1e-12
    assert fs.metrics.time_to_rendezvous == rs.metrics.time_to_rendezvous


@pytest.mark.parametrize("law", ["z-nullspace", "task-space"])
@pytest.mark.parametrize(
    "extra", [[], ['base.model="diff-drive"'], ["base_control.unicycle.arrive_xy=0.002"]]
)
def test_the_compiled_offline_run_equals_the_numpy_path(law, extra):
    runs = [
        simulate(
            load_scenario("thesis-offline", overrides=[*extra, f"sim.compiled={c}"]),
            "offline",
            arm_law=law,
        )
        for c in ("true", "false")
    ]
    fast, ref = (r.trajectory for r in runs)
    for key, want in ref.to_dict().items():  # no chattering here: everything to rounding
        assert np.max(np.abs(np.asarray(getattr(fast, key), float) - want)) <= 1e-12, key
    assert runs[0].summary.rendezvous.success == runs[1].summary.rendezvous.success
    assert runs[0].summary.metrics.time_to_rendezvous == runs[1].summary.metrics.time_to_rendezvous


def test_compiled_is_the_default_and_the_kernel_says_where_it_applies():
    from common.compiled import fastsim

    sc = load_scenario("thesis-online")
    assert sc.sim.compiled is True
    assert fastsim.applies(setup(sc, "online")) is None
    ref = load_scenario("thesis-online", overrides=["sim.compiled=false"])
    assert fastsim.applies(setup(ref, "online")) == "sim.compiled is false"
    off = load_scenario("thesis-offline", overrides=["sim.compiled=true"])
    assert fastsim.applies(setup(off, "offline")) is None
    assert "law redundancy" in fastsim.applies(setup(off, "offline", arm_law="redundancy"))
    assert "car" in fastsim.applies(setup(off, "offline", base_model="car"))
    net = load_scenario("thesis-online", overrides=["sim.compiled=true", "faults.drop=0.1"])
    assert "network" in fastsim.applies(setup(net, "online"))
    fd = load_scenario(
        "thesis-online", overrides=["sim.compiled=true", 'objective.gradient="finite-difference"']
    )
    assert "objective" in fastsim.applies(setup(fd, "online"))


@pytest.mark.parametrize("variant", ["thesis", "improved"])
@pytest.mark.parametrize(
    "net",
    [
        ['network.mode="decentralized"', "faults.delay=0.1", "faults.drop=0.3"],
        ["faults.delay=0.2", "faults.drop=0.3", 'network.estimator="kf"'],
    ],
)
def test_the_compiled_tick_in_networked_runs_follows_the_numpy_path(variant, net):
    """With a network in the loop the compiled arm tick replaces the numpy one tick by
    tick: the same run to rounding (bounded as above), the same switch and outcome."""
    fast = simulate(
        load_scenario("thesis-online", overrides=[*net, "sim.compiled=true"]),
        "online",
        variant=variant,
    )
    ref = simulate(load_scenario("thesis-online", overrides=net), "online", variant=variant)
    assert fast.summary.rendezvous.t_switch == ref.summary.rendezvous.t_switch
    assert fast.summary.rendezvous.success == ref.summary.rendezvous.success
    for key in ("q", "p_e", "z_error", "phi_error"):
        assert _diff(fast.trajectory, ref.trajectory, key).max() <= 1e-9, key
    assert abs(fast.summary.metrics.final_xy_error - ref.summary.metrics.final_xy_error) <= 1e-9


def _plain_run(sc, scheme, tick_by_tick: bool, **kw):
    """The in-process run: the whole-run kernel, or the tick-by-tick loop every other
    driver runs (a listener on the recorder keeps the kernel out) with the compiled ticks
    in it. ``(trajectory, the drivers' verdicts)``."""
    from common.sim import simulate as sim
    from common.sim.recorder import Recorder
    from common.sim.robots import make_arm_plant, make_base_plant

    st = setup(sc, scheme, **kw)
    arm, base = make_arm_plant(st.sc, st.arm, st.limits), make_base_plant(st.sc, st.base_model)
    assert arm.ticks is not None and base.ticks is not None
    if tick_by_tick:
        rec = Recorder(st, None, lambda T, i: None)
        sim._plain(st, rec, arm, base)
    else:
        rec = Recorder(st)
        assert fastsim.run(st, rec, arm, base)
    return rec.trajectory(), (arm.safety.counts.to_dict(), base.safety.counts.to_dict())


@pytest.mark.parametrize(
    "scheme, kw, extra",
    [
        ("online", {"variant": "thesis"}, []),
        ("online", {"variant": "improved"}, ['arm_control.joint_limits="clamp"']),
        ("online", {"variant": "improved"}, ['base.model="diff-drive"', "safety.accel_max=0.5"]),
        ("offline", {"arm_law": "z-nullspace"}, ["base_control.unicycle.arrive_xy=0.002"]),
        ("offline", {"arm_law": "task-space"}, ['base.model="diff-drive"']),
    ],
)
def test_the_whole_run_is_the_loop_over_the_ticks_bit_for_bit(scheme, kw, extra):
    """The whole-run kernel calls the ticks the coordinator and the agents call: every
    array of the two equal to the last bit, and the drivers' verdicts the same."""
    sc = load_scenario(f"thesis-{scheme}", overrides=extra)
    st = setup(sc, scheme, **kw)
    assert fastsim.applies(st) is None
    whole, whole_counts = _plain_run(sc, scheme, False, **kw)
    ticks, tick_counts = _plain_run(sc, scheme, True, **kw)
    for key, want in ticks.to_dict().items():
        np.testing.assert_array_equal(getattr(whole, key), want, err_msg=key)
    assert whole_counts == tick_counts and sum(tick_counts[0].values()) == len(ticks) - 1
    np.testing.assert_array_equal(whole.q, simulate(sc, scheme, **kw).trajectory.q)


@pytest.mark.parametrize("accel_max", [0.0, 1.5])
def test_the_compiled_drivers_let_through_what_the_reference_drivers_do(accel_max):
    """The compiled drivers (every compiled run's) against ArmLimits.check and
    BaseLimits.check tick by tick: the same commands let through — clamps, refusals
    beyond refuse_factor, non-finite commands — and the same verdicts."""
    from common.sim.plant import ArmLimits, BaseLimits

    steps = fastsim.plant_ticks()
    arm_driver, base_driver = steps[0], steps[2]
    rng = np.random.default_rng(0)
    V, W = rng.normal(0, 3, 2000), rng.normal(0, 3, 2000)
    V[5], W[7], V[9] = np.nan, np.inf, 100.0
    ref = BaseLimits(2.0, 2.0, accel_max, 10.0)
    limits = np.array((2.0, 2.0, accel_max, 10.0))
    prev, verdicts = 0.0, [0, 0, 0]
    for v, w in zip(V, W, strict=True):
        want = ref.check(float(v), float(w), prev, 0.01)
        *got, verdict = base_driver(float(v), float(w), prev, limits, 0.01)
        assert tuple(got) == want
        verdicts[verdict] += 1
        prev = want[0]
    assert verdicts == [ref.counts.ok, ref.counts.clamped, ref.counts.refused]
    qmax = np.array((1.0, 2.0, 0.5))
    arm = ArmLimits(qmax, None, 10.0)
    for qd in [*rng.normal(0, 2, (500, 3)).tolist(), [np.nan, 0, 0], [30.0, 0, 0]]:
        before = arm.counts.to_dict()
        want = arm.check(np.array(qd))
        got, verdict = arm_driver(np.array(qd), qmax, 10.0)
        np.testing.assert_array_equal(got, want)
        changed = [k for k in before if arm.counts.to_dict()[k] != before[k]]
        assert changed == [("ok", "clamped", "refused")[verdict]]


def test_the_stale_cache_check_runs_before_any_kernel_and_keeps_a_fresh_cache(tmp_path):
    """The sources' stamp is written before the first kernel compiles, whichever loads
    first: the planner kernel compiled on a fresh installation is not wiped by the first
    simulation load (it was, and every later process compiled it again, ≈ 10 s)."""
    import shutil
    from pathlib import Path

    import common.compiled as compiled
    from common.compiled import clear_stale_cache, fastplan

    here = Path(compiled.__file__).parent
    for f in compiled.SOURCES:
        shutil.copy(here / f, tmp_path / f)
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    (cache / "plan_kernels.plan_kernel-1.py311.nbi").write_bytes(b"old")
    clear_stale_cache(tmp_path)  # no stamp: an old cache, cleared
    assert not list(cache.glob("*.nbi")) and (cache / "kernels.sha256").exists()
    (cache / "plan_kernels.plan_kernel-1.py311.nbi").write_bytes(b"fresh")  # compiled now
    clear_stale_cache(tmp_path)  # the simulation's load after it: the stamp matches
    assert (cache / "plan_kernels.plan_kernel-1.py311.nbi").read_bytes() == b"fresh"
    (tmp_path / "step_kernels.py").write_text("# edited\n")
    clear_stale_cache(tmp_path)  # a callee's source changed: every kernel's cache goes
    # (numba keys a cache by the kernel's own file: one calling another module's kernel
    # would keep the old callee)
    assert not list(cache.glob("*.nbi"))
    # the planner's load checks the stamp first too
    src = Path(fastplan.__file__).read_text()
    assert src.index("clear_stale_cache()") < src.index("if not _compiled_before():")


_F = {"allow_nan": False, "allow_infinity": False, "allow_subnormal": False}


def _twins():
    from common.compiled import step_kernels
    from common.sim import plant_ticks

    return step_kernels, plant_ticks


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    qd=st.lists(st.floats(-20, 20, **_F) | st.sampled_from([0.0, -0.0, float("nan")]),
                min_size=7, max_size=7),
    qm=st.lists(st.floats(0.1, 3.0, **_F), min_size=7, max_size=7),
    refuse=st.floats(1.0, 4.0, **_F),
    q=st.lists(st.floats(-3.5, 3.5, **_F), min_size=7, max_size=7),
    dt=st.sampled_from([0.01, 0.001, 0.02]),
    clamp=st.booleans(),
)  # fmt: skip
def test_the_plants_python_twins_give_the_kernels_bits(qd, qm, refuse, q, dt, clamp):
    """The drivers and integration a robot's plant steps with (common.sim.plant_ticks)
    equal the compiled kernels to the last bit, verdicts and signed zeros included."""
    k, t = _twins()
    qd, qm, q = np.array(qd), np.array(qm), np.array(q)
    a, b = k.arm_driver(qd, qm, refuse), t.arm_driver(qd, qm, refuse)
    assert a[1] == b[1] and a[0].tobytes() == b[0].tobytes()
    lo, hi = -np.abs(qm) - 2.0, np.abs(qm) + 0.5
    a, b = k.arm_integrate(q, a[0], dt, lo, hi, clamp), t.arm_integrate(q, b[0], dt, lo, hi, clamp)
    assert a.tobytes() == b.tobytes()


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    v=st.floats(-3, 3, **_F), w=st.floats(-4, 4, **_F), v_prev=st.floats(-1, 1, **_F),
    pose=st.tuples(st.floats(-5, 5, **_F), st.floats(-5, 5, **_F), st.floats(-7, 7, **_F)),
    accel=st.sampled_from([0.0, 0.5, 2.0]), dt=st.sampled_from([0.01, 0.001]),
)  # fmt: skip
def test_the_base_twins_give_the_kernels_bits(v, w, v_prev, pose, accel, dt):
    k, t = _twins()
    limits = np.array((0.5, 1.5, accel, 2.0))
    a, b = k.base_driver(v, w, v_prev, limits, dt), t.base_driver(v, w, v_prev, limits, dt)
    assert np.array(a).tobytes() == np.array(b).tobytes() and a[2] == b[2]
    a = k.unicycle_integrate(*pose, a[0], a[1], dt)
    b = t.unicycle_integrate(*pose, b[0], b[1], dt)
    assert np.array(a).tobytes() == np.array(b).tobytes()
