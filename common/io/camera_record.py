"""The base's camera frames in ``run.mcap`` (``--sensing camera``): what each camera
delivered — as ``foxglove.CompressedImage`` (JPEG) — with its ``foxglove.CameraCalibration``
(the intrinsics and the distortion the detector was given) and the markers it found as
``foxglove.ImageAnnotations`` (each marker's outline and id), on
``/camera/<name>/image``, ``…/calibration`` and ``…/annotations``; each camera's optical
frame ``cam_<name>`` is placed on the base (``/camera/tf``) so that Foxglove's 3D panel
draws its frustum on the moving base. The frames are kept at ``camera.record_fps``."""

from __future__ import annotations

import numpy as np

__all__ = ["log_shots"]

_OPTICAL = np.diag((1.0, -1.0, -1.0))  # MuJoCo's camera frame (y up, looking along −z) → OpenCV's


def _ns(t: float) -> int:
    return round(float(t) * 1e9)


def log_shots(log, context, shots: list, sc, t0: float, parent: str) -> None:
    """Write ``shots`` on camera channels in Foxglove ``context`` (the messages built with
    :class:`~common.io.recording.RunLog` ``log``'s helpers), the cameras' mounts on the
    base's frame ``parent`` at ``t0``."""
    import pinocchio as pin
    from foxglove import channels as ch

    from common.perception.camera import CAMERAS, camera_rotation, intrinsics
    from common.perception.camera_model import CameraModel

    m, ctx = log.m, {"context": context}
    K = {n: intrinsics(sc.camera, n) for n in CAMERAS}
    dist = [float(v) for v in CameraModel(sc.camera, K, sc.network.seed).distortion()]
    tfs = []
    for name, (pos, direction, _) in CAMERAS.items():
        quat = pin.Quaternion(camera_rotation(direction) @ _OPTICAL)
        quat.normalize()
        x, y, z, w = (float(v) for v in quat.coeffs())
        tfs.append(m.FrameTransform(
            timestamp=log._stamp(t0), parent_frame_id=parent, child_frame_id=f"cam_{name}",
            translation=log._vec(pos), rotation=m.Quaternion(x=x, y=y, z=z, w=w)))  # fmt: skip
    ch.FrameTransformsChannel("/camera/tf", **ctx).log(
        m.FrameTransforms(transforms=tfs), log_time=_ns(t0)
    )
    chans = {
        n: (
            ch.CompressedImageChannel(f"/camera/{n}/image", **ctx),
            ch.CameraCalibrationChannel(f"/camera/{n}/calibration", **ctx),
            ch.ImageAnnotationsChannel(f"/camera/{n}/annotations", **ctx),
        )
        for n in CAMERAS
    }
    w, h = int(sc.camera.width), int(sc.camera.height)
    seen = m.Color(r=0.1, g=0.9, b=0.2, a=1.0)
    for s in shots:
        name, t = s["camera"], s["t"]
        image, calib, notes = chans[name]
        stamp, ns, frame = log._stamp(t), _ns(t), f"cam_{name}"
        k = K[name]
        image.log(m.CompressedImage(timestamp=stamp, frame_id=frame, data=s["jpeg"],
                                    format="jpeg"), log_time=ns)  # fmt: skip
        calib.log(m.CameraCalibration(
            timestamp=stamp, frame_id=frame, width=w, height=h, distortion_model="plumb_bob",
            D=dist, K=[float(v) for v in k.ravel()], R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
            P=[k[0, 0], 0.0, k[0, 2], 0.0, 0.0, k[1, 1], k[1, 2], 0.0, 0.0, 0.0, 1.0, 0.0],
        ), log_time=ns)  # fmt: skip
        points = [m.PointsAnnotation(
            timestamp=stamp, type=m.PointsAnnotationType.LineLoop, outline_color=seen,
            thickness=2.0, points=[m.Point2(x=float(u), y=float(v)) for u, v in corners])
            for _, corners in s["markers"]]  # fmt: skip
        texts = [m.TextAnnotation(
            timestamp=stamp, position=m.Point2(x=float(c[0][0]), y=float(c[0][1]) - 4.0),
            text=f"id {i}", font_size=14.0, text_color=seen)
            for i, c in s["markers"]]  # fmt: skip
        notes.log(m.ImageAnnotations(points=points, texts=texts), log_time=ns)
