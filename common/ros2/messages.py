"""The ROS 2 messages of a run, built from numbers by one set of functions for both ends:
live ``rclpy`` messages (:data:`RCLPY`) and ``rosbags`` messages for a rosbag2 folder
(:func:`rosbags_types`) — the field names are the standard definitions', so the same
arguments give the same message and the same CDR bytes.

Conventions: a stamp is integer nanoseconds; the base's pose ``(x, y, θ)`` is planar
(z = 0, a yaw quaternion); its twist is in its own frame (``linear.x = v``,
``angular.z = ω``, and ``linear.y`` for a base that moves sideways), as
``diff_drive_controller`` and a mecanum drive's controller publish and read them.
"""

from __future__ import annotations

import importlib
import math
from array import array

import numpy as np

__all__ = [
    "RCLPY",
    "Types",
    "compose",
    "float64_array",
    "joint_positions",
    "joint_state",
    "odometry",
    "planar_pose",
    "point_stamped",
    "relative",
    "rosbags_types",
    "string",
    "tf_message",
    "transform_stamped",
    "twist",
    "twist_stamped",
    "twist_type",
    "yaw_quaternion",
]


class Types:
    """Message classes by their full name (``sensor_msgs/msg/JointState``) and how a
    ``float64[]`` field takes its values."""

    def __init__(self, lookup, vec):
        self._lookup, self.vec, self._cache = lookup, vec, {}

    def __getitem__(self, name: str):
        cls = self._cache.get(name)
        if cls is None:
            cls = self._cache[name] = self._lookup(name)
        return cls


def _rclpy_class(name: str):
    pkg, kind, cls = name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), cls)


RCLPY = Types(_rclpy_class, lambda a: array("d", np.asarray(a, float).ravel().tolist()))
"""The live messages' classes (imported on first use)."""


def rosbags_types(store=None) -> Types:
    """The classes of a ``rosbags`` type store (default: the newest ROS 2 distribution
    it knows), for writing a rosbag2 folder."""
    from rosbags.typesys import Stores, get_typestore

    typestore = store or get_typestore(Stores.LATEST)
    types = Types(lambda name: typestore.types[name], lambda a: np.asarray(a, float).ravel())
    types.store = typestore
    return types


def _time(T: Types, ns: int):
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)


def _header(T: Types, ns: int, frame: str):
    return T["std_msgs/msg/Header"](stamp=_time(T, ns), frame_id=frame)


def _vector3(T: Types, x: float, y: float, z: float):
    return T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def _quaternion(T: Types, xyzw):
    x, y, z, w = (float(c) for c in xyzw)
    return T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)


def yaw_quaternion(theta: float) -> tuple[float, float, float, float]:
    """The unit quaternion ``(x, y, z, w)`` of a rotation by ``theta`` about z."""
    return 0.0, 0.0, math.sin(theta / 2.0), math.cos(theta / 2.0)


def joint_state(T: Types, ns: int, names, q, qdot):
    """``sensor_msgs/msg/JointState``: ``names``' positions ``q`` (rad) and velocities
    ``qdot`` (rad/s); no efforts."""
    return T["sensor_msgs/msg/JointState"](
        header=_header(T, ns, ""),
        name=list(names),
        position=T.vec(q),
        velocity=T.vec(qdot),
        effort=T.vec([]),
    )


def odometry(T: Types, ns: int, frame: str, child: str, pose, v: float, w: float,
             vy: float = 0.0):  # fmt: skip
    """``nav_msgs/msg/Odometry`` of a planar pose ``(x, y, θ)`` in ``frame`` and the
    twist ``(v, ω)`` in ``child`` (covariances zero: not estimated)."""
    x, y, theta = (float(c) for c in pose)
    pose_msg = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
        orientation=_quaternion(T, yaw_quaternion(theta)),
    )
    return T["nav_msgs/msg/Odometry"](
        header=_header(T, ns, frame),
        child_frame_id=child,
        pose=T["geometry_msgs/msg/PoseWithCovariance"](
            pose=pose_msg, covariance=T.vec(np.zeros(36))
        ),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=twist(T, v, w, vy), covariance=T.vec(np.zeros(36))
        ),
    )


def twist_type(stamped: bool) -> str:
    """The full name of the base's command type: TwistStamped or Twist."""
    return "geometry_msgs/msg/TwistStamped" if stamped else "geometry_msgs/msg/Twist"


def twist(T: Types, v: float, w: float, vy: float = 0.0):
    """``geometry_msgs/msg/Twist``: ``linear.x = v`` (m/s), ``linear.y = vy`` (m/s, an
    omnidirectional base's sideways speed), ``angular.z = ω`` (rad/s)."""
    return T["geometry_msgs/msg/Twist"](
        linear=_vector3(T, v, vy, 0.0), angular=_vector3(T, 0.0, 0.0, w)
    )


def twist_stamped(T: Types, ns: int, frame: str, v: float, w: float, vy: float = 0.0):
    """``geometry_msgs/msg/TwistStamped`` of :func:`twist`."""
    return T["geometry_msgs/msg/TwistStamped"](
        header=_header(T, ns, frame), twist=twist(T, v, w, vy)
    )


def float64_array(T: Types, data):
    """``std_msgs/msg/Float64MultiArray`` with an empty layout (as ros2_control's
    forward command controllers read it: ``data`` only)."""
    layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    return T["std_msgs/msg/Float64MultiArray"](layout=layout, data=T.vec(data))


def string(T: Types, text: str):
    """``std_msgs/msg/String``."""
    return T["std_msgs/msg/String"](data=text)


def transform_stamped(T: Types, ns: int, parent: str, child: str, xyz, xyzw):
    """``geometry_msgs/msg/TransformStamped``: ``child``'s frame in ``parent``'s."""
    tf = T["geometry_msgs/msg/Transform"](
        translation=_vector3(T, *xyz), rotation=_quaternion(T, xyzw)
    )
    return T["geometry_msgs/msg/TransformStamped"](
        header=_header(T, ns, parent), child_frame_id=child, transform=tf
    )


def tf_message(T: Types, transforms):
    """``tf2_msgs/msg/TFMessage`` of :func:`transform_stamped` messages."""
    return T["tf2_msgs/msg/TFMessage"](transforms=list(transforms))


def point_stamped(T: Types, ns: int, frame: str, p):
    """``geometry_msgs/msg/PointStamped``."""
    point = T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2]))
    return T["geometry_msgs/msg/PointStamped"](header=_header(T, ns, frame), point=point)


# ----------------------------------------------------------------- reading back
def joint_positions(msg, index: dict) -> tuple[np.ndarray, np.ndarray] | None:
    """The positions of a JointState in the arm's order, and which joints it held:
    ``index`` maps the robot's joint names to the URDF's positions. None when it names
    none of them (another robot's joints on a shared topic)."""
    n = len(index)
    q = np.full(n, np.nan)
    names, position = msg.name, msg.position
    if len(position) != len(names):
        return None
    for name, value in zip(names, position, strict=True):
        i = index.get(name)
        if i is not None:
            q[i] = value
    seen = np.isfinite(q)
    return (q, seen) if seen.any() else None


def compose(origin, pose) -> tuple[float, float, float]:
    """``pose`` (x, y, θ) given in the frame at ``origin`` (x, y, θ), in the outer frame."""
    ox, oy, oth = (float(c) for c in origin)
    x, y, th = (float(c) for c in pose)
    c, s = math.cos(oth), math.sin(oth)
    return ox + c * x - s * y, oy + s * x + c * y, oth + th


def relative(origin, pose) -> tuple[float, float, float]:
    """``pose`` (x, y, θ) of the outer frame, in the frame at ``origin``: the inverse of
    :func:`compose`."""
    ox, oy, oth = (float(c) for c in origin)
    x, y, th = (float(c) for c in pose)
    c, s = math.cos(oth), math.sin(oth)
    dx, dy = x - ox, y - oy
    return c * dx + s * dy, -s * dx + c * dy, th - oth


def planar_pose(msg) -> tuple[float, float, float]:
    """``(x, y, θ)`` of an Odometry message's pose (θ: the yaw of its quaternion)."""
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    theta = math.atan2(2.0 * (o.w * o.z + o.x * o.y), 1.0 - 2.0 * (o.y * o.y + o.z * o.z))
    return float(p.x), float(p.y), theta
