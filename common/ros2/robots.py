"""``rendezvous ros2 robot arm|base``: simulated ROS 2 robots that expose exactly the
interfaces the agents drive (as ros2_control's mock hardware does), so the ROS path is
tried — and tested — without a robot.

The arm reads ``std_msgs/msg/Float64MultiArray`` joint velocities (one per joint of
``ros2.joints``, in order; positions with ``ros2.arm_command_mode = "position"``, reached
within a tick, as a JointGroupPositionController on an ideal robot) and publishes
``sensor_msgs/msg/JointState``; the base reads
``geometry_msgs/msg/Twist`` (or ``TwistStamped``) and publishes ``nav_msgs/msg/Odometry``.
Each integrates its plant (``kinematic``: the thesis's integration; ``mujoco``: the physics
plant) in real time at ``1/sim.dt`` from the scenario's start, within the scenario's
``[safety]`` limits, as a robot's own driver would. A command of the wrong length or not
finite is dropped and counted. Without a command for ``command_timeout`` seconds the robot
stops (``diff_drive_controller``'s ``cmd_vel_timeout``; 0: hold the last one, as a
``JointGroupVelocityController`` does).
"""

from __future__ import annotations

import math
import sys
import threading
import time

import numpy as np

from common.ros2 import messages as m
from common.ros2.node import OwnNode
from common.ros2.settings import Ros2Settings

__all__ = ["SimulatedRobot"]


class SimulatedRobot:
    """One simulated ROS 2 robot (``role``: arm or base) of scenario ``sc`` (its
    ``sim.plant``: kinematic or mujoco) under ``namespace`` (None: ``ros2.namespace``);
    the arm is the run's ``arm`` (an :class:`~common.arm.model.ArmModel`) clamped to
    ``limits`` (full-configuration bounds, or None)."""

    def __init__(self, role: str, sc, namespace: str | None = None,
                 command_timeout: float = 0.5, log=None, arm=None,
                 limits=None):  # fmt: skip
        from common.sim.robots import make_arm_plant, make_base_plant

        self.role, self.dt = role, float(sc.sim.dt)
        self.timeout = float(command_timeout)
        self.log = log or (lambda msg: print(f"[{role} robot] {msg}", file=sys.stderr, flush=True))
        self.lock = threading.Lock()
        self.counts = {"commands": 0, "dropped": 0, "states": 0, "timeouts": 0,
                       "late_ticks": 0, "late_max_s": 0.0}  # fmt: skip
        self.last_cmd_at = -math.inf
        if role == "arm":
            if arm is None:
                raise TypeError("the simulated ROS 2 arm needs the run's arm model")
            self.s = Ros2Settings.from_scenario(sc, arm.joint_names)
            self.plant = make_arm_plant(sc, arm, limits)
            position = self.s.arm_command_mode == "position"
            self.cmd = None if position else np.zeros(self.plant.nq)  # position: no target yet
        else:
            from common.base import base_model

            self.s = Ros2Settings.from_scenario(sc)
            self.model = base_model(sc.base.model)
            self.plant = make_base_plant(sc)
            self.cmd = (0.0, 0.0, 0.0)  # the body twist heard: vx, vy, ω
        ns = self.s.namespace if namespace is None else namespace
        self.own = OwnNode(f"rendezvous_{role}_robot", ns, spin=False)
        node = self.own.node
        if role == "arm":
            from sensor_msgs.msg import JointState
            from std_msgs.msg import Float64MultiArray

            node.create_subscription(Float64MultiArray, self.s.arm_command, self._on_arm,
                                     self.s.command_qos)  # fmt: skip
            self.pub = node.create_publisher(JointState, self.s.joint_states, self.s.state_qos)
            self.topics = (node.resolve_topic_name(self.s.arm_command),
                           node.resolve_topic_name(self.s.joint_states))  # fmt: skip
        else:
            from nav_msgs.msg import Odometry

            cls = m.RCLPY[m.twist_type(self.s.twist_stamped)]
            node.create_subscription(cls, self.s.cmd_vel, self._on_base, self.s.command_qos)
            self.pub = node.create_publisher(Odometry, self.s.odom, self.s.state_qos)
            self.topics = (node.resolve_topic_name(self.s.cmd_vel),
                           node.resolve_topic_name(self.s.odom))  # fmt: skip

    # --------------------------------------------------------------- commands
    def _on_arm(self, msg) -> None:
        data = np.asarray(msg.data, float)
        with self.lock:
            if data.shape != (self.plant.nq,) or not np.all(np.isfinite(data)):
                self.counts["dropped"] += 1
                return
            self.cmd, self.last_cmd_at = data, time.monotonic()
            self.counts["commands"] += 1

    def _on_base(self, msg) -> None:
        tw = msg.twist if hasattr(msg, "header") else msg
        twist = (float(tw.linear.x), float(tw.linear.y), float(tw.angular.z))
        with self.lock:
            if not all(map(math.isfinite, twist)):
                self.counts["dropped"] += 1
                return
            self.cmd, self.last_cmd_at = twist, time.monotonic()
            self.counts["commands"] += 1

    def _apply(self, now: float) -> None:
        with self.lock:
            cmd, fresh = self.cmd, self.timeout <= 0 or now - self.last_cmd_at <= self.timeout
            if not fresh and self.last_cmd_at > -math.inf:
                self.counts["timeouts"] += 1
                self.last_cmd_at = -math.inf  # counted once per silence
        if self.role == "arm" and self.s.arm_command_mode == "position":
            # a position controller holds its last target (no timeout): the joints go to
            # it within one tick, as far as the plant's limits let them
            q = self.plant.read()
            self.plant.command(np.zeros(self.plant.nq) if cmd is None else (cmd - q) / self.dt)
        elif self.role == "arm":
            self.plant.command(cmd if fresh else np.zeros(self.plant.nq))
        else:
            # the twist as the model's command (what it cannot carry dropped: a
            # differential drive has no linear.y)
            self.plant.command(self.model.from_twist(*cmd) if fresh else self.model.zero())

    def _publish(self) -> None:
        ns = time.time_ns()
        if self.role == "arm":
            msg = m.joint_state(m.RCLPY, ns, self.s.joints, self.plant.read(), self.plant.qdot)
        else:
            pose = m.relative(self.s.odom_origin, self.plant.read())  # odometry's own frame
            v, vy, w = self.model.twist(self.plant.u)
            msg = m.odometry(m.RCLPY, ns, self.s.odom_frame, self.s.base_frame, pose, v, w, vy)
        self.pub.publish(msg)
        self.counts["states"] += 1

    # ------------------------------------------------------------------- loop
    def run(self, stop: threading.Event, seconds: float | None = None) -> None:
        """Publish the state, then every ``sim.dt`` of real time: apply the newest
        command, integrate, publish — until ``stop`` is set (or ``seconds`` passed)."""
        t0 = time.monotonic()
        k = 0
        self._publish()
        while not stop.is_set() and (seconds is None or time.monotonic() - t0 < seconds):
            target = t0 + (k + 1) * self.dt
            while (remaining := target - time.monotonic()) > 0 and not stop.is_set():
                self.own.spin_once(min(remaining, 0.05))
            late = time.monotonic() - target
            self.counts["late_max_s"] = max(self.counts["late_max_s"], late)
            if late > self.dt:  # frozen (SIGSTOP): no burst of old ticks, real time goes on
                k += int(late // self.dt)
                self.counts["late_ticks"] += 1
            self._apply(time.monotonic())
            self.plant.advance(self.dt)
            k += 1
            self._publish()

    def close(self) -> None:
        self.own.close()
