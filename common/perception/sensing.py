"""How the decentralized base learns of the end effector: each sensing mode is one
object registered in one table (:data:`TABLE`), which the scenario's choices, the run's
validation, both drivers (in-process and the agents), the scene and the replay read.

Adding a mode is a subclass of :class:`SensingMode` with ``@register`` (here, or in a
module of its own imported at the end of this one); a package outside the project
registers one through the entry-point group ``rendezvous.sensing_modes``."""

from __future__ import annotations

from typing import ClassVar

from common.core.fields import NONNEG, POS, F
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
        params: its own parameters, ``{key: Field}``; ``section`` where they live (None:
            ``[network.NAME]``).
    """

    name: ClassVar[str] = ""
    order: ClassVar[int] = 100
    decentralized_online_only: ClassVar[bool] = False
    arm_stream: ClassVar[str] = "ee_state"
    scene_cameras: ClassVar[bool] = False
    params: ClassVar[dict] = {}
    section: ClassVar[str | None] = None

    # each hook takes the run's camera set-up, ``setup``
    # (:class:`~common.perception.camera_view.CameraSetup`: the [camera] parameters, the
    # seed, the mount, the view's filter, the scene), and the tick ``dt`` (s)

    def adjust_gains(self, setup, gains):
        """The online gains under this mode (unchanged by default)."""
        return gains

    def base_sensor(self, setup, dt: float):
        """``(sensor, view)`` the base senses with, or None (it hears the arm)."""
        return None

    def base_view(self, setup, dt: float):
        """The view alone, or None (the wall clock's agent runs the sensor in a process
        of its own, :mod:`common.perception.camera_worker`); by default the one
        :meth:`base_sensor` builds."""
        built = self.base_sensor(setup, dt)
        return None if built is None else built[1]


TABLE = Table("sensing mode", "network.sensing", SensingMode, group="rendezvous.sensing_modes",
              section="network")  # fmt: skip
"""The sensing modes, by name (:class:`~common.core.registry.Table`)."""

register = TABLE.register
names = TABLE.names
sensing_mode = TABLE.get


# the [camera] section: the camera sensing mode's own parameters
CAMERA: dict = {
    "width": F("int", 640, "image width (px)", minimum=16, maximum=4096),
    "height": F("int", 480, "image height (px)", minimum=16, maximum=4096),
    "fovy": F("float", 70.0, "vertical field of view (degrees)", **POS, maximum=179.0),
    "fps": F("float", 30.0, "frames per second of each camera", **POS, maximum=1000.0),
    "samples": F(
        "int",
        0,
        "multisample anti-aliasing of the render (samples per pixel; MuJoCo's offscreen "
        "default is 4): 0 renders a frame in half the CPU on software GL, the edges then "
        "softened by the camera's flaws (camera.ideal false) and the corners refined to "
        "subpixels",
        minimum=0,
        maximum=16,
    ),
    "record_fps": F(
        "float",
        5.0,
        "camera frames kept in run.mcap per second, the cameras together (JPEG, with the "
        "calibration and the markers found); 0: none",
        **NONNEG,
        maximum=1000.0,
    ),
    "ideal": F(
        "bool",
        False,
        "true: the rendered pinhole image as it is; false: a real camera's flaws "
        "(distortion, motion blur, noise: common.perception.camera_model)",
    ),
    "noise": F("float", 2.0, "pixel read noise, σ in grey levels of 255", **NONNEG, maximum=255.0),
    "distortion": F(
        "floats",
        [-0.1, 0.02, 5e-4, -5e-4, 0.0],
        "lens distortion [k1, k2, p1, p2, k3] (OpenCV's radial–tangential model); the "
        "detector undistorts with these (its calibration)",
        maximum=10.0,
    ),
    "exposure": F(
        "float",
        0.008,
        "exposure time (s): motion blur from the camera's turn",
        **NONNEG,
        maximum=1.0,
    ),
    "latency": F("float", 0.05, "capture to estimate: render, detect, hand over (s)", **NONNEG),
    "marker_size": F("float", 0.12, "side of each ArUco marker's black square (m)", **POS),
    "face_size": F("float", 0.14, "side of the marker cube's faces (m)", **POS),
    "switch_speed": F(
        "float",
        0.003,
        "phase switch when the seen end effector's estimated speed is below (m/s)",
        **POS,
    ),
    "switch_distance": F(
        "float",
        0.003,
        "and the tracked point within this of the seen "
        "end effector (m; online.switch_distance with the network)",
        **POS,
    ),
    "predict_for": F("float", 1.0, "marker lost: predict for this long, then hold (s)", **NONNEG),
    "search": F(
        "str",
        "mount",
        "never seen yet: mount (face where the arm is bolted down — the base knows it, as it "
        "knows the floor — scanning ±search_sweep about it while closing to "
        "search_standoff) or rotate (round 1's: rotate in place at search_rate)",
        choices=("mount", "rotate"),
    ),
    "search_rate": F(
        "float", 0.4, "the search's turn rate (rad/s; rotate: in place at it)", **NONNEG
    ),
    "search_sweep": F(
        "float", 0.35, "mount search: the scan's half-width about the mount (rad)", **NONNEG
    ),
    "search_standoff": F(
        "float", 1.6, "mount search: close to this distance from the mount (m)", **POS
    ),
    "search_speed": F("float", 0.15, "mount search: at most this fast (m/s)", **NONNEG),
    "kf_r": F("float", 1e-6, "measurement variance of a near camera fix (m², rad²)", **POS),
    "gate": F(
        "float",
        16.27,
        "outlier gate: a fix whose squared Mahalanobis distance to the prediction is above "
        "this is rejected (16.27: χ² with 3 degrees of freedom, p = 0.999; 0: no gate)",
        **NONNEG,
    ),
    "gate_floor": F(
        "floats",
        [0.02, 0.1],
        "the gate's floor under the prediction's spread, [m, rad]: what the constant-"
        "velocity model misses of an accelerating end effector between frames (an IPPE "
        "flip, ≈ 0.8 rad, stays far outside)",
        maximum=10.0,
    ),
    "gate_reinit": F(
        "int",
        5,
        "this many fixes rejected in a row re-initialise the filter on the newest (the "
        "gate cannot lock onto a wrong track)",
        minimum=1,
        maximum=1000,
    ),
    "near": F(
        "float",
        1.2,
        "fixes from within this range give the end effector's pose; "
        "from farther only its position, from the faces' centres (m)",
        **POS,
    ),
}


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
    params: ClassVar[dict] = CAMERA
    section = "camera"

    def adjust_gains(self, setup, gains):
        from dataclasses import replace

        # the switch's distance test on what is seen
        return replace(gains, switch_distance=setup.cam.switch_distance)

    def base_sensor(self, setup, dt: float):
        from common.perception.camera_view import CameraEEView, CameraSensor

        return CameraSensor(setup, dt), CameraEEView(setup, dt)

    def base_view(self, setup, dt: float):
        from common.perception.camera_view import CameraEEView

        return CameraEEView(setup, dt)  # no renderer here: the sensor lives elsewhere
