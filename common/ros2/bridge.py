"""A run live on ROS 2 (``rendezvous run --ros2 [NS]``, ``rendezvous ros2 bridge``): what
rviz2, Foxglove and ``ros2 bag record`` read, published as each tick is recorded (or, for
the bridge, heard from the pair's Zenoh keys).

Topics (``NS`` = the namespace, default ``rendezvous``; stamps: the wall clock now):

================================ ==================================== ==========================
topic                            type                                 what
================================ ==================================== ==========================
``/NS/joint_states``             sensor_msgs/msg/JointState           the arm's 7 joints: q, q̇
``/NS/robot_description``        std_msgs/msg/String                  the URDF (transient local)
``/NS/odom``                     nav_msgs/msg/Odometry                the base in the world
``/NS/arm/commands``             std_msgs/msg/Float64MultiArray       q̇ commanded, 7 joints
``/NS/cmd_vel``                  geometry_msgs/msg/Twist              (v, ω) commanded
``/NS/meeting_point``            geometry_msgs/msg/PointStamped       at the switch (latched)
``/NS/meeting_point_marker``     visualization_msgs/msg/Marker        a sphere there (latched)
``/NS/obstacles``                visualization_msgs/msg/MarkerArray   the scenario's obstacles:
                                                                      a cube or cylinder each,
                                                                      world frame (latched)
``/tf``                          tf2_msgs/msg/TFMessage               world → arm_mount → every
                                                                      link; world → base_link
================================ ==================================== ==========================

``/tf`` needs ``tf2_msgs``, which PyPI's ROS 2 wheels lack: it is published where a ROS 2
install provides it (the links' transforms from the arm model the controllers use, so rviz2
draws the robot from ``robot_description`` and ``/tf`` alone); with the wheels only, run
``robot_state_publisher`` on ``/NS/joint_states`` and ``/NS/robot_description``
(docs/ros2.md). The rosbag2 export always holds ``/tf`` (rosbags carries the definition).
"""

from __future__ import annotations

import os
import time

import numpy as np

from common.io.recording import ARM_ROOT, ArmFrames, Row, row
from common.ros2 import messages as m
from common.ros2.node import OwnNode
from common.ros2.settings import Ros2Settings, check_name

__all__ = ["Ros2Bridge", "arm_transforms"]


def arm_transforms(T, frames: ArmFrames, ns: int, q, base, world: str, base_frame: str,
                   arm=None):  # fmt: skip
    """The ``/tf`` transforms of one tick: world → arm_mount → every URDF link (at full
    configuration ``q``; or ``arm``, this tick's (parent, child, xyz, quaternion) computed
    for a whole run by :meth:`~common.io.recording.ArmFrames.all_transforms`) and world →
    the base (planar pose ``base``), stamped ``ns``."""
    from common.io.recording import quat_xyzw

    if arm is None:
        arm = [(a, b, xyz, quat_xyzw(R)) for a, b, xyz, R in frames.transforms(q)]
    out = []
    for parent, child, xyz, xyzw in arm:
        parent = world if child == ARM_ROOT else parent
        out.append(m.transform_stamped(T, ns, parent, child, xyz, xyzw))
    x, y, theta = (float(c) for c in base)
    out.append(m.transform_stamped(T, ns, world, base_frame, (x, y, 0.0),
                                   m.yaw_quaternion(theta)))  # fmt: skip
    return out


class Ros2Bridge:
    """Publish rows of a run on ROS 2 under ``namespace``: :meth:`publish` one
    :class:`~common.io.recording.Row`, or :meth:`listener` as a recorder's."""

    def __init__(self, sc, arm, namespace: str = "rendezvous"):
        from geometry_msgs.msg import PointStamped, Twist
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray, String
        from visualization_msgs.msg import Marker

        s = Ros2Settings.from_scenario(sc)
        body = namespace.strip("/")
        if body:
            check_name("namespace", body)
        self.prefix = "/" + body if body else "/"
        self.world, self.base_frame = s.world_frame, s.base_frame
        self.domain = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
        self.frames = ArmFrames(arm)
        self.names = self.frames.joint_names
        self.own = OwnNode("rendezvous_bridge", body)
        node = self.own.node
        qos, latched = s.qos("reliable"), s.qos("reliable", latched=True)
        self.pub = {
            "joint_states": node.create_publisher(JointState, "joint_states", qos),
            "odom": node.create_publisher(Odometry, "odom", qos),
            "arm_cmd": node.create_publisher(Float64MultiArray, "arm/commands", qos),
            "cmd_vel": node.create_publisher(Twist, "cmd_vel", qos),
            "meeting": node.create_publisher(PointStamped, "meeting_point", latched),
            "marker": node.create_publisher(Marker, "meeting_point_marker", latched),
        }
        try:  # PyPI has no tf2_msgs wheel: /tf where a ROS install provides it
            from tf2_msgs.msg import TFMessage

            self.pub["tf"] = node.create_publisher(TFMessage, "/tf", qos)
        except ImportError:
            pass
        self.has_tf = "tf" in self.pub
        description = node.create_publisher(String, "robot_description", latched)
        description.publish(m.string(m.RCLPY, self.frames.urdf))
        self._obstacles(node, sc, latched)
        self.published = 0
        self.new_session()

    def _obstacles(self, node, sc, latched) -> None:
        """The scenario's obstacles, once, latched: what rviz2 and Foxglove draw beside the
        robots (the same boxes and cylinders as the MuJoCo scene and run.mcap's /scene)."""
        from visualization_msgs.msg import Marker, MarkerArray

        from common.world.obstacles import obstacles_from

        obstacles = obstacles_from(sc.get("obstacles"))
        if not obstacles:
            return
        stamp = m.point_stamped(m.RCLPY, time.time_ns(), self.world, (0.0, 0.0, 0.0)).header
        out = MarkerArray()
        for k, ob in enumerate(obstacles):
            box = ob.shape == "box"
            mk = Marker(ns="obstacles", id=k, action=Marker.ADD,
                        type=Marker.CUBE if box else Marker.CYLINDER)  # fmt: skip
            mk.header = stamp
            mk.text = ob.name
            x, y, z = ob.center
            mk.pose.position.x, mk.pose.position.y, mk.pose.position.z = x, y, z
            mk.pose.orientation.z = float(np.sin(0.5 * ob.pose[2]))
            mk.pose.orientation.w = float(np.cos(0.5 * ob.pose[2]))
            sx, sy, sz = ob.size if box else (2 * ob.size[0], 2 * ob.size[0], ob.size[1])
            mk.scale.x, mk.scale.y, mk.scale.z = float(sx), float(sy), float(sz)
            mk.color.r = mk.color.g = mk.color.b = 0.6
            mk.color.a = 0.8
            out.markers.append(mk)
        self.pub["obstacles"] = node.create_publisher(MarkerArray, "obstacles", latched)
        self.pub["obstacles"].publish(out)

    def new_session(self) -> None:
        """A new run: its meeting point is published again at its switch."""
        self._switched = False

    def publish(self, r: Row) -> None:
        """One tick: every state topic, the commands, and the meeting point at the switch."""
        T, ns = m.RCLPY, time.time_ns()
        q, qdot = np.asarray(r.q, float), np.asarray(r.qdot, float)
        p = self.pub
        p["joint_states"].publish(m.joint_state(T, ns, self.names, q, qdot))
        p["odom"].publish(m.odometry(T, ns, self.world, self.base_frame, r.base, r.v, r.omega,
                                     r.vy))  # fmt: skip
        p["arm_cmd"].publish(m.float64_array(T, qdot))
        p["cmd_vel"].publish(m.twist(T, r.v, r.omega, r.vy))
        if self.has_tf:
            tf = arm_transforms(T, self.frames, ns, q, r.base, self.world, self.base_frame)
            p["tf"].publish(m.tf_message(T, tf))
        switched = bool(r.phase == 2)
        if switched and not self._switched:
            self._meeting(ns, np.asarray(r.p_e, float))
        self._switched = switched
        self.published += 1

    def _meeting(self, ns: int, point) -> None:
        from visualization_msgs.msg import Marker

        stamped = m.point_stamped(m.RCLPY, ns, self.world, point)
        self.pub["meeting"].publish(stamped)
        marker = Marker(ns="rendezvous", id=0, type=Marker.SPHERE, action=Marker.ADD)
        marker.header = stamped.header
        marker.pose.position.x, marker.pose.position.y = float(point[0]), float(point[1])
        marker.pose.position.z = float(point[2])
        marker.pose.orientation.w = 1.0
        marker.scale.x = marker.scale.y = marker.scale.z = 0.06
        marker.color.r, marker.color.g, marker.color.b, marker.color.a = 1.0, 0.55, 0.0, 0.9
        self.pub["marker"].publish(marker)

    def listener(self, T, i: int) -> None:
        """For a recorder: row ``i`` of ``T`` is complete."""
        self.publish(row(T, i))

    def close(self) -> None:
        self.own.close()
