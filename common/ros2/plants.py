"""ROS 2 robots as the agents' plants (``sim.plant = "ros2"``): the same interface as the
simulated plants (:mod:`common.sim.plant`), over the topics a ROS 2 lab's robots already
speak.

- The arm publishes ``std_msgs/msg/Float64MultiArray`` joint velocities (ros2_control's
  JointGroupVelocityController) — or, with ``ros2.arm_command_mode = "position"``, the
  joint positions those velocities reach tick by tick from the measured start (a
  JointGroupPositionController: ``lbr_fri_ros2_stack``'s iiwa has position and torque
  command interfaces, no velocity one) — and reads ``sensor_msgs/msg/JointState``, joints
  matched by name.
- The base publishes ``geometry_msgs/msg/Twist`` (or ``TwistStamped``) on ``cmd_vel`` and
  reads ``nav_msgs/msg/Odometry`` (``diff_drive_controller``, Nav2's robots).

Every command passes the driver's limits (:class:`~common.sim.plant.ArmLimits`,
:class:`~common.sim.plant.BaseLimits`) before anything is published. The robot's state is
*stale* when none came for ``ros2.stale_periods`` ticks while the agent drives it — counted
from its first command on (before it, the robot is commanded nothing, and the agent's own
start-up, which may hold its process for tens of milliseconds, is no robot's fault): a guard
on the node's own thread then publishes zero velocity at once (whatever the agent's loop is
doing), every command after is replaced by zero, and :meth:`read` raises — the agent stops,
the run fails. At
exit (:meth:`close`) zero is published and its delivery awaited.

The robot moves by itself in real time: :meth:`advance` is a no-op and only the wall clock
makes sense (a lockstep tick cannot hold a real robot between two commands).
"""

from __future__ import annotations

import contextlib
import math
import threading
import time

import numpy as np

from common.core.errors import RendezvousError
from common.ros2 import messages as m
from common.ros2 import require_rclpy
from common.ros2.intruders import PublisherWatch
from common.ros2.node import OwnNode
from common.ros2.settings import Ros2Settings

__all__ = ["RobotStateError", "RosArm", "RosBase"]

ZERO_ACK_S = 0.5  # s to wait at exit for the zero command's delivery (reliable QoS)
WATCH_S = 0.1  # s between two looks at who else publishes on the plant's topics


class RobotStateError(RendezvousError):
    """The robot's state did not come (at start) or stopped coming (stale)."""


class IntruderError(RobotStateError):
    """Another node of the ROS 2 domain publishes on the plant's command or state topic."""


class _Robot:
    """What both ROS plants share: the node, the command publisher, the newest state and
    the stale guard."""

    role = ""

    def __init__(self, settings: Ros2Settings, dt: float, log=None):
        self.s, self.dt = settings, float(dt)
        self.stale_after = settings.stale_periods * self.dt
        self.log = log or (lambda msg: None)
        self.lock = threading.Lock()
        self.heard_at = -np.inf  # monotonic time of the newest complete state
        self.driven_at: float | None = None  # monotonic time of the first command
        self.stale = False
        self.halted = False  # another publisher found: every command is zero from then on
        self.intrusion: str | None = None  # the line naming it (read() then raises)
        self.watch: PublisherWatch | None = None
        self.counts = {"states": 0, "ignored_states": 0, "commands": 0, "stale_zeros": 0}
        self.node = OwnNode(f"rendezvous_{self.role}", settings.namespace)
        self._closing = threading.Event()
        self._guard_thread = threading.Thread(target=self._guard, name="stale-guard", daemon=True)

    # ------------------------------------------------------------------ state
    def _heard(self) -> None:
        self.heard_at = time.monotonic()
        self.counts["states"] += 1

    def _age(self) -> float:
        """How old the newest state is, as the guard judges it: from the first command on
        (a state older than that counts from the command), zero before any command."""
        if self.driven_at is None:
            return 0.0
        return time.monotonic() - max(self.heard_at, self.driven_at)

    def _driving(self) -> None:
        """A command is going out (the caller holds the lock): the guard counts from now."""
        if self.driven_at is None:
            self.driven_at = time.monotonic()

    def _guard(self) -> None:
        """A thread of its own: the moment the newest state is ``stale_after`` old, zero
        velocity is published (whatever the agent's loop and the node's callbacks do)."""
        next_look = time.monotonic()
        while not self._closing.is_set():
            if time.monotonic() >= next_look:
                self._look()
                next_look = time.monotonic() + WATCH_S
            with self.lock:
                armed = self.driven_at is not None and not self.stale
                wait = self.stale_after - self._age() if armed else self.dt
            wait = min(wait, next_look - time.monotonic())
            if wait > 0:  # woken early or late: the deadline is read again
                self._closing.wait(wait)
                continue
            with self.lock:
                age = self._age()
                if not self.stale and age > self.stale_after:
                    self._zero_stale(age)

    def _watch_start(self, command_topic: str) -> None:
        """The command publisher is made: from now on only it may publish there."""
        self.watch = PublisherWatch(self.node.node, command_topic, self._state_topic,
                                    self.s.allow_publishers)  # fmt: skip

    def _look(self) -> None:
        """Another publisher on the command or state topic: zero at once, then the line
        naming it (which may wait a moment for the graph to learn the node's name)."""
        if self.watch is None or self.halted:
            return
        found = self.watch.intruder()
        if found is None:
            return
        with self.lock:
            self.halted = True
            self._publish_zero()
            self.counts["intruders"] = self.counts.get("intruders", 0) + 1
        line = self.watch.line(self.role, found)  # the agent's ticks command zero meanwhile
        with self.lock:
            self.intrusion = line
        self.log(line)

    def _zero_stale(self, age: float) -> None:
        """The newest state is ``age`` old, past the bound (the caller holds the lock):
        zero velocity published at once, counted and said — by the guard, or by the
        agent's loop when it reads the state first (a loaded machine may wake the guard
        late)."""
        self.stale = True
        self._publish_zero()
        self.counts["stale_zeros"] += 1
        self.counts["zeroed_after_s"] = age
        self.log(f"the {self.role}'s state stopped coming on {self._state_topic}: no state "
                 f"for {age * 1e3:.1f} ms ({age / self.dt:.3f} ticks), zero velocity "
                 "published")  # fmt: skip

    def wait_first(self) -> None:
        """Block until the robot's first complete state (``ros2.wait`` seconds).

        Raises:
            RobotStateError: none came.
        """
        t_end = time.monotonic() + self.s.wait
        while time.monotonic() < t_end:
            with self.lock:
                heard = self.heard_at > -np.inf
            if heard:
                if self.watch is not None:  # the state's publisher now is the robot
                    line = self.watch.robot_found()
                    if line is not None:
                        self.close()
                        raise IntruderError(line)
                self._guard_thread.start()
                return
            time.sleep(0.01)
        self.close(zero=False)
        raise RobotStateError(
            f"no {self._state_type} on {self._state_topic} within {self.s.wait:g} s (ros2.wait): "
            f"is the {self.role} (or 'rendezvous ros2 robot {self.role}') running, in this "
            "ROS_DOMAIN_ID, with matching QoS (ros2.state_reliability)?"
        )

    def _check_fresh(self) -> None:
        if self.intrusion is not None:
            raise IntruderError(self.intrusion)
        age = self._age()
        if not self.stale and age > self.stale_after:
            self._zero_stale(age)
        if self.stale:
            gap = self.counts.get("zeroed_after_s", age)
            raise RobotStateError(
                f"the {self.role}'s state on {self._state_topic} is stale: none for "
                f"{gap * 1e3:.0f} ms (more than ros2.stale_periods = {self.s.stale_periods:g} "
                f"ticks of {self.dt * 1e3:g} ms) while it was driven; it was commanded zero "
                "velocity"
            )

    # --------------------------------------------------------------- commands
    def advance(self, dt: float) -> None:
        """The robot moves by itself: nothing to integrate."""

    def close(self, zero: bool = True) -> None:
        """Publish zero velocity and wait for its delivery, then leave ROS (idempotent)."""
        if self._closing.is_set():
            return
        self._closing.set()
        if zero:
            from rclpy.duration import Duration

            with self.lock:
                self._publish_zero()
            with contextlib.suppress(Exception):  # best effort QoS: nothing to wait for
                self.pub.wait_for_all_acked(Duration(seconds=ZERO_ACK_S))
        self.node.close()


class RosArm(_Robot):
    """The arm of a ROS 2 robot.

    Args:
        settings: ``[ros2]`` (:class:`~common.ros2.settings.Ros2Settings`).
        dt: the tick (s), for the staleness.
        safety: the driver's limits (:class:`~common.sim.plant.ArmLimits`).
        log: where the plant says what happened (one line each).
    """

    role = "arm"
    _state_type = "sensor_msgs/msg/JointState"

    def __init__(self, settings: Ros2Settings, dt: float, safety, log=None, bounds=None):
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        self.position_mode = settings.arm_command_mode == "position"
        self.bounds = bounds  # (lower, upper): where position targets are kept
        self.q_cmd = None  # position mode: the target, integrated from the measured start
        self.nq = len(settings.joints)
        self.index = {name: i for i, name in enumerate(settings.joints)}
        self.q = np.full(self.nq, np.nan)
        self._fresh_at = np.full(self.nq, -np.inf)
        self.qdot = np.zeros(self.nq)
        self.safety = safety
        self._state_topic = settings.joint_states
        super().__init__(settings, dt, log)
        node = self.node.node
        self.pub = node.create_publisher(
            Float64MultiArray, settings.arm_command, settings.command_qos
        )
        self._watch_start(settings.arm_command)
        node.create_subscription(JointState, settings.joint_states, self._on_state,
                                 settings.state_qos)  # fmt: skip

    def _on_state(self, msg) -> None:
        got = m.joint_positions(msg, self.index)
        with self.lock:
            if got is None:
                self.counts["ignored_states"] += 1
                return
            q, seen = got
            now = time.monotonic()
            self.q[seen] = q[seen]
            self._fresh_at[seen] = now
            if np.all(np.isfinite(self.q)):  # every joint heard, the oldest just now
                self.heard_at = float(self._fresh_at.min())
                self.counts["states"] += 1

    def _publish_zero(self) -> None:
        """Zero velocity: zeros, or (position mode) the target held where it is."""
        self.pub.publish(m.float64_array(m.RCLPY, self._data(np.zeros(self.nq))))

    def _data(self, qdot: np.ndarray) -> np.ndarray:
        """What the command holds for velocities ``qdot`` over one tick (lock held)."""
        if not self.position_mode:
            return qdot
        if self.q_cmd is None:  # from where the robot stands
            self.q_cmd = self.q.copy()
        self.q_cmd = self.q_cmd + qdot * self.dt
        if self.bounds is not None:
            np.clip(self.q_cmd, self.bounds[0], self.bounds[1], out=self.q_cmd)
        return self.q_cmd

    def command(self, qdot) -> None:
        qdot = np.asarray(qdot, dtype=float)
        qdot = qdot if self.safety is None else self.safety.check(qdot)
        with self.lock:
            self._driving()
            if self.stale or self.halted:  # never move on a state that stopped coming,
                qdot = np.zeros(self.nq)  # nor beside another voice on the topics
            self.qdot = qdot
            self.pub.publish(m.float64_array(m.RCLPY, self._data(qdot)))
            self.counts["commands"] += 1

    def read(self) -> np.ndarray:
        with self.lock:
            self._check_fresh()
            return self.q.copy()


class RosBase(_Robot):
    """The base of a ROS 2 robot, driven through its ``cmd_vel`` Twist: the body twist of
    the model's command (``linear.x``, ``linear.y``, ``angular.z``).

    Args:
        settings: ``[ros2]`` (:class:`~common.ros2.settings.Ros2Settings`).
        dt: the tick (s), for the staleness and the acceleration limit.
        safety: the driver's limits (:class:`~common.sim.plant.BaseLimits`).
        log: where the plant says what happened (one line each).
        model: the base model (:class:`~common.base.model.BaseModel`; the unicycle when
            None).
    """

    role = "base"
    _state_type = "nav_msgs/msg/Odometry"

    def __init__(self, settings: Ros2Settings, dt: float, safety, log=None, model=None):
        from nav_msgs.msg import Odometry

        from common.base import base_model

        self.safety = safety
        self.model = model if model is not None else base_model("unicycle")
        self.u = self.model.zero()
        self.pose = (np.nan, np.nan, np.nan)
        self._state_topic = settings.odom
        super().__init__(settings, dt, log)
        node = self.node.node
        cls = m.RCLPY[m.twist_type(settings.twist_stamped)]
        self.pub = node.create_publisher(cls, settings.cmd_vel, settings.command_qos)
        self._watch_start(settings.cmd_vel)
        node.create_subscription(Odometry, settings.odom, self._on_state, settings.state_qos)

    def _on_state(self, msg) -> None:
        x, y, yaw = m.compose(self.s.odom_origin, m.planar_pose(msg))  # in the arm's world
        with self.lock:
            if not all(np.isfinite((x, y, yaw))):
                self.counts["ignored_states"] += 1
                return
            prev = self.pose[2]  # the heading kept continuous, as the simulated bases keep it
            theta = yaw if not np.isfinite(prev) else prev + math.remainder(yaw - prev, math.tau)
            self.pose = (x, y, theta)
            self._heard()

    def _twist(self, u):
        v, vy, w = self.model.twist(u)
        if self.s.twist_stamped:
            ns = time.time_ns()
            return m.twist_stamped(m.RCLPY, ns, self.s.base_frame, v, w, vy)
        return m.twist(m.RCLPY, v, w, vy)

    def _publish_zero(self) -> None:
        self.pub.publish(self._twist(self.model.zero()))

    def command(self, u) -> None:
        u = tuple(float(x) for x in u)
        if self.safety is not None:
            u = self.model.limit(u, self.u, self.safety, self.dt)
        with self.lock:
            self._driving()
            if self.stale or self.halted:
                u = self.model.zero()
            self.u = u
            self.pub.publish(self._twist(u))
            self.counts["commands"] += 1

    def read(self) -> tuple[float, float, float]:
        with self.lock:
            self._check_fresh()
            return self.pose


def _log(role: str):
    import sys

    return lambda msg: print(f"[{role}] {msg}", file=sys.stderr, flush=True)


def ros_arm(sc, arm, safety) -> RosArm:
    """The scenario's arm as a ROS 2 robot (``[ros2]``), once its first joint state came.

    Raises:
        ConfigError: a bad ``[ros2]``.
        RobotStateError: no joint state within ``ros2.wait``.
    """
    require_rclpy()
    bounds = (arm.lower_full, arm.upper_full)
    settings = Ros2Settings.from_scenario(sc, arm.joint_names)
    plant = RosArm(settings, sc.sim.dt, safety, _log("arm"), bounds)
    plant.wait_first()
    return plant


def ros_base(sc, safety, model=None) -> RosBase:
    """The scenario's base as a ROS 2 robot (``[ros2]``), once its first odometry came.

    Raises:
        ConfigError: a bad ``[ros2]``.
        RobotStateError: no odometry within ``ros2.wait``.
    """
    require_rclpy()
    plant = RosBase(Ros2Settings.from_scenario(sc), sc.sim.dt, safety, _log("base"), model)
    plant.wait_first()
    return plant
