"""The compiled schemes (numba): each robot's tick (:mod:`common.compiled.step_kernels`,
:mod:`common.compiled.sim_kernels`), called by every driver — the in-process simulation,
the coordinator, the agents' kinematic plants, the estimators, a viewer — and the whole
in-process run, a compiled loop over those same ticks. ``sim.compiled = true`` (the
default) runs them wherever they apply, so a lockstep distributed run equals ``simulate``
bit for bit; where they do not, and with ``sim.compiled = false``, the numpy path runs
(the readable reference: the tests hold the two to rounding).

The ticks take: online, the manipulability objective with its exact gradient on a serial
revolute chain (:class:`OnlineKernel`); offline, laws 1 and 2 after the plan and a
unicycle's pose regulation (:class:`OfflineKernel`); the kinematic plants' drivers and
integration, a unicycle or differential-drive base (:func:`plant_ticks`). The whole run
(:func:`run`) also needs no network in the loop and joint limits ``none`` or ``clamp``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from common.compiled import clear_stale_cache

__all__ = [
    "LOAD_S",
    "OfflineKernel",
    "OnlineKernel",
    "StateKernel",
    "applies",
    "load",
    "loaded_kind",
    "plant_ticks",
    "run",
    "steps",
]

_RUN = None
LOAD_S = 0.0
"""Seconds the first use in this process spent loading (or compiling) the kernel."""


def applies(st) -> str | None:
    """None when the compiled whole run takes this set-up, else why not."""
    if not st.controller.timing.compiled:
        return "sim.compiled is false"
    if not st.online and st.controller.law_obj.kernel_mode is None:
        return f"offline arm law {st.arm_law} (the kernel runs laws 1 and 2)"
    if not st.network.plain:
        return "a network in the loop: the ticks run one by one"
    if st.spec.plant != "kinematic":
        return f"the {st.spec.plant} plant runs the numpy path"
    if (
        getattr(st.controller, "route", None) is not None
        or getattr(st.controller, "router", None) is not None
    ):
        return "a route around obstacles: the base's ticks run one by one"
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
    return any(cache.glob("step_kernels.online_run-*.nbi"))


def load() -> float:
    """Load the kernels now; the seconds it took (0 once loaded)."""
    global _RUN, LOAD_S
    if _RUN is not None:
        return 0.0
    t0 = time.perf_counter()
    from common.compiled import aot

    built = aot.load()
    if built is not None:  # compiled ahead of time: no numba in this process
        _RUN = _table(built, built)
        LOAD_S = time.perf_counter() - t0
        return LOAD_S
    clear_stale_cache()
    fresh = not _compiled_before()
    if fresh:
        print(
            "rendezvous: compiling the simulation kernels (numba), once per installation, "
            "≈ 40 s ...",
            file=sys.stderr,
            flush=True,
        )
    t0 = time.perf_counter()
    from common.compiled import sim_kernels, step_kernels

    if fresh:  # every tick's signature into the cache, for every process to find
        sim_kernels.compile_all()
    else:
        sim_kernels.warm_up()
    _RUN = _table(step_kernels, sim_kernels)
    LOAD_S = time.perf_counter() - t0
    return LOAD_S


def _table(steps, offline) -> dict:
    """What the drivers call: the whole runs, the online ticks' namespace ``steps`` and
    the offline ticks of ``offline`` (the two kernel modules, or the one built module)."""
    return {
        "online": steps.online_run,
        "offline": offline.offline_run,
        "steps": steps,
        "offline_ticks": (offline.offline_arm_tick, offline.pose_regulation_tick),
    }


def _pack(p, dt: float, law: tuple, limits: tuple) -> np.ndarray:
    """The packed gains of the kernels (the index names of common.compiled.sim_kernels):
    φd, the scheme's law, the task-space hold, the controller's limits, dt, z_f, and the
    drivers' ``[safety]`` (``p.safety``)."""
    s = p.safety
    packed = (
        p.phi_d,
        *law,
        *p.task_K,
        p.task_damping,
        *limits,
        dt,
        p.z_f,
        s.refuse_factor,
        s.v_max,
        s.omega_max,
        s.accel_max,
        s.refuse_factor,
    )
    return np.array(packed, dtype=float)


def online_gains(p, dt: float) -> np.ndarray:
    """The packed gains of the online kernels from
    :class:`~common.control.controllers.OnlineGains`."""
    law = (p.K[0], p.K[1], p.k_H, p.b, p.k_y, p.k_theta, p.r_min, p.switch_qdot, p.switch_distance)
    return _pack(p, dt, law, (p.v_max, p.omega_max))


def _gains(st) -> np.ndarray:
    ctl = st.controller
    if st.online:
        return online_gains(ctl.gains, ctl.dt)
    # the offline laws read φd, the task-space gains and ω's limit here
    return _pack(ctl.gains, ctl.dt, (0.0,) * 9, (0.0, ctl.gains.omega_max))


class StateKernel:
    """The recorder's compiled row (:func:`~common.compiled.step_kernels.arm_state`) for
    ``arm``: what the recorder reads of the controllers' kernels below, and what a reader
    of a run computes from the states it hears (a viewer)."""

    def __init__(self, arm):
        load()
        self.chain = _chain(arm)
        self._state = _RUN["steps"].arm_state

    @classmethod
    def maybe(cls, compiled: bool, arm, objective):
        """The row when ``compiled`` (``sim.compiled``) and the arm and objective take it."""
        if not compiled or _arm_declines(arm, objective, exact=False) is not None:
            return None
        return cls(arm)

    def state(self, q) -> tuple:
        """``(p, aₑ, φ, H)`` at full ``q``."""
        return self._state(np.asarray(q, float), self.chain)


class OnlineKernel(StateKernel):
    """The online scheme's compiled ticks for one set-up
    (:mod:`common.compiled.step_kernels`), as the controller and the recorder call them."""

    def __init__(self, arm, gains, dt: float):
        super().__init__(arm)
        self.g = online_gains(gains, dt)
        self._arm, self._base = _RUN["steps"].online_arm_tick, _RUN["steps"].online_base_tick
        self._free = np.zeros(3)

    @classmethod
    def maybe(cls, arm, objective, gains, dt: float):
        """The ticks where they apply (the controller asks when ``sim.compiled``), else
        None."""
        if _arm_declines(arm, objective, exact=True) is not None:
            return None
        return cls(arm, gains, dt)

    def arm(self, q, zd: float, zdd: float, hold_xy=None) -> tuple:
        """:func:`~common.compiled.step_kernels.online_arm_tick`: ``(ok, q̇ active, H, px,
        py, θ, vx, vy, θ̇d, ‖q̇‖, r)``; ``ok`` False leaves the tick to the numpy path."""
        hold = self._free if hold_xy is None else np.array((1.0, hold_xy[0], hold_xy[1]))
        return self._arm(np.asarray(q, float), self.chain, float(zd), float(zdd), self.g, hold)

    def base(self, pose, ee, theta_d_prev: float, switched: bool, improved: bool) -> tuple:
        """:func:`~common.compiled.step_kernels.online_base_tick`: ``(v, ω, θd, switched)``
        from an :class:`~common.control.controllers.EndEffectorInfo` ``ee``."""
        info = (float(ee.px), float(ee.py), float(ee.theta), float(ee.vx), float(ee.vy),
                float(ee.theta_dot), float(ee.qdot_norm), bool(ee.commanded))  # fmt: skip
        pose = np.array((float(pose[0]), float(pose[1]), float(pose[2])))
        return self._base(pose, info, float(theta_d_prev), bool(switched), bool(improved), self.g)


class OfflineKernel(StateKernel):
    """The offline scheme's compiled ticks for one controller
    (:func:`~common.compiled.sim_kernels.offline_arm_tick` for laws 1 and 2,
    :func:`~common.compiled.sim_kernels.pose_regulation_tick` for a unicycle's pose
    regulation), as :class:`~common.control.controllers.OfflineController` and the
    recorder call them; ``arm_mode`` / ``base`` None where the numpy path runs."""

    def __init__(self, ctl):
        from common.base.unicycle import PoseRegulator

        super().__init__(ctl.arm)
        p = ctl.gains
        self.g = _pack(p, ctl.dt, (0.0,) * 9, (0.0, p.omega_max))
        regulated = type(ctl.base_ctl) is PoseRegulator
        self.bg = _regulation(p, regulated)
        self.qa_f = np.asarray(ctl.qa_f, float)
        self.p_f = np.asarray(ctl.plan.p_f, float)
        self.arm_mode = ctl.law_obj.kernel_mode
        self._arm, self._base = _RUN["offline_ticks"]
        self.base = self._pose if regulated else None

    @classmethod
    def maybe(cls, ctl):
        """The ticks of controller ``ctl`` when its timing says compiled and its arm law
        has them, else None."""
        if not ctl.timing.compiled or ctl.law_obj.kernel_mode is None:
            return None
        if _arm_declines(ctl.arm, ctl.objective, exact=False) is not None:
            return None
        return cls(ctl)

    def arm(self, q, zd: float, zdd: float) -> tuple:
        """``(ok, q̇ active, H)``; ``ok`` False leaves the tick to the numpy path."""
        q = np.asarray(q, float)
        return self._arm(q, self.chain, self.arm_mode, float(zd), float(zdd), self.g,
                         self.qa_f, self.p_f, self.bg)  # fmt: skip

    def _pose(self, reg, pose) -> tuple[float, float]:
        """The pose regulator ``reg`` one tick on at ``pose``: ``(v, ω)``."""
        pose = np.array((float(pose[0]), float(pose[1]), float(pose[2])))
        goal = np.asarray(reg.goal, float)
        v, w, reg.atan_prev, reg.arrived = self._base(pose, goal, reg.atan_prev, reg.arrived,
                                                      self.bg)  # fmt: skip
        return v, w


def loaded_kind() -> str | None:
    """Which kernels this process loaded: ``"aot"`` (the module compiled ahead of time,
    :mod:`common.compiled.aot`), ``"jit"`` (numba's), or None (none yet)."""
    if _RUN is None:
        return None
    return getattr(_RUN["steps"], "kind", "jit")


def steps():
    """:mod:`common.compiled.step_kernels`, loaded, or None without numba."""
    from common.compiled import fastplan

    if not fastplan.available():
        return None
    load()
    return _RUN["steps"]


def warm_ticks() -> None:
    """Every tick kernel's signature loaded now, before a clock starts: numba loads a
    kernel from its cache on the kernel's first call (≈ 20 ms each), which under the
    wall clock would be the first tick's — seen as an agent's 3 dropped ticks at its
    first command. Nothing without numba."""
    if steps() is not None and loaded_kind() == "jit":  # the built module: all loaded
        from common.compiled import sim_kernels

        sim_kernels.compile_all()  # from the cache: ≈ 0.2 s


def plant_ticks():
    """The compiled drivers and integration of the kinematic plants (``(arm_driver,
    arm_integrate, base_driver, unicycle_integrate)`` of
    :mod:`~common.compiled.step_kernels`), or None without numba."""
    s = steps()
    return None if s is None else (s.arm_driver, s.arm_integrate, s.base_driver,
                                   s.unicycle_integrate)  # fmt: skip


def _offline_target(st) -> tuple:
    """``(qa_f, p_f, goal, [k1, k2, k3, ω max, arrive_xy, arrive_heading, k_z, k_q])``."""
    ctl = st.controller
    return (
        np.asarray(ctl.qa_f, float),
        np.asarray(ctl.plan.p_f, float),
        np.asarray(ctl.goal, float),
        _regulation(ctl.gains),
    )


def _regulation(p, regulated: bool = True) -> np.ndarray:
    """``[k1, k2, k3, ω max, arrive_xy, arrive_heading, k_z, k_q]``: the unicycle's pose
    regulation (its own section; zeros for a model the kernel's base tick does not drive:
    ``regulated`` False, or parameters of another shape) and law 2's gains."""
    law2, b = p.laws["z-nullspace"], p.base
    k = b.get("k", (0.0, 0.0, 0.0)) if regulated else (0.0, 0.0, 0.0)
    if not isinstance(k, tuple | list) or len(k) != 3:
        k = (0.0, 0.0, 0.0)
    own = (b.get("arrive_xy", 0.0), b.get("arrive_heading", 0.0)) if regulated else (0.0, 0.0)
    base = (*k, p.omega_max, *own)
    return np.array((*base, law2.k_z, law2.k_q), dtype=float)


def _drivers(arm_limits, base_limits) -> tuple:
    """The kernels' ``(q̇ max, [v max, ω max, accel max, refuse factor])``."""
    b = base_limits
    limits = np.array((b.v_max, b.omega_max, b.accel_max, b.refuse_factor), dtype=float)
    return np.asarray(arm_limits.qdot_max, float), limits


def run(st, rec, arm, base) -> bool:
    """Fill recorder ``rec`` with the whole run of set-up ``st`` on the kinematic plants
    ``arm`` and ``base`` (their drivers' ``[safety]`` limits and verdicts; they are left
    where the run ends); False when the kernel met a tick it leaves to the tick-by-tick
    loop (a singular task Jacobian: nothing of it is kept)."""
    load()
    ctl, T = st.controller, rec.T
    arm_limits, base_limits = arm.safety, base.safety
    bounds = arm.limits
    clamp = bounds is not None
    if bounds is None:
        bounds = (np.zeros(st.arm.nq), np.zeros(st.arm.nq))
    n = ctl.n_steps
    phase = np.ones(n + 1, dtype=np.int64)
    out = (T.q, T.qdot, T.p_e, T.a_e, T.H, T.base, T.v, T.omega, T.z_error, T.phi_error, phase,
           T.qdot_applied, T.v_applied, T.omega_applied)  # fmt: skip
    mode = (st.variant == "improved") if st.online else st.controller.law_obj.kernel_mode
    args = (
        np.asarray(arm.q, float),
        np.asarray(base.pose, float),
        _chain(st.arm),
        (np.ascontiguousarray(ctl.zd), np.ascontiguousarray(ctl.zdd)),
        _gains(st),
        np.array((n, mode, clamp), dtype=np.int64),
        _drivers(arm_limits, base_limits),
        (np.asarray(bounds[0], float), np.asarray(bounds[1], float)),
    )
    if not st.online:
        code, arrived, atan_prev, verdicts = _RUN["offline"](*args, _offline_target(st), out)
        if code != 0:
            return False
        ctl.base_ctl.arrived, ctl.base_ctl.atan_prev = bool(arrived), float(atan_prev)
    else:
        code, k_switch, hx, hy, theta_d, verdicts = _RUN["online"](*args, out)
        if code != 0:
            return False
        if k_switch >= 0:
            ctl.switched, ctl.t_switch = True, k_switch * ctl.dt
            ctl.hold_xy = np.array((hx, hy))
        ctl.theta_d_prev = theta_d
    _finish(st, rec, phase, (arm, base), verdicts)
    return True


def _finish(st, rec, phase, plants, verdicts) -> None:
    """What the kernel leaves to numpy: the phase, the commands and wheel speeds (the
    recorder's arithmetic), the drivers' verdicts, the plants' end state, the row count,
    the progress."""
    T, n = rec.T, st.controller.n_steps
    T.phase[:] = phase
    T.u[:, 0], T.u[:, 1] = T.v, T.omega  # a compiled model's command is (v, ω)
    radius, track = st.wheels
    T.wheels[:n, 0] = (T.v[:n] + 0.5 * T.omega[:n] * track) / radius
    T.wheels[:n, 1] = (T.v[:n] - 0.5 * T.omega[:n] * track) / radius
    arm, base = plants
    for counts, (ok, clamped, refused) in ((arm.safety.counts, verdicts[:3]),
                                          (base.safety.counts, verdicts[3:])):  # fmt: skip
        counts.ok += int(ok)
        counts.clamped += int(clamped)
        counts.refused += int(refused)
    arm.q, arm.qdot = T.q[n].copy(), T.qdot_applied[n - 1].copy()
    base.pose = tuple(float(x) for x in T.base[n])
    base.u = (float(T.v_applied[n - 1]), float(T.omega_applied[n - 1]))
    rec.rows = n + 1
    if rec.progress is not None:
        rec.progress(n, n)
