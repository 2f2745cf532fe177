"""Estimators against synthetic moving targets with known delay (seeded)."""

import bisect
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.base.kinematics import planar_step, unicycle_step
from common.compiled import fastplan
from common.control.estimation import ConstantVelocityKF, HoldLast, IntegratorKF, UnicycleEKF

DT = 0.01


def _run(est, truth, controls, delay_steps, drop, seed=0, n=1500):
    """Feed measurements of ``truth[k]`` delayed by ``delay_steps`` with Bernoulli drops;
    return the estimation errors at every tick after the first measurement."""
    rng = np.random.default_rng(seed)
    errs = []
    for k in range(n):
        if controls is not None:
            est.control(k * DT, controls[k])
        j = k - delay_steps
        if j >= 0 and rng.random() >= drop:
            est.update(truth[j], j * DT)
        x = est.estimate(k * DT)
        if x is not None:
            errs.append(truth[k] - x)
    return np.array(errs)


def unicycle_truth(n=1500):
    t = np.arange(n) * DT
    u = np.c_[0.6 + 0.3 * np.sin(0.7 * t), 0.5 * np.cos(0.4 * t)]
    x = [np.array([2.0, -1.0, 0.3])]
    for k in range(n - 1):
        x.append(np.array(unicycle_step(x[-1], *u[k], DT)))
    return np.array(x), u


@pytest.mark.parametrize(("delay", "drop"), [(0.2, 0.0), (0.2, 0.3), (0.05, 0.5)])
def test_unicycle_ekf_predicts_through_delay(delay, drop):
    x, u = unicycle_truth()
    d = round(delay / DT)
    kf = _run(UnicycleEKF(DT), x, u, d, drop)
    hold = _run(HoldLast(DT), x, u, d, drop)
    pos_kf = np.hypot(kf[:, 0], kf[:, 1])
    pos_hold = np.hypot(hold[:, 0], hold[:, 1])
    assert pos_kf.max() < 1e-6  # the commands are known: the prediction is exact
    assert pos_hold.mean() > 0.5 * 0.6 * delay  # holding lags by about v·delay
    assert np.abs(kf[:, 2]).max() < 1e-6


def omni_truth(n=1500):
    """An omnidirectional base's pose under a body twist that moves it sideways."""
    t = np.arange(n) * DT
    u = np.c_[0.2 * np.cos(0.5 * t), 0.5 + 0.2 * np.sin(0.9 * t), 0.4 * np.cos(0.3 * t)]
    x = [np.array([1.0, 0.5, -0.4])]
    for k in range(n - 1):
        x.append(np.array(planar_step(x[-1], *u[k], DT)))
    return np.array(x), u


@pytest.mark.parametrize(("delay", "drop"), [(0.2, 0.0), (0.1, 0.4)])
def test_the_ekf_of_a_base_that_moves_sideways_predicts_through_delay(delay, drop):
    """With ``lateral`` the filter's model is the body twist ``(vx, vy, ω)``: exact
    through the delay, where the unicycle's model (the lateral speed dropped) lags."""
    x, u = omni_truth()
    d = round(delay / DT)
    kf = _run(UnicycleEKF(DT, lateral=True), x, u, d, drop)
    blind = _run(UnicycleEKF(DT), x, u[:, [0, 2]], d, drop)  # what it would know of a unicycle
    assert np.hypot(kf[:, 0], kf[:, 1]).max() < 1e-6 and np.abs(kf[:, 2]).max() < 1e-6
    assert np.hypot(blind[:, 0], blind[:, 1]).mean() > 0.3 * 0.5 * delay


@given(x=st.floats(-5, 5), y=st.floats(-5, 5), th=st.floats(-4, 4),
       vx=st.floats(-1, 1), w=st.floats(-1, 1))  # fmt: skip
def test_the_planar_step_without_a_lateral_speed_is_the_unicycle_step(x, y, th, vx, w):
    """``planar_step`` with ``vy = 0`` is the thesis's midpoint rule to the last bit but
    the sign of a zero; with ``vx = ω = 0`` it moves straight across the heading."""
    a, b = planar_step((x, y, th), vx, 0.0, w, DT), unicycle_step((x, y, th), vx, w, DT)
    assert all(p == q for p, q in zip(a, b, strict=True)), (a, b)
    x1, y1, th1 = planar_step((x, y, th), 0.0, 0.5, 0.0, DT)
    assert th1 == th
    assert math.isclose(-(x1 - x) * math.sin(th) + (y1 - y) * math.cos(th), 0.5 * DT,
                        rel_tol=1e-9, abs_tol=1e-15)  # fmt: skip


def test_integrator_kf_predicts_joints():
    n = 1000
    t = np.arange(n) * DT
    u = np.c_[np.sin(t), np.cos(2 * t), 0.3 * np.ones(n)]
    q = np.vstack((np.zeros(3), np.cumsum(u[:-1] * DT, axis=0)))
    kf = _run(IntegratorKF(3, DT), q, u, 20, 0.3, n=n)
    hold = _run(HoldLast(DT), q, u, 20, 0.3, n=n)
    assert np.abs(kf).max() < 1e-6
    assert np.abs(hold).max() > 0.05


def test_constant_velocity_kf_tracks_a_moving_end_effector():
    """The end effector moves along a smooth curve; messages carry position, heading
    and their rates, 200 ms late with 30 % drops."""
    n = 2000
    t = np.arange(n) * DT
    px, py, th = 0.5 + 0.2 * np.sin(0.5 * t), 0.3 * np.cos(0.3 * t), 0.4 * np.sin(0.2 * t)
    z = np.c_[px, py, th, 0.1 * np.cos(0.5 * t), -0.09 * np.sin(0.3 * t), 0.08 * np.cos(0.2 * t)]
    kf = _run(ConstantVelocityKF(DT), z, None, 20, 0.3, n=n)
    hold = _run(HoldLast(DT), z, None, 20, 0.3, n=n)
    e_kf = np.hypot(kf[200:, 0], kf[200:, 1])
    e_hold = np.hypot(hold[200:, 0], hold[200:, 1])
    assert e_kf.mean() < 0.2 * e_hold.mean()
    assert e_kf.max() < 2e-3


def test_out_of_order_and_duplicates_are_ignored():
    est = UnicycleEKF(DT)
    est.control(0.0, [1.0, 0.0])
    assert est.update([0.0, 0.0, 0.0], 0.10)
    assert not est.update([5.0, 5.0, 0.0], 0.05)  # older than the newest used
    assert not est.update([5.0, 5.0, 0.0], 0.10)  # a duplicate
    assert est.used == 1 and est.ignored == 2
    x = est.estimate(0.20)
    assert x[0] == pytest.approx(0.1, abs=1e-9) and x[1] == pytest.approx(0.0, abs=1e-9)


def test_heading_wraps_in_the_ekf():
    est = UnicycleEKF(DT)
    est.update([0.0, 0.0, math.pi - 0.01], 0.0)
    est.update([0.0, 0.0, -math.pi + 0.01], 0.01)
    x = est.estimate(0.01)
    assert math.cos(x[2]) == pytest.approx(-1.0, abs=1e-3)


@settings(max_examples=40, deadline=None)
@given(
    events=st.lists(
        st.tuples(st.sampled_from(["tick", "update", "late"]), st.floats(-1, 1), st.floats(-1, 1)),
        min_size=5, max_size=200,
    ),
    delay=st.integers(0, 25),
)  # fmt: skip
def test_a_prediction_carried_on_from_the_last_tick_equals_one_integrated_afresh(events, delay):
    """The estimators keep their prediction of the posterior and go on from it tick by
    tick: bit for bit the prediction integrated over the whole delay each time."""
    dt = 0.01
    pairs = [(IntegratorKF(2, dt), UnicycleEKF(dt))]
    if fastplan.available():  # and the compiled predictions (the compiled default's)
        pairs.append((IntegratorKF(2, dt, compiled=True), UnicycleEKF(dt, compiled=True)))
        assert pairs[1][0].predict is not None and pairs[1][1].predict is not None
    history: list = []
    for k, (what, a, b) in enumerate(events):
        t = k * dt
        history.append((t, np.array([a, b, a * b])))
        for kf, ekf in pairs:
            kf.control(t, (a, b))
            ekf.control(t, (a, b))
            if what == "update" and k >= delay:  # a measurement of `delay` ticks ago
                t_m, z = history[k - delay]
                kf.update(z[:2], t_m)
                ekf.update(z, t_m)
            if kf.t_post is not None:
                got = kf.estimate(t)
                want = kf._predict_to(kf.kf.x, kf.kf.P, kf.t_post, t)[0]
                assert np.array_equal(got, want)
                got = ekf.estimate(t)
                want = ekf._predict_to(ekf.kf.x, ekf.kf.P, ekf.t_post, t)[0]
                assert np.array_equal(got, want)


def test_the_controls_kept_in_arrays_read_as_the_list_they_replace():
    """Appended in time order, forgotten from the front, compacted and grown in place:
    every read equals the plain list's."""
    from common.control.estimation import _Controls

    rng = np.random.default_rng(3)
    c, ts, us = _Controls(2), [], []
    for k in range(1000):
        t, u = k * 0.01, rng.normal(size=2)
        c.add(t, u)
        ts.append(t)
        us.append(u)
        if rng.random() < 0.3:  # forget what is older than a few ticks ago
            cut = t - 0.01 * rng.integers(0, 40)
            c.forget_before(cut)
            i = bisect.bisect_right(ts, cut + 1e-12) - 1
            if i > 0:
                del ts[:i], us[:i]
        assert c.t.tolist() == ts and np.array_equal(c.u, np.array(us))
        probe = t - 0.01 * rng.integers(0, 50)
        i = bisect.bisect_right(ts, probe + 1e-12) - 1
        assert np.array_equal(c.at(probe), us[i] if i >= 0 else np.zeros(2))
    with pytest.raises(ValueError, match="time order"):
        c.add(0.0, (0.0, 0.0))
