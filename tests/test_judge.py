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
    """Law 4 with the differential drive: the base drives through the arm's pedestal (its
    URDF's link 0) at 6.30 s, 170 mm deep (the thesis's kinematic run does not see it). The
    summary's robots reports the overlap; with success.robots the run is not met, naming
    when; every tick's distance checked by coal agrees."""
    st, res = _run("thesis-offline", 'arm_control.law="joint-tracking"', 'base.model="diff-drive"',
                   "success.robots=true")  # fmt: skip
    s = res.summary
    assert -0.18 < s.robots["min_m"] < -0.16 and math.isclose(s.robots["t"], 6.3)
    assert "the arm ran into the base at t = 6.30 s (170 mm deep)" in s.rendezvous.why_not
    from common.sim.judge import clearance_of

    _, c = clearance_of(st.sc, st.arm)
    T = res.trajectory
    every = [c.robots(T.base[i], T.q[i]) for i in range(len(T))]
    assert math.isclose(min(every), s.robots["min_m"])
    assert every[round(s.robots["t"] / 0.01)] == s.robots["min_m"]
    assert s.robots["self_m"] > 0.0  # the arm clear of itself all along


def test_the_online_meeting_keeps_the_arm_above_the_base():
    _, res = _run("thesis-online", scheme="online", variant="improved")
    r = res.summary.robots
    assert 0.05 < r["min_m"] < 0.5 and res.summary.rendezvous.success


def _arm_and_clearance():
    from common.assembly.factory import arm_from_scenario
    from common.sim.judge import clearance_of

    sc = load_scenario("thesis-offline")
    arm = arm_from_scenario(sc)
    return arm, clearance_of(sc, arm)[1]


_ARM, _C = None, None


def _shared():
    global _ARM, _C
    if _ARM is None:
        _ARM, _C = _arm_and_clearance()
    return _ARM, _C


_ANGLES = st_.lists(st_.floats(-2.0, 2.0), min_size=4, max_size=4)


@settings(max_examples=60, deadline=None)
@given(x=st_.floats(-1.0, 1.0), y=st_.floats(-1.0, 1.0), th=st_.floats(-math.pi, math.pi),
       qa=_ANGLES)  # fmt: skip
def test_the_cheap_bound_never_exceeds_the_distance(x, y, th, qa):
    """_lower_bounds ≤ coal's chassis–arm distance where they do not overlap, and < 0 where
    they do, for any pose and any posture (the URDF's collision objects' bounding spheres):
    the samples it skips could not have been closer."""
    from common.sim.judge import _lower_bounds

    arm, c = _shared()
    q = arm.full(np.array(qa))
    lb = _lower_bounds(c, np.array([[x, y, th]]), c.geometry.centres(q)[None])[0]
    d = c.robots((x, y, th), q)
    assert lb <= d + 1e-9 if d >= 0.0 else lb < 0.0


@settings(max_examples=60, deadline=None)
@given(qa=_ANGLES)
def test_the_self_bound_never_exceeds_the_arm_s_own_clearance(qa):
    """_self_bounds ≤ the smallest distance between the arm's non-adjacent links (coal on
    each pair of the URDF's collision objects), for any posture."""
    from common.sim.judge import _self_bounds

    arm, c = _shared()
    q = arm.full(np.array(qa))
    own, links = c.geometry.self_clearance(q)
    assert _self_bounds(c.geometry, c.geometry.centres(q)[None])[0] <= own + 1e-9
    assert len(links) == 2


@settings(max_examples=80, deadline=None, derandomize=True)
@given(qa=_ANGLES)
def test_the_arm_s_own_clearance_is_every_pair_s_smallest(qa):
    """self_clearance, which asks coal only for the pairs whose bounding spheres could beat
    the closest found: the distance and links of coal asked for every pair in order (the
    first of equally close pairs), bit for bit."""
    arm, c = _shared()
    g = c.geometry
    q = arm.full(np.array(qa))
    Ts = g.place(q)
    best, links = np.inf, None
    for a, b in g.pairs:
        d = g.distance(a, Ts[a], g.shapes[b], Ts[b])
        if d < best:
            best, links = d, (g.links[a], g.links[b])
    assert g.self_clearance(q) == (best, links)


def test_the_arm_s_geometry_is_the_urdf_s_capsules():
    """The packaged URDF's collision objects, read by Pinocchio: a cylinder and a sphere per
    link, the flange's sphere at the end effector, placed where the kinematics puts the joint
    origins (any posture, the inclined mount); the pedestal the links before joint 2; no
    pair of adjacent links, nor links 5 and 7 (the wrist) among the self pairs."""
    arm, c = _shared()
    g = c.geometry
    q = arm.full(np.array([0.4, -0.7, 1.1, 0.3]))
    centres = g.centres(q)
    spheres = [k for k, s in enumerate(g.shapes) if type(s).__name__ == "Sphere"]
    pts = np.vstack((arm.joint_origins(q), arm.position(q)))
    np.testing.assert_allclose(centres[spheres[1:]], pts, atol=1e-12)
    assert list(g.joints[g.pedestal]) == [0, 0, 1, 1]
    assert all(abs(int(g.joints[a]) - int(g.joints[b])) >= 3 for a, b in g.pairs)
    assert not any({int(g.joints[a]), int(g.joints[b])} == {5, 7} for a, b in g.pairs)


def test_a_folded_arm_runs_into_itself_and_the_verdict_says_which_links():
    """The arm folded down onto its pedestal (joint 2 at -2, joint 4 at +2 rad) overlaps it;
    a trajectory made by hand that moves through that posture at t = 0.6 s and back is
    reported (self_m, self_t, the two objects) and, with success.robots, not met, naming
    them (sampled every 5th tick, exact around the closest sample)."""
    from common.sim.judge import judge_robots

    arm, c = _shared()
    folded = arm.full(np.array([-2.0, 0.0, 2.0, -0.9]))
    assert c.geometry.self_clearance(arm.full(np.zeros(4)))[0] > 0.1
    own, links = c.geometry.self_clearance(folded)
    assert own < -0.05 and links == ("iiwa_link_0", "iiwa_link_7")
    st, res = _run("thesis-offline", "sim.duration=1.0", "sim.dt=0.1", "success.robots=true")
    T = res.trajectory
    s = np.clip(1.0 - np.abs(np.arange(len(T)) - 6) / 6.0, 0.0, 1.0)[:, None]
    T.q[:] = (1.0 - s) * arm.q0 + s * folded
    report, why = judge_robots(st, T, every=5)
    assert report["self_m"] == own and math.isclose(report["self_t"], 0.6)
    assert report["self_links"] == ["iiwa_link_0", "iiwa_link_7"]
    assert any("the arm ran into itself (iiwa_link_0 and iiwa_link_7) at t = 0.60 s" in w
               for w in why), why  # fmt: skip


def test_an_arm_without_collision_geometry_is_not_judged_and_obstacles_refuse_it(arm6):
    """A URDF without <collision> (tests/data/arm6.urdf): the clearances that need the arm's
    geometry are refused in one line naming the file; the run's robots report is null (not
    judged) rather than a failure."""
    import pytest

    from common.core.errors import ModelError
    from common.sim.judge import judge_robots
    from common.world.arm_geometry import ArmGeometry

    with pytest.raises(ModelError, match=r"arm6.urdf has no <collision> geometry"):
        ArmGeometry(arm6)
    st, res = _run("thesis-offline", "sim.duration=0.2", "success.robots=true")
    st.arm = arm6
    T = res.trajectory
    T.q = np.tile(arm6.q0, (len(T), 1))
    assert judge_robots(st, T) == (None, [])
