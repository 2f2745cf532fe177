"""The clearance between the robots and the obstacles, measured with coal (the collision
library Pinocchio ships): signed distances — negative when they overlap — between each
obstacle and the base's chassis (a box at the base's pose) and the arm's links
(capsules about the segments between its joint origins and the end effector).

The arm's capsules approximate its links (the packaged URDF has no collision geometry);
``ARM_RADIUS`` is the iiwa 14's link radius.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

__all__ = ["ARM_RADIUS", "Clearance"]

ARM_RADIUS = 0.07  # m: the iiwa 14's links as capsules of this radius


def _transform(coal, R, p):
    return coal.Transform3s(np.asarray(R, float), np.asarray(p, float))


def _rz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array(((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0)))


def _along_z(d: np.ndarray) -> np.ndarray:
    """A rotation taking the z axis onto the unit vector ``d``: Rodrigues' about
    ``z × d = (−d_y, d_x, 0)``, written out (this runs for every link at every sample).
    For ``d`` below the horizon it is the rotation onto ``−d`` composed with a half turn
    about x (Rodrigues' divides by ``1 + d_z``, which vanishes pointing straight down)."""
    x, y, z = float(d[0]), float(d[1]), float(d[2])
    if z < 0.0:
        return _along_z(-np.asarray(d, float)) @ np.diag((1.0, -1.0, -1.0))
    f = 1.0 / (1.0 + z)
    return np.array(((1.0 - f * x * x, -f * x * y, x),
                     (-f * x * y, 1.0 - f * y * y, y),
                     (-x, -y, 1.0 - f * (x * x + y * y))))  # fmt: skip


class Clearance:
    """Signed distances to ``obstacles`` (:class:`~common.world.obstacles.Obstacle`).

    Args:
        obstacles: the scenario's obstacles.
        chassis: the base chassis's half sizes ``(hx, hy, hz)`` (m).
        chassis_at: its centre in the base's frame ``(x, y, z)`` (m).
        arm_radius: the arm's capsules' radius (m).
    """

    def __init__(self, obstacles, chassis, chassis_at, arm_radius: float = ARM_RADIUS):
        import coal

        self.coal, self.obstacles = coal, tuple(obstacles)
        self.radius = float(arm_radius)
        self.chassis = coal.Box(*(2.0 * float(h) for h in chassis))
        self.chassis_at = np.asarray(chassis_at, float)
        self.chassis_half = np.asarray(chassis, float)
        self._capsules: dict = {}  # the arm's capsule of each length, made once
        self.shapes = []
        for ob in self.obstacles:
            if ob.shape == "box":
                shape = coal.Box(*ob.size)
            else:
                shape = coal.Cylinder(ob.size[0], ob.size[1])  # its axis along z
            self.shapes.append((shape, _transform(coal, _rz(ob.pose[2]), ob.center)))

    def _distance(self, shape, T, k: int) -> float:
        c = self.coal
        res = c.DistanceResult()
        c.distance(shape, T, self.shapes[k][0], self.shapes[k][1], c.DistanceRequest(), res)
        return float(res.min_distance)

    def base(self, pose) -> np.ndarray:
        """The chassis's signed distance to each obstacle at ``pose = (x, y, θ)`` (m)."""
        T = self.chassis_at_pose(pose)
        return np.array([self._distance(self.chassis, T, k) for k in range(len(self.shapes))])

    def capsules(self, points):
        """The arm's capsules ``(shape, transform)`` about the segments between
        consecutive ``points`` (its joint origins and end effector, world)."""
        pts = np.asarray(points, float)
        for a, b in itertools.pairwise(pts):
            d = b - a
            length = float(np.linalg.norm(d))
            if length < 1e-9:
                continue  # two origins at one point (the iiwa's co-located joints)
            key = round(length, 9)  # a link's length, the same at every posture
            cap = self._capsules.get(key)
            if cap is None:
                cap = self._capsules[key] = self.coal.Capsule(self.radius, length)
            yield cap, _transform(self.coal, _along_z(d / length), 0.5 * (a + b))

    def chassis_at_pose(self, pose):
        """The chassis box's transform at the base's ``pose = (x, y, θ)``."""
        x, y, th = (float(v) for v in pose)
        R = _rz(th)
        return _transform(self.coal, R, np.array((x, y, 0.0)) + R @ self.chassis_at)

    def robots(self, pose, points) -> float:
        """The signed distance between the base's chassis at ``pose`` and the arm's
        capsules about ``points`` (m)."""
        c, T = self.coal, self.chassis_at_pose(pose)
        best = math.inf
        for cap, Tc in self.capsules(points):
            res = c.DistanceResult()
            c.distance(self.chassis, T, cap, Tc, c.DistanceRequest(), res)
            best = min(best, float(res.min_distance))
        return best

    def arm(self, points) -> np.ndarray:
        """The arm's smallest signed distance to each obstacle (m): capsules of
        ``arm_radius`` about the segments between consecutive ``points`` (its joint
        origins and its end effector, in the world)."""
        out = np.full(len(self.shapes), np.inf)
        for cap, T in self.capsules(points):
            for k in range(len(self.shapes)):
                out[k] = min(out[k], self._distance(cap, T, k))
        return out
