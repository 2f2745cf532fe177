"""The arm's collision geometry, read from its URDF by Pinocchio (``pin.buildGeomFromUrdf``,
``<collision>`` elements) and placed at a posture with ``pin.updateGeometryPlacements``;
the shapes are coal's, so a distance to an obstacle or to the base's body is one
``coal.distance`` per pair.

The packaged iiwa 14's collision geometry is each link a capsule of 7 cm about the segment
between its joint origin and the next, written as a cylinder and spheres (URDF has no
capsule). A user's URDF brings its own; one without any ``<collision>`` is refused.
"""

from __future__ import annotations

import itertools

import numpy as np

from common.core.errors import ModelError

__all__ = ["ArmGeometry", "NoCollisionGeometryError", "signed_distance"]

# a pair is skipped when its bounding spheres are farther apart than the closest pair
# found by more than this: coal's distance of shapes touching their spheres may differ from
# the spheres' in the last digits, and skipping must never change the answer
_SLACK = 1e-6


def signed_distance(coal, a, Ta, b, Tb, result=None) -> float:
    """coal's signed distance between shape ``a`` at ``Ta`` and ``b`` at ``Tb`` (m,
    negative: they overlap); ``result`` keeps its witness points and normal."""
    res = coal.DistanceResult() if result is None else result
    coal.distance(a, Ta, b, Tb, coal.DistanceRequest(), res)
    return float(res.min_distance)


class NoCollisionGeometryError(ModelError):
    """The arm's URDF has no ``<collision>`` element."""


class ArmGeometry:
    """The collision objects of ``arm`` (:class:`~common.arm.model.ArmModel`, mount applied).

    Attributes:
        shapes: each object's coal shape.
        joints: each object's parent joint (0: the world, 1…nq: the URDF's joints).
        moving: the objects a joint moves (attached at or after the first active joint).
        pedestal: the others (the mount and the frozen joints before the first active one).
        pairs: the pairs whose distance is the arm's own clearance: links three joints
            apart or more, apart with the arm stretched out (q = 0), not both on the
            pedestal. Adjacent links share an end; links two apart turn about the one joint
            between them, whose limits keep the real arm's apart but not the fatter
            capsules (the iiwa's wrist, links 5 and 7 across its 81 mm link 6) — the pairs
            a MoveIt SRDF disables as "adjacent" and "default".
        bound: each object's bounding-sphere radius about its placement (m).
    """

    def __init__(self, arm):
        import coal
        import pinocchio as pin

        self.pin, self.coal, self.arm = pin, coal, arm
        try:
            g = pin.buildGeomFromUrdf(arm.model, str(arm.urdf_path), pin.COLLISION)
        except Exception as exc:  # pinocchio raises plain ValueError/RuntimeError
            where = arm.urdf_path
            raise ModelError(f"cannot read the collision geometry of {where}: {exc}") from exc
        if g.ngeoms == 0:
            raise NoCollisionGeometryError(
                f"{arm.urdf_path.name} has no <collision> geometry: the clearances to obstacles "
                "and between the robots need it"
            )
        self.model, self.data = g, g.createData()
        self._last = None  # (q's bytes, its transforms): place()'s last answer
        # each object's link (the frame it hangs from: the URDF's link name)
        self.links = [arm.model.frames[o.parentFrame].name for o in g.geometryObjects]
        self.shapes = [o.geometry for o in g.geometryObjects]
        self.joints = np.array([o.parentJoint for o in g.geometryObjects], int)
        first = int(arm.idx[0]) + 1  # the first active joint (1-based: pinocchio's index)
        self.moving = [k for k, j in enumerate(self.joints) if j >= first]
        self.pedestal = [k for k, j in enumerate(self.joints) if j < first]
        for s in self.shapes:
            s.computeLocalAABB()
        # about the placement, not the box's centre: a mesh's may lie off its origin
        self.bound = np.array([float(np.linalg.norm(s.aabb_center)) + float(s.aabb_radius)
                               for s in self.shapes])  # fmt: skip
        stretched = self.place(np.zeros(arm.nq))
        self.pairs = [
            (a, b)
            for a, b in itertools.combinations(range(g.ngeoms), 2)
            if abs(int(self.joints[a]) - int(self.joints[b])) >= 3
            and (a in self.moving or b in self.moving)
            and self.distance(a, stretched[a], self.shapes[b], stretched[b]) > 0.0
        ]
        self._pair_index = np.array(self.pairs, int).reshape(-1, 2).T

    def _placed(self, q) -> list:
        """Pinocchio's placements (``oMg``) of every object at full ``q``."""
        self.pin.updateGeometryPlacements(
            self.arm.model, self.arm.data, self.model, self.data, np.asarray(q, float)
        )
        return self.data.oMg

    def place(self, q) -> list:
        """Every object's world transform (coal ``Transform3s``) at full ``q`` (the last
        call's kept: a clearance asks the arm's and the base's distances at one ``q``)."""
        key = np.asarray(q, float).tobytes()
        last = self._last
        if last is not None and last[0] == key:
            return last[1]
        T = self.coal.Transform3s
        Ts = [T(M.rotation, M.translation) for M in self._placed(q)]
        self._last = (key, Ts)
        return Ts

    def jacobians(self, q) -> None:
        """The joints' Jacobians at full ``q`` on the arm model's data, for
        :meth:`point_jacobian` (and its forward kinematics)."""
        self.pin.computeJointJacobians(self.arm.model, self.arm.data, np.asarray(q, float))

    def point_jacobian(self, k: int, w) -> np.ndarray:
        """The velocity Jacobian (3 × n, active joints) of the point ``w`` (world) of
        object ``k`` — after :meth:`jacobians` at the same ``q``; zero on the pedestal."""
        arm, pin = self.arm, self.pin
        j = int(self.joints[k])
        if j < int(arm.idx[0]) + 1:
            return np.zeros((3, arm.n))
        Jj = pin.getJointJacobian(arm.model, arm.data, j, pin.LOCAL_WORLD_ALIGNED)
        r = np.asarray(w, float) - arm.data.oMi[j].translation
        return Jj[:3, arm.idx] - np.cross(r, Jj[3:, arm.idx].T).T  # v(w) = v_j + ω × r

    def centres(self, q) -> np.ndarray:
        """Every object's placement (the centre of its bounding sphere) at ``q`` (k × 3)."""
        return np.array([M.translation for M in self._placed(q)])

    def distance(self, k: int, T, shape, Ts, result=None) -> float:
        """The signed distance of object ``k`` at ``T`` to ``shape`` at ``Ts`` (m)."""
        return signed_distance(self.coal, self.shapes[k], T, shape, Ts, result)

    def self_clearance(self, q) -> tuple[float, tuple[str, str] | None]:
        """The arm's smallest distance between its own links at ``q`` (m, negative: they
        overlap) and the two links' names (``inf``, None without a pair; of pairs equally
        close, the first of :attr:`pairs`). coal is asked pair by pair in the order of
        their bounding spheres' distance, until no pair's can beat the closest found."""
        Ts = self.place(q)
        if not self.pairs:
            return np.inf, None
        a, b = self._pair_index
        c = np.array([T.getTranslation() for T in Ts])
        lower = np.linalg.norm(c[a] - c[b], axis=1) - self.bound[a] - self.bound[b]
        best, first = np.inf, None
        for j in np.argsort(lower, kind="stable").tolist():
            if lower[j] > best + _SLACK:
                break  # this pair and every later one are farther apart
            i, k = self.pairs[j]
            d = self.distance(i, Ts[i], self.shapes[k], Ts[k])
            if d < best or (d == best and j < first):
                best, first = d, j
        i, k = self.pairs[first]
        return best, (self.links[i], self.links[k])
