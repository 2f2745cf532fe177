"""The scenario's obstacles as Foxglove scene entities (run.mcap's and the live view's
``/scene``): a grey cube or cylinder each, in the world frame, named after it."""

from __future__ import annotations

import math

__all__ = ["obstacle_entities"]


def obstacle_entities(m, tables, stamp) -> list:
    """One ``SceneEntity`` per obstacle (``id`` ``obstacle/NAME``).

    Args:
        m: ``foxglove.messages``.
        tables: the scenario's ``obstacles`` (validated tables), or None.
        stamp: the entities' ``Timestamp``.

    Returns:
        The entities (none without obstacles).
    """
    from common.world.obstacles import obstacles_from

    out = []
    for ob in obstacles_from(tables or ()):
        yaw = ob.pose[2]
        x, y, z = ob.center
        pose = m.Pose(position=m.Vector3(x=x, y=y, z=z),
                      orientation=m.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2),
                                               w=math.cos(yaw / 2)))  # fmt: skip
        color = m.Color(r=0.6, g=0.6, b=0.6, a=0.9)
        if ob.shape == "box":
            sx, sy, sz = ob.size
            shapes = {"cubes": [m.CubePrimitive(pose=pose, size=m.Vector3(x=sx, y=sy, z=sz),
                                                color=color)]}  # fmt: skip
        else:
            d, h = 2.0 * ob.size[0], ob.size[1]
            shapes = {"cylinders": [m.CylinderPrimitive(
                pose=pose, size=m.Vector3(x=d, y=d, z=h), bottom_scale=1.0, top_scale=1.0,
                color=color)]}  # fmt: skip
        out.append(m.SceneEntity(timestamp=stamp, frame_id="world", id=f"obstacle/{ob.name}",
                                 **shapes))  # fmt: skip
    return out
