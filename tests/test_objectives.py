"""Objectives H: exact gradients against finite differences and against Pinocchio."""

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from common.arm.model import ArmModel, Mount
from common.arm.objectives import (
    OBJECTIVES,
    _manip_grad_chain,
    _manip_grad_svd,
    make_objective,
    manipulability,
    manipulability_gradient,
)
from common.arm.task import task_state
from common.core.errors import ConfigError
from tests.conftest import Q_THESIS


def _objective(kind, arm, q):
    """Each objective with parameters that make its extra term active at q."""
    if kind == "joint-limit-barrier":
        return make_objective(kind, k=1e-2, eps=2.5)  # every joint within ε of a limit
    if kind == "joint-limit-penalty":
        return make_objective(kind, k_J=1e-2)
    if kind == "obstacle-barrier":
        p = task_state(arm, q).p
        return make_objective(
            kind, obstacles=[p + np.array([0.05, 0.02, 0.0]), [0.2, 0.1, 0.5]], k=1e-3, eps=0.6
        )
    return make_objective(kind)


def numeric_gradient(obj, arm, q, h=1e-6):
    g = []
    for j in arm.idx:
        dq = np.zeros_like(q)
        dq[j] = h
        g.append(
            (obj.value(arm, task_state(arm, q + dq)) - obj.value(arm, task_state(arm, q - dq)))
            / (2 * h)
        )
    return np.array(g)


configs = st.lists(st.floats(-1.8, 1.8), min_size=4, max_size=4).map(np.array)


@pytest.mark.parametrize("kind", sorted(OBJECTIVES))
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(qa=configs)
def test_exact_gradient_matches_finite_differences(thesis_arm, kind, qa):
    q = thesis_arm.full(qa)
    ts = task_state(thesis_arm, q)
    # where H is not differentiable: φ at a vertical axis, μ (a product of singular
    # values) at a singularity, and the barrier's min(qM − q, q − qm) at mid-range
    assume(ts.r > 0.05)
    assume(manipulability(ts.J) > 1e-3)
    if kind == "joint-limit-barrier":
        assume(np.all(np.abs(qa - 0.5 * (thesis_arm.upper + thesis_arm.lower)) > 1e-3))
    obj = _objective(kind, thesis_arm, q)
    H, g = obj.evaluate(thesis_arm, ts)
    assert pytest.approx(obj.value(thesis_arm, ts), rel=1e-12, abs=1e-14) == H
    np.testing.assert_allclose(g, numeric_gradient(obj, thesis_arm, q), atol=1e-6, rtol=1e-5)


def test_finite_difference_option_is_the_thesis_forward_difference(thesis_arm):
    ts = task_state(thesis_arm, Q_THESIS)
    obj = make_objective("manipulability", gradient="finite-difference", fd_step=0.002)
    H, g = obj.evaluate(thesis_arm, ts)
    expect = []
    for j in thesis_arm.idx:
        q = Q_THESIS.copy()
        q[j] += 0.002
        expect.append((manipulability(thesis_arm.kinematics(q).J) - H) / 0.002)
    np.testing.assert_allclose(g, expect, rtol=1e-12)
    # forward differences are first-order accurate: close to, not equal to, the exact one
    _, g_exact = make_objective("manipulability").evaluate(thesis_arm, ts)
    assert 1e-6 < np.abs(g - g_exact).max() < 5e-3


def test_three_exact_gradient_paths_agree(thesis_arm):
    J = task_state(thesis_arm, Q_THESIS + 0.2).J
    dJ = thesis_arm.jacobian_derivative(J)
    mu1, g1 = _manip_grad_chain(J)
    mu2, g2 = manipulability_gradient(J, dJ)
    mu3, g3 = _manip_grad_svd(J, dJ)
    assert mu3 == pytest.approx(mu2, rel=1e-10)
    assert mu1 == pytest.approx(mu2, rel=1e-12)
    np.testing.assert_allclose(g1, g2, atol=1e-13)
    np.testing.assert_allclose(g3, g2, atol=1e-13)


def test_jacobian_derivative_matches_pinocchio_kinematic_hessian():
    """Independent evidence: Pinocchio's frame kinematic Hessian. pin 4.1 returns its
    buffer in the wrong memory layout (read in Fortran order it is right); whichever
    layout is right must equal ours exactly, the other is off by O(1)."""
    arm = ArmModel(mount=Mount.thesis_incline(), active_joints=range(1, 8), q0=Q_THESIS)
    m, d = arm.model, arm.data
    pin.computeJointJacobians(m, d, Q_THESIS)
    pin.computeJointKinematicHessians(m, d, Q_THESIS)
    raw = np.asarray(pin.getFrameKinematicHessian(m, d, arm.frame_id, pin.LOCAL_WORLD_ALIGNED))
    fortran = raw.ravel(order="C").reshape(raw.shape, order="F")
    ours = arm.jacobian_derivative(arm.kinematics(Q_THESIS).J)  # [k, r, i]
    errors = [np.abs(np.einsum("rik->kri", H) - ours).max() for H in (raw, fortran)]
    assert min(errors) < 1e-12
    assert max(errors) > 1e-3  # the layouts really differ: the check is not vacuous


def test_redundant_arm_uses_jjt(arm6):
    """n ≥ 6: μ = sqrt(det(JJᵀ)), and its exact gradient still matches."""
    q = arm6.q0
    ts = task_state(arm6, q)
    assert manipulability(ts.J) == pytest.approx(abs(np.linalg.det(ts.J)), rel=1e-10)
    obj = make_objective("manipulability")
    _, g = obj.evaluate(arm6, ts)
    np.testing.assert_allclose(g, numeric_gradient(obj, arm6, q), atol=1e-6)


def test_gradient_at_a_singular_configuration_is_finite(flat_arm):
    # joints 2, 4, 6 at zero on flat ground: the arm is stretched straight up
    q = np.zeros(7)
    ts = task_state(flat_arm, q)
    H, g = make_objective("manipulability").evaluate(flat_arm, ts)
    assert H < 1e-6
    assert np.all(np.isfinite(g))


def test_joint_limit_objectives_penalise_limits(thesis_arm):
    near = Q_THESIS.copy()
    near[1] = 2.05  # joint 2 within 0.05 rad of its limit
    ts_near, ts_mid = task_state(thesis_arm, near), task_state(thesis_arm, Q_THESIS)
    for kind in ("joint-limit-barrier", "joint-limit-penalty"):
        obj = make_objective(kind)
        pen_near = manipulability(ts_near.J) - obj.value(thesis_arm, ts_near)
        pen_mid = manipulability(ts_mid.J) - obj.value(thesis_arm, ts_mid)
        assert pen_near > pen_mid >= 0


@pytest.mark.parametrize(
    ("kind", "kwargs"),
    [
        ("nope", {}),
        ("manipulability", {"gradient": "analytic"}),
        ("manipulability", {"fd_step": 0.0}),
        ("joint-limit-barrier", {"eps": -1.0}),
        ("joint-limit-penalty", {"k_J": -1.0}),
    ],
)
def test_bad_objective_parameters(kind, kwargs):
    with pytest.raises(ConfigError):
        make_objective(kind, **kwargs)


def test_barrier_is_finite_and_c1_past_its_floor():
    from common.arm.objectives import Barrier

    b = Barrier(k=1e-3, eps=0.1, floor=0.1)
    s0 = 0.01
    v_lo, d_lo = b(np.array([s0 - 1e-9]))
    v_hi, d_hi = b(np.array([s0 + 1e-9]))
    assert v_lo[0] == pytest.approx(v_hi[0], rel=1e-6) and d_lo[0] == pytest.approx(
        d_hi[0], rel=1e-6
    )
    v, d = b(np.array([-0.5, 0.0, 0.05, 0.2]))
    assert np.all(np.isfinite(v)) and v[0] > v[1] > v[2] > v[3] == 0.0
    assert d[0] == d[1] == pytest.approx(-1e-3 / s0**2) and d[3] == 0.0
