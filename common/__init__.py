"""The math and the contracts of rendezvous: importable and testable without Zenoh.

This package is also the one place that prepares what a native library reads once, when
it is first loaded; every entry point — the command line, the agents, the tests, a Dask
worker unpickling a task — imports ``common`` before any of its modules imports mujoco
or numpy does its linear algebra, and the processes a run starts inherit it:

- MuJoCo's rendering backend (``MUJOCO_GL``): EGL renders offscreen without a display.
- OpenBLAS's threads (``OPENBLAS_NUM_THREADS``, numpy's and scipy's): one. Every product
  here is of a few joints, which OpenBLAS computes on one thread anyway; its other
  threads only spin between the calls — ≈ 12 % of a lockstep run's CPU, taken from the
  pair's other processes on a small machine.

A value the user chose (``MUJOCO_GL=osmesa``, ``OPENBLAS_NUM_THREADS=4``) is kept.
"""

import os as _os

_os.environ.setdefault("MUJOCO_GL", "egl")
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
