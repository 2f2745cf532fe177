"""The base's view of the end effector from its cameras (``network.sensing = "camera"``):
the sensor that renders and detects at the cameras' rate, and the Kalman filter that
fuses its fixes — each with its latency — with the base's odometry.

The filter is the constant-velocity model of the network view
(:class:`~common.control.estimation.ConstantVelocityKF`, ``[px, py, θ, vx, vy, θ̇]``) measuring
only ``[px, py, θ]``, with a variance that grows with the range (a marker's pose from
far is poor); beyond ``camera.near`` a fix is the faces' centre with the cube's size as
its uncertainty, and no heading. A fix is folded in at its capture time once its
latency has passed, unless it is an outlier: a fix whose squared Mahalanobis distance
to the prediction exceeds ``camera.gate`` is rejected, and ``camera.gate_reinit``
rejections in a row re-initialise the filter on the newest fix (so the gate cannot lock
onto a wrong track); the estimate is predicted to now. What the base does without a fix:

- never seen yet: **search** — ``camera.search = "mount"``: turn the front camera to
  where the arm is bolted down and scan about it while closing in; ``"rotate"``: rotate
  in place at ``camera.search_rate``;
- lost for less than ``camera.predict_for``: **predict** — the filter's extrapolation;
- lost for longer: **hold** — the last estimate with its rates zeroed (the end effector
  is taken to stand where it was last seen).

Every frame is counted (detected or not) with the ground truth beside what was seen.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from common.control.controllers import EndEffectorInfo

__all__ = ["CameraEEView", "CameraSensor", "CameraSetup", "shot"]


@dataclass(frozen=True)
class CameraSetup:
    """What the base's cameras and their view need, typed (the assembly makes it of a
    scenario: :func:`common.assembly.factory.camera_setup`).

    Attributes:
        cam: the ``[camera]`` parameters (:class:`~common.core.fields.Params`).
        seed: the seed of the sensor noise's stream (``network.seed``).
        mount_xy: where the arm is bolted down on the floor (m).
        q_ee: the view filter's acceleration noise per step (``network.kf.q_ee``).
        switch_qdot, r_min: the online scheme's phase switch and θd's range (rad/s, m).
        scene: ``scene()`` → the MuJoCo scene of both robots with the cameras.
    """

    cam: Any
    seed: int
    mount_xy: tuple
    q_ee: float
    switch_qdot: float
    r_min: float
    scene: Any


class CameraEEView:
    """The base's estimate of the end effector from camera fixes."""

    def __init__(self, setup: CameraSetup, dt: float):
        from common.control.estimation import constant_velocity_filter

        cam, self.dt = setup.cam, dt
        self.r_min, self.switch_qdot = setup.r_min, setup.switch_qdot
        self.switch_speed, self.predict_for = cam.switch_speed, cam.predict_for
        self.search_rate, self.latency, self.r0 = cam.search_rate, cam.latency, cam.kf_r
        self.search_mode, self.sweep = cam.search, cam.search_sweep
        self.standoff, self.search_speed = cam.search_standoff, cam.search_speed
        self.mount_xy = np.asarray(setup.mount_xy, float)
        self.gate, self.gate_reinit, self.rejected_in_a_row = cam.gate, cam.gate_reinit, 0
        fp, fh = (float(v) for v in cam.gate_floor)
        self.gate_floor = np.diag((fp * fp, fp * fp, fh * fh))
        self.frame = 1.0 / cam.fps
        self.near, self.far_var = cam.near, cam.face_size**2
        self.kf = constant_velocity_filter(dt, setup.q_ee, dim_z=3)
        self.t_post: float | None = None
        self.pending: list = []  # (t_capture, z, r, range)
        # the wall clock's camera fixes are offered from another thread (camera_worker):
        # the pending fixes are the only state the two threads share
        self._lock = threading.Lock()
        self.last_fix: float | None = None
        self.commanded = True
        self.counts = {
            "fixes": 0,
            "gated_out": 0,
            "reinitialised": 0,
            "search_ticks": 0,
            "predict_ticks": 0,
            "hold_ticks": 0,
        }

    def offer(self, t_capture: float, det, rng: float) -> None:
        """A fix (a :class:`~common.perception.camera.Detection`) captured at ``t_capture`` from
        ``rng`` metres; usable once the latency has passed. Near, the end effector's
        position and heading; far, the faces' centre as its position, no heading."""
        near = rng <= self.near
        p = det.p if near else det.centres
        theta = math.atan2(det.a[1], det.a[0])
        r = math.hypot(det.a[0], det.a[1]) if near else None
        fix = (t_capture, np.array((p[0], p[1], theta)), r, rng)
        with self._lock:
            self.pending.append(fix)

    def _fold(self, now: float) -> None:
        with self._lock:
            ready = [f for f in self.pending if f[0] + self.latency <= now + 1e-9]
            self.pending = [f for f in self.pending if f[0] + self.latency > now + 1e-9]
        for t, z, r, rng in sorted(ready, key=lambda f: f[0]):
            kf = self.kf
            if self.t_post is None:
                self._initialise(z, r, rng)
            else:
                if t <= self.t_post + 1e-12:
                    continue
                for _ in range(max(0, round((t - self.t_post) / self.dt))):
                    kf.predict()
                self.t_post = t  # the filter stands at t now, fix or not
                z = z.copy()
                z[2] = kf.x[2] + math.remainder(float(z[2] - kf.x[2]), 2 * math.pi)
                R = self._variance(r, rng)
                if self._outlier(z, R):
                    self.counts["gated_out"] += 1
                    self.rejected_in_a_row += 1
                    if self.rejected_in_a_row < self.gate_reinit:
                        continue
                    # the gate kept refusing: the track is what is wrong, not the fixes
                    self.counts["reinitialised"] += 1
                    self._initialise(z, r, rng)
                else:
                    kf.update(z, R=R)
            self.rejected_in_a_row = 0
            self.t_post, self.last_fix = t, t
            if r is not None:
                self.commanded = r >= self.r_min
            self.counts["fixes"] += 1

    def search(self, now: float, pose) -> tuple[float, float]:
        """``(v, ω)`` while the marker was never seen. ``rotate``: in place at
        ``search_rate``. ``mount``: the front camera turned to where the arm stands, the
        heading scanning ``±search_sweep`` about it (a 4 s period: the links hide the cube
        from some bearings while the arm lifts), closing to ``search_standoff`` from the
        mount at up to ``search_speed`` while facing it."""
        if self.search_mode == "rotate":
            return 0.0, self.search_rate
        x, y, th = (float(v) for v in pose)
        dx, dy = self.mount_xy[0] - x, self.mount_xy[1] - y
        aim = math.atan2(dy, dx) + self.sweep * math.sin(2.0 * math.pi * now / 4.0)
        err = math.remainder(aim - th, 2.0 * math.pi)
        w = max(-self.search_rate, min(self.search_rate, 2.0 * err))
        facing = max(0.0, math.cos(err))  # slow down while turning away from the aim
        v = min(self.search_speed, 0.5 * max(0.0, math.hypot(dx, dy) - self.standoff)) * facing
        return v, w

    def _initialise(self, z, r, rng: float) -> None:
        """The filter at the fix ``z``, at rest, with the fix's variance."""
        self.kf.x = np.r_[z, 0.0, 0.0, 0.0]
        self.kf.P = np.diag(np.r_[np.diag(self._variance(r, rng)), 1.0, 1.0, 1.0])

    def _outlier(self, z, R) -> bool:
        """The fix's squared Mahalanobis distance to the prediction above ``camera.gate``
        (an IPPE flip of a marker's orientation, a face mistaken for another), the spread
        being the prediction's, the fix's and ``camera.gate_floor``'s."""
        if self.gate <= 0.0:
            return False
        kf = self.kf
        y = z - kf.H @ kf.x
        S = kf.H @ kf.P @ kf.H.T + R + self.gate_floor
        return float(y @ np.linalg.solve(S, y)) > self.gate

    def _variance(self, r, rng: float) -> np.ndarray:
        """A fix's measurement covariance: near, ``camera.kf_r`` growing with the range⁴;
        far, the cube's size for the position and no heading at all."""
        if r is None:
            return np.diag((self.far_var, self.far_var, 1e6))
        return self.r0 * max(1.0, (rng / 0.5) ** 4) * np.eye(3)

    def estimate(self, now: float):
        """``(EndEffectorInfo, mode)``: mode ``track``/``predict``/``hold``, or ``(None,
        "search")`` before the first fix."""
        self._fold(now)
        if self.t_post is None:
            self.counts["search_ticks"] += 1
            return None, "search"
        x = self.kf.x.copy()
        lost = now - self.last_fix
        mode = "track" if lost <= 3.0 * self.frame + self.latency else "predict"
        if lost > self.predict_for + self.latency:
            mode = "hold"
            x[3:] = 0.0
        else:
            x[:3] += round((now - self.t_post) / self.dt) * self.dt * x[3:]
        if mode != "track":
            self.counts[f"{mode}_ticks"] += 1
        speed = math.hypot(x[3], x[4])
        # the base's switch test reads ‖q̇‖ < online.switch_qdot: the camera's stand-in is
        # the end effector's estimated speed against camera.switch_speed
        qdot_norm = speed * self.switch_qdot / self.switch_speed
        info = EndEffectorInfo(
            float(x[0]),
            float(x[1]),
            float(math.remainder(x[2], 2 * math.pi)),
            float(x[3]),
            float(x[4]),
            float(x[5]),
            qdot_norm,
            self.commanded,
        )
        return info, mode


class CameraSensor:
    """The base's cameras in the simulation: every ``1 / camera.fps`` s one camera (the
    two alternate) is rendered at the true state of both robots and searched for the
    marker cube; what it sees, measured from the base's odometry, goes to the view. The
    ground truth is kept beside every frame."""

    def __init__(self, setup: CameraSetup, dt: float):
        from common.perception.camera import CAMERAS, CameraRig
        from common.sim.scene import gl_available

        ok, why = gl_available()
        if not ok:
            from common.core.errors import RendezvousError

            raise RendezvousError(f"camera sensing needs offscreen OpenGL: {why}")
        self.scene = setup.scene()
        self.rig = CameraRig(self.scene, setup.cam, setup.seed)
        self.names = list(CAMERAS)
        self.period = max(1, round(1.0 / (setup.cam.fps * dt)))
        # (t, camera, detected, faces, error of the position used, axis error (near), range,
        # the position used [x, y, z] or None)
        self.frames: list = []
        self.cost_s = 0.0
        # the frames kept for run.mcap (common.io.camera_record): every record_every-th
        frame_hz = 1.0 / (self.period * dt)
        rec = setup.cam.record_fps
        self.record_every = max(1, round(frame_hz / rec)) if rec > 0 else 0
        self.shots: list = []

    def due(self, tick: int) -> bool:
        return tick % self.period == 0

    def capture(self, tick: int, t: float, q, pose, truth_p, truth_a, view: CameraEEView):
        """Render and detect at tick ``tick`` (``pose``: the base's odometry, which is
        its true pose in the simulation); hand a fix to ``view``."""
        t0 = time.perf_counter()
        name = self.names[(tick // self.period) % len(self.names)]
        self.scene.set_state(q, pose)
        image = self.rig.frame(name, tick, t, float(pose[2]))
        found = self.rig.find(image)
        det = self.rig.pose(found, name, pose)
        self.cost_s += time.perf_counter() - t0
        if self.record_every and (tick // self.period) % self.record_every == 0:
            self.shots.append(shot(t, name, image, found))
        rng = float(np.linalg.norm(np.asarray(truth_p) - self.rig.camera_pose(name, pose)[1]))
        if det is None:
            self.frames.append((t, name, False, [], None, None, rng, None))
            return
        near = rng <= view.near  # what the view takes of the fix: see CameraEEView.offer
        fix = det.p if near else det.centres
        perr = float(np.linalg.norm(fix - truth_p))
        aerr = float(np.degrees(np.arccos(np.clip(det.a @ np.asarray(truth_a), -1.0, 1.0))))
        self.frames.append((t, name, True, det.faces, perr, aerr if near else None, rng,
                            [float(v) for v in fix]))  # fmt: skip
        view.offer(t, det, rng)

    def report(self, view: CameraEEView) -> dict:
        """The camera's part of the summary: detection rate, pose errors, gaps, cost."""
        from common.core.stats import percentiles

        n = len(self.frames)
        seen = [f for f in self.frames if f[2]]
        gap = longest = 0
        for f in self.frames:
            gap = 0 if f[2] else gap + 1
            longest = max(longest, gap)
        period = self.period * view.dt
        return {
            "frames": n,
            "rate_hz": 1.0 / period,
            "cameras": self.names,
            "detected": len(seen),
            "detection_rate": len(seen) / n if n else 0.0,
            "frames_without_detection": n - len(seen),
            "longest_gap_s": longest * period,
            "first_fix_s": seen[0][0] if seen else None,
            "position_error_m": percentiles([f[4] for f in seen]),
            "axis_error_deg": percentiles([f[5] for f in seen if f[5] is not None]),
            "near_fixes": sum(f[5] is not None for f in seen),
            "latency_s": view.latency,
            "frame_cost_ms": 1e3 * self.cost_s / n if n else None,
            **view.counts,
        }


JPEG_QUALITY = 80  # the frames kept for run.mcap


def shot(t: float, name: str, image: np.ndarray, found) -> dict:
    """One recorded frame: the JPEG of ``image`` (RGB) and the markers ``found``
    (``(corners, ids)`` of :meth:`~common.perception.camera.CameraRig.find`)."""
    import cv2

    ok, jpeg = cv2.imencode(".jpg", image[..., ::-1], (cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY))
    corners, ids = found
    markers = []
    if ids is not None:
        for c, i in zip(corners, np.asarray(ids).ravel(), strict=True):
            markers.append((int(i), np.asarray(c, float).reshape(4, 2).tolist()))
    return {"t": float(t), "camera": name, "jpeg": jpeg.tobytes() if ok else b"",
            "markers": markers}  # fmt: skip
