"""The differential drive (thesis 3.8): a unicycle whose ``(v, ω)`` its two wheels
realise, ``v = r(ωR + ωL)/2``, ``ω = r(ωR − ωL)/d`` (``base.wheel_radius`` r,
``base.track`` d) — the wheel speeds are recorded; the pose moves as the unicycle's."""

from __future__ import annotations

from common.base.model import register
from common.base.unicycle import Unicycle

__all__ = ["DiffDrive"]


@register
class DiffDrive(Unicycle):
    name = "diff-drive"
    order = 2
    section = "base_control.unicycle"  # driven by the unicycle's pose regulation, its gains
