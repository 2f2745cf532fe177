"""MuJoCo's conversions, shared by the scene, the physics plant and the cameras."""

from __future__ import annotations

import numpy as np

__all__ = ["quat_of"]


def quat_of(R) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of the rotation matrix ``R``, as MuJoCo computes
    it (``mju_mat2Quat``)."""
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(R, float).reshape(9))
    return q
