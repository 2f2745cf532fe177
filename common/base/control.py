"""Mobile base controllers (thesis 4.3.2, 5.2). Pure functions: state in, command out.

- :func:`pose_regulation` — unicycle polar pose regulation (4.39);
- :func:`io_linearisation` — online tracking of the end effector's floor projection by
  input–output linearisation of a point ``b`` ahead of the axle (5.4–5.8);
- :func:`rotate_in_place` — the online second phase (5.10).
"""

from __future__ import annotations

import math

from common.arm.task import wrap_angle

__all__ = [
    "io_linearisation",
    "lyapunov",
    "polar_errors",
    "pose_regulation",
    "rotate_in_place",
    "sincos_over",
    "unwrap_near",
]


def sincos_over(g: float) -> float:
    """``sin γ cos γ / γ`` with its limit 1 at γ → 0.

    Args:
        g: γ (rad).

    Returns:
        The value (its series ``1 − 2γ²/3`` below 1e-6 rad).
    """
    if abs(g) < 1e-6:
        return 1.0 - (2.0 / 3.0) * g * g
    return math.sin(g) * math.cos(g) / g


def unwrap_near(angle: float, previous: float) -> float:
    """An angle made continuous with the one before.

    Args:
        angle: the angle (rad); previous: the last value of the continuous angle (rad).

    Returns:
        ``angle`` shifted by a multiple of 2π to lie within π of ``previous``.
    """
    return previous + wrap_angle(angle - previous)


def polar_errors(pose, goal, atan_prev: float) -> tuple[float, float, float, float]:
    """The polar errors of (4.39), with ``em = xm − xd`` as in the thesis code.

    Args:
        pose: the base's pose ``(x m, y m, θ rad)``; goal: the goal pose.
        atan_prev: the previous tick's bearing (rad), to unwrap from.

    Returns:
        ``(ρ m, γ rad, δ rad, bearing rad)`` — the bearing ``atan2(emy, emx)`` unwrapped.
    """
    ex, ey = pose[0] - goal[0], pose[1] - goal[1]
    rho = math.hypot(ex, ey)
    a = unwrap_near(math.atan2(ey, ex), atan_prev)
    gamma = a - pose[2] + math.pi
    delta = gamma + pose[2] - goal[2]
    return rho, gamma, delta, a


def pose_regulation(pose, goal, k, atan_prev: float = 0.0):
    """Unicycle pose regulation (4.39): ``v = k1 ρ cos γ``,
    ``ω = k2 γ + k1 (sin γ cos γ / γ)(γ + k3 δ)``.

    No saturation here (the caller applies the thesis's ``|ω| ≤ 0.7``).

    Args:
        pose: the base's pose ``(x m, y m, θ rad)``; goal: the goal pose.
        k: ``(k1 1/s, k2 1/s, k3)``.
        atan_prev: the previous tick's bearing (rad).

    Returns:
        ``(v m/s, ω rad/s, bearing rad)``; feed the bearing back as ``atan_prev``.
    """
    k1, k2, k3 = k
    rho, gamma, delta, a = polar_errors(pose, goal, atan_prev)
    v = k1 * rho * math.cos(gamma)
    w = k2 * gamma + k1 * sincos_over(gamma) * (gamma + k3 * delta)
    return v, w, a


def lyapunov(pose, goal, k3: float, atan_prev: float = 0.0) -> float:
    """The Lyapunov function of (4.39), non-increasing under it without saturation.

    Args:
        pose, goal: poses ``(x m, y m, θ rad)``; k3: the gain on δ.
        atan_prev: the previous tick's bearing (rad).

    Returns:
        ``V = ½(ρ² + γ² + k3 δ²)``.
    """
    rho, gamma, delta, _ = polar_errors(pose, goal, atan_prev)
    return 0.5 * (rho * rho + gamma * gamma + k3 * delta * delta)


def io_linearisation(pose, yd, yd_dot, b: float, k_y: float) -> tuple[float, float]:
    """Track ``yd`` with the point ``y = [x + b cos θ, y + b sin θ]`` (5.4–5.8):
    ``[v, ω] = T(θ)⁻¹ (ẏd + k_y (yd − y))``.

    Args:
        pose: the base's pose ``(x m, y m, θ rad)``.
        yd: the point to track (m); yd_dot: its velocity (m/s).
        b: the distance of the tracked point ahead of the axle (m, > 0).
        k_y: the gain (1/s).

    Returns:
        ``(v m/s, ω rad/s)``.
    """
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    ux = yd_dot[0] + k_y * (yd[0] - (x + b * c))
    uy = yd_dot[1] + k_y * (yd[1] - (y + b * s))
    return c * ux + s * uy, (-s * ux + c * uy) / b


def rotate_in_place(theta: float, theta_d: float, theta_d_dot: float, k_theta: float) -> float:
    """Second online phase (5.10): ``v = 0``, ``ω = θ̇d + k_θ (θd − θ)``.

    Args:
        theta: the heading (rad); theta_d: its reference (rad); theta_d_dot: its rate.
        k_theta: the gain (1/s).

    Returns:
        ω (rad/s).
    """
    return theta_d_dot + k_theta * (theta_d - theta)


class CarParking:
    """Two-phase parking of a rear-wheel-drive car (thesis 4.3.3, 4.41–4.43) to any goal.

    Phase 1 drives at constant speed ``±V1`` (reverse when the goal lies behind:
    ``cos(atan2(y, x) − θ) > 0``) with ``tan ψ = −(l/u1)(k1 u1 (sin θ/θ) y + k2 θ)``,
    which gives ``V̇ = −k2 θ²`` for ``V = k1 y² + θ²``, until ``|y| < ε1`` and
    ``|θ| < ε2``; optionally the driving direction is re-decided after every
    ``redecide`` metres. Phase 2: ``u1 = −k3 x``, ``tan ψ = −u1 θ`` (4.43). Coordinates
    are the car's pose in the goal frame. Holds the phase and travelled distance.

    Args:
        goal: the goal pose ``(x m, y m, θ rad)``.
        speed: |V1| (m/s).
        k: ``(k1 1/m², k2 1/s, k3 1/s)``.
        eps: ``(ε1 m, ε2 rad)``.
        wheelbase: l (m).
        steer_max: the |ψ| limit (rad).
        redecide: metres after which the direction is chosen again; 0: never.
    """

    def __init__(self, goal, speed, k, eps, wheelbase, steer_max, redecide=0.0):
        self.goal = tuple(float(g) for g in goal)
        self.speed, self.k, self.eps = float(speed), tuple(k), tuple(eps)
        self.l, self.steer_max, self.redecide = float(wheelbase), float(steer_max), float(redecide)
        self.phase = 1
        self.sign = 0.0
        self.travelled = 0.0

    def relative(self, pose) -> tuple[float, float, float]:
        gx, gy, gth = self.goal
        c, s = math.cos(gth), math.sin(gth)
        dx, dy = pose[0] - gx, pose[1] - gy
        return c * dx + s * dy, -s * dx + c * dy, wrap_angle(pose[2] - gth)

    @staticmethod
    def direction(x: float, y: float, th: float) -> float:
        """The thesis's rule: reverse (−1) when the goal is behind, else forward (+1)."""
        return -1.0 if math.cos(math.atan2(y, x) - th) > 0.0 else 1.0

    def step(self, pose, dt: float) -> tuple[float, float]:
        """``(u1, ψ)`` for the current pose; advances the phase logic by ``dt``."""
        x, y, th = self.relative(pose)
        k1, k2, k3 = self.k
        if self.phase == 1 and abs(y) < self.eps[0] and abs(th) < self.eps[1]:
            self.phase = 2
        if self.phase == 1:
            if self.sign == 0.0 or (self.redecide > 0.0 and self.travelled >= self.redecide):
                self.sign = self.direction(x, y, th)
                self.travelled = 0.0
            u1 = self.sign * self.speed
            sinc = math.sin(th) / th if abs(th) > 1e-9 else 1.0
            tan_psi = -(self.l / u1) * (k1 * u1 * sinc * y + k2 * th)
            self.travelled += abs(u1) * dt
        else:
            u1 = -k3 * x
            tan_psi = -u1 * th
        psi = max(-self.steer_max, min(self.steer_max, math.atan(tan_psi)))
        return u1, psi
