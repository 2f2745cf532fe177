"""Direction of approach (thesis 4.4, Appendix A.2/A.3): the height reference lifts
from ``z_in`` to ``z_max = max(z_in, z_f) + lift`` and descends to ``z_f`` along a
cosine profile with zero velocity at both ends, then holds ``z_f``."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.core.errors import ConfigError

__all__ = ["ApproachProfile"]


@dataclass(frozen=True)
class ApproachProfile:
    """``zd(t)``, ``żd(t)`` of (4.4).

    Attributes
    ----------
    z_in : start height (m); z_f : final height (m); z_max : apex (m);
    T : duration of the lift-and-descend arc (s).
    """

    z_in: float
    z_f: float
    z_max: float
    T: float

    @classmethod
    def make(cls, z_in: float, z_f: float, lift: float, T: float) -> ApproachProfile:
        if not T > 0:
            raise ConfigError(f"approach.T must be > 0, got {T}")
        return cls(float(z_in), float(z_f), max(z_in, z_f) + lift, float(T))

    def __call__(self, t: float) -> tuple[float, float]:
        w = 2.0 * math.pi / self.T
        if t < 0.5 * self.T:
            zd = 0.5 * (1.0 - math.cos(w * t)) * (self.z_max - self.z_in) + self.z_in
            zdd = 0.5 * w * math.sin(w * t) * (self.z_max - self.z_in)
        elif t < self.T:
            # the thesis's (4.4) says 0 after T; its code (and this) holds z_f
            zd = 0.5 * (1.0 + math.cos(w * t)) * (self.z_f - self.z_max) + self.z_max
            zdd = -0.5 * w * math.sin(w * t) * (self.z_f - self.z_max)
        else:
            zd, zdd = self.z_f, 0.0
        return zd, zdd

    def sample(self, n: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``zd``, ``żd`` at ``t = i·dt`` for ``i = 0..n−1``."""
        out = np.array([self(i * dt) for i in range(n)])
        return out[:, 0].copy(), out[:, 1].copy()
