"""The clearance between the robots and the obstacles, measured with coal (the collision
library Pinocchio ships): signed distances — negative when they overlap — between each
obstacle, the base's chassis (a box at the base's pose) and the arm's collision geometry
from its URDF (:class:`~common.world.arm_geometry.ArmGeometry`, placed by Pinocchio).
"""

from __future__ import annotations

import math

import numpy as np

from common.world.arm_geometry import ArmGeometry, signed_distance

__all__ = ["Clearance"]


def _transform(coal, R, p):
    return coal.Transform3s(np.asarray(R, float), np.asarray(p, float))


# a bounding spheres' gap must exceed the margin by this much before coal's distance is
# skipped: coal's answer for a shape touching its sphere (a sphere, a box's corner) may
# differ from the gap in the last digits, and the two ways must agree
_SLACK = 1e-6


def _sphere(shape, T) -> tuple[tuple, float]:
    """The bounding sphere (world centre, radius) of coal ``shape`` at transform ``T``."""
    shape.computeLocalAABB()
    return tuple(T.transform(np.asarray(shape.aabb_center, float))), float(shape.aabb_radius)


def _rz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array(((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0)))


class Clearance:
    """Signed distances to ``obstacles`` (:class:`~common.world.obstacles.Obstacle`).

    Args:
        obstacles: the scenario's obstacles.
        chassis: the base chassis's half sizes ``(hx, hy, hz)`` (m).
        chassis_at: its centre in the base's frame ``(x, y, z)`` (m).
        arm: the :class:`~common.arm.model.ArmModel` whose URDF's collision geometry the
            arm's distances use (None: only the base's are asked).
    """

    def __init__(self, obstacles, chassis, chassis_at, arm=None):
        import coal

        self.coal, self.obstacles = coal, tuple(obstacles)
        self.chassis = coal.Box(*(2.0 * float(h) for h in chassis))
        self.chassis_at = np.asarray(chassis_at, float)
        self.chassis_half = np.asarray(chassis, float)
        # the disc the body sweeps turning in place about the base's origin (a cylinder of
        # the body's height): wherever the base meets the arm, it may arrive heading any way
        hx, hy, hz = self.chassis_half
        ax, ay = float(self.chassis_at[0]), float(self.chassis_at[1])
        self.turning_radius = max(math.hypot(ax + sx * hx, ay + sy * hy)
                                  for sx in (-1, 1) for sy in (-1, 1))  # fmt: skip
        self.turning = coal.Cylinder(self.turning_radius, 2.0 * float(hz))
        self.geometry = None
        self._pedestal = None  # the pedestal's transforms (they never move): attach
        if arm is not None:
            self.attach(arm)
        self.shapes = []
        for ob in self.obstacles:
            if ob.shape == "box":
                shape = coal.Box(*ob.size)
            else:
                shape = coal.Cylinder(ob.size[0], ob.size[1])  # its axis along z
            self.shapes.append((shape, _transform(coal, _rz(ob.pose[2]), ob.center)))
        # bounding spheres (centre, radius) for at_least: the obstacles', and the chassis's
        # centre in the base's frame and radius
        self._spheres = [_sphere(shape, T) for shape, T in self.shapes]
        self.chassis.computeLocalAABB()
        self._chassis_sphere = (self.chassis_at + np.asarray(self.chassis.aabb_center, float),
                                float(self.chassis.aabb_radius))  # fmt: skip

    def attach(self, arm) -> Clearance:
        """Measure ``arm``'s collision geometry (read once per arm model), its pedestal
        placed here once: it never moves, and a route's search on a worker thread then
        never moves the arm model's data under the control thread."""
        if self.geometry is None or self.geometry.arm is not arm:
            g = ArmGeometry(arm)
            Ts = g.place(arm.q0)
            self.geometry, self._pedestal = g, [(k, Ts[k]) for k in g.pedestal]
            self._pedestal_placed = [(g.shapes[k], Tk) for k, Tk in self._pedestal]
            self._pedestal_spheres = [_sphere(shape, Tk) for shape, Tk in self._pedestal_placed]
        return self

    def base_at_least(self, pose, margin: float, pedestal_own: float | None = None) -> bool:
        """Whether the chassis at ``pose = (x, y, θ)`` keeps ``margin`` from every obstacle
        (and, ``pedestal_own`` given, whether each of the pedestal's distances plus
        ``pedestal_own`` is ``>= margin``) — the answer of ``min(self.base(pose)) >=
        margin`` (and ``self.pedestal(pose) + pedestal_own >= margin``), without coal's
        distance of what the two bounding spheres already keep farther apart than asked (a
        path search asks it of thousands of poses, most far from everything)."""
        x, y, th = (float(v) for v in pose)
        c, s = math.cos(th), math.sin(th)
        (ax, ay, az), r = self._chassis_sphere
        centre = (x + c * ax - s * ay, y + s * ax + c * ay, az)
        T = None
        # (what is added, the spheres, the shapes, whether coal is asked chassis first: in
        # the order base() and pedestal() ask it, whose answers are not symmetric in the
        # last digits)
        asked = [(0.0, self._spheres, self.shapes, True)]
        if pedestal_own is not None and self._pedestal:
            asked.append((pedestal_own, self._pedestal_spheres, self._pedestal_placed, False))
        for own, spheres, shapes, chassis_first in asked:
            for (o, ro), (shape, To) in zip(spheres, shapes, strict=True):
                if math.dist(centre, o) - r - ro + own >= margin + _SLACK:
                    continue  # farther apart than asked, whatever the shapes inside
                if T is None:
                    T = self.chassis_at_pose(pose)
                pair = (
                    (self.chassis, T, shape, To) if chassis_first else (shape, To, self.chassis, T)
                )
                if signed_distance(self.coal, *pair) + own < margin:
                    return False
        return True

    def _distance(self, shape, T, k: int) -> float:
        return signed_distance(self.coal, shape, T, *self.shapes[k])

    def base(self, pose) -> np.ndarray:
        """The chassis's signed distance to each obstacle at ``pose = (x, y, θ)`` (m)."""
        T = self.chassis_at_pose(pose)
        return np.array([self._distance(self.chassis, T, k) for k in range(len(self.shapes))])

    def chassis_at_pose(self, pose):
        """The chassis box's transform at the base's ``pose = (x, y, θ)``."""
        x, y, th = (float(v) for v in pose)
        R = _rz(th)
        return _transform(self.coal, R, np.array((x, y, 0.0)) + R @ self.chassis_at)

    def turning_at(self, x: float, y: float):
        """The transform of :attr:`turning` (the disc the body sweeps) at the base's
        position ``(x, y)``."""
        at = np.array((float(x), float(y), float(self.chassis_at[2])))
        return _transform(self.coal, np.eye(3), at)

    def robots(self, pose, q) -> float:
        """The signed distance between the base's chassis at ``pose`` and the arm's
        collision geometry at full ``q`` (m)."""
        g, T = self.geometry, self.chassis_at_pose(pose)
        Ts = g.place(q)
        return min(g.distance(k, Ts[k], self.chassis, T) for k in range(len(Ts)))

    def pedestal(self, pose) -> float:
        """The signed distance between the base's chassis at ``pose`` and the arm's
        pedestal (its objects before the first active joint, at ``q0``: they never move)."""
        g, T = self.geometry, self.chassis_at_pose(pose)
        ds = [g.distance(k, Tk, self.chassis, T) for k, Tk in self._pedestal]
        return min(ds, default=math.inf)

    def arm(self, q) -> np.ndarray:
        """The arm's smallest signed distance to each obstacle at full ``q`` (m)."""
        g = self.geometry
        Ts = g.place(q)
        out = np.full(len(self.shapes), np.inf)
        for k in range(len(Ts)):
            for i, (shape, To) in enumerate(self.shapes):
                out[i] = min(out[i], g.distance(k, Ts[k], shape, To))
        return out
