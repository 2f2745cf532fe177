"""The ROS 2 side of a scenario (``[ros2]``): topic names resolved in the namespace, the
arm's joint names as its robot reports them, the frames and the QoS profiles."""

from __future__ import annotations

from dataclasses import dataclass

from common.core.errors import ConfigError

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
