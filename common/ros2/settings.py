"""The ROS 2 side of a scenario (``[ros2]``): topic names resolved in the namespace, the
arm's joint names as its robot reports them, the frames and the QoS profiles."""

from __future__ import annotations

from dataclasses import dataclass

from common.core.errors import ConfigError
from common.core.fields import POS, RELIABILITY, F

__all__ = ["Ros2Settings", "check_name", "resolve"]


def resolve(namespace: str, name: str) -> str:
    """A topic name as ROS 2 resolves it in ``namespace``: absolute names stay, relative
    ones are prefixed (``("", "odom")`` → ``/odom``, ``("robot1", "odom")`` →
    ``/robot1/odom``)."""
    if name.startswith("/"):
        return name
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{ns}/{name}"


def check_name(what: str, name: str) -> None:
    """Refuse what ROS 2 would refuse as a topic name or namespace (``what``: where it came
    from, for the message).

    Raises:
        ConfigError: ``name`` is no ROS 2 name.
    """
    body = name.strip("/")
    ok = body and all(part and (part[0].isalpha() or part[0] == "_") for part in body.split("/"))
    if not ok or not all(c.isalnum() or c in "_/~{}" for c in name):
        raise ConfigError(f"{what} = {name!r} is not a ROS 2 name")


@dataclass(frozen=True)
class Ros2Settings:
    """``[ros2]`` of a scenario, validated: every topic resolved (see the schema for each
    key's meaning)."""

    namespace: str
    joints: tuple
    arm_command: str
    arm_command_mode: str
    joint_states: str
    cmd_vel: str
    twist_stamped: bool
    odom: str
    odom_origin: tuple
    world_frame: str
    odom_frame: str
    base_frame: str
    command_reliability: str
    state_reliability: str
    depth: int
    stale_periods: float
    wait: float
    allow_publishers: tuple = ()

    @classmethod
    def from_scenario(cls, sc, urdf_joints=None) -> Ros2Settings:
        """``sc.ros2`` with ``urdf_joints`` (the arm model's joint names, in order; None:
        the base's settings, no joints to check).

        Raises:
            ConfigError: a name ROS 2 would refuse, or a joint list of another length or
                with repeats.
        """
        r = sc.ros2
        joints = tuple(r.joints) or tuple(urdf_joints or ())
        if urdf_joints is not None and len(joints) != len(urdf_joints):
            raise ConfigError(
                f"ros2.joints names {len(joints)} joints; the URDF has {len(urdf_joints)} "
                f"({', '.join(urdf_joints)})"
            )
        if len(set(joints)) != len(joints):
            raise ConfigError(f"ros2.joints repeats a name: {list(joints)}")
        if r.namespace:
            check_name("ros2.namespace", r.namespace)
        for key in ("arm_command", "joint_states", "cmd_vel", "odom"):
            check_name(f"ros2.{key}", getattr(r, key))
        topics = {k: resolve(r.namespace, getattr(r, k))
                  for k in ("arm_command", "joint_states", "cmd_vel", "odom")}  # fmt: skip
        data = r.to_dict()  # every key of [ros2] is a field
        for name in r.allow_publishers:
            check_name("ros2.allow_publishers", name)
        data.update(joints=joints, odom_origin=tuple(float(c) for c in r.odom_origin),
                    allow_publishers=tuple(r.allow_publishers), **topics)  # fmt: skip
        return cls(**data)

    def qos(self, reliability: str, latched: bool = False):
        """The rclpy QoS profile of a topic (keep last ``depth``; ``latched``: transient
        local, for ``robot_description``)."""
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.depth,
            reliability=ReliabilityPolicy.RELIABLE
            if reliability == "reliable"
            else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )

    @property
    def command_qos(self):
        return self.qos(self.command_reliability)

    @property
    def state_qos(self):
        return self.qos(self.state_reliability)


# the [ros2] section: the ROS 2 plant's own parameters
ROS2: dict = {
    # sim.plant = ros2: the agents drive ROS 2 robots (common.ros2); topic names
    # without a leading '/' resolve in the namespace
    "namespace": F("str", "", "namespace of the agents' ROS 2 nodes (empty: the root)"),
    "joints": F(
        "strs",
        [],
        "the arm's joint names as the robot reports them, one per URDF joint in the "
        "URDF's order (empty: the URDF's names); commands hold one velocity per entry",
    ),
    "arm_command": F(
        "str",
        "forward_velocity_controller/commands",
        "the arm's joint velocity commands (std_msgs/msg/Float64MultiArray; ros2_control's "
        "JointGroupVelocityController)",
    ),
    "arm_command_mode": F(
        "str",
        "velocity",
        "what the arm's commands hold: velocity (a JointGroupVelocityController) or "
        "position (a JointGroupPositionController, e.g. lbr_fri_ros2_stack's "
        "forward_position_controller: the agent integrates its velocity from the measured "
        "start, within the URDF's joint limits)",
        choices=("velocity", "position"),
    ),
    "joint_states": F("str", "joint_states", "the arm's state (sensor_msgs/msg/JointState)"),
    "cmd_vel": F("str", "cmd_vel", "the base's velocity commands (geometry_msgs Twist)"),
    "twist_stamped": F(
        "bool",
        False,
        "publish geometry_msgs/msg/TwistStamped on cmd_vel (Jazzy's diff_drive_controller) "
        "instead of Twist",
    ),
    "odom": F("str", "odom", "the base's state (nav_msgs/msg/Odometry)"),
    "odom_origin": F(
        "floats",
        [0.0, 0.0, 0.0],
        "the odometry frame's pose [x, y, θ] in the world of the arm's mount (m, m, rad): "
        "a diff_drive_controller's odometry starts at zero where the base was switched on",
        length=3,
    ),
    "world_frame": F("str", "world", "the frame of the arm's mount and of the odometry"),
    "odom_frame": F("str", "odom", "frame_id of the base's odometry and commands"),
    "base_frame": F("str", "base_link", "child_frame_id of the base's odometry"),
    "command_reliability": F(
        "str", "reliable", "QoS reliability of the commands", choices=RELIABILITY
    ),
    "state_reliability": F(
        "str",
        "reliable",
        "QoS reliability the states are read with (best_effort also hears a sensor-data publisher)",
        choices=RELIABILITY,
    ),
    "depth": F("int", 10, "QoS history depth of every topic", minimum=1, maximum=1000),
    "stale_periods": F(
        "float",
        10.0,
        "the robot's state is stale when none came for this many ticks (sim.dt) while the "
        "agent drives it: zero velocity, and the agent stops (10 ticks of 10 ms: above what a "
        "busy 2-core host holds a process back, below diff_drive_controller's 0.5 s)",
        minimum=1.0,
        maximum=1000.0,
    ),
    "wait": F("float", 10.0, "seconds an agent waits for its robot's first state", **POS),
    "allow_publishers": F(
        "strs",
        [],
        "full node names (/ns/node) also allowed to publish on the command and state topics; "
        "any other node there but the agent's own and the robot's (its state's publisher when "
        "the first state came) stops the robots (by name, which a rogue could borrow: a "
        "domain of its own is the real boundary, docs/ros2.md)",
    ),
}
