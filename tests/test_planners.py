"""Meeting-point planners against the thesis (chapter 6.1) and against each other."""

import numpy as np
import pytest

from common.arm.model import ArmModel, Mount
from common.arm.objectives import make_objective
from common.arm.task import task_state
from common.core.errors import ConfigError, InfeasibleError
from common.planning.plan import dls_pinv
from tests.conftest import Q_LAGRANGE, plan_g, plan_l, plan_r

Z_F, PHI_D = 0.5, np.pi / 4


@pytest.fixture(scope="module")
def mu():
    return make_objective("manipulability")


@pytest.fixture(scope="module")
def thesis_plan(thesis_arm, mu):
    return plan_r(thesis_arm, mu, Z_F, PHI_D)


def test_thesis_offline_plan_meets_constraints(thesis_arm, thesis_plan):
    r = thesis_plan
    assert r.converged and r.iterations == 1800
    assert abs(r.z_error) < 1e-6 and abs(r.phi_error) < 1e-6
    ts = task_state(thesis_arm, r.q_f)
    assert ts.z == pytest.approx(Z_F, abs=1e-6)
    assert ts.phi == pytest.approx(PHI_D, abs=1e-6)
    # frozen joints untouched, goal pose from the approach axis
    np.testing.assert_allclose(r.q_f[[0, 4, 6]], thesis_arm.q0[[0, 4, 6]])
    assert r.base_goal[2] == pytest.approx(np.arctan2(r.a_f[1], r.a_f[0]))


def test_thesis_offline_plan_behaviour_figure_6_6(thesis_plan):
    """Errors converge exponentially and vanish within ~3 s; H keeps rising past 5 s."""
    h = thesis_plan.history
    t = np.arange(h.H.size) * 0.01
    assert np.abs(h.z_error[t >= 3.0]).max() < 2e-3
    assert np.abs(h.phi_error[t >= 3.0]).max() < 3e-3
    assert np.abs(h.z_error[t >= 6.0]).max() < 1e-5
    # exponential: the error shrinks by about e^{-K t}, K = 2
    ratio = abs(h.z_error[200]) / abs(h.z_error[100])
    assert ratio == pytest.approx(np.exp(-2.0), rel=0.3)
    H2, H5, Hend = h.H[200], h.H[500], h.H[-1]
    assert H2 < H5 < Hend
    assert np.all(np.diff(h.H[300:]) > -1e-9)  # internal motion only increases H


def test_history_layout(thesis_arm, thesis_plan):
    h = thesis_plan.history
    assert h.q.shape == (1801, 7) and h.qdot.shape == (1800, 7)
    np.testing.assert_allclose(h.q[0], thesis_arm.q0)
    np.testing.assert_allclose(h.q[1:], h.q[:-1] + 0.01 * h.qdot, atol=1e-15)
    np.testing.assert_allclose(h.q[-1], thesis_plan.q_f)


def test_finite_difference_reproduces_thesis_and_exact_agrees(thesis_arm, thesis_plan):
    fd = plan_r(
        thesis_arm, make_objective("manipulability", gradient="finite-difference"), Z_F, PHI_D
    )
    assert fd.converged
    assert pytest.approx(thesis_plan.H, abs=1e-4) == fd.H
    assert np.abs(fd.q_f - thesis_plan.q_f).max() < 1e-2


def test_adaptive_termination_stops_at_tolerance(thesis_arm, mu, thesis_plan):
    r = plan_r(thesis_arm, mu, Z_F, PHI_D, termination="adaptive", gradient_tolerance=1e-4)
    assert r.reason == "tolerance" and r.converged
    assert r.H >= thesis_plan.H - 1e-9  # runs on past the thesis's 18 s while H still rises
    short = plan_r(thesis_arm, mu, Z_F, PHI_D, termination="adaptive", max_steps=50)
    assert short.reason == "max-steps" and not short.converged


def test_global_is_at_least_as_good_as_local(thesis_arm, mu, thesis_plan):
    g = plan_g(thesis_arm, mu, Z_F, PHI_D, local=thesis_plan, starts=6, seed=1)
    assert g.converged
    assert g.H >= thesis_plan.H - 1e-9
    assert g.info["H_gap"] == pytest.approx(g.H - thesis_plan.H)
    assert np.all(g.q_f[thesis_arm.idx] <= thesis_arm.upper + 1e-9)
    again = plan_g(thesis_arm, mu, Z_F, PHI_D, local=thesis_plan, starts=6, seed=1)
    np.testing.assert_array_equal(g.q_f, again.q_f)  # seeded: reproducible


def test_lagrange_thesis_joints_do_not_settle_in_3000_iterations(mu):
    """Thesis 6.1.1: with joints [2, 3, 4, 6] the oscillation may not die out."""
    arm = ArmModel(mount=Mount.thesis_incline(), active_joints=[2, 3, 4, 6], q0=Q_LAGRANGE)
    r = plan_l(arm, mu, 0.4, PHI_D)
    assert not r.converged and r.reason == "not-settled"
    assert r.history.extra["lambda"].shape == (3000, 2)
    # run long enough, it does converge (local convergence of the saddle-point flow)
    long = plan_l(
        arm, mu, 0.4, PHI_D, termination="adaptive", max_steps=30000, gradient_tolerance=1e-5
    )
    assert long.converged and long.reason == "tolerance"


def test_lagrange_and_redundancy_reach_the_same_kind_of_point(mu):
    arm = ArmModel(mount=Mount.thesis_incline(), active_joints=[1, 2, 6, 7], q0=Q_LAGRANGE)
    lg = plan_l(
        arm, mu, 0.4, PHI_D, termination="adaptive", max_steps=30000, gradient_tolerance=1e-5
    )
    assert lg.converged
    assert abs(lg.z_error) < 1e-6 and abs(lg.phi_error) < 1e-6


def test_unreachable_height_is_infeasible(thesis_arm, mu):
    with pytest.raises(InfeasibleError, match="out of reach"):
        plan_r(thesis_arm, mu, 3.0, PHI_D)
    with pytest.raises(InfeasibleError):
        plan_r(thesis_arm, mu, 0.5, 4.0)


def test_height_just_out_of_the_workspace_does_not_converge(thesis_arm, mu):
    """Within the crude reach bound but beyond what the joints reach: not converged."""
    r = plan_r(thesis_arm, mu, 1.45, PHI_D, dls_threshold=1e-2, dls_damping=5e-2)
    assert not r.converged
    assert abs(r.z_error) > 1e-3


def test_angle_the_active_joints_cannot_produce(mu):
    """Only joints 1 and 7 active: neither changes φ on flat ground."""
    arm = ArmModel(mount=Mount.flat(), active_joints=[1, 7], q0=Q_LAGRANGE)
    r = plan_r(arm, mu, task_state(arm, Q_LAGRANGE).z, 0.3, dls_threshold=1e-2, dls_damping=1e-2)
    assert not r.converged


def test_dls_pinv():
    A = np.array([[1.0, 0.0, 0.0], [0.0, 1e-6, 0.0]])
    exact = dls_pinv(A)
    np.testing.assert_allclose(A @ exact, np.eye(2), atol=1e-9)
    damped = dls_pinv(A, threshold=1e-2, damping=1e-2)
    assert np.abs(damped).max() < 1e3 < np.abs(exact).max()
    wide = np.random.default_rng(0).normal(size=(3, 5))
    np.testing.assert_allclose(dls_pinv(wide), np.linalg.pinv(wide), atol=1e-12)
    with pytest.raises(np.linalg.LinAlgError):
        dls_pinv(np.zeros((2, 3)))


def test_z_reference_profile_and_bad_arguments(thesis_arm, mu):
    n = 300
    zd = np.linspace(0.856, 0.6, n)
    zdd = np.gradient(zd, 0.01)
    r = plan_r(thesis_arm, mu, 0.6, PHI_D, steps=n, z_reference=(zd, zdd))
    assert np.abs(r.history.z_error[100:]).max() < 5e-3
    with pytest.raises(ConfigError):
        plan_r(thesis_arm, mu, 0.6, PHI_D, steps=n, z_reference=(zd[:10], zdd[:10]))
    with pytest.raises(ConfigError):
        plan_r(thesis_arm, mu, 0.6, PHI_D, termination="sometimes")


@pytest.mark.parametrize(
    "kind",
    ["joint-limit-barrier", "joint-limit-penalty", "task-manipulability", "obstacle-barrier"],
)
def test_every_objective_plans(thesis_arm, kind):
    kw = {"obstacles": [[0.6, 0.5, 0.5]]} if kind == "obstacle-barrier" else {}
    obj = make_objective(kind, **kw)
    r = plan_r(thesis_arm, obj, Z_F, PHI_D, tolerance=1e-5)
    assert r.converged
    assert r.history.H[-1] > r.history.H[0]
