"""The arm model: URDF loading, mount, active joints, FK and Jacobian."""

import numpy as np
import pinocchio as pin
import pytest

from common.arm.model import ArmModel, Mount, default_urdf_path
from common.core.errors import ModelError
from tests.conftest import DATA, Q_THESIS


def test_thesis_figure_4_5_height(thesis_arm):
    """q = [π/6, −π/8, 0, −π/3, 0, π/8, π/3] on the inclined base: ze = 0.856."""
    p = thesis_arm.position(Q_THESIS)
    assert p[2] == pytest.approx(0.856, abs=5e-4)


def test_incline_is_the_thesis_transform(thesis_arm, flat_arm):
    """World quantities of the inclined arm are the flat ones mapped by Ru = Rz(0.7)Ry(0.7)
    with z + 0.1, and J = diag(Ru, Ru) Jᵘ."""
    c, s = np.cos(0.7), np.sin(0.7)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    Ru = Rz @ Ry
    q = Q_THESIS + 0.1
    pi, Ri, Ji = thesis_arm.kinematics(q)
    pf, Rf, Jf = flat_arm.kinematics(q)
    np.testing.assert_allclose(pi, Ru @ pf + [0, 0, 0.1], atol=1e-12)
    np.testing.assert_allclose(Ri, Ru @ Rf, atol=1e-12)
    np.testing.assert_allclose(Ji[:3], Ru @ Jf[:3], atol=1e-12)
    np.testing.assert_allclose(Ji[3:], Ru @ Jf[3:], atol=1e-12)


def test_jacobian_matches_finite_differences_of_position(thesis_arm):
    q = Q_THESIS.copy()
    _, _, J = thesis_arm.kinematics(q)
    h = 1e-6
    for k, j in enumerate(thesis_arm.idx):
        dq = np.zeros(7)
        dq[j] = h
        num = (thesis_arm.position(q + dq) - thesis_arm.position(q - dq)) / (2 * h)
        np.testing.assert_allclose(J[:3, k], num, atol=1e-8)


def test_frozen_joints_do_not_move_and_active_columns_are_selected(thesis_arm):
    assert thesis_arm.n == 4
    assert list(thesis_arm.idx) == [1, 2, 3, 5]
    full = thesis_arm.full([1.0, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(full[[0, 4, 6]], Q_THESIS[[0, 4, 6]])
    np.testing.assert_allclose(thesis_arm.active(full), [1, 2, 3, 4])
    J7 = ArmModel(mount=Mount.thesis_incline(), active_joints=range(1, 8)).kinematics(Q_THESIS).J
    np.testing.assert_allclose(thesis_arm.kinematics(Q_THESIS).J, J7[:, [1, 2, 3, 5]])


def test_limits_from_urdf(thesis_arm):
    np.testing.assert_allclose(
        thesis_arm.upper_full, [2.96706, 2.0944, 2.96706, 2.0944, 2.96706, 2.0944, 3.05433]
    )
    np.testing.assert_allclose(thesis_arm.lower, -thesis_arm.upper)
    assert np.all(thesis_arm.velocity_limit > 1.0)


def test_custom_mount_rpy_xyz():
    m = Mount.from_rpy_xyz([0, 0, np.pi / 2], [1, 2, 3])
    arm = ArmModel(mount=m, active_joints=[2], q0=np.zeros(7))
    flat = ArmModel(mount=Mount.flat(), active_joints=[2], q0=np.zeros(7))
    Rz = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    np.testing.assert_allclose(
        arm.position(np.zeros(7)), Rz @ flat.position(np.zeros(7)) + [1, 2, 3], atol=1e-12
    )


def test_other_urdf_six_joint_arm(arm6):
    """Any URDF and end-effector frame can replace the iiwa: straight-up arm6 at q = 0."""
    p = arm6.position(np.zeros(6))
    # heights 0.15 + 0.4 + 0.35 + 0.1, lateral offsets 0.1 − 0.05 + 0.1 + 0.08
    np.testing.assert_allclose(p, [0.0, 0.23, 1.0], atol=1e-12)
    assert arm6.kinematics(np.zeros(6)).J.shape == (6, 6)


def test_urdf_mount_applies_to_frames_of_the_root():
    arm = ArmModel(mount=Mount.thesis_incline())
    fid = arm.model.getFrameId("iiwa_link_0")
    pin.framesForwardKinematics(arm.model, arm.data, np.zeros(7))
    np.testing.assert_allclose(arm.data.oMf[fid].translation, [0, 0, 0.1], atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"active_joints": [0, 2]}, "out of range"),
        ({"active_joints": [2, 8]}, "out of range"),
        ({"active_joints": [2, 2]}, "repeat"),
        ({"active_joints": [4, 2]}, "chain order"),
        ({"active_joints": []}, "at least one"),
        ({"ee_frame": "nope"}, "not in"),
        ({"urdf": DATA / "missing.urdf"}, "not found"),
        ({"q0": [0, 0]}, "q0 needs 7"),
    ],
)
def test_bad_model_requests_raise_model_error(kwargs, message):
    with pytest.raises(ModelError, match=message):
        ArmModel(**kwargs)


def test_broken_urdf_is_a_model_error(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'></robot>")
    with pytest.raises(ModelError):
        ArmModel(urdf=bad)


def test_default_urdf_ships_with_the_package():
    assert default_urdf_path().is_file()
