"""A compiled kernel (numba) of the redundancy planner for its most common case: a serial
chain of revolute joints with the manipulability objective and its exact gradient.

Same iteration as :func:`common.planning.planners.plan_redundancy` — same equations, same
order — with the forward kinematics, the Jacobian, the Cholesky factor of ``JᵀJ``, the
chain-rule gradient of μ and the 2 × n damped pseudo-inverse written as loops that numba
compiles. The kinematic data (joint placements and axes, the mount, the end-effector
frame) are read from the Pinocchio model, so the URDF stays the single source; the test
suite checks the kernel against the Pinocchio/numpy path to rounding error.

Why a compiled kernel: the numpy path spends ≈ 40 µs per iteration in ≈ 1 µs numpy calls
around a 0.8 µs Pinocchio call; the whole 1800-step thesis planning here takes a few ms.
"""

from __future__ import annotations

import importlib.util

import numpy as np

__all__ = ["available", "chain_data", "load", "run_kernel"]

_KERNEL = None
LOAD_S = 0.0
"""Seconds the first use in this process spent importing numba and loading (or, the
very first time after installation, compiling) the kernel."""


def available() -> bool:
    """Whether numba is installed (imported only when the kernel is first needed: a
    process that never plans does not pay its ≈ 0.4 s import)."""
    return importlib.util.find_spec("numba") is not None


def _compiled_before() -> bool:
    """Whether numba's on-disk cache already holds the kernel."""
    from pathlib import Path

    cache = Path(__file__).parent / "__pycache__"
    return any(cache.glob("plan_kernels.plan_kernel-*.nbi"))


def _kernel_fn():
    """The compiled iteration (compiled once per installation into numba's cache,
    ≈ 6–10 s, saying so on stderr; loaded from it in ≈ 0.2 s per process after that)."""
    global _KERNEL, LOAD_S
    if _KERNEL is None:
        import sys
        import time

        from common.compiled import aot, clear_stale_cache

        t0 = time.perf_counter()
        built = aot.load()
        if built is not None:  # compiled ahead of time: no numba in this process
            _KERNEL = built.plan_kernel
            LOAD_S = time.perf_counter() - t0
            return _KERNEL

        clear_stale_cache()
        if not _compiled_before():
            print(
                "rendezvous: compiling the planner kernel (numba), once per installation, "
                "≈ 10 s ...",
                file=sys.stderr,
                flush=True,
            )
        t0 = time.perf_counter()
        from common.compiled.plan_kernels import plan_kernel, warm_up

        warm_up()
        _KERNEL = plan_kernel
        LOAD_S = time.perf_counter() - t0
    return _KERNEL


def chain_data(arm):
    """``(placements (nq, 4, 4), axes (nq, 3), ee (4, 4))`` of a serial revolute chain, or
    None when the model is not one (the caller then uses the numpy path)."""
    m = arm.model
    nq = m.nq
    placements = np.zeros((nq, 4, 4))
    axes = np.zeros((nq, 3))
    for j in range(1, m.njoints):
        if m.parents[j] != j - 1:
            return None
        name = m.joints[j].shortname()
        axis = {
            "JointModelRX": (1, 0, 0),
            "JointModelRY": (0, 1, 0),
            "JointModelRZ": (0, 0, 1),
        }.get(name)
        if axis is None:
            return None
        placements[j - 1] = m.jointPlacements[j].homogeneous
        axes[j - 1] = axis
    f = m.frames[arm.frame_id]
    if f.parentJoint != nq:
        return None
    return placements, axes, np.ascontiguousarray(f.placement.homogeneous)


def load() -> float:
    """Load the kernel now; returns the seconds the loading took (0 once loaded)."""
    before = _KERNEL is None
    _kernel_fn()
    return LOAD_S if before else 0.0


def run_kernel(arm, data, q0, target, params, stop, z_reference):
    """Run the compiled iteration of :func:`~common.planning.planners.plan_redundancy`
    (``target``: :class:`~common.arm.task.TaskTarget`, ``params``:
    :class:`~common.planning.plan.RedundancyParams`, ``stop``:
    :class:`~common.planning.plan.Termination`); returns (iterations, reason, q, Q, QD, Hs,
    EZ, EP) or None when the kernel cannot take this case."""
    placements, axes, ee = data
    nq = q0.size
    n_max = stop.cap(params.steps)
    Q = np.empty((n_max + 1, nq))
    QD = np.zeros((n_max, nq))
    Hs, EZ, EP = np.empty(n_max), np.empty(n_max), np.empty(n_max)
    if z_reference is None:
        zd_arr = zdd_arr = np.zeros(1)
        use_ref = False
    else:
        zd_arr, zdd_arr = (np.ascontiguousarray(a, dtype=float) for a in z_reference)
        use_ref = True
    gains = np.array((
        target.z_f, target.phi_d, params.K[0], params.K[1], params.k_H, params.alpha,
        stop.tolerance, stop.gradient_tolerance, params.dls_threshold, params.dls_damping,
    ), dtype=float)  # fmt: skip
    flags = np.array((n_max, stop.adaptive, use_ref), dtype=np.int64)
    chain = (placements, axes, ee, np.asarray(arm.idx, np.int64))
    iters, code, q = _kernel_fn()(
        np.asarray(q0, float), chain, gains, flags, (zd_arr, zdd_arr), (Q, QD, Hs, EZ, EP)
    )
    if code == 4:
        return None
    reason = {0: "steps", 1: "tolerance", 2: "diverged", 3: "singular"}[int(code)]
    return iters, reason, q, Q, QD, Hs, EZ, EP
