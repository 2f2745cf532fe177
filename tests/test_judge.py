"""Every run judged against the arm's limits (summary ``limits``) and against the other robot
(summary ``robots``): fractions of the URDF's limits, the closest approach of the arm's links
to the base's body, and the verdicts they fail."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st_

from common.config.scenario import load_scenario


def _run(name, *overrides, scheme="offline", variant="thesis"):
    from common.assembly.setup import setup
    from common.sim.simulate import simulate_setup

    st = setup(load_scenario(name, overrides=list(overrides)), scheme, variant=variant)
    return st, simulate_setup(st)


def test_the_limits_report_is_the_largest_fraction_of_each_limit():
    """A trajectory made by hand: joint 4 at its upper limit at t = 0.5 s, joint 2 at twice
    its velocity limit at t = 0.2 s, a step from rest of 1 rad/s in 0.1 s — the report has
    exactly those fractions, joints and times; success.limits turns them into verdicts."""
    from common.sim.judge import judge_limits

    st, res = _run("thesis-offline", "sim.duration=1.0", "sim.dt=0.1")
    T = res.trajectory
    arm = st.arm
    T.q[:] = 0.5 * (arm.upper_full + arm.lower_full)
    T.q[5, 3] = arm.upper_full[3]  # joint 4 (an active joint), at its limit
    T.qdot_applied[:] = 0.0
    T.qdot_applied[2, 1] = 2.0 * arm.velocity_limit[0]  # joint 2, the first active one
    T.qdot_applied[8, 5] = 1.0  # joint 6: from 0 to 1 rad/s in one tick and back
    report, why = judge_limits(st, T)
    assert report["position"] == {"fraction": 1.0, "joint": 4, "t": 0.5}
    assert report["velocity"]["joint"] == 2 and math.isclose(report["velocity"]["fraction"], 2.0)
    assert math.isclose(report["velocity"]["t"], 0.2)
    assert math.isclose(report["qddot_peak"], 2.0 * arm.velocity_limit[0] / 0.1)
    assert why == []  # thesis-offline: success.limits = false
    st, res = _run("thesis-offline", "sim.duration=1.0", "sim.dt=0.1", "success.limits=true",
                   f"success.qddot_max={report['qddot_peak'] / 4}")  # fmt: skip
    T2 = res.trajectory
    T2.q[:], T2.qdot_applied[:] = T.q, T.qdot_applied
    report, why = judge_limits(st, T2)
    assert math.isclose(report["acceleration"]["fraction"], 4.0)
    assert why == [
        "joint 2's velocity reached 2.00× its limit at t = 0.20 s (success.limits)",
        "joint 2's acceleration reached 4.00× its limit at t = 0.20 s (success.limits)",
    ]


def test_the_thesis_run_leaves_the_urdf_limits_and_is_not_met_when_held_to_them():
    """The thesis offline run (z-nullspace law): joint 3 at 3.54× the URDF's velocity limit
    at the start — reported always; with success.limits it is not met, saying so."""
    _, res = _run("thesis-offline")
    s = res.summary
    assert s.rendezvous.success and s.limits["velocity"]["joint"] == 3
    assert 3.5 < s.limits["velocity"]["fraction"] < 3.6 and s.limits["velocity"]["t"] == 0.0
    _, held = _run("thesis-offline", "success.limits=true")
    why = held.summary.rendezvous.why_not
    assert not held.summary.rendezvous.success and not held.summary.metrics.met
    assert why == ["joint 3's velocity reached 3.54× its limit at t = 0.00 s (success.limits)"]


def test_the_base_that_drives_into_the_arm_is_reported_and_judged():
    """Law 4 with the differential drive: the base passes through the arm's pedestal at
    5.15 s (the thesis's kinematic run does not see it). The summary's robots reports the
    overlap; with success.robots the run is not met, naming when; every sample's distance
    checked by coal at that tick agrees."""
    st, res = _run("thesis-offline", 'arm_control.law="joint-tracking"', 'base.model="diff-drive"',
                   "success.robots=true")  # fmt: skip
    s = res.summary
    assert -0.07 < s.robots["min_m"] < -0.05 and math.isclose(s.robots["t"], 5.15)
    assert "the arm ran into the base at t = 5.15 s (60 mm deep)" in s.rendezvous.why_not
    from common.sim.judge import arm_posture, clearance_of

    _, c = clearance_of(st.sc)
    T = res.trajectory
    every = [c.robots(T.base[i], arm_posture(st.arm, T.q[i], T.p_e[i])) for i in range(len(T))]
    assert math.isclose(min(every), s.robots["min_m"])
    assert every[round(s.robots["t"] / 0.01)] == s.robots["min_m"]


def test_the_online_meeting_keeps_the_arm_above_the_base():
    _, res = _run("thesis-online", scheme="online", variant="improved")
    r = res.summary.robots
    assert 0.05 < r["min_m"] < 0.5 and res.summary.rendezvous.success


@settings(max_examples=60, deadline=None)
@given(
    x=st_.floats(-1.0, 1.0), y=st_.floats(-1.0, 1.0), th=st_.floats(-math.pi, math.pi),
    pts=st_.lists(st_.tuples(st_.floats(-1, 1), st_.floats(-1, 1), st_.floats(0, 1.2)),
                  min_size=2, max_size=6),
)  # fmt: skip
def test_the_cheap_bound_never_exceeds_the_distance(x, y, th, pts):
    """_lower_bounds ≤ coal's chassis–capsule distance where they do not overlap, and < 0
    where they do, for any pose and any posture: the samples it skips could not have been
    closer."""
    from common.sim.judge import _lower_bounds, clearance_of

    _, c = clearance_of(load_scenario("thesis-offline"))
    P = np.array(pts, float)
    if np.min(np.linalg.norm(np.diff(P, axis=0), axis=1)) < 1e-6:
        return
    lb = _lower_bounds(c, np.array([[x, y, th]]), P[None])[0]
    d = c.robots((x, y, th), P)
    assert lb <= d + 1e-9 if d >= 0.0 else lb < 0.0


def test_a_link_pointing_straight_down_has_its_rotation():
    """_along_z for every direction, straight down and within 1e-11 of it included (the
    written-out Rodrigues' divides by 1 + d_z: a vertical link once raised ZeroDivisionError)."""
    from common.world.clearance import _along_z

    rng = np.random.default_rng(3)
    dirs = [(0.0, -7.2e-12, -1.0), (0.0, 0.0, -1.0), (0.0, 0.0, 1.0), (1e-13, 0.0, 1.0)]
    dirs += [tuple(v) for v in rng.normal(size=(500, 3))]
    for d in dirs:
        d = np.asarray(d) / np.linalg.norm(d)
        R = _along_z(d)
        np.testing.assert_allclose(R @ (0.0, 0.0, 1.0), d, atol=1e-12)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert math.isclose(np.linalg.det(R), 1.0, abs_tol=1e-12)
