"""Who else publishes where a ROS 2 plant listens and speaks. A ROS 2 domain is one
trust zone: any node that joins it may publish on ``/cmd_vel`` or ``/odom`` (SROS2 aside,
DDS authenticates nobody), so a plant must not take for granted that it is the only
voice on its command topic, nor that its state topic has one publisher, the robot.

:class:`PublisherWatch` asks the ROS graph (``get_publishers_info_by_topic``) at start
and then every few ticks: on the command topic only the plant's own publisher (its
endpoint, identified when it was made) may be; on the state topic only the publisher(s)
there when the robot's first state came (one, unless ``ros2.allow_publishers`` names
more). Anything else is an intruder: the plant zeroes its robot and stops, with one line
naming the node (docs/ros2.md, "The domain is a trust boundary").
"""

from __future__ import annotations

import time

__all__ = ["PublisherWatch"]

UNKNOWN = "_NODE_NAME_UNKNOWN_"  # the graph knows an endpoint before its node's name
NAME_WAIT_S = 1.0  # how long the line waits for the intruder's node name


def _full(name: str, namespace: str) -> str:
    if name == UNKNOWN:
        return ""
    return f"{namespace.rstrip('/')}/{name}"


class PublisherWatch:
    """The publishers a plant accepts on its two topics, and the check of the rest.

    Args:
        node: the plant's rclpy node; command, state: its topics (resolved names).
        allowed: full node names (``/ns/node``) accepted as well on either topic
            (``ros2.allow_publishers``: a robot stack with two state publishers) — by
            name, which a rogue could borrow: prefer a dedicated domain.
    """

    def __init__(self, node, command: str, state: str, allowed=()):
        self.node, self.command, self.state = node, command, state
        self.allowed = set(allowed)
        self.robot: set | None = None  # None: not known yet (before the first state)
        self.me = _full(node.get_name(), node.get_namespace())
        # right after the publisher was made, only ours carries our name: a remote one is
        # not discovered within the instant (and one of the same name is an intruder)
        mine = [gid for gid, name in self._publishers(command) if name == self.me]
        self.own = set(mine[:1])
        self.twin = len(mine) > 1

    def _publishers(self, topic: str) -> list:
        """``[(endpoint gid, full node name or "")]`` of ``topic``'s publishers."""
        out = []
        for info in self.node.get_publishers_info_by_topic(topic):
            out.append((bytes(info.endpoint_gid), _full(info.node_name, info.node_namespace)))
        return out

    def robot_found(self) -> str | None:
        """The robot's first state came: its publishers on the state topic are the
        robot. Returns the intruder's line where there are more than one (and
        ``allow_publishers`` does not name them)."""
        t_end = time.monotonic() + NAME_WAIT_S
        while True:  # the graph learns endpoints after data may come, names after them:
            every = self._publishers(self.state)  # judge by names, the robot's among them
            pubs = [(g, n) for g, n in every if n not in self.allowed]
            if (pubs and all(n for _, n in every)) or time.monotonic() >= t_end:
                break
            time.sleep(0.02)
        if len(pubs) > 1:
            names = ", ".join(n or "a node not yet named" for _, n in pubs)
            return (
                f"{len(pubs)} nodes publish on {self.state} ({names}): which one is the robot? "
                "Another node of the ROS 2 domain may be lying (give the robot a domain of its "
                "own, or name the robot's publishers in ros2.allow_publishers)"
            )
        self.robot = {g for g, _ in pubs}
        return None

    def intruder(self) -> tuple[str, bytes, str] | None:
        """``(topic, endpoint gid, node name or "")`` of the first publisher that is
        neither the plant's own (command) nor the robot's (state), or None."""
        if self.twin:
            return self.command, b"", self.me
        for topic, ok in ((self.command, self.own), (self.state, self.robot)):
            if ok is None:
                continue
            for gid, name in self._publishers(topic):
                if gid not in ok and name not in self.allowed:
                    return topic, gid, name
        return None

    def name_of(self, topic: str, gid: bytes, name: str, wait: float = NAME_WAIT_S) -> str:
        """The intruder's node name, waiting up to ``wait`` s for the graph to learn it
        (DDS announces an endpoint before the node's name)."""
        t_end = time.monotonic() + wait
        while not name and time.monotonic() < t_end:
            time.sleep(0.02)
            name = next((n for g, n in self._publishers(topic) if g == gid), "")
        return name or f"a node not yet named (endpoint {gid[:12].hex()})"

    def line(self, role: str, found: tuple[str, bytes, str]) -> str:
        topic, gid, name = found
        name = self.name_of(topic, gid, name) if gid else f"a second node named {name}"
        what = "commands" if topic == self.command else "state"
        return (
            f"another ROS 2 node, {name}, publishes on {topic} (the {role}'s {what}): "
            "zero velocity published, the run stops — every node of the ROS 2 domain can "
            "reach the robot (docs/ros2.md: a domain of its own closes it)"
        )
