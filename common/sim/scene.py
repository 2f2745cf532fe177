"""One MuJoCo scene of both robots (the thesis's Gazebo, figure 6.12): the project's own
iiwa 14 URDF — the file Pinocchio loads, so the two kinematics cannot drift apart — on
the scenario's mount, a floor, and a differential-drive base with the scenario's wheel
radius and track, two driven wheels and a caster; the meeting point as a marker.

:class:`Scene` places both robots (``set_state``) and renders offscreen through EGL
(``MUJOCO_GL=egl``, set by the ``common`` package before mujoco is imported);
:func:`gl_available` tells whether this machine can.
"""

from __future__ import annotations

import functools
import math
import re
from pathlib import Path

import numpy as np

from common.sim.mjmath import quat_of

__all__ = ["Scene", "add_diff_drive", "add_floor_and_light", "arm_spec", "gl_available"]

CHASSIS = (0.25, 0.18, 0.06)  # half sizes of the base's chassis (m)
CHASSIS_MASS = 25.0  # kg: a small research platform with its battery
WHEEL_MASS = 1.0
WHEEL_WIDTH = 0.03
CASTER_RADIUS = 0.025


def _mujoco():
    import mujoco

    return mujoco


def _urdf_path(sc) -> Path:
    from common.arm.model import default_urdf_path

    return Path(sc.arm.urdf) if sc.arm.urdf else default_urdf_path()


def arm_spec(sc):
    """The arm's MjSpec from the scenario's URDF, told to keep its visual geometry and
    every fixed link (the end-effector frame among them). Its ``<collision>`` elements are
    left out: the physics plant's arm is its visuals (the capsules Pinocchio reads for the
    clearances would double every link)."""
    mj = _mujoco()
    text = re.sub(r"<collision\b.*?</collision>\s*", "", _urdf_path(sc).read_text(), flags=re.S)
    compiler = '<mujoco><compiler discardvisual="false" fusestatic="false"/></mujoco>'
    text, n = re.subn(r"(<robot\b[^>]*>)", r"\1" + compiler, text, count=1)
    if n != 1:
        raise ValueError("not a URDF: no <robot> element")
    return mj.MjSpec.from_string(text)


def add_floor_and_light(spec, half: float = 6.0) -> None:
    mj = _mujoco()
    tex = spec.add_texture(name="grid", type=mj.mjtTexture.mjTEXTURE_2D,
                           builtin=mj.mjtBuiltin.mjBUILTIN_CHECKER, width=512, height=512,
                           rgb1=[0.97, 0.97, 0.97], rgb2=[0.86, 0.87, 0.89])  # fmt: skip
    repeat = 8 * half / 6.0  # 0.75 m squares whatever the floor's size
    mat = spec.add_material(name="floor", texrepeat=[repeat, repeat], reflectance=0.0)
    mat.textures[mj.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    spec.worldbody.add_geom(name="floor", type=mj.mjtGeom.mjGEOM_PLANE, size=[half, half, 0.1],
                            material="floor", friction=[1.0, 0.005, 0.0001])  # fmt: skip
    spec.add_texture(name="sky", type=mj.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mj.mjtBuiltin.mjBUILTIN_GRADIENT, width=256, height=256,
                     rgb1=[0.78, 0.86, 0.95], rgb2=[0.98, 0.98, 1.0])  # fmt: skip
    spec.worldbody.add_light(pos=[0, 0, 6], dir=[0, 0, -1], diffuse=[0.55, 0.55, 0.55],
                             castshadow=True)  # fmt: skip
    spec.worldbody.add_light(pos=[3, -3, 4], dir=[-0.5, 0.5, -0.7], diffuse=[0.3, 0.3, 0.3],
                             castshadow=False)  # fmt: skip
    spec.visual.headlight.ambient = [0.45, 0.45, 0.45]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    spec.visual.quality.shadowsize = 1024  # software EGL: a large shadow map costs 30 ms a frame


def add_diff_drive(spec, radius: float, track: float):
    """The differential drive: a free chassis whose origin is the axle's midpoint on the
    ground (the unicycle's point), two driven wheels, a caster behind."""
    mj = _mujoco()
    body = spec.worldbody.add_body(name="base", pos=[0, 0, 0])
    body.add_freejoint(name="base_free")
    hx, hy, hz = CHASSIS
    body.add_geom(name="chassis", type=mj.mjtGeom.mjGEOM_BOX, size=[hx, hy, hz],
                  pos=[-0.08, 0, radius + 0.02 + hz], mass=CHASSIS_MASS,
                  rgba=[0.15, 0.35, 0.75, 1])  # fmt: skip
    body.add_geom(name="nose", type=mj.mjtGeom.mjGEOM_BOX, size=[0.04, 0.06, 0.01],
                  pos=[hx - 0.06, 0, radius + 0.02 + 2 * hz + 0.01], mass=0.1,
                  rgba=[0.95, 0.8, 0.1, 1])  # fmt: skip
    for side, y in (("left", track / 2), ("right", -track / 2)):
        wheel = body.add_body(name=f"wheel_{side}", pos=[0, y, radius])
        wheel.add_joint(name=f"wheel_{side}", axis=[0, 1, 0], damping=0.01)
        # what is seen: a cylinder; what touches the floor: one point (a sphere of the
        # wheel's radius), as a narrow tyre does (a cylinder's two contacts would scrub)
        wheel.add_geom(type=mj.mjtGeom.mjGEOM_CYLINDER, size=[radius, WHEEL_WIDTH / 2, 0],
                       quat=[math.sqrt(0.5), math.sqrt(0.5), 0, 0], mass=WHEEL_MASS,
                       rgba=[0.1, 0.1, 0.1, 1], contype=0, conaffinity=0)  # fmt: skip
        wheel.add_geom(type=mj.mjtGeom.mjGEOM_SPHERE, size=[radius, 0, 0], mass=0.0, group=3,
                       rgba=[0, 0, 0, 0], friction=[1.2, 0.005, 0.0001])  # fmt: skip
    body.add_geom(name="caster", type=mj.mjtGeom.mjGEOM_SPHERE, size=[CASTER_RADIUS, 0, 0],
                  pos=[-2 * hx + 0.06, 0, CASTER_RADIUS], mass=0.2, friction=[0, 0, 0],
                  condim=1, priority=1, rgba=[0.3, 0.3, 0.3, 1])  # fmt: skip
    # (priority: the caster's frictionless contact wins over the floor's friction)
    return body


def diff_drive_footprint(radius: float, track: float) -> tuple[tuple, tuple]:
    """The box that holds the differential drive's body — chassis, nose, wheels, from the
    floor up — as ``(half sizes, centre in the base's frame)`` (m): what the clearance to
    obstacles is measured from (:mod:`common.sim.judge`)."""
    hx, hy, hz = CHASSIS
    back, front = -0.08 - hx, (hx - 0.06) + 0.04  # the chassis's back, the nose's tip
    side = max(hy, track / 2 + WHEEL_WIDTH / 2)
    top = radius + 0.02 + 2 * hz + 0.02  # the nose's top
    return ((front - back) / 2, side, top / 2), ((front + back) / 2, 0.0, top / 2)


def _car(spec, radius: float, track: float, wheelbase: float):
    """The car-like base as it is seen (no physics plant drives it): its origin the rear
    axle's midpoint on the ground (the model's point), a body over both axles, four
    wheels, the front ones at the wheelbase ahead."""
    mj = _mujoco()
    body = spec.worldbody.add_body(name="base", pos=[0, 0, 0])
    body.add_freejoint(name="base_free")
    hx, hy, hz = wheelbase / 2 + 0.08, track / 2 - WHEEL_WIDTH, CHASSIS[2]
    body.add_geom(name="chassis", type=mj.mjtGeom.mjGEOM_BOX, size=[hx, hy, hz],
                  pos=[wheelbase / 2, 0, radius + 0.02 + hz], mass=CHASSIS_MASS,
                  rgba=[0.15, 0.35, 0.75, 1])  # fmt: skip
    body.add_geom(name="nose", type=mj.mjtGeom.mjGEOM_BOX, size=[0.04, 0.06, 0.01],
                  pos=[wheelbase + 0.02, 0, radius + 0.02 + 2 * hz + 0.01], mass=0.1,
                  rgba=[0.95, 0.8, 0.1, 1])  # fmt: skip
    for x in (0.0, wheelbase):
        for y in (track / 2, -track / 2):
            body.add_geom(type=mj.mjtGeom.mjGEOM_CYLINDER, size=[radius, WHEEL_WIDTH / 2, 0],
                          pos=[x, y, radius], quat=[math.sqrt(0.5), math.sqrt(0.5), 0, 0],
                          mass=WHEEL_MASS, rgba=[0.1, 0.1, 0.1, 1], contype=0,
                          conaffinity=0)  # fmt: skip
    return body


def add_obstacles(spec, tables) -> None:
    """The scenario's obstacles (``[[obstacles]]``, :mod:`common.world.obstacles`) as static
    geoms of the world, named ``obstacle/NAME``: they collide with the robots' bodies."""
    from common.world.obstacles import obstacles_from

    mj = _mujoco()
    for ob in obstacles_from(tables or ()):
        yaw = ob.pose[2]
        quat = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        if ob.shape == "box":
            kind, size = mj.mjtGeom.mjGEOM_BOX, [s / 2 for s in ob.size]
        else:
            kind, size = mj.mjtGeom.mjGEOM_CYLINDER, [ob.size[0], ob.size[1] / 2, 0.0]
        spec.worldbody.add_geom(name=f"obstacle/{ob.name}", type=kind, size=size, pos=ob.center,
                                quat=quat, rgba=[0.6, 0.6, 0.6, 1])  # fmt: skip


def build(sc, cameras=None, floor: float = 6.0, body: str = "diff-drive"):
    """The whole scene of a scenario as an MjSpec: floor (``floor`` m either side of the
    origin), light, the arm on its mount, the base (``body``: a base model's,
    ``diff-drive`` or ``car``), and a meeting-point marker; ``cameras``:
    ``cameras(spec, ee_body, base_body)`` adds the marker cube on the end effector and
    the base's cameras (:func:`common.perception.camera.camera_bodies`), or None."""
    from common.arm.model import mount_of

    mj = _mujoco()
    spec = mj.MjSpec()
    spec.modelname = "rendezvous"
    add_floor_and_light(spec, floor)
    mount = mount_of(sc.get("arm.mount"))
    q = quat_of(mount.rotation)
    # what the arm stands on: a slab under its base plane (the thesis's inclined ground)
    below = mount.translation - 0.03 * mount.rotation[:, 2]
    spec.worldbody.add_geom(name="pedestal", type=mj.mjtGeom.mjGEOM_CYLINDER,
                            size=[0.16, 0.03, 0], pos=below, quat=q, rgba=[0.55, 0.55, 0.58, 1],
                            contype=0, conaffinity=0)  # fmt: skip
    frame = spec.worldbody.add_frame(pos=mount.translation, quat=q)
    frame.attach_body(arm_spec(sc).worldbody.first_body(), "arm/", "")
    if body == "car":
        base = _car(spec, sc.base.wheel_radius, sc.base.track, sc.base.wheelbase)
    else:
        base = add_diff_drive(spec, sc.base.wheel_radius, sc.base.track)
    if cameras is not None:
        cameras(spec, spec.body(f"arm/{sc.arm.ee_frame}"), base)
    add_obstacles(spec, sc.get("obstacles"))
    spec.worldbody.add_site(name="meeting_point", type=mj.mjtGeom.mjGEOM_CYLINDER,
                            size=[0.06, 0.002, 0], pos=[0, 0, 0.002],
                            rgba=[0.85, 0.1, 0.1, 0.8])  # fmt: skip
    return spec


_PROBE = (
    "import common, mujoco; "  # common prepares the backend, as in every process
    "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody/></mujoco>'); "
    "r = mujoco.Renderer(m, 8, 8); r.render(); r.close()"
)


@functools.cache
def gl_available() -> tuple[bool, str]:
    """Whether offscreen OpenGL works here (``(False, why)`` when not), tried in a child
    process: a missing GL platform can abort a process outright, not raise."""
    import subprocess
    import sys

    try:
        p = subprocess.run(
            [sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=60
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        return False, str(exc)
    if p.returncode != 0:
        lines = [ln for ln in p.stderr.strip().splitlines() if ln.strip()]
        return False, lines[-1] if lines else f"exit code {p.returncode}"
    return True, ""


class Scene:
    """Both robots of a scenario in one MuJoCo model, placed by :meth:`set_state`."""

    def __init__(self, sc, cameras=None, floor: float = 6.0, body: str = "diff-drive"):
        mj = _mujoco()
        self.mj = mj
        self.model = build(sc, cameras, floor, body).compile()
        self.data = mj.MjData(self.model)
        m = self.model
        self.arm_qpos = np.array([m.joint(j).qposadr[0] for j in _arm_joints(m)])
        self.base_qpos = m.joint("base_free").qposadr[0]
        self.ee = m.body(f"arm/{sc.arm.ee_frame}").id
        self.marker = m.site("meeting_point").id

    def set_state(self, q, pose, meeting_xy=None, show_meeting: bool = True) -> None:
        """The arm at ``q`` (full configuration), the base at ``pose = (x, y, θ)``, the
        meeting-point marker at ``meeting_xy`` (hidden without ``show_meeting``)."""
        d = self.data
        d.qpos[self.arm_qpos] = q
        x, y, th = pose
        a = self.base_qpos
        d.qpos[a : a + 7] = [x, y, 0.0, math.cos(th / 2), 0.0, 0.0, math.sin(th / 2)]
        if meeting_xy is not None:
            self.model.site_pos[self.marker][:2] = meeting_xy
        self.model.site_rgba[self.marker][3] = 0.8 if show_meeting else 0.0
        self.mj.mj_kinematics(self.model, d)

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The end effector's world position and rotation."""
        return self.data.xpos[self.ee].copy(), self.data.xmat[self.ee].reshape(3, 3).copy()


def _arm_joints(m) -> list[str]:
    """The arm's joints of the compiled model ``m`` in the URDF's chain order (MuJoCo keeps
    the URDF's movable joints, depth first: Pinocchio's configuration order)."""
    names = [m.joint(j).name for j in range(m.njnt)]
    return [n for n in names if n.startswith("arm/")]
