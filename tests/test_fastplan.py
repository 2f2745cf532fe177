"""The compiled planner kernel against the numpy/Pinocchio path."""

import numpy as np
import pytest

from common.arm.model import ArmModel, Mount
from common.arm.objectives import make_objective
from common.compiled import fastplan
from common.core.errors import ConfigError
from tests.conftest import DATA, plan_r

pytestmark = pytest.mark.skipif(not fastplan.available(), reason="numba is not installed")

MU = make_objective("manipulability")


def both(arm, z_f, phi_d, **kw):
    a = plan_r(arm, MU, z_f, phi_d, kernel="numpy", **kw)
    b = plan_r(arm, MU, z_f, phi_d, kernel="compiled", **kw)
    assert a.info["kernel"] == "numpy" and b.info["kernel"] == "compiled"
    return a, b


def assert_same(a, b, tol=1e-12):
    assert a.iterations == b.iterations and a.reason == b.reason and a.converged == b.converged
    np.testing.assert_allclose(b.q_f, a.q_f, atol=tol)
    np.testing.assert_allclose(b.history.H, a.history.H, atol=tol)
    np.testing.assert_allclose(b.history.qdot, a.history.qdot, atol=tol)
    np.testing.assert_allclose(b.history.z_error, a.history.z_error, atol=tol)


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"termination": "adaptive"},
        {"dls_threshold": 0.2, "dls_damping": 0.1, "steps": 600},
        {"K": (3.0, 1.0), "k_H": 5.0, "alpha": 0.02, "steps": 500},
    ],
)
def test_kernel_equals_the_numpy_path(thesis_arm, kw):
    assert_same(*both(thesis_arm, 0.5, np.pi / 4, **kw), tol=1e-10)


def test_kernel_with_a_height_profile(thesis_arm):
    n = 400
    zd = np.linspace(0.86, 0.6, n)
    assert_same(*both(thesis_arm, 0.6, np.pi / 4, steps=n, z_reference=(zd, np.gradient(zd, 0.01))))


def test_kernel_on_other_chains():
    """Flat ground, other active joints, and a URDF with joints about y."""
    flat = ArmModel(
        mount=Mount.flat(), active_joints=[1, 2, 6, 7], q0=[0.3, -0.4, 0, -1.2, 0, 0.6, 0.2]
    )
    assert_same(*both(flat, 0.6, 1.0, steps=500), tol=1e-10)
    arm6 = ArmModel(
        urdf=DATA / "arm6.urdf",
        ee_frame="tool0",
        active_joints=[1, 2, 3, 4, 6],
        q0=[0.3, -0.5, 1.0, -0.7, 0.4, 0.6],
    )
    assert fastplan.chain_data(arm6) is not None
    assert_same(*both(arm6, 0.7, 1.2, steps=500), tol=1e-10)


def test_auto_falls_back_where_the_kernel_does_not_apply(thesis_arm, arm6):
    barrier = make_objective("joint-limit-barrier")
    r = plan_r(thesis_arm, barrier, 0.5, np.pi / 4, steps=50)
    assert r.info["kernel"] == "numpy"
    fd = make_objective("manipulability", gradient="finite-difference")
    assert plan_r(thesis_arm, fd, 0.5, np.pi / 4, steps=50).info["kernel"] == "numpy"
    assert plan_r(arm6, MU, 0.8, 1.0, steps=50).info["kernel"] == "numpy"  # n = 6: JJᵀ
    with pytest.raises(ConfigError, match="compiled"):
        plan_r(thesis_arm, barrier, 0.5, np.pi / 4, steps=50, kernel="compiled")
    with pytest.raises(ConfigError):
        plan_r(thesis_arm, MU, 0.5, np.pi / 4, kernel="fortran")


def test_kernel_reports_divergence_like_numpy(thesis_arm):
    a, b = both(thesis_arm, 0.5, np.pi / 4, alpha=50.0, steps=200)
    assert a.reason == b.reason
