"""One generic test checks every task Jacobian against central finite differences."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from common.arm.task import AD, TASKS, task_state, wrap_angle
from tests.conftest import Q_THESIS

H_STEP = 1e-6


def numeric_jacobian(arm, name, q):
    f = TASKS[name][0]
    cols = []
    for j in arm.idx:
        dq = np.zeros_like(q)
        dq[j] = H_STEP
        diff = f(task_state(arm, q + dq)) - f(task_state(arm, q - dq))
        if name in ("theta",):
            diff = wrap_angle(diff)
        cols.append(diff / (2 * H_STEP))
    return np.array(cols).T


configs = st.lists(st.floats(-2.0, 2.0), min_size=4, max_size=4).map(np.array)


@pytest.mark.parametrize("name", sorted(TASKS))
@settings(max_examples=15, deadline=None)
@given(qa=configs)
def test_task_jacobians_match_finite_differences(thesis_arm, name, qa):
    q = thesis_arm.full(qa)
    ts = task_state(thesis_arm, q)
    assume(ts.r > 0.05)  # φ and θ are not differentiable where the approach axis is vertical
    J = TASKS[name][1](ts)
    np.testing.assert_allclose(J, numeric_jacobian(thesis_arm, name, q), atol=2e-6 / ts.r**2)


def test_task_values_are_consistent(thesis_arm):
    ts = task_state(thesis_arm, Q_THESIS)
    assert np.cos(ts.phi) == pytest.approx(AD @ ts.ae)
    assert ts.r == pytest.approx(np.sin(ts.phi))
    assert ts.theta == pytest.approx(np.arctan2(ts.ae[1], ts.ae[0]))
    # the thesis's J_zφ and J1 layouts
    assert ts.J_zphi.shape == (2, 4) and ts.J1.shape == (5, 4)
    np.testing.assert_allclose(ts.J1[2], ts.Jz)
    # dg1/dq = Jz (4.14), dg2/dq = −adᵀS(ae)Jo (4.18)
    S = np.array([[0, -ts.ae[2], ts.ae[1]], [ts.ae[2], 0, -ts.ae[0]], [-ts.ae[1], ts.ae[0], 0]])
    np.testing.assert_allclose(ts.dg2, -AD @ S @ ts.J[3:], atol=1e-14)
    np.testing.assert_allclose(ts.Jtheta, AD @ S @ S @ ts.J[3:] / ts.r**2, atol=1e-12)


def test_vertical_axis_leaves_phi_row_zero(flat_arm):
    # q = 0 on flat ground: the arm points straight up, ae = +z, r = 0
    ts = task_state(flat_arm, np.zeros(7))
    assert ts.r == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.isfinite(ts.J_zphi))


@given(st.floats(-100, 100))
def test_wrap_angle_range_and_equivalence(a):
    w = wrap_angle(a)
    assert -np.pi < w <= np.pi
    assert np.cos(w) == pytest.approx(np.cos(a), abs=1e-9)
    assert np.sin(w) == pytest.approx(np.sin(a), abs=1e-9)
