"""The arm model: a URDF loaded with Pinocchio, mounted on a (possibly inclined) base,
with a chosen subset of active joints.

All quantities are expressed in the world frame. The geometric Jacobian of the
end-effector point has rows ``[linear; angular]`` (Pinocchio ``LOCAL_WORLD_ALIGNED``),
which is MATLAB's ``geometricJacobian`` with its two row blocks swapped.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from common.core.errors import ModelError

__all__ = [
    "DEFAULT_EE_FRAME",
    "ArmModel",
    "Kinematics",
    "Mount",
    "default_urdf_path",
    "mount_of",
]

DEFAULT_EE_FRAME = "iiwa_link_ee_kuka"


def default_urdf_path() -> Path:
    """Path of the iiwa 14 URDF shipped with the package."""
    return Path(str(resources.files("common") / "data" / "urdf" / "iiwa14.urdf"))


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@dataclass(frozen=True)
class Mount:
    """Placement of the arm's base frame in the world.

    Attributes
    ----------
    rotation : (3, 3) array
        Orientation of the arm base in the world frame.
    translation : (3,) array, metres
        Position of the arm base in the world frame.
    name : str
        How the mount was specified (for reports).
    """

    rotation: np.ndarray
    translation: np.ndarray
    name: str = "custom"

    @classmethod
    def thesis_incline(cls) -> Mount:
        """The thesis's inclined ground (4.4): ``Ru = Rz(0.7)·Ry(0.7)``, z + 0.1 m."""
        return cls(_rz(0.7) @ _ry(0.7), np.array([0.0, 0.0, 0.1]), "thesis-incline")

    @classmethod
    def flat(cls) -> Mount:
        """Flat ground: identity rotation, no translation."""
        return cls(np.eye(3), np.zeros(3), "flat")

    @classmethod
    def from_rpy_xyz(cls, rpy, xyz) -> Mount:
        """A mount from roll-pitch-yaw angles (rad, URDF convention) and a position (m)."""
        rpy = np.asarray(rpy, dtype=float)
        xyz = np.asarray(xyz, dtype=float)
        if rpy.shape != (3,) or xyz.shape != (3,):
            raise ModelError("a mount needs rpy and xyz of 3 numbers each")
        return cls(pin.rpy.rpyToMatrix(*rpy), xyz, "custom")

    def se3(self) -> pin.SE3:
        return pin.SE3(np.asarray(self.rotation, float), np.asarray(self.translation, float))


class Kinematics(NamedTuple):
    """End-effector quantities at one configuration, all in the world frame.

    ``J`` is 6 × n (n active joints), rows ``[vx, vy, vz, wx, wy, wz]``.
    """

    p: np.ndarray
    R: np.ndarray
    J: np.ndarray


class ArmModel:
    """A serial arm with some joints active and the others frozen.

    Args:
        urdf (path, optional): URDF file; the packaged iiwa 14 by default.
        ee_frame (str): Name of the end-effector frame in the URDF.
        mount (Mount, optional): Placement of the arm base in the world; flat by default.
        active_joints (sequence of int): 1-based indices of the joints that move (the
            others stay at ``q0``).
        q0 (sequence of float, optional): Full initial configuration (rad); zeros by
            default. Frozen joints keep these values.

    Configurations passed to the methods are always *full* (``nq`` values); the
    Jacobians have one column per *active* joint.
    """

    def __init__(
        self,
        urdf: str | Path | None = None,
        ee_frame: str = DEFAULT_EE_FRAME,
        mount: Mount | None = None,
        active_joints=(2, 3, 4, 6),
        q0=None,
    ):
        path = Path(urdf) if urdf is not None else default_urdf_path()
        if not path.is_file():
            raise ModelError(f"URDF file not found: {path}")
        try:
            model = pin.buildModelFromUrdf(str(path))
        except Exception as exc:  # pinocchio raises plain ValueError/RuntimeError
            raise ModelError(f"cannot load URDF {path}: {exc}") from exc
        if model.nq != model.nv:
            raise ModelError("only arms with revolute/prismatic joints (nq == nv) are supported")
        if not model.existFrame(ee_frame):
            raise ModelError(f"frame {ee_frame!r} not in {path.name}")
        self.urdf_path = path
        self.ee_frame = ee_frame
        self.mount = mount if mount is not None else Mount.flat()
        self._apply_mount(model, self.mount.se3())
        self.model = model
        self.data = model.createData()
        self.frame_id = model.getFrameId(ee_frame)
        self.nq = model.nq
        # the URDF's movable joints in chain order (the configuration's order)
        self.joint_names = [model.names[j] for j in range(1, model.njoints)]

        active = [int(j) for j in active_joints]
        if not active:
            raise ModelError("at least one joint must be active")
        if len(set(active)) != len(active):
            raise ModelError(f"active joints repeat an index: {active}")
        bad = [j for j in active if not 1 <= j <= self.nq]
        if bad:
            raise ModelError(f"active joint index out of range 1..{self.nq}: {bad}")
        self.active_joints = tuple(active)
        self.idx = np.array(sorted(j - 1 for j in active), dtype=int)
        if list(self.idx + 1) != active:
            raise ModelError(f"active joints must be listed in chain order: {active}")
        self.n = len(self.idx)

        if q0 is None:
            q0 = np.zeros(self.nq)
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (self.nq,):
            raise ModelError(f"q0 needs {self.nq} values, got {q0.size}")
        self.q0 = q0.copy()

        self.lower_full = model.lowerPositionLimit.copy()
        self.upper_full = model.upperPositionLimit.copy()
        self.lower = self.lower_full[self.idx]
        self.upper = self.upper_full[self.idx]
        self.velocity_limit = model.velocityLimit[self.idx].copy()

    @staticmethod
    def _apply_mount(model: pin.Model, M: pin.SE3) -> None:
        for j in range(1, model.njoints):
            if model.parents[j] == 0:
                model.jointPlacements[j] = M * model.jointPlacements[j]
        for i in range(1, len(model.frames)):
            f = model.frames[i]
            if f.parentJoint == 0:
                f.placement = M * f.placement
                model.frames[i] = f

    # ------------------------------------------------------------------ helpers
    def full(self, qa, base=None) -> np.ndarray:
        """Full configuration from the active joints' values (frozen ones from ``base``
        or ``q0``)."""
        q = (self.q0 if base is None else np.asarray(base, float)).copy()
        q[self.idx] = qa
        return q

    def active(self, q) -> np.ndarray:
        """The active joints' values of a full configuration."""
        return np.asarray(q, float)[self.idx]

    # ------------------------------------------------------------ kinematics
    def kinematics(self, q) -> Kinematics:
        """End-effector position, rotation and active-joint Jacobian at full ``q``."""
        J = pin.computeFrameJacobian(
            self.model, self.data, q, self.frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        M = self.data.oMf[self.frame_id]
        return Kinematics(M.translation.copy(), M.rotation.copy(), J.take(self.idx, axis=1))

    def position(self, q) -> np.ndarray:
        """End-effector position only (cheaper than :meth:`kinematics`)."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.frame_id].translation.copy()

    def joint_points(self, q) -> tuple[np.ndarray, np.ndarray]:
        """World positions of every joint origin (nq × 3) and their position
        Jacobians with respect to the active joints (nq × 3 × n)."""
        pin.computeJointJacobians(self.model, self.data, q)
        pts = np.empty((self.nq, 3))
        jac = np.empty((self.nq, 3, self.n))
        for j in range(1, self.model.njoints):
            pts[j - 1] = self.data.oMi[j].translation
            Jj = pin.getJointJacobian(self.model, self.data, j, pin.LOCAL_WORLD_ALIGNED)
            jac[j - 1] = Jj[:3, self.idx]
        return pts, jac

    def joint_origins(self, q) -> np.ndarray:
        """World positions of every joint origin (nq × 3): :meth:`joint_points` without
        the Jacobians."""
        pin.forwardKinematics(self.model, self.data, q)
        return np.array([self.data.oMi[j].translation for j in range(1, self.model.njoints)])

    def all_joint_frames(self, q) -> list[np.ndarray]:
        """4×4 world transforms of the mount and of every joint, then the end effector
        (for drawing)."""
        pin.framesForwardKinematics(self.model, self.data, q)
        out = [self.mount.se3().homogeneous]
        out += [self.data.oMi[j].homogeneous for j in range(1, self.model.njoints)]
        out.append(self.data.oMf[self.frame_id].homogeneous)
        return out

    def jacobian_derivative(self, J: np.ndarray) -> np.ndarray:
        """∂J/∂q_k for every active joint k, from the Jacobian alone.

        For a serial chain, with column i = ``[ω_i × (p − o_i); ω_i]``:
        ``∂J_i/∂q_k = [ω_k × Jv_i; ω_k × ω_i]`` when joint k precedes (or is) joint i,
        and ``[ω_i × Jv_k; 0]`` when it follows. Returns an (n, 6, n) array
        ``dJ[k] = ∂J/∂q_k``. Exact; checked against finite differences and
        Pinocchio's kinematic Hessian in the tests.
        """
        Jv = J[:3].T  # (n, 3)
        w = J[3:].T
        n = J.shape[1]
        wk = w[:, None, :]
        before = np.cross(wk, Jv[None, :, :])  # [k, i] = w_k × Jv_i
        ang = np.cross(wk, w[None, :, :])  # [k, i] = w_k × w_i
        after = np.cross(w[None, :, :], Jv[:, None, :])  # [k, i] = w_i × Jv_k
        k_le_i = (np.arange(n)[:, None] <= np.arange(n)[None, :])[:, :, None]
        dv = np.where(k_le_i, before, after)
        dw = np.where(k_le_i, ang, 0.0)
        dJ = np.concatenate([dv, dw], axis=2)  # (k, i, 6)
        return np.ascontiguousarray(dJ.transpose(0, 2, 1))


def mount_of(value) -> Mount:
    """The arm's mount of a scenario's ``arm.mount``.

    Args:
        value: ``"thesis-incline"``, ``"flat"`` or ``{"rpy": [rad × 3], "xyz": [m × 3]}``.

    Returns:
        The :class:`~common.arm.model.Mount` (the base frame in the world).
    """
    if value == "thesis-incline":
        return Mount.thesis_incline()
    if value == "flat":
        return Mount.flat()
    return Mount.from_rpy_xyz(value["rpy"], value["xyz"])
