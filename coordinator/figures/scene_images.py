"""Both robots in the MuJoCo scene (the thesis's figure 6.12): ``scene_start.png``,
``scene_end.png`` and an animation ``scene.gif`` of the run — the base's and the end
effector's paths and the meeting point drawn in — from any run's trajectory (the
kinematic plant's too)."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from common.base import TABLE as BASES
from common.perception.sensing import sensing_mode
from coordinator.figures.style import save_image

__all__ = ["write_scene_images"]

SIZE = (640, 480)  # width, height of the snapshots (shadows, multisampling)
GIF = "scene.gif"  # the animation's file
ANIMATION = (400, 300, 48)  # width, height, frames of the animation (plain: software GL)


def _camera(mj, traj, i: int | None = None):
    """A fixed camera that frames both robots over the whole run — or, with ``i``, both
    robots as they stand at tick ``i`` (the end's close-up: over the whole 3 m path the
    robots filled a tenth of the picture)."""
    if i is None:
        pts = np.vstack([traj.base[:, :2], traj.p_e[:, :2], np.zeros((1, 2))])
        reach = 1.2
    else:
        pts = np.vstack([traj.base[i, :2], traj.p_e[i, :2], np.zeros((1, 2))])
        reach = 1.1  # the arm's pedestal, its reach and the base's body in the picture
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    cam = mj.MjvCamera()
    cam.type = mj.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.25]
    cam.distance = 1.4 * max(float(np.max(hi - lo)), reach) + (0.8 if i is None else 0.5)
    cam.azimuth, cam.elevation = 150.0, -52.0 if i is None else -40.0
    return cam


def _path(mj, scn, points, rgba, segments: int, width=0.006):
    """A polyline of capsules in the scene's user geometry (thinned to ``segments``)."""
    step = max(1, len(points) // segments)
    pts = points[::step]
    for a, b in itertools.pairwise(pts):
        if scn.ngeom >= scn.maxgeom or np.allclose(a, b):
            continue
        g = scn.geoms[scn.ngeom]
        mj.mjv_initGeom(g, mj.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                        np.asarray(rgba, np.float32))  # fmt: skip
        mj.mjv_connector(g, mj.mjtGeom.mjGEOM_CAPSULE, width, np.asarray(a, float),
                         np.asarray(b, float))  # fmt: skip
        scn.ngeom += 1


def _frame(scene, renderer, cam, traj, i: int, meeting, segments: int = 150):
    """Tick ``i``; ``meeting`` is ``(xy, t_from)``: the marker is shown from ``t_from`` on
    (online: the switch, when the robots agree on it; never when ``t_from`` is None)."""
    mj = scene.mj
    xy, t_from = meeting
    scene.set_state(traj.q[i], traj.base[i], xy, t_from is not None and traj.t[i] >= t_from)
    renderer.update_scene(scene.data, camera=cam)
    base_path = np.c_[traj.base[: i + 1, :2], np.full(i + 1, 0.004)]
    _path(mj, renderer.scene, base_path, (0.15, 0.35, 0.75, 0.9), segments)
    _path(mj, renderer.scene, traj.p_e[: i + 1], (1.0, 0.45, 0.05, 0.9), segments)
    return renderer.render()


def meeting_of(summary, traj):
    """Where the robots meet and from when it is known: the planned point from the start
    (offline); online the end effector's floor projection at the switch, from the switch
    on (before it there is no meeting point: the base tracks the moving end effector)."""
    if summary.plan is not None:
        return np.asarray(summary.plan["p_f"][:2]), 0.0
    ts = summary.rendezvous.t_switch
    if ts is None:
        return None, None
    i = min(round(ts / float(traj.t[1] - traj.t[0])), len(traj.t) - 1)
    return traj.p_e[i, :2], ts


def floor_size(traj) -> float:
    """The floor's half size: the default 6 m, or more for paths that go farther."""
    far = float(np.max(np.abs(np.vstack([traj.base[:, :2], traj.p_e[:, :2]]))))
    return max(6.0, far + 1.0)


def _rig(scene, sc):
    """The base's cameras, rendering small for the animation's inset."""
    from common.perception.camera import CameraRig

    return CameraRig(scene, sc.camera, sc.network.seed)


def _camera_view(rig, traj, i: int):
    """The view of the camera facing the end effector (the up camera near it, the front
    one farther), half the animation's width, with the detected markers outlined."""
    from PIL import Image, ImageDraw

    d = float(np.hypot(*(traj.p_e[i, :2] - traj.base[i, :2])))
    name = "up" if d < 0.6 else "front"
    rig.scene.set_state(traj.q[i], traj.base[i])
    img = rig.frame(name, i, float(traj.t[i]), float(traj.base[i][2]))  # as the camera delivers it
    det = rig.detect(img, name, traj.base[i])
    w = ANIMATION[0] // 2  # a panel beside the scene
    view = Image.fromarray(img).resize((w, round(w * img.shape[0] / img.shape[1])))
    draw = ImageDraw.Draw(view)
    draw.rectangle((0, 0, view.width - 1, view.height - 1), outline=(255, 255, 255), width=2)
    label = f"{name}: " + (f"{det.faces}" if det else "no marker")
    draw.rectangle((2, 2, 6 + 6 * len(label), 14), fill=(0, 0, 0))
    draw.text((4, 3), label, fill=(255, 255, 0) if det else (255, 90, 90))
    return view


class Cancelled(Exception):  # noqa: N818 - a request, not an error
    """The scene's images were asked to stop (``cancel`` set): nothing half-written left."""


def write_scene_images(out: Path, sc, traj, summary, cancel=None) -> list[str]:
    """The snapshots at the start and the end and the animation; returns their paths
    (empty, with a line on stderr, where offscreen OpenGL is not available). ``cancel``:
    an event that stops it between frames (raising :class:`Cancelled`)."""

    def check() -> None:
        if cancel is not None and cancel.is_set():
            raise Cancelled("the scene's images were interrupted")

    import sys

    from common.sim.scene import Scene, gl_available

    ok, why = gl_available()
    if not ok:
        print(f"rendezvous: no offscreen OpenGL here ({why}): scene images skipped "
              "(set MUJOCO_GL=egl where an EGL driver exists)", file=sys.stderr)  # fmt: skip
        return []
    from PIL import Image

    seeing = sensing_mode(sc.network.sensing).scene_cameras  # the cube and the cameras too
    model = BASES.entries.get(summary.base_model)  # a third party's, if installed still
    body = model.body if model is not None else "diff-drive"
    from common.perception.camera import camera_bodies

    cams = camera_bodies(sc.camera) if seeing else None
    scene = Scene(sc, cameras=cams, floor=floor_size(traj), body=body)
    mj, cam, meeting = scene.mj, _camera(scene.mj, traj), meeting_of(summary, traj)
    rig = _rig(scene, sc) if seeing else None
    files = []
    n = len(traj.t)
    with mj.Renderer(scene.model, SIZE[1], SIZE[0]) as r:
        close = _camera(mj, traj, n - 1)  # the end: the robots at the handover, close up
        for name, i, c in (("scene_start.png", 0, cam), ("scene_end.png", n - 1, close)):
            check()
            save_image(Image.fromarray(_frame(scene, r, c, traj, i, meeting)), out / name)
            files.append(str(out / name))
    w, h, count = ANIMATION
    scene.model.light_castshadow[:] = 0  # software rendering: shadows double a frame's cost
    scene.model.vis.quality.offsamples = 0
    frames = []
    with mj.Renderer(scene.model, h, w) as r:
        for i in np.linspace(0, n - 1, count).round().astype(int):
            check()
            img = Image.fromarray(_frame(scene, r, cam, traj, int(i), meeting, 40))
            if rig is not None:  # the base's camera view in a panel beside the scene
                view = _camera_view(rig, traj, int(i))
                panel = Image.new("RGB", (w + view.width + 8, h), (24, 24, 28))
                panel.paste(img, (0, 0))
                panel.paste(view, (w + 4, (h - view.height) // 2))
                img = panel
            frames.append(img)
    duration = max(20, int(1000 * traj.t[-1] / count / 4))  # 4x real time
    check()
    save_image(frames[0], out / GIF, save_all=True, append_images=frames[1:],
               duration=duration, loop=0)  # fmt: skip
    files.append(str(out / GIF))
    return files
