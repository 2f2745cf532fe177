"""arm_control.joint_limits = "qp": every joint velocity of the law through a velocity QP
(proxsuite) — within the joints' position, velocity and acceleration limits, and kept off
obstacles by velocity dampers on coal's distances; the law's own q̇ where no limit is near."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from common.config.scenario import load_scenario

pytest.importorskip("proxsuite", reason="the velocity QP is solved by proxsuite")

QP = 'arm_control.joint_limits="qp"'
LAMP = ('obstacles=[{name="lamp", shape="cylinder", pose=[0.72, 0.42, 0.0], size=[0.05, 0.4], '
        "z=0.75}]")  # fmt: skip


def _run(name, *overrides, scheme="offline", **kw):
    from common.assembly.setup import setup
    from common.sim.simulate import simulate_setup

    st = setup(load_scenario(name, overrides=list(overrides)), scheme, **kw)
    return st, simulate_setup(st)


def test_where_no_limit_is_near_the_qp_gives_the_law_back():
    """At the start posture a small q̇ within every bound comes back unchanged (to the
    solver's 1e-10), and a q̇ beyond a velocity limit comes back at the limit, the other
    joints moved to keep the end effector's velocity as close as they can."""
    from common.control.qp import VelocityQP

    st, _ = _run("thesis-offline", "sim.duration=0.1", QP)
    qp = VelocityQP(st.arm, 0.01, st.sc.params("arm_control.qp"))
    q = st.arm.q0
    v = np.zeros(7)
    v[st.arm.idx] = [0.1, -0.2, 0.05, 0.3]
    np.testing.assert_allclose(qp(q, v), v, atol=1e-9)
    fast = v.copy()
    fast[st.arm.idx[1]] = 3.0 * st.arm.velocity_limit[1]
    out = qp(q, fast)[st.arm.idx]
    assert abs(out[1]) <= st.arm.velocity_limit[1] + 1e-9
    assert np.isclose(abs(out[1]), st.arm.velocity_limit[1])
    assert qp.ticks == 2 and qp.shaped == 1


def test_the_thesis_run_within_the_urdf_limits_still_meets():
    """thesis offline (its z-nullspace law asks 3.54× joint 3's velocity limit): through the
    QP every joint stays within the URDF's velocity limit and range throughout, and the run
    meets its goal — judged with success.limits."""
    st, res = _run("thesis-offline", QP, "success.limits=true")
    s = res.summary
    assert s.rendezvous.success, s.rendezvous.why_not
    assert s.limits["velocity"]["fraction"] <= 1.0 + 1e-9
    assert s.limits["position"]["fraction"] < 1.0
    assert st.controller.shield.shaped > 0


def test_the_acceleration_bound_holds():
    """arm_control.qp.qddot_max = 20 rad/s²: the joints never accelerate faster (the thesis
    run's peak is 618), and the run still meets."""
    _, res = _run("thesis-offline", QP, "arm_control.qp.qddot_max=20", "success.qddot_max=20",
                  "success.limits=true")  # fmt: skip
    s = res.summary
    assert s.limits["qddot_peak"] <= 20.0 + 1e-6 and s.rendezvous.success, s.rendezvous.why_not


def test_a_plan_beyond_a_position_limit_is_held_at_it_and_not_met():
    """Law 4 (joint tracking) of the thesis plan drives joint 4 to 1.05 of its range: the QP
    holds it inside (position fraction < 1), and the run says the arm missed its task."""
    _, free = _run("thesis-offline", 'arm_control.law="joint-tracking"')
    assert free.summary.limits["position"]["fraction"] > 1.0
    _, held = _run("thesis-offline", 'arm_control.law="joint-tracking"', QP)
    s = held.summary
    assert s.limits["position"]["fraction"] < 1.0 and not s.rendezvous.success
    assert any("arm z error" in w for w in s.rendezvous.why_not)


def test_the_dampers_keep_the_arm_off_a_lamp_it_would_sweep_through():
    """A lamp hanging where the arm swings at the start: the law alone sweeps through it
    (119 mm deep); through the QP the arm's links keep the dampers' safety distance (30 mm).
    Whether the arm then finds its way round the lamp to its task is not asserted: velocity
    dampers have local minima, and which side of one the arm ends on turns on the solver's
    last bits (met on this machine; held 320 mm short on CI's fresh clone)."""
    _, free = _run("thesis-offline", LAMP)
    assert free.summary.clearance["lamp"]["arm_m"] < -0.1 and not free.summary.rendezvous.success
    _, kept = _run("thesis-offline", LAMP, QP)
    s = kept.summary
    assert s.clearance["lamp"]["arm_m"] >= 0.03 - 2e-3, s.clearance


def test_online_improved_through_the_qp_meets_within_the_limits():
    _, res = _run("thesis-online", QP, "success.limits=true", scheme="online", variant="improved")
    s = res.summary
    assert s.rendezvous.success, s.rendezvous.why_not
    assert s.limits["velocity"]["fraction"] <= 1.0 + 1e-9


def test_the_handover_rows_are_the_derivatives_of_the_clearances():
    """Each handover damper's row is the rate of its clearance — the disc the base sweeps
    at the end effector's floor projection, to an arm object or an obstacle: against
    central differences (1e-4 rad; coal's GJK on curved shapes is exact to ~1e-6 m), at
    random postures of the shelf scenario, with the influence wide enough that every pair
    has a row."""
    from common.arm.task import task_state
    from common.assembly.setup import setup
    from common.world.arm_geometry import signed_distance

    sc = load_scenario("shelf-in-the-way", overrides=[QP, "arm_control.qp.influence=5.0"])
    st = setup(sc, "online", variant="improved")
    qp, arm = st.controller.shield, st.arm
    c = qp.world

    def clearances(q):
        ts = task_state(arm, q)
        T, Ts = c.turning_at(ts.p[0], ts.p[1]), c.geometry.place(q)
        links = [c.geometry.distance(k, Ts[k], c.turning, T) for k in range(len(Ts))]
        return np.array(links + [signed_distance(c.coal, c.turning, T, *o) for o in c.shapes])

    rng = np.random.default_rng(3)
    for _ in range(4):
        q = arm.q0.copy()
        q[arm.idx] += rng.normal(0.0, 0.4, arm.n)
        rows, bounds = qp._handover(qp._placed(q), task_state(arm, q))
        c0, k = clearances(q), st.sc.params("arm_control.qp")
        assert len(rows) == len(c0)  # ḋ ≥ −ξ (d − handover) / influence, row by row
        np.testing.assert_allclose(bounds, k.damper * (c0 - k.handover) / k.influence)
        v = rng.normal(0.0, 1.0, arm.n)
        dq = np.zeros(arm.nq)
        dq[arm.idx] = 1e-4 * v
        fd = (clearances(q + dq) - clearances(q - dq)) / 2e-4
        np.testing.assert_allclose(-np.array(rows) @ v, fd, atol=3e-3)


def test_online_the_meeting_point_is_held_clear_of_the_arm():
    """Online from the shelf scenario's start the improved law carries the end effector
    to 34 cm from its pedestal, and the base meeting it there stands in the arm (100 mm
    deep). Through the QP the handover dampers hold the meeting point out: met with the
    robots judged (success.robots) and clear of the shelf and the bin."""
    _, res = _run("shelf-in-the-way", QP, "success.robots=true", "sim.duration=30",
                  scheme="online", variant="improved")  # fmt: skip
    s = res.summary
    assert s.rendezvous.success, s.rendezvous.why_not
    assert s.robots["min_m"] >= 0.05, s.robots
    assert min(o["base_m"] for o in s.clearance.values()) > 0.1, s.clearance


def test_over_agents_the_qp_gives_the_same_trajectory_bit_for_bit(tmp_path):
    """rendezvous run with the QP — its limits, the handover dampers and the base's route
    round the shelf (online, the shelf scenario's start): every array equal to rendezvous
    simulate's. (The obstacle dampers' case, a lamp in the arm's swing, turns on
    proxsuite's last bits, which differ between processes even on the grid — seen on CI.)"""
    for cmd in ("simulate", "run"):
        p = subprocess.run([sys.executable, "-m", "coordinator.cli", cmd, "online", "--variant",
                            "improved", "--scenario", "shelf-in-the-way", "--set", QP,
                            "--no-plots", "--json", "--out", str(tmp_path / cmd)],
                           capture_output=True, text=True, timeout=300)  # fmt: skip
        assert p.returncode == 0, p.stderr
        assert json.loads(p.stdout)["rendezvous"]["success"]
    a, b = (np.load(tmp_path / d / "trajectory.npz") for d in ("simulate", "run"))
    for name in a.files:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_bench_qp_reports_each_case_against_the_law_alone():
    """rendezvous bench qp: the three cases, µs per tick and the ratio to the first (no
    timing is asserted: a benchmark)."""
    p = subprocess.run([sys.executable, "-m", "coordinator.cli", "bench", "qp", "--repeat", "1",
                        "--json"], capture_output=True, text=True, timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["rows"][0]["case"] == out["baseline"] and len(out["rows"]) == 3
    assert out["rows"][0]["ratio"] == 1.0 and all(r["us_per_tick"] > 0 for r in out["rows"])
