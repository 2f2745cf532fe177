"""What a real camera does to the image the renderer draws (``camera.ideal = false``, the
default): a global-shutter 640 × 480 camera's flaws, each with a stated parameter.

- **Lens distortion**, radial–tangential (OpenCV's model, ``camera.distortion = [k1, k2,
  p1, p2, k3]``): the rendered pinhole image is resampled (``cv2.remap``) to where the lens
  puts each point; the detector is given the calibration and undistorts the corners it
  finds (``solvePnP`` with the coefficients). The lens sees a little more than the rendered
  pinhole frame, so the distorted frame's rim (≈ 3–5 % of its width with the default
  coefficients) comes out black.
- **Motion blur** over the exposure (``camera.exposure`` s): the camera's own yaw during
  it, from the base's heading between two frames of this camera, smears the image
  horizontally by ``f · ω · exposure`` pixels (a line kernel). The camera's translation
  and the end effector's own motion are not blurred (both are slow beside the turn).
- **Pixel noise**: Gaussian read noise of ``camera.noise`` grey levels (of 255) on every
  pixel, seeded by ``network.seed`` and the frame's tick — the same run gives the same
  images (a window, at a per-frame offset, of one bank of samples drawn at the start).
- **Exposure and latency**: the fix is stamped at the middle of the exposure and used
  ``camera.latency`` s after it (:class:`~common.perception.camera_view.CameraEEView`).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["CameraModel"]


class CameraModel:
    """The flaws of one scenario's cameras (None-free: ``ideal`` makes every step a no-op).

    Args:
        cam: the ``[camera]`` parameters.
        intrinsics: camera name → 3 × 3 K.
        seed: the seed of the sensor noise's stream (``network.seed``).
    """

    def __init__(self, cam, intrinsics: dict, seed: int = 0):
        self.ideal = bool(cam.ideal)
        self.noise = 0.0 if self.ideal else float(cam.noise)
        self.exposure = 0.0 if self.ideal else float(cam.exposure)
        self.dist = np.zeros(5) if self.ideal else np.asarray(cam.distortion, float)
        self.seed = int(seed)
        self.K = intrinsics
        self.size = (int(cam.width), int(cam.height))
        self._maps: dict = {}
        self._bank: np.ndarray | None = None
        self._last: dict = {}  # camera -> (t, heading) of its previous frame

    def distortion(self) -> np.ndarray:
        """The calibration's distortion coefficients the detector is given."""
        return self.dist

    def _map(self, name: str):
        """For every pixel of the distorted frame, where it is in the pinhole one."""
        if name not in self._maps:
            import cv2

            w, h = self.size
            u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
            pts = np.stack((u.ravel(), v.ravel()), axis=1).reshape(-1, 1, 2)
            K = self.K[name]
            ideal = cv2.undistortPoints(pts, K, self.dist, P=K).reshape(h, w, 2)
            self._maps[name] = (ideal[..., 0].astype(np.float32), ideal[..., 1].astype(np.float32))
        return self._maps[name]

    def blur_px(self, name: str, t: float, heading: float) -> float:
        """The horizontal smear (px) of this frame: the camera's yaw rate since its last
        frame times the exposure, through the focal length."""
        last = self._last.get(name)
        self._last[name] = (t, heading)
        if self.exposure <= 0.0 or last is None or t <= last[0]:
            return 0.0
        rate = math.remainder(heading - last[1], 2.0 * math.pi) / (t - last[0])
        return float(self.K[name][0, 0] * rate * self.exposure)

    def _noisy(self, image: np.ndarray, tick: int) -> np.ndarray:
        """``image`` with the read noise: a window of a bank of Gaussian samples (drawn once,
        rounded to grey levels), at an offset drawn for the frame — a frame's noise costs
        an addition, not 0.9 M fresh samples."""
        n = image.size
        if self._bank is None or self._bank.size < 2 * n:
            rng = np.random.default_rng((self.seed, 2**31))  # apart from every tick
            self._bank = np.rint(rng.standard_normal(2 * n) * self.noise).astype(np.int16)
        start = int(np.random.default_rng((self.seed, tick)).integers(0, self._bank.size - n))
        out = image.astype(np.int16)
        out += self._bank[start : start + n].reshape(image.shape)
        return np.clip(out, 0, 255).astype(np.uint8)

    def apply(self, image: np.ndarray, name: str, tick: int, t: float, heading: float):
        """The frame the camera delivers of the rendered ``image`` at tick ``tick``."""
        blur = self.blur_px(name, t, heading)
        if self.ideal:
            return image
        import cv2

        out = image
        if np.any(self.dist):
            mx, my = self._map(name)
            out = cv2.remap(out, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        n = round(abs(blur))
        if n >= 2:
            kernel = np.full((1, n), 1.0 / n, dtype=np.float32)
            out = cv2.filter2D(out, -1, kernel, borderType=cv2.BORDER_REPLICATE)
        if self.noise > 0.0:
            out = self._noisy(out, tick)
        return out
