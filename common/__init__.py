"""The math and the contracts of rendezvous: importable and testable without Zenoh.

This package is also the one place that prepares MuJoCo's rendering backend. MuJoCo reads
``MUJOCO_GL`` once, when it is first imported, and every entry point — the command line,
the agents, the tests, a Dask worker unpickling a task — imports ``common`` before any of
its modules imports mujoco. EGL renders offscreen without a display; a backend the user
chose (``MUJOCO_GL=osmesa``, ``glfw``) is kept.
"""

import os as _os

_os.environ.setdefault("MUJOCO_GL", "egl")
