"""Mobile base models and the thesis's discretisation (SPEC 2, thesis 3.7, 3.8, 4.40)."""

from __future__ import annotations

import math

__all__ = ["car_step", "diff_drive_wheels", "planar_step", "unicycle_from_wheels", "unicycle_step"]


def unicycle_step(pose, v: float, w: float, dt: float) -> tuple[float, float, float]:
    """One step of ``ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω`` (3.7) with the thesis's midpoint
    heading rule: ``x += v cos(θ + ω dt/2) dt``, ``y += v sin(θ + ω dt/2) dt``,
    ``θ += ω dt``.

    Args:
        pose: ``(x m, y m, θ rad)``; v: m/s; w: rad/s; dt: s.

    Returns:
        The next pose.
    """
    x, y, th = pose
    h = th + 0.5 * w * dt
    return x + v * math.cos(h) * dt, y + v * math.sin(h) * dt, th + w * dt


def planar_step(pose, vx: float, vy: float, w: float, dt: float) -> tuple[float, float, float]:
    """One step of a base that moves along and across its heading (an omnidirectional
    base's body twist): the unicycle's midpoint heading rule with a lateral speed,
    ``x += (vx cos h − vy sin h) dt``, ``y += (vx sin h + vy cos h) dt``, ``θ += ω dt``,
    ``h = θ + ω dt/2``.

    Args:
        pose: ``(x m, y m, θ rad)``; vx, vy: the body frame's forward and lateral
            speeds (m/s); w: rad/s; dt: s.

    Returns:
        The next pose.
    """
    x, y, th = pose
    h = th + 0.5 * w * dt
    c, s = math.cos(h), math.sin(h)
    return x + (vx * c - vy * s) * dt, y + (vx * s + vy * c) * dt, th + w * dt


def diff_drive_wheels(v: float, w: float, radius: float, track: float) -> tuple[float, float]:
    """The wheel speeds of a differential drive (3.8): ``v = r(ωR + ωL)/2``,
    ``ω = r(ωR − ωL)/d``.

    Args:
        v: m/s; w: rad/s; radius: the wheels' r (m); track: their distance d (m).

    Returns:
        ``(ωR, ωL)`` (rad/s).
    """
    return (v + 0.5 * w * track) / radius, (v - 0.5 * w * track) / radius


def unicycle_from_wheels(wr: float, wl: float, radius: float, track: float) -> tuple[float, float]:
    """The body speeds of a differential drive from its wheel speeds (3.8).

    Args:
        wr, wl: the right and left wheel speeds (rad/s); radius: r (m); track: d (m).

    Returns:
        ``(v m/s, ω rad/s)``.
    """
    return radius * (wr + wl) / 2.0, radius * (wr - wl) / track


def car_step(state, u1: float, psi: float, dt: float, wheelbase: float):
    """One step of the rear-wheel-drive car (4.40), the steering angle ``ψ`` as input:
    ``ẋ = u1 cos θ, ẏ = u1 sin θ, θ̇ = u1 tan ψ / l`` (midpoint heading rule).

    Args:
        state: ``(x m, y m, θ rad)``; u1: the speed (m/s); psi: ψ (rad); dt: s.
        wheelbase: l (m).

    Returns:
        The next pose.
    """
    x, y, th = state
    w = u1 * math.tan(psi) / wheelbase
    return unicycle_step((x, y, th), u1, w, dt)
