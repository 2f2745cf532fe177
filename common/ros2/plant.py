"""The ROS 2 robots as an entry of the plants' table (``sim.plant = "ros2"``): its own
section ``[ros2]`` (:data:`~common.ros2.settings.ROS2`), the wall clock only, the agents
only. Imported when the plants' table is first asked; ``rclpy`` only when a robot is
made."""

from __future__ import annotations

from typing import ClassVar

from common.core.errors import ConfigError
from common.ros2.settings import ROS2, Ros2Settings
from common.sim.plants import Plant

__all__ = ["Ros2Plant"]


class Ros2Plant(Plant):
    """ROS 2 robots the agents drive over their topics (``[ros2]``): they move in real
    time by themselves, so the wall clock only, through the agents only, centralized."""

    name = "ros2"
    order = 3
    clocks: ClassVar[tuple] = ("wall",)
    in_process = False
    decentralized = False
    params: ClassVar[dict] = ROS2
    section = "ros2"

    def check_clock(self, clock):
        if clock == "sim":
            raise ConfigError(
                "sim.plant = ros2 runs on the wall clock only: a ROS 2 robot moves in real "
                "time by itself, so a lockstep tick cannot hold it between two commands "
                "(use --clock wall)"
            )
        return "wall"

    def check(self, sc, arm) -> None:
        Ros2Settings.from_scenario(sc, arm.joint_names)  # a bad [ros2] in one line

    def arm(self, sc, arm, limits, safety):
        from common.ros2.plants import ros_arm

        return ros_arm(sc, arm, safety)

    def base(self, sc, model, safety):
        from common.base import base_model
        from common.ros2.plants import ros_base

        return ros_base(sc, safety, base_model(model))  # its Twist: the model's body twist
