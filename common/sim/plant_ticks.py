"""The kinematic plants' drivers and integration of the compiled path, in plain Python.

The same arithmetic as :func:`~common.compiled.step_kernels.arm_driver`,
``arm_integrate``, ``base_driver`` and ``unicycle_integrate``, operation for operation
(IEEE additions and products in the same order, ``math``'s cos and sin — the C library's,
which the compiled kernels call too), so they give the kernels' bits
(``tests/test_fastsim.py`` holds them equal on random inputs). A robot's plant steps with
these: an agent of a plain or faulted-link run then never loads numba (≈ 1 s of CPU and
start-up per process), and the in-process whole-run kernel, which steps its plants with
the compiled ones, still equals it bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["CLAMPED", "OK", "REFUSED", "arm_driver", "arm_integrate", "base_driver",
           "ticks", "unicycle_integrate"]  # fmt: skip

OK, CLAMPED, REFUSED = 0, 1, 2  # the drivers' verdicts (as the kernels')


def arm_driver(qdot, qdot_max, refuse):
    """What the arm's driver lets through: ``(q̇ applied, verdict)`` — clamped to
    ``qdot_max``, zero beyond ``refuse`` × it."""
    worst = 0.0
    finite = True
    qd, qm = qdot.tolist(), qdot_max.tolist()
    for k in range(len(qd)):
        if not math.isfinite(qd[k]):
            finite = False
        worst = max(worst, abs(qd[k]) / qm[k])
    if not finite or worst > refuse:
        return np.zeros_like(qdot), REFUSED
    if worst > 1.0:
        return np.array([min(max(x, -m), m) for x, m in zip(qd, qm, strict=True)]), CLAMPED
    return qdot.copy(), OK


def arm_integrate(q, qdot, dt, lower, upper, clamp):
    """The kinematic arm one tick on: ``q + q̇ dt``, clamped to ``[lower, upper]``."""
    out = q + qdot * dt
    if clamp:
        lo, hi = lower.tolist(), upper.tolist()
        out = np.array([min(max(x, a), b) for x, a, b in zip(out.tolist(), lo, hi, strict=True)])
    return out


def base_driver(v, w, v_prev, limits, dt):
    """What the base's driver lets through, ``limits = (v max, ω max, accel max, refuse
    factor)``: ``(v, ω, verdict)``."""
    v_max, w_max, accel, refuse = (float(x) for x in limits)
    ratio = max(abs(v) / v_max, abs(w) / w_max)
    if not (math.isfinite(v) and math.isfinite(w)) or ratio > refuse:
        return 0.0, 0.0, REFUSED
    clamped = ratio > 1.0
    v = min(max(v, -v_max), v_max)
    w = min(max(w, -w_max), w_max)
    if accel > 0.0 and abs(v - v_prev) > accel * dt:
        v = v_prev + math.copysign(accel * dt, v - v_prev)
        clamped = True
    return v, w, CLAMPED if clamped else OK


def unicycle_integrate(x, y, th, v, w, dt):
    """The unicycle one tick on, at the midpoint heading."""
    h = th + 0.5 * w * dt
    return x + v * math.cos(h) * dt, y + v * math.sin(h) * dt, th + w * dt


def ticks() -> tuple:
    """``(arm_driver, arm_integrate, base_driver, unicycle_integrate)``, as the plants take
    them."""
    return arm_driver, arm_integrate, base_driver, unicycle_integrate
