"""Controllers against their Lyapunov functions and their defining properties."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from common.arm.objectives import make_objective
from common.arm.task import task_state
from common.base.control import (
    CarParking,
    io_linearisation,
    lyapunov,
    pose_regulation,
    sincos_over,
    unwrap_near,
)
from common.base.kinematics import car_step, diff_drive_wheels, unicycle_from_wheels, unicycle_step
from common.control.arm_laws import law_redundancy, law_task_space, law_z_nullspace
from common.planning.approach import ApproachProfile
from tests.conftest import Q_THESIS

K = (0.8, 2.5, 3.0)
poses = st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-math.pi, math.pi))


@settings(max_examples=60, deadline=None)
@given(start=poses, goal=poses)
def test_unicycle_lyapunov_never_increases_without_saturation(start, goal):
    """V = ½(ρ² + γ² + k3 δ²) along the closed loop (4.39), small steps, no saturation."""
    pose, a = start, 0.0
    _, _, _, a = __import__("common.base.control", fromlist=["x"]).polar_errors(pose, goal, a)
    # start away from the γ = ±π boundary where atan2 itself jumps
    V = lyapunov(pose, goal, K[2], a)
    assume(math.hypot(pose[0] - goal[0], pose[1] - goal[1]) > 0.05)
    dt = 1e-3
    for _ in range(400):
        v, w, a = pose_regulation(pose, goal, K, a)
        pose = unicycle_step(pose, v, w, dt)
        V_new = lyapunov(pose, goal, K[2], a)
        assert V_new <= V + 1e-6 * dt + 1e-12
        V = V_new


def test_unicycle_reaches_the_thesis_goal():
    goal = (0.8475, 0.2928, -0.8703)
    pose, a = (2.3, -2.3, 0.6), 0.0
    for _ in range(1800):
        v, w, a = pose_regulation(pose, goal, K, a)
        pose = unicycle_step(pose, v, max(-0.7, min(0.7, w)), 0.01)
    assert math.hypot(pose[0] - goal[0], pose[1] - goal[1]) < 5e-3
    assert abs(pose[2] - goal[2]) < 0.01


def test_sincos_over_gamma_limit():
    assert sincos_over(0.0) == 1.0
    for g in (1e-7, 1e-5, 1e-3, 0.5):
        assert sincos_over(g) == pytest.approx(math.sin(g) * math.cos(g) / g, rel=1e-9)


@given(st.floats(-20, 20), st.floats(-20, 20))
def test_unwrap_near_is_within_pi(a, prev):
    u = unwrap_near(a, prev)
    assert abs(u - prev) <= math.pi + 1e-9
    assert math.cos(u) == pytest.approx(math.cos(a), abs=1e-9)


@given(st.floats(-1, 1), st.floats(-2, 2), st.floats(0.01, 0.2), st.floats(0.1, 1.0))
def test_diff_drive_wheels_round_trip(v, w, r, d):
    wr, wl = diff_drive_wheels(v, w, r, d)
    v2, w2 = unicycle_from_wheels(wr, wl, r, d)
    assert v2 == pytest.approx(v, abs=1e-9) and w2 == pytest.approx(w, abs=1e-9)


@settings(max_examples=30, deadline=None)
@given(pose=poses, target=st.tuples(st.floats(-2, 2), st.floats(-2, 2)))
def test_io_linearisation_makes_the_point_move_as_commanded(pose, target):
    """ẏ = ẏd + k (yd − y) exactly, for the point b ahead (5.4–5.8)."""
    b, k = 0.005, 1.5
    v, w = io_linearisation(pose, target, (0.1, -0.2), b, k)
    th = pose[2]
    ydot = (v * math.cos(th) - b * w * math.sin(th), v * math.sin(th) + b * w * math.cos(th))
    y = (pose[0] + b * math.cos(th), pose[1] + b * math.sin(th))
    expect = (0.1 + k * (target[0] - y[0]), -0.2 + k * (target[1] - y[1]))
    assert ydot == pytest.approx(expect, abs=1e-9)


@pytest.mark.parametrize(
    "goal",
    [
        (0.8475, 0.2928, -0.8703),
        (-0.12, 0.22, 1.46),
        (0.0, 0.0, 0.0),
        (3.0, 1.0, 2.5),
        (0.5, 0.6, -0.3),
    ],
)
def test_car_parking_reaches_goal_within_1cm(goal):
    car = CarParking(goal, 0.5, (4.0, 3.0, 1.0), (0.003, 0.005), 0.3, 0.7, redecide=2.0)
    pose = (2.3, -2.3, 0.6)
    for _ in range(6000):
        u1, psi = car.step(pose, 0.01)
        pose = car_step(pose, u1, psi, 0.01, 0.3)
    x, y, th = car.relative(pose)
    assert car.phase == 2
    assert math.hypot(x, y) < 0.01 and abs(th) < 0.02


def test_car_phase1_lyapunov_decreases():
    """Phase 1 (4.41–4.42): V = k1 y² + θ² has V̇ = −k2 θ² ≤ 0 (unsaturated steering)."""
    k1, k2 = 4.0, 3.0
    car = CarParking((0, 0, 0), 0.5, (k1, k2, 1.0), (1e-9, 1e-9), 0.3, steer_max=1.55)
    pose = (-2.0, 0.4, 0.3)
    V = k1 * pose[1] ** 2 + pose[2] ** 2
    for _ in range(500):
        u1, psi = car.step(pose, 1e-3)
        pose = car_step(pose, u1, psi, 1e-3, 0.3)
        V_new = k1 * pose[1] ** 2 + pose[2] ** 2
        assert V_new <= V + 1e-9
        V = V_new


def test_car_direction_rule():
    assert CarParking.direction(1.0, 0.0, 0.0) == -1.0  # goal behind: reverse
    assert CarParking.direction(-1.0, 0.0, 0.0) == 1.0  # goal ahead: forward


def test_approach_profile_shape():
    prof = ApproachProfile.make(0.856, 0.5, 0.1, 15.0)
    assert prof.z_max == pytest.approx(0.956)
    assert prof(0.0) == pytest.approx((0.856, 0.0))
    assert prof(7.5)[0] == pytest.approx(0.956) and abs(prof(7.5)[1]) < 1e-12
    assert prof(15.0) == (0.5, 0.0) and prof(20.0) == (0.5, 0.0)
    zd, zdd = prof.sample(1500, 0.01)
    np.testing.assert_allclose(np.gradient(zd, 0.01)[5:-5], zdd[5:-5], atol=2e-4)
    assert zd.max() == pytest.approx(0.956, abs=1e-6)


configs = st.lists(st.floats(-1.8, 1.8), min_size=4, max_size=4).map(np.array)


@settings(max_examples=30, deadline=None)
@given(qa=configs, qf=configs)
def test_null_space_terms_never_change_the_task_velocity(thesis_arm, qa, qf):
    """The z-nullspace and redundancy laws: the null-space term leaves ż (and φ̇) as
    commanded, whatever qf or ∇H is."""
    ts = task_state(thesis_arm, thesis_arm.full(qa))
    assume(ts.r > 0.05 and np.linalg.svd(ts.J_zphi, compute_uv=False)[-1] > 1e-3)
    zd, zdd = 0.6, 0.1
    a = law_z_nullspace(ts, qa, qf, zd, zdd, 7.0, 5.0)
    b = law_z_nullspace(ts, qa, qf, zd, zdd, 7.0, 0.0)
    assert ts.Jz @ a == pytest.approx(ts.Jz @ b, abs=1e-9)
    assert ts.Jz @ b == pytest.approx(zdd + 7.0 * (zd - ts.z), abs=1e-9)
    g = np.asarray(qf)
    c = law_redundancy(ts, g, zd, zdd, 0.7, (2.0, 2.0), 6.0)
    d = law_redundancy(ts, 0 * g, zd, zdd, 0.7, (2.0, 2.0), 6.0)
    np.testing.assert_allclose(ts.J_zphi @ c, ts.J_zphi @ d, atol=1e-8)


def test_task_space_law_drives_the_task_error_down(thesis_arm):
    ts = task_state(thesis_arm, Q_THESIS)
    target = ts.p + np.array([0.05, -0.03, 0.0])
    qd = law_task_space(ts, target, ts.z + 0.02, 0.0, ts.phi + 0.05, (2, 2, 15, 2), 5e-4)
    x_dot = np.vstack((ts.J[:3], ts.Jphi)) @ qd
    e = np.array([0.05, -0.03, 0.02, 0.05])
    assert np.all(x_dot * e > 0)  # every task error component decreases


def test_redundancy_law_with_gradient_increases_h(thesis_arm):
    ts = task_state(thesis_arm, Q_THESIS)
    _, g = make_objective("manipulability").evaluate(thesis_arm, ts)
    qd = law_redundancy(ts, g, ts.z, 0.0, ts.phi, (2.0, 2.0), 2.0)
    assert g @ qd > 0
