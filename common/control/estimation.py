"""Estimators of the other robot's current state from delayed, timestamped messages.

Every estimator keeps a posterior at the time of the newest measurement it used,
``update(z, t)`` folds in a measurement taken at time ``t`` (a message's send time, so
its network delay is accounted for), and ``estimate(now)`` predicts from that
posterior to ``now`` with the process model and the controls known to have been
commanded in between. Out-of-order and duplicate messages — those not newer than the
newest used — are ignored and counted: the newest information always wins, and an old
message never drags the estimate back.

- :class:`HoldLast` (``none``): the last message as it is, the naive baseline.
- :class:`IntegratorKF` (``kf``, the arm seen by the coordinator): ``q̇ = u``, a linear
  Kalman filter (filterpy ``KalmanFilter``) driven by the commanded joint velocities.
- :class:`UnicycleEKF` (``kf``, the base seen by the coordinator): the unicycle with the
  thesis's midpoint discretisation, an extended Kalman filter (filterpy
  ``ExtendedKalmanFilter``) driven by the commanded ``(v, ω)``.
- :class:`ConstantVelocityKF` (``kf``, the end effector seen by the base in the
  decentralized mode): position and heading with their rates, whose messages measure
  both (the arm publishes ``Jp q̇`` and ``θ̇d``).
"""

from __future__ import annotations

import bisect
import math

import numpy as np

from common.arm.task import wrap_angle
from common.base.kinematics import planar_step, unicycle_step
from common.core.errors import ConfigError

__all__ = [
    "ConstantVelocityKF",
    "HoldLast",
    "IntegratorKF",
    "UnicycleEKF",
    "constant_velocity_filter",
]


class _Controls:
    """Piecewise-constant controls ``u(t)`` from their start times, in arrays (the
    compiled predictions read them as they are)."""

    def __init__(self, dim: int):
        self._t = np.empty(64)
        self._u = np.empty((64, dim))
        self.start = self.n = 0
        self.zero = np.zeros(dim)

    @property
    def t(self) -> np.ndarray:
        return self._t[self.start : self.n]

    @property
    def u(self) -> np.ndarray:
        return self._u[self.start : self.n]

    def add(self, t: float, u) -> None:
        if self.n > self.start and t < self._t[self.n - 1]:
            raise ValueError("controls must be added in time order")
        if self.n == len(self._t):  # full: drop what is forgotten, or grow
            live = self.n - self.start
            if live * 2 > len(self._t):
                self._t = np.concatenate((self._t, np.empty(len(self._t))))
                self._u = np.concatenate((self._u, np.empty_like(self._u)))
            live_t, live_u = self.t.copy(), self.u.copy()
            self._t[:live], self._u[:live] = live_t, live_u
            self.start, self.n = 0, live
        self._t[self.n] = t
        self._u[self.n] = u
        self.n += 1

    def at(self, t: float) -> np.ndarray:
        i = bisect.bisect_right(self.t, t + 1e-12) - 1
        return self.u[i] if i >= 0 else self.zero

    def forget_before(self, t: float) -> None:
        i = bisect.bisect_right(self.t, t + 1e-12) - 1
        if i > 0:
            self.start += i


def _compiled(name: str):
    """The compiled prediction ``name`` of :mod:`common.compiled.step_kernels` (None
    without numba)."""
    from common.compiled import fastsim

    steps = fastsim.steps()
    return None if steps is None else getattr(steps, name)


class _Estimator:
    """Posterior at ``t_post``; prediction to ``now`` in steps of ``dt``."""

    def __init__(self, dt: float):
        if not dt > 0:
            raise ConfigError("estimator dt must be > 0")
        self.dt = dt
        self.t_post: float | None = None
        self.used = 0
        self.ignored = 0

    def _fresh(self, t: float) -> bool:
        if self.t_post is not None and t <= self.t_post + 1e-12:
            self.ignored += 1  # out of order, duplicate, or no newer than what we have
            return False
        self.used += 1
        return True

    def _steps(self, t0: float, t1: float) -> int:
        return max(0, round((t1 - t0) / self.dt))

    def stats(self) -> dict:
        return {"used": self.used, "ignored": self.ignored}


class HoldLast(_Estimator):
    """The newest message as it is (``--estimator none``)."""

    def __init__(self, dt: float = 0.01):
        super().__init__(dt)
        self.z = None

    def control(self, t, u) -> None:
        pass

    def update(self, z, t: float) -> bool:
        if not self._fresh(t):
            return False
        self.z, self.t_post = np.asarray(z, dtype=float), t
        return True

    def estimate(self, now: float):
        return self.z


class _Kalman(_Estimator):
    """The update shared by the Kalman estimators: the first measurement initialises the
    filter (``x = z``, ``P = R``); each later one is predicted to its own time and folded in
    by :meth:`_correct`; controls older than the new posterior are forgotten."""

    kf: object  # the filterpy filter
    controls: _Controls | None = None
    # the prediction of the posterior, ``(t_post, steps, x)``: ticks later the estimate
    # goes on from it instead of integrating the whole delay again — the same steps in the
    # same order, so the same bits
    _ahead: tuple | None = None
    # the compiled prediction (common.compiled.step_kernels.predict_*), or None
    predict = None

    def _correct(self, z: np.ndarray, t: float) -> None:
        raise NotImplementedError

    def _step(self, x, u):
        """The state one step on under control ``u`` (the covariance: ``_predict_to``'s)."""
        raise NotImplementedError

    def control(self, t: float, u) -> None:
        self.controls.add(t, u)
        a = self._ahead
        if a is not None and t <= a[0] + (a[1] - 1) * self.dt + 1e-12:
            self._ahead = None  # a control for a time already predicted through

    def estimate(self, now: float):
        if self.t_post is None:
            return None
        steps = self._steps(self.t_post, now)
        a = self._ahead
        if a is None or a[0] != self.t_post or a[1] > steps:
            a = (self.t_post, 0, self.kf.x)
        x = a[2]
        if self.predict is not None and steps > a[1]:  # the compiled loop: the same bits
            x = self.predict(x, self.t_post, a[1], steps, self.dt, self.controls.t,
                             self.controls.u)  # fmt: skip
        for k in range(a[1], steps if self.predict is None else 0):
            x = self._step(x, self.controls.at(self.t_post + k * self.dt))
        self._ahead = (self.t_post, steps, x)
        return np.array(x, dtype=float)  # the caller's own: the cache stays as computed

    def update(self, z, t: float) -> bool:
        if not self._fresh(t):
            return False
        z = np.asarray(z, dtype=float)
        if self.t_post is None:
            self.kf.x = z.copy()
            self.kf.P = self.kf.R.copy()
        else:
            self._correct(z, t)
        self.t_post = t
        if self.controls is not None:
            self.controls.forget_before(t)
        return True


class IntegratorKF(_Kalman):
    """Joint positions under commanded joint velocities: ``q_{k+1} = q_k + u_k dt``.

    Args:
        n: the number of joints.
        dt: the step (s).
        q_var: process noise per step (rad²: commands are not applied as sent).
        r_var: measurement noise (rad²; the states are exact, so small).
    """

    def __init__(self, n: int, dt: float, q_var: float = 1e-6, r_var: float = 1e-10,
                 compiled: bool = False):  # fmt: skip
        super().__init__(dt)
        self.predict = _compiled("predict_integrator") if compiled else None
        from filterpy.kalman import KalmanFilter  # on first use: it imports scipy.stats

        kf = KalmanFilter(dim_x=n, dim_z=n, dim_u=n)
        kf.F = np.eye(n)
        kf.B = dt * np.eye(n)
        kf.H = np.eye(n)
        kf.Q = q_var * np.eye(n)
        kf.R = r_var * np.eye(n)
        kf.P = 1e3 * np.eye(n)
        self.kf = kf
        self.controls = _Controls(n)

    def _predict_to(self, x, P, t0, t1):
        for k in range(self._steps(t0, t1)):
            x = self._step(x, self.controls.at(t0 + k * self.dt))
            P = P + self.kf.Q
        return x, P

    def _step(self, x, u):
        return x + u * self.dt

    def _correct(self, z, t):
        kf = self.kf
        kf.x, kf.P = self._predict_to(kf.x, kf.P, self.t_post, t)
        kf.update(z)


class UnicycleEKF(_Kalman):
    """Base pose ``[x, y, θ]`` under commanded ``(v, ω)``, midpoint discretisation; with
    ``lateral``, under a body twist ``(vx, vy, ω)`` (an omnidirectional base,
    :func:`~common.base.kinematics.planar_step`).

    Args:
        dt: the step (s).
        q_var: process noise per step (m² and rad²).
        r_var: measurement noise (m² and rad²).
        compiled: predict with the compiled kernel (``(v, ω)`` only).
        lateral: the controls are ``(vx, vy, ω)``.
    """

    def __init__(self, dt: float, q_var: float = 1e-6, r_var: float = 1e-10,
                 compiled: bool = False, lateral: bool = False):  # fmt: skip
        super().__init__(dt)
        self.lateral = lateral
        self.predict = _compiled("predict_unicycle") if compiled and not lateral else None
        from filterpy.kalman import ExtendedKalmanFilter

        ekf = ExtendedKalmanFilter(dim_x=3, dim_z=3, dim_u=3 if lateral else 2)
        ekf.Q = q_var * np.eye(3)
        ekf.R = r_var * np.eye(3)
        ekf.P = 1e3 * np.eye(3)
        self.kf = ekf
        self.controls = _Controls(3 if lateral else 2)

    def _predict_to(self, x, P, t0, t1):
        dt = self.dt
        for k in range(self._steps(t0, t1)):
            u = self.controls.at(t0 + k * dt)
            if self.lateral:
                vx, vy, w = u
                h = x[2] + 0.5 * w * dt
                dx = -(vx * math.sin(h) + vy * math.cos(h)) * dt  # ∂x'/∂θ
                dy = (vx * math.cos(h) - vy * math.sin(h)) * dt  # ∂y'/∂θ
            else:
                v, w = u
                h = x[2] + 0.5 * w * dt
                dx, dy = -v * math.sin(h) * dt, v * math.cos(h) * dt
            F = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy], [0.0, 0.0, 1.0]])
            P = F @ P @ F.T + self.kf.Q
            x = self._step(x, u)
        return x, P

    @staticmethod
    def _residual(a, b):
        r = np.subtract(a, b)
        r[2] = wrap_angle(float(r[2]))
        return r

    def _correct(self, z, t):
        ekf = self.kf
        ekf.x, ekf.P = self._predict_to(ekf.x, ekf.P, self.t_post, t)
        ekf.x[2] = z[2] + wrap_angle(float(ekf.x[2] - z[2]))  # on the same branch as z
        ekf.update(z, HJacobian=lambda x: np.eye(3), Hx=lambda x: x, residual=self._residual)

    def _step(self, x, u):
        if self.lateral:
            return np.array(planar_step(x, *u, self.dt))
        v, w = u
        return np.array(unicycle_step(x, v, w, self.dt))


def constant_velocity_filter(dt: float, q_var: float, dim_z: int):
    """A Kalman filter of ``[px, py, θ, vx, vy, θ̇]`` with constant rates (white
    acceleration noise ``q_var`` per step) measuring the first ``dim_z`` states, with a
    vague prior."""
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=6, dim_z=dim_z)
    F = np.eye(6)
    F[0, 3] = F[1, 4] = F[2, 5] = dt
    kf.F = F
    kf.H = np.eye(dim_z, 6)
    G = np.vstack((0.5 * dt * dt * np.eye(3), dt * np.eye(3)))
    kf.Q = q_var * (G @ G.T) + 1e-12 * np.eye(6)
    kf.P = 1e3 * np.eye(6)
    return kf


class ConstantVelocityKF(_Kalman):
    """``[px, py, θ, vx, vy, θ̇]`` with constant rates; messages measure all six.

    Args:
        dt: the step (s).
        q_var: acceleration noise per step.
        r_var: measurement noise (m², rad²).
    """

    def __init__(self, dt: float, q_var: float = 1e-4, r_var: float = 1e-8):
        super().__init__(dt)
        kf = constant_velocity_filter(dt, q_var, dim_z=6)
        kf.R = r_var * np.eye(6)
        self.kf = kf

    def control(self, t, u) -> None:
        pass

    def _correct(self, z, t):
        kf = self.kf
        for _ in range(self._steps(self.t_post, t)):
            kf.predict()
        z = z.copy()
        z[2] = kf.x[2] + wrap_angle(float(z[2] - kf.x[2]))  # heading on the filter's branch
        kf.update(z)

    def estimate(self, now: float):
        if self.t_post is None:
            return None
        x = self.kf.x.copy()
        tau = self._steps(self.t_post, now) * self.dt
        x[:3] += tau * x[3:]
        return x
