"""The base sees the arm: a fiducial cube on the end effector, cameras on the base, and
the end effector's pose from their images (thesis 7.2's "through their sensing units,
for example cameras").

- **Marker cube**: five ArUco markers (OpenCV's ``DICT_4X4_50``, ids 1–5,
  ``camera.marker_size`` black square on a white face of ``camera.face_size``) on the
  faces of a cube beyond the flange — the tool face (normal = the approach axis aₑ) and
  the four sides. One plate would be seen only from where aₑ points; on the thesis's
  online scenario aₑ points away from the approaching base until the very end, so the
  base would drive blind. With a cube some face looks at the base from every side.
- **Cameras** (MuJoCo cameras rendered offscreen, ``camera.width × camera.height``,
  square pixels, principal point at the image centre, ``fx = fy = (h/2)/tan(fovy/2)``;
  ``fovy`` = ``camera.fovy`` × 0.6 for the front camera, × 1 for the other): ``front``
  on a mast at the chassis's rear (out of the other camera's view), looking ahead and a
  little up (the approach: it must resolve the cube from 3–4 m), and ``up`` on a bracket
  ahead of the chassis, looking back and up at ≈ 40° (the meeting: the end effector ends
  above the base with its tool face pointing forward-down, straight at this camera).
- **Detection and pose** with OpenCV's ``aruco`` module and ``solvePnP`` (IPPE_SQUARE) per
  marker; each detected face gives the end effector's position and approach axis through
  the face's known pose on the cube; the faces seen are averaged. The camera's pose in the
  world comes from the base's own odometry (its pose) and the mount. From far a small
  marker's orientation is ambiguous (IPPE's two solutions; ≈ 48° flips seen at 2–4 m),
  so beyond ``camera.near`` the view uses only the faces' centres (the end effector
  within the cube's size), and the approach axis only from near.
"""

from __future__ import annotations

import functools
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.sim.mjmath import quat_of

__all__ = ["CAMERAS", "FACES", "CameraRig", "Detection", "add_to_scene", "intrinsics"]

DICTIONARY = "DICT_4X4_50"
# face id -> (outward normal in the end-effector frame, the face's x axis there)
FACES = {
    1: ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0)),  # the tool face: normal = aₑ
    2: ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    3: ((-1.0, 0.0, 0.0), (0.0, -1.0, 0.0)),
    4: ((0.0, 1.0, 0.0), (-1.0, 0.0, 0.0)),
    5: ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0)),
}
# camera name -> (position in the base frame, viewing direction there, fovy scale):
# the front camera's field is camera.fovy × 0.6 (it must resolve the cube from 3–4 m)
CAMERAS = {
    "front": ((-0.2, 0.0, 0.45), (1.0, 0.0, math.tan(math.radians(12.0))), 0.6),
    "up": ((0.30, 0.0, 0.25), (-0.77, 0.0, 0.64), 1.0),
}


def _cv2():
    import cv2

    return cv2


def _frame(normal, x_axis) -> np.ndarray:
    """The rotation whose columns are x, y, z = (x_axis, normal × x_axis, normal)."""
    z = np.asarray(normal, float)
    x = np.asarray(x_axis, float)
    return np.column_stack((x, np.cross(z, x), z))


def cube_center(cam) -> np.ndarray:
    """The cube's centre in the end-effector frame: just beyond the flange, on aₑ
    (``cam``: the ``[camera]`` parameters)."""
    return np.array((0.0, 0.0, 0.5 * cam.face_size + 0.01))


def face_pose(cam, face: int) -> tuple[np.ndarray, np.ndarray]:
    """``(R, p)`` of a face (its marker frame: x right, y up, z out of the face) in the
    end-effector frame."""
    normal, x_axis = FACES[face]
    R = _frame(normal, x_axis)
    return R, cube_center(cam) + 0.5 * cam.face_size * np.asarray(normal, float)


@functools.cache
def _texture_dir() -> Path:
    """This process's own folder for the markers' textures (0700, removed at exit): a
    file of the shared temporary folder could be half-written by another process — the
    camera worker, a parallel run — or planted by another user."""
    import atexit
    import shutil

    d = Path(tempfile.mkdtemp(prefix="rendezvous-aruco-"))
    atexit.register(shutil.rmtree, d, True)
    return d


@functools.cache
def _marker_png(face: int, pixels: int, quiet: int) -> str:
    """A face's texture: its marker with a white margin, written once per process."""
    cv2 = _cv2()
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, DICTIONARY))
    img = cv2.aruco.generateImageMarker(d, face, pixels)
    img = cv2.copyMakeBorder(img, quiet, quiet, quiet, quiet, cv2.BORDER_CONSTANT, value=255)
    path = _texture_dir() / f"aruco-{face}-{pixels}-{quiet}.png"
    if not cv2.imwrite(str(path), np.dstack([img] * 3)):
        from common.core.errors import RendezvousError

        raise RendezvousError(f"the marker texture {path} could not be written")
    return str(path)


def camera_rotation(direction) -> np.ndarray:
    """A MuJoCo camera's rotation (it looks along its −z, y up) looking along
    ``direction`` with the world's z up."""
    f = np.asarray(direction, float) / np.linalg.norm(direction)
    x = np.cross(f, (0.0, 0.0, 1.0))
    x /= np.linalg.norm(x)
    y = np.cross(x, f)
    return np.column_stack((x, y, -f))


def camera_bodies(cam):
    """What a scene calls to add the marker cube and the cameras
    (``cameras(spec, ee_body, base_body)``, :class:`~common.sim.scene.Scene`) with the
    ``[camera]`` parameters ``cam``."""
    return functools.partial(add_to_scene, cam=cam)


def add_to_scene(spec, ee_body, base_body, cam) -> None:
    """The marker cube on ``ee_body`` and the cameras (and the front camera's mast) on
    ``base_body`` of a MuJoCo spec (``cam``: the ``[camera]`` parameters)."""
    import mujoco

    h, s = 0.5 * cam.face_size, cam.marker_size
    pixels = 240
    quiet = round(pixels * (cam.face_size / s - 1.0) / 2.0)
    mesh = spec.add_mesh(name="marker_face")
    t = -0.001  # a 1 mm slab: the marker on its outer face
    mesh.uservert = [-h, -h, 0, h, -h, 0, h, h, 0, -h, h, 0, -h, -h, t, h, -h, t, h, h, t, -h, h, t]
    mesh.usertexcoord = [0, 1, 1, 1, 1, 0, 0, 0] * 2
    mesh.userface = [0, 1, 2, 0, 2, 3, 4, 6, 5, 4, 7, 6]
    mesh.userfacetexcoord = [0, 1, 2, 0, 2, 3, 4, 6, 5, 4, 7, 6]
    ee_body.add_geom(
        name="marker_cube",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[h * 0.999] * 3,
        pos=cube_center(cam),
        rgba=[0.96, 0.96, 0.96, 1],
        contype=0,
        conaffinity=0,
        mass=0.0,
    )
    for face in FACES:
        tex = spec.add_texture(
            name=f"aruco_{face}",
            type=mujoco.mjtTexture.mjTEXTURE_2D,
            file=_marker_png(face, pixels, quiet),
        )
        mat = spec.add_material(name=f"aruco_{face}")
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
        R, p = face_pose(cam, face)
        ee_body.add_geom(
            name=f"marker_{face}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname="marker_face",
            material=f"aruco_{face}",
            pos=p,
            quat=quat_of(R).tolist(),
            contype=0,
            conaffinity=0,
            mass=0.0,
        )
    mx, _, mast_top = CAMERAS["front"][0]
    base_body.add_geom(
        name="bracket",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.07, 0.01, 0.01],
        pos=[CAMERAS["up"][0][0] - 0.07, 0, CAMERAS["up"][0][2] - 0.02],
        rgba=[0.3, 0.3, 0.3, 1],
        contype=0,
        conaffinity=0,
        mass=0.1,
    )
    base_body.add_geom(
        name="mast",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.012, mast_top / 2, 0],
        pos=[mx, 0, mast_top / 2],
        rgba=[0.3, 0.3, 0.3, 1],
        contype=0,
        conaffinity=0,
        mass=0.2,
    )
    for name, (pos, direction, scale) in CAMERAS.items():
        c = base_body.add_camera(name=f"cam_{name}", pos=list(pos), fovy=cam.fovy * scale)
        c.quat = quat_of(camera_rotation(direction)).tolist()


def intrinsics(cam, name: str) -> np.ndarray:
    """Camera ``name``'s 3 × 3 intrinsic matrix (OpenCV convention; ``cam``: the
    ``[camera]`` parameters)."""
    f = 0.5 * cam.height / math.tan(math.radians(cam.fovy * CAMERAS[name][2]) / 2.0)
    return np.array(((f, 0.0, cam.width / 2.0), (0.0, f, cam.height / 2.0), (0.0, 0.0, 1.0)))


@dataclass
class Detection:
    """What one frame of one camera tells of the end effector, in the world frame."""

    camera: str
    faces: list  # the marker ids seen
    p: np.ndarray  # end-effector position
    a: np.ndarray  # approach axis
    centres: np.ndarray  # the seen faces' centres (robust where the orientation is not)


_CV_TO_MJ = np.diag((1.0, -1.0, -1.0))  # OpenCV's camera frame (z ahead, y down) → MuJoCo's


class CameraRig:
    """Renders the base's cameras in a :class:`~common.sim.scene.Scene` built with the
    cameras, and finds the end effector in the images."""

    def __init__(self, scene, cam, seed: int = 0):
        cv2 = _cv2()
        self.scene, self.cam, self.mj = scene, cam, scene.mj
        quality = scene.model.vis.quality  # the offscreen buffer's multisampling, read as
        kept, quality.offsamples = quality.offsamples, int(cam.samples)  # it is made
        try:
            self.renderer = scene.mj.Renderer(scene.model, cam.height, cam.width)
        finally:
            quality.offsamples = kept
        self.K = {n: intrinsics(cam, n) for n in CAMERAS}
        from common.perception.camera_model import CameraModel

        self.model = CameraModel(cam, self.K, seed)  # a real camera's flaws (camera.ideal: none)
        self.dist = self.model.distortion()  # the calibration the detector is given
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, DICTIONARY))
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        self.detector = cv2.aruco.ArucoDetector(d, params)
        s = cam.marker_size / 2.0
        self.obj = np.array(((-s, s, 0.0), (s, s, 0.0), (s, -s, 0.0), (-s, -s, 0.0)))
        self.faces = {f: face_pose(cam, f) for f in FACES}
        self.cams = {n: scene.model.camera(f"cam_{n}").id for n in CAMERAS}

    def render(self, name: str) -> np.ndarray:
        """The RGB image of camera ``name`` at the scene's current state."""
        mj = self.mj
        mj.mj_camlight(self.scene.model, self.scene.data)  # cameras follow the base
        self.renderer.update_scene(self.scene.data, camera=self.cams[name])
        flags = self.renderer.scene.flags  # software GL: no shadows, reflections
        flags[mj.mjtRndFlag.mjRND_SHADOW] = flags[mj.mjtRndFlag.mjRND_REFLECTION] = False
        return self.renderer.render()

    def frame(self, name: str, tick: int, t: float, heading: float) -> np.ndarray:
        """What camera ``name`` delivers at tick ``tick`` (time ``t``, the base's
        ``heading``): the rendered image through :class:`CameraModel`'s flaws."""
        return self.model.apply(self.render(name), name, tick, t, heading)

    def camera_pose(self, name: str, base_pose) -> tuple[np.ndarray, np.ndarray]:
        """The camera's world rotation (MuJoCo convention) and position, from the base's
        pose (its odometry) and the mount."""
        x, y, th = base_pose
        c, s = math.cos(th), math.sin(th)
        Rb = np.array(((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0)))
        pos, direction, _ = CAMERAS[name]
        return Rb @ camera_rotation(direction), np.array((x, y, 0.0)) + Rb @ np.asarray(pos, float)

    def detect(self, image: np.ndarray, name: str, base_pose) -> Detection | None:
        """The end effector seen in ``image`` of camera ``name`` (None: no face found)."""
        return self.pose(self.find(image), name, base_pose)

    def find(self, image: np.ndarray):
        """The markers' corners and ids in ``image`` (``(corners, ids)``, ids None: none)."""
        cv2 = _cv2()
        gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        corners, ids, _ = self.detector.detectMarkers(gray)
        return corners, ids

    def pose(self, found, name: str, base_pose) -> Detection | None:
        """The end effector from the markers :meth:`find` found (each face's pose by
        ``solvePnP`` with the calibration, distortion included)."""
        cv2 = _cv2()
        corners, ids = found
        if ids is None:
            return None
        Rwc, pwc = self.camera_pose(name, base_pose)
        ps, axes, seen, centres = [], [], [], []
        for c, face in zip(corners, np.asarray(ids).ravel(), strict=True):
            if int(face) not in self.faces:
                continue
            ok, rvec, tvec = cv2.solvePnP(
                self.obj,
                c.reshape(4, 2).astype(float),
                self.K[name],
                self.dist,
                flags=cv2.SOLVEPNP_IPPE_SQUARE,
            )
            if not ok:
                continue
            Rcm, _ = cv2.Rodrigues(rvec)
            Rwm = Rwc @ _CV_TO_MJ @ Rcm  # the marker's frame in the world
            pwm = pwc + Rwc @ _CV_TO_MJ @ tvec.ravel()
            Rem, pem = self.faces[int(face)]
            Rwe = Rwm @ Rem.T  # the end effector's frame
            ps.append(pwm - Rwe @ pem)
            axes.append(Rwe[:, 2])
            seen.append(int(face))
            centres.append(pwm)
        if not seen:
            return None
        a = np.mean(axes, axis=0)
        return Detection(
            name, seen, np.mean(ps, axis=0), a / np.linalg.norm(a), np.mean(centres, axis=0)
        )
