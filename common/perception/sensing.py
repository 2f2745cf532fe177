"""How the decentralized base learns of the end effector: each sensing mode is one
object registered in one table (:data:`TABLE`), which the scenario's choices, the run's
validation, both drivers (in-process and the agents), the scene and the replay read.

Adding a mode is a subclass of :class:`SensingMode` with ``@register`` (here, or in a
module of its own imported at the end of this one); a package outside the project
registers one through the entry-point group ``rendezvous.sensing_modes``."""

from __future__ import annotations

from typing import ClassVar

from common.core.registry import Table

__all__ = ["TABLE", "SensingMode", "names", "register", "sensing_mode"]


class SensingMode:
    """A way for the base to learn of the end effector.

    Class attributes:
        name: the choice (``network.sensing``, ``--sensing``).
        order: where it is listed among the choices.
        decentralized_online_only: the mode exists only in the decentralized online
            scheme (the base then runs its own half).
        arm_stream: what the arm publishes for the base in the decentralized mode:
            ``ee_state`` (its end effector, the controller's input) or ``arm_world``
            (its joints, for a simulator to render what the base films: never the
            controller's input).
        scene_cameras: the MuJoCo scene carries the marker cube and the base's cameras.
    """

    name: ClassVar[str] = ""
    order: ClassVar[int] = 100
    decentralized_online_only: ClassVar[bool] = False
    arm_stream: ClassVar[str] = "ee_state"
    scene_cameras: ClassVar[bool] = False

    def adjust_gains(self, sc, gains):
        """The online gains under this mode (unchanged by default)."""
        return gains

    def base_sensor(self, sc, dt: float):
        """``(sensor, view)`` the base senses with, or None (it hears the arm)."""
        return None

    def base_view(self, sc, dt: float):
        """The view alone, or None (the wall clock's agent runs the sensor in a process
        of its own, :mod:`common.perception.camera_worker`); by default the one
        :meth:`base_sensor` builds."""
        built = self.base_sensor(sc, dt)
        return None if built is None else built[1]


TABLE = Table("sensing mode", "network.sensing", SensingMode, group="rendezvous.sensing_modes")
"""The sensing modes, by name (:class:`~common.core.registry.Table`)."""

register = TABLE.register
names = TABLE.names
sensing_mode = TABLE.get


@register
class NetworkSensing(SensingMode):
    """The arm's messages over the (faulted) network."""

    name = "network"
    order = 1


@register
class CameraSensing(SensingMode):
    """The base's own cameras and the marker cube on the end effector; nothing of the
    arm over the network (:mod:`common.perception.camera_view`)."""

    name = "camera"
    order = 2
    decentralized_online_only = True
    arm_stream = "arm_world"
    scene_cameras = True

    def adjust_gains(self, sc, gains):
        from dataclasses import replace

        # the switch's distance test on what is seen
        return replace(gains, switch_distance=sc.camera.switch_distance)

    def base_sensor(self, sc, dt: float):
        from common.perception.camera_view import CameraEEView, CameraSensor

        return CameraSensor(sc, dt), CameraEEView(sc, dt)

    def base_view(self, sc, dt: float):
        from common.perception.camera_view import CameraEEView

        return CameraEEView(sc, dt)  # no renderer here: the sensor lives elsewhere
