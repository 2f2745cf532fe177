"""Shared fixtures: the thesis arm on its inclined base, the flat arm, a 6-joint arm."""

from __future__ import annotations

import os
from pathlib import Path

# first: what native libraries read when they load (one OpenBLAS thread, MUJOCO_GL),
# before numpy loads its OpenBLAS in the test processes (common/__init__.py)
import common  # noqa: F401

# isort: split
import numpy as np
import pytest
from hypothesis import settings

from common.arm.model import ArmModel, Mount

# CI draws the same hypothesis examples every run (derandomized); locally they vary
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("dev", print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "dev")


def pytest_report_header(config):
    """Which SIMD kernels numpy dispatches to here: the golden files must hold under each
    (``make test-golden-older-cpu`` runs them with the newest switched off)."""
    from numpy._core import _multiarray_umath as um

    found = [f for f in um.__cpu_dispatch__ if um.__cpu_features__.get(f)]
    off = os.environ.get("NPY_DISABLE_CPU_FEATURES")
    blas = os.environ.get("OPENBLAS_CORETYPE")
    return [f"numpy SIMD dispatch: {' '.join(found) or 'baseline only'}"
            + (f" (disabled: {off})" if off else "") + (f", OpenBLAS core {blas}" if blas else "")]  # fmt: skip


def pytest_configure(config):
    """Runs without --out land in a temporary folder of the session, not in the
    checkout's runs/ (the suite left a folder there per such run); every worker and
    spawned process inherits it."""
    if not os.environ.get("RENDEZVOUS_RUNS"):
        import tempfile

        os.environ["RENDEZVOUS_RUNS"] = tempfile.mkdtemp(prefix="rendezvous-test-runs-")
        config._rendezvous_runs = os.environ["RENDEZVOUS_RUNS"]  # ours: removed at the end
    _compile_kernels(config)


def pytest_unconfigure(config):
    folder = getattr(config, "_rendezvous_runs", None)
    if folder is not None:
        import shutil

        shutil.rmtree(folder, ignore_errors=True)


def _compile_kernels(config):
    """The numba kernels compiled (or found in the cache) once, before any worker or
    spawned agent starts: on a fresh clone every process would otherwise compile them at
    once (≈ 40 s each on 2 shared cores), inside the tests' stop guarantees."""
    if hasattr(config, "workerinput"):  # an xdist worker: the controller did it
        return
    from common.compiled import fastplan, fastsim

    if fastplan.available():
        fastplan.load()
        fastsim.load()


DATA = Path(__file__).parent / "data"
Q_THESIS = np.array([np.pi / 6, -np.pi / 8, 0, -np.pi / 3, 0, np.pi / 8, np.pi / 3])
Q_LAGRANGE = np.array([np.pi / 3, -np.pi / 8, 0, -np.pi / 2, 0, np.pi / 8, np.pi / 3])


@pytest.fixture(scope="session")
def thesis_arm() -> ArmModel:
    return ArmModel(mount=Mount.thesis_incline(), active_joints=[2, 3, 4, 6], q0=Q_THESIS)


@pytest.fixture(scope="session")
def flat_arm() -> ArmModel:
    return ArmModel(mount=Mount.flat(), active_joints=[2, 3, 4, 6], q0=Q_THESIS)


@pytest.fixture(scope="session")
def arm6() -> ArmModel:
    return ArmModel(
        urdf=DATA / "arm6.urdf",
        ee_frame="tool0",
        active_joints=[1, 2, 3, 4, 5, 6],
        q0=[0.3, -0.5, 1.0, -0.7, 0.4, 0.6],
    )


# the planners with keyword arguments, as the tests write them: each keyword lands in
# the parameter object it belongs to
_STOP = {"termination": "kind", "tolerance": "tolerance", "gradient_tolerance": "gradient_tolerance",
         "max_steps": "max_steps"}  # fmt: skip


def _split(kw: dict):
    from common.planning.plan import Termination

    stop = {_STOP[k]: kw.pop(k) for k in list(kw) if k in _STOP}
    return kw, Termination(**stop)


def plan_r(arm, objective, z_f, phi_d, z_reference=None, **kw):
    from common.arm.task import TaskTarget
    from common.planning.plan import RedundancyParams
    from common.planning.planners import plan_redundancy

    kw, stop = _split(kw)
    params = RedundancyParams(**kw)
    return plan_redundancy(arm, objective, TaskTarget(z_f, phi_d), params, stop, None, z_reference)


def plan_l(arm, objective, z_f, phi_d, **kw):
    from common.arm.task import TaskTarget
    from common.planning.plan import LagrangeParams
    from common.planning.planners import plan_lagrange

    kw, stop = _split(kw)
    return plan_lagrange(arm, objective, TaskTarget(z_f, phi_d), LagrangeParams(**kw), stop)


def plan_g(arm, objective, z_f, phi_d, local=None, **kw):
    from common.arm.task import TaskTarget
    from common.planning.plan import GlobalParams
    from common.planning.planners import plan_global

    return plan_global(arm, objective, TaskTarget(z_f, phi_d), GlobalParams(**kw), local=local)
