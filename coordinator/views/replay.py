"""An interactive 3D replay of a saved run in the browser (``rendezvous replay``), served
by ``viser``: the MuJoCo scene of both robots — the same geometry as the scene's images,
so the arm is drawn from the URDF the kinematics load — the floor, the meeting point,
both paths, and a timeline to scrub and play.

The poses come from the MuJoCo scene's kinematics at every shown frame
(:class:`ReplayFrames`); the server only moves what it was given.
"""

from __future__ import annotations

import contextlib
import io
import threading
import time

import numpy as np

from common.perception.sensing import sensing_mode

__all__ = ["ReplayFrames", "serve"]

FPS = 30  # frames per second of the run's clock that the timeline holds


class ReplayFrames:
    """Every visible geometry of the scene and its world pose at each frame (the run's
    ticks thinned to :data:`FPS`)."""

    def __init__(self, saved):
        from common.io.recording import meeting_point
        from common.sim.scene import Scene

        T = saved.trajectory
        sc = saved.scenario
        # the cube, the mast where the base senses with cameras
        from common.perception.camera import camera_bodies

        seeing = sensing_mode(sc.network.sensing).scene_cameras
        self.scene = Scene(sc, cameras=camera_bodies(sc.camera) if seeing else None)
        mj, model = self.scene.mj, self.scene.model
        dt = float(T.t[1] - T.t[0]) if len(T) > 1 else 1.0
        step = max(1, round(1.0 / (FPS * dt)))
        self.rows = np.r_[np.arange(0, len(T), step), len(T) - 1]
        self.rows = np.unique(self.rows)
        self.t = T.t[self.rows]
        self.meeting = meeting_point(saved.summary, T)
        G = mj.mjtGeom
        kinds = {
            int(G.mjGEOM_BOX): "box",
            int(G.mjGEOM_SPHERE): "sphere",
            int(G.mjGEOM_CYLINDER): "cylinder",
            int(G.mjGEOM_CAPSULE): "capsule",
        }
        self.geoms = [
            (g, kinds[int(model.geom_type[g])], model.geom_size[g].copy(), model.geom_rgba[g])
            for g in range(model.ngeom)
            if int(model.geom_type[g]) in kinds and model.geom_rgba[g][3] > 0.05
        ]
        ids = [g for g, *_ in self.geoms]
        n = len(self.rows)
        self.pos = np.empty((n, len(ids), 3))
        self.wxyz = np.empty((n, len(ids), 4))
        cam_ids = self._cameras(sc, n)
        quat = np.empty(4)
        for k, i in enumerate(self.rows):
            self.scene.set_state(T.q[i], T.base[i], self.meeting)
            d = self.scene.data
            self.pos[k] = d.geom_xpos[ids]
            for j, g in enumerate(ids):
                mj.mju_mat2Quat(quat, d.geom_xmat[g])
                self.wxyz[k, j] = quat
            if cam_ids:
                self._camera_poses(k, cam_ids)
        self.ee_path = T.p_e
        self.base_path = np.c_[T.base[:, :2], np.full(len(T), 0.004)]
        route = saved.summary.route  # the path planned around obstacles, if there was one
        self.route = None
        if route is not None:
            P = np.asarray(route["path"], float)
            self.route = np.c_[P, np.full(len(P), 0.006)]
        self.fix = _fixes(saved.summary.camera_frames, self.t)

    def _cameras(self, sc, n: int) -> list:
        """The base's cameras (a sensing base's scene): ``cameras`` name → (fovy rad,
        aspect), ``cam_pos``/``cam_wxyz`` (``n`` frames × cameras × 3/4) to be filled by
        :meth:`_camera_poses`; returns their MuJoCo ids."""
        model = self.scene.model
        ids = {name: model.camera(f"cam_{name}").id for name in _camera_names(model)}
        aspect = float(sc.camera.width) / float(sc.camera.height)
        self.cameras = {m: (np.radians(float(model.cam_fovy[i])), aspect) for m, i in ids.items()}
        self.cam_pos, self.cam_wxyz = np.empty((n, len(ids), 3)), np.empty((n, len(ids), 4))
        return list(ids.values())

    def _camera_poses(self, k: int, cam_ids: list) -> None:
        """Frame ``k``'s camera poses at the scene's current state, in OpenCV's convention
        (z ahead, y down), as a frustum is drawn."""
        mj, d = self.scene.mj, self.scene.data
        mj.mj_camlight(self.scene.model, d)
        quat, flip = np.empty(4), np.diag((1.0, -1.0, -1.0))  # MuJoCo's camera → OpenCV's
        for c, cid in enumerate(cam_ids):
            self.cam_pos[k, c] = d.cam_xpos[cid]
            mj.mju_mat2Quat(quat, (d.cam_xmat[cid].reshape(3, 3) @ flip).ravel())
            self.cam_wxyz[k, c] = quat

    def frame_at(self, t: float) -> int:
        """The frame shown at run time ``t``."""
        return int(np.clip(np.searchsorted(self.t, t - 1e-9), 0, len(self.t) - 1))


FIX_HOLD = 0.3  # s: a camera fix is shown this long after its frame


def _camera_names(model) -> list:
    """The base's cameras in the scene (``cam_<name>``), none without them."""
    names = [model.camera(i).name for i in range(model.ncam)]
    return [n[4:] for n in names if n.startswith("cam_")]


def _fixes(frames, t: np.ndarray) -> np.ndarray:
    """At each shown time, the position the base's view took of the newest camera fix
    at most :data:`FIX_HOLD` old (NaN: none) — the estimate beside the truth (the cube)."""
    out = np.full((len(t), 3), np.nan)
    seen = sorted((f[0], f[7]) for f in frames or () if len(f) > 7 and f[7] is not None)
    if not seen:
        return out
    tf = np.array([s[0] for s in seen])
    xyz = np.array([s[1] for s in seen], float)
    k = np.searchsorted(tf, t + 1e-9, side="right") - 1
    ok = (k >= 0) & (t - tf[np.maximum(k, 0)] <= FIX_HOLD)
    out[ok] = xyz[k[ok]]
    return out


def _rgb(rgba) -> tuple[int, int, int]:
    return tuple(round(255 * float(c)) for c in rgba[:3])


def _segments(points: np.ndarray, most: int = 800) -> np.ndarray:
    step = max(1, len(points) // most)
    p = points[::step]
    return np.stack([p[:-1], p[1:]], axis=1)


def _add_geometry(server, frames: ReplayFrames) -> list:
    scn, handles = server.scene, []
    for j, (_, kind, size, rgba) in enumerate(frames.geoms):
        name, color = f"/robots/g{j}", _rgb(rgba)
        pose = {"position": frames.pos[0, j], "wxyz": frames.wxyz[0, j]}
        if kind == "box":
            h = scn.add_box(name, color=color, dimensions=tuple(2 * size), **pose)
        elif kind == "sphere":
            h = scn.add_icosphere(name, radius=float(size[0]), color=color, **pose)
        else:  # cylinder (a capsule drawn as its cylinder)
            h = scn.add_cylinder(
                name, radius=float(size[0]), height=float(2 * size[1]), color=color, **pose
            )
        handles.append(h)
    return handles


def _add_static(server, frames: ReplayFrames) -> list:
    """The floor, the paths (and the route planned around obstacles), the meeting point;
    and the cameras' frustums and the fix marker, which move (returned: their handles)."""
    scn, handles = server.scene, []
    scn.add_grid(
        "/floor",
        width=12.0,
        height=12.0,
        cell_size=0.5,
        section_size=1.0,
        position=(0.0, 0.0, -0.001),
    )
    scn.add_line_segments(
        "/paths/end_effector", _segments(frames.ee_path), (255, 115, 13), thickness=0.006
    )
    scn.add_line_segments(
        "/paths/base", _segments(frames.base_path), (38, 89, 191), thickness=0.006
    )
    if frames.route is not None:  # dashed in the figures; a purple line on the floor here
        scn.add_line_segments(
            "/paths/route", _segments(frames.route), (150, 90, 200), thickness=0.004
        )
    for c, (name, (fov, aspect)) in enumerate(frames.cameras.items()):
        handles.append(scn.add_camera_frustum(
            f"/cameras/{name}", fov=fov, aspect=aspect, scale=0.15, color=(40, 160, 60),
            position=frames.cam_pos[0, c], wxyz=frames.cam_wxyz[0, c]))  # fmt: skip
    if frames.meeting is not None:
        x, y = frames.meeting
        scn.add_cylinder(
            "/meeting_point",
            radius=0.06,
            height=0.004,
            color=(217, 26, 26),
            position=(float(x), float(y), 0.002),
        )
    if frames.cameras:  # what the cameras saw of the end effector, beside the cube
        # a cage about the fix: the cube (the truth) sits within it when they agree
        cage = {"wireframe": True, "subdivisions": 1, "visible": False}
        handles.append(scn.add_icosphere("/cameras/fix", radius=0.1, color=(40, 200, 60), **cage))
    return handles


def serve(
    saved,
    host: str = "127.0.0.1",
    port: int = 8080,
    speed: float = 1.0,
    ready=None,
    stop: threading.Event | None = None,
    at: float = 0.0,
) -> None:
    """Serve the replay of ``saved`` until ``stop`` is set (or forever), showing run
    time ``at`` first; ``ready(url)`` is called once the page can be opened."""
    import viser

    from common.net.transport import free_port
    from coordinator.views.gate import OriginGate

    frames = ReplayFrames(saved)
    gate = OriginGate(host, port, free_port())  # who may open the page (its own module)
    with contextlib.redirect_stdout(io.StringIO()):  # viser's banner: the caller says where
        server = viser.ViserServer(host="127.0.0.1", port=gate.backend, verbose=False)
    gate.backend = server.get_port()  # viser takes the next port where that one is taken
    server.scene.set_up_direction("+z")
    moving = _add_static(server, frames)
    handles = _add_geometry(server, frames)
    pts = np.vstack([frames.base_path[:, :2], frames.ee_path[:, :2], np.zeros((1, 2))])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    center = np.r_[(lo + hi) / 2, 0.3]
    reach = max(float(np.max(hi - lo)), 1.5)  # frame both robots over the whole run
    server.initial_camera.look_at = tuple(center)
    server.initial_camera.position = tuple(center + reach * np.array([-0.55, -0.7, 0.6]))
    gui = server.gui
    gui.add_markdown(f"**{saved.label}**")
    if frames.cameras:
        gui.add_markdown(
            "green: the base's cameras, and a cage about their newest fix of "
            "the end effector (the cube is the truth)"
        )
    t_end = float(frames.t[-1])
    at = min(max(float(at), 0.0), t_end)
    slider = gui.add_slider("t (s)", min=0.0, max=t_end, step=float(1.0 / FPS), initial_value=at)
    play = gui.add_checkbox("play", initial_value=False)
    rate = gui.add_dropdown(
        "speed",
        options=("0.25", "0.5", "1", "2", "4"),
        initial_value=str(speed if speed in (0.25, 0.5, 2, 4) else 1),
    )

    def show(k: int) -> None:
        with server.atomic():
            for j, h in enumerate(handles):
                h.position = frames.pos[k, j]
                h.wxyz = frames.wxyz[k, j]
            for c in range(len(frames.cameras)):
                moving[c].position, moving[c].wxyz = frames.cam_pos[k, c], frames.cam_wxyz[k, c]
            if frames.cameras:
                fix, marker = frames.fix[k], moving[-1]
                marker.visible = bool(np.all(np.isfinite(fix)))
                if marker.visible:
                    marker.position = fix

    slider.on_update(lambda _: show(frames.frame_at(slider.value)))
    show(frames.frame_at(at))
    if ready is not None:
        ready(gate.url("http"))
    stop = stop or threading.Event()
    last = time.monotonic()
    try:
        while not stop.is_set():
            time.sleep(1.0 / FPS)
            now = time.monotonic()
            if play.value:
                t = slider.value + (now - last) * float(rate.value)
                slider.value = 0.0 if t > t_end else round(t, 6)
            last = now
    finally:
        gate.close()
        server.stop()
