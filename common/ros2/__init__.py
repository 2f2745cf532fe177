"""ROS 2: the robots a ROS 2 lab drives (``sim.plant = "ros2"``), simulated ROS 2 robots,
the live bridge of a run to ROS tools and the rosbag2 export.

Nothing of the core needs ROS: these modules import ``rclpy`` (PyPI's ROS 2 wheels, the
``ros2`` extra, or a sourced ROS 2 install) and ``rosbags`` only when a ROS 2 command runs,
and say in one line what to install where they are absent.
"""

from __future__ import annotations

from common.core.errors import RendezvousError

__all__ = ["INSTALL", "MESSAGE_PACKAGES", "require_rclpy", "require_rosbags"]

INSTALL = "pip install 'rendezvous[ros2]'"
"""What to install for the ROS 2 pieces."""
MESSAGE_PACKAGES = ("std_msgs", "sensor_msgs", "geometry_msgs", "nav_msgs", "visualization_msgs")
"""The message packages the live ROS 2 pieces publish and read."""


def require_rclpy():
    """``rclpy``, imported.

    Raises:
        RendezvousError: it is not installed (one line: what to install).
    """
    import importlib

    try:
        import rclpy

        for package in MESSAGE_PACKAGES:
            importlib.import_module(f"{package}.msg")
    except ImportError as exc:
        raise RendezvousError(
            f"ROS 2 needs rclpy and {', '.join(MESSAGE_PACKAGES)}, not all importable here "
            f"({exc}): {INSTALL} (PyPI's ROS 2 wheels), or source a ROS 2 install"
        ) from None
    return rclpy


def require_rosbags():
    """``rosbags``, imported.

    Raises:
        RendezvousError: it is not installed (one line: what to install).
    """
    try:
        import rosbags
    except ImportError:
        raise RendezvousError(f"the rosbag2 export needs rosbags: {INSTALL}") from None
    return rosbags
