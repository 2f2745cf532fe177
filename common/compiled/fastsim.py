"""The in-process schemes as one compiled kernel (numba), the way the planner's
iteration is (:mod:`common.compiled.fastplan`): the arm's task state, H and its exact
gradient, law (4.23) and the improved variant's hold (online) or laws 1 and 2 and the
pose regulation (offline, after the plan), the base's controllers, both kinematic
plants within their ``[safety]`` limits, and the recorder's rows — every tick of a run
in one call.

It runs with ``sim.compiled = true``, where the numpy path runs nothing it does not: no
network in the loop, the kinematic plant, a unicycle or differential-drive base, the
manipulability objective (online with its exact gradient), offline arm laws 1 and 2,
joint limits ``none`` or ``clamp``. Everything else runs the numpy path — the reference, and
the default, because it is bit-for-bit what a lockstep distributed run computes tick by
tick. The two agree to rounding (the tests: the arm's arrays to 1e-12; the base where
the reference itself amplifies a 1e-15 m change of its start, no more than that).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["LOAD_S", "applies", "load", "run"]

_RUN = None
LOAD_S = 0.0
"""Seconds the first use in this process spent loading (or compiling) the kernel."""


def applies(st) -> str | None:
    """None when the compiled run takes this set-up, else why not."""
    sc = st.sc
    if not sc.sim.compiled:
        return "sim.compiled is false"
    if not st.online and st.controller.law_obj.kernel_mode is None:
        return f"offline arm law {st.arm_law} (the kernel runs laws 1 and 2)"
    if not st.network.plain:
        return "a network in the loop runs the numpy path"
    if sc.sim.plant != "kinematic":
        return "the physics plant runs the numpy path"
    from common.base import base_model

    if not base_model(st.base_model).compiled:
        return f"base model {st.base_model} (the kernel runs the unicycle's kinematics)"
    if st.limits_mode not in ("none", "clamp"):
        return f"joint limits {st.limits_mode}"
    return _arm_declines(st.arm, st.objective, exact=st.online)


def _arm_declines(arm, objective, exact: bool) -> str | None:
    """Why the kernels cannot take this arm and objective (``exact``: the gradient is
    used, so it must be the exact one), or None."""
    from common.arm.objectives import Manipulability
    from common.compiled import fastplan

    if type(objective) is not Manipulability or (exact and objective.gradient != "exact"):
        return "objective other than manipulability (online: with the exact gradient)"
    if not fastplan.available() or fastplan.chain_data(arm) is None:
        return "numba is not installed, or the arm is not a serial revolute chain"
    return None


def _chain(arm) -> tuple:
    """The kernels' ``(placements, axes, ee, active joint indices)`` of ``arm``."""
    from common.compiled import fastplan

    placements, axes, ee = fastplan.chain_data(arm)
    return placements, axes, ee, np.asarray(arm.idx, np.int64)


def _compiled_before() -> bool:
    cache = Path(__file__).parent / "__pycache__"
    return any(cache.glob("sim_kernels.online_run-*.nbi"))


def load() -> float:
    """Load the kernel now; the seconds it took (0 once loaded)."""
    global _RUN, LOAD_S
    if _RUN is not None:
        return 0.0
    if not _compiled_before():
        print(
            "rendezvous: compiling the simulation kernel (numba), once per installation, "
            "≈ 15 s ...",
            file=sys.stderr,
            flush=True,
        )
    t0 = time.perf_counter()
    from common.compiled.sim_kernels import offline_run, online_arm_step, online_run, warm_up

    warm_up()
    _RUN = {"online": online_run, "offline": offline_run, "online_arm_step": online_arm_step}
    LOAD_S = time.perf_counter() - t0
    return LOAD_S


def _pack(p, sc, dt: float, law: tuple, limits: tuple) -> np.ndarray:
    """The packed gains of the kernels (the index names of common.compiled.sim_kernels):
    φd, the scheme's law, the task-space hold, the controller's limits, dt, z_f, and the
    drivers' ``[safety]``."""
    s = sc.safety
    packed = (
        p.phi_d,
        *law,
        *p.task_K,
        p.task_damping,
        *limits,
        dt,
        sc.task.z_f,
        s.refuse_factor,
        s.v_max,
        s.omega_max,
        s.accel_max,
        s.refuse_factor,
    )
    return np.array(packed, dtype=float)


def online_gains(p, sc, dt: float) -> np.ndarray:
    """The packed gains of the online kernels from
    :class:`~common.control.controllers.OnlineGains`."""
    law = (p.K[0], p.K[1], p.k_H, p.b, p.k_y, p.k_theta, p.r_min, p.switch_qdot, p.switch_distance)
    return _pack(p, sc, dt, law, (p.v_max, p.omega_max))


def _gains(st) -> np.ndarray:
    ctl = st.controller
    if st.online:
        return online_gains(ctl.gains, st.sc, ctl.dt)
    # the offline laws read φd, the task-space gains and ω's limit here
    return _pack(ctl.gains, st.sc, ctl.dt, (0.0,) * 9, (0.0, ctl.gains.omega_max))


class OnlineArmKernel:
    """The online arm's tick (:meth:`~common.control.controllers.OnlineController.arm_step`)
    compiled, for the runs with a network in the loop (in process and over Zenoh):
    ``kernel(q, zd, żd, hold_xy)`` → ``(ok, q̇ active, H, px, py, θ, vx, vy, θ̇d, ‖q̇‖,
    r)``; ``ok`` False leaves the tick to the numpy path."""

    def __init__(self, sc, arm, gains, dt: float):
        load()
        self.chain = _chain(arm)
        self.g = online_gains(gains, sc, dt)
        self.fn = _RUN["online_arm_step"]
        self._free = np.zeros(3)

    @classmethod
    def maybe(cls, sc, arm, objective, gains, dt: float):
        """The kernel when ``sim.compiled`` is true and it applies, else None."""
        if not sc.sim.compiled or _arm_declines(arm, objective, exact=True) is not None:
            return None
        return cls(sc, arm, gains, dt)

    def __call__(self, q, zd: float, zdd: float, hold_xy=None):
        hold = self._free if hold_xy is None else np.array((1.0, hold_xy[0], hold_xy[1]))
        return self.fn(np.asarray(q, float), self.chain, float(zd), float(zdd), self.g, hold)


def _offline_target(st) -> tuple:
    """``(qa_f, p_f, goal, [k1, k2, k3, ω max, arrive_xy, arrive_heading, k_z, k_q])``."""
    ctl = st.controller
    p = ctl.gains
    base = (*p.k, p.omega_max, p.arrive_xy, p.arrive_heading, p.k_z, p.k_q)
    return (
        np.asarray(ctl.qa_f, float),
        np.asarray(ctl.plan.p_f, float),
        np.asarray(ctl.goal, float),
        np.array(base, dtype=float),
    )


def run(st, rec, arm_limits) -> bool:
    """Fill recorder ``rec`` with the whole run of set-up ``st`` (the arm plant's
    ``[safety]`` limits: ``arm_limits``); False when the kernel met a case it leaves
    to the numpy path (a singular task Jacobian: nothing of it is kept)."""
    load()
    ctl, T, arm = st.controller, rec.T, st.arm
    bounds = st.limits if st.limits is not None else arm_limits.q_bounds
    clamp = bounds is not None
    if bounds is None:
        bounds = (np.zeros(arm.nq), np.zeros(arm.nq))
    n = ctl.n_steps
    phase = np.ones(n + 1, dtype=np.int64)
    out = (T.q, T.qdot, T.p_e, T.a_e, T.H, T.base, T.v, T.omega, T.z_error, T.phi_error, phase)
    mode = (st.variant == "improved") if st.online else st.controller.law_obj.kernel_mode
    args = (
        np.asarray(arm.q0, float),
        np.asarray(st.sc.base.start, float),
        _chain(arm),
        (np.ascontiguousarray(ctl.zd), np.ascontiguousarray(ctl.zdd)),
        _gains(st),
        np.array((n, mode, clamp), dtype=np.int64),
        np.asarray(arm_limits.qdot_max, float),
        (np.asarray(bounds[0], float), np.asarray(bounds[1], float)),
    )
    if not st.online:
        code, arrived = _RUN["offline"](*args, _offline_target(st), out)
        if code != 0:
            return False
        ctl.base_ctl.arrived = bool(arrived)
        _finish(st, rec, phase, arm_limits)
        return True
    code, k_switch, hx, hy, theta_d = _RUN["online"](*args, out)
    if code != 0:
        return False
    if k_switch >= 0:
        ctl.switched, ctl.t_switch, ctl.hold_xy = True, k_switch * ctl.dt, np.array((hx, hy))
    ctl.theta_d_prev = theta_d
    _finish(st, rec, phase, arm_limits)
    return True


def _finish(st, rec, phase, arm_limits) -> None:
    """What the kernel leaves to numpy: the phase, steering and wheel speeds (the same
    element-wise arithmetic as the recorder's), what the drivers applied (the plants'
    own limits, row by row), the row count, the progress."""
    from common.sim.plant import BaseLimits, applied_arm, applied_base

    T, n = rec.T, st.controller.n_steps
    T.qdot_applied[:n] = applied_arm(T.qdot[:n], arm_limits)
    T.v_applied[:n], T.omega_applied[:n] = applied_base(
        T.v[:n], T.omega[:n], BaseLimits.from_scenario(st.sc), st.controller.dt
    )
    T.phase[:] = phase
    T.steer[:] = 0.0
    radius, track = st.sc.base.wheel_radius, st.sc.base.track
    T.wheels[:, 0] = (T.v + 0.5 * T.omega * track) / radius
    T.wheels[:, 1] = (T.v - 0.5 * T.omega * track) / radius
    rec.rows = n + 1
    if rec.progress is not None:
        rec.progress(n, n)
