"""The trajectory of a run, one row per tick, filled identically by the in-process
simulation and by the coordinator of a distributed run."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from common.arm.task import task_state
from common.base.kinematics import diff_drive_wheels
from common.control.controllers import Command
from common.control.run import Setup

__all__ = ["Recorder", "Trajectory"]


@dataclass
class Trajectory:
    """Every tick of a run: time, the arm's q, q̇, end-effector position and approach
    axis, H, the base pose, its commanded body twist (``v`` forward, ``vy`` lateral, ``ω``),
    wheel speeds, its command in its model's own components (``u``: one column per
    :attr:`~common.base.model.BaseModel.command` name — ``(v, ω)`` for a unicycle,
    ``(v, ω, ψ)`` for the car), the z and φ errors, the scheme's phase, and what each
    robot's driver applied of the command (``qdot_applied``, ``v_applied``,
    ``vy_applied``, ``omega_applied``: within its ``[safety]`` limits, zero when it was
    refused, and — over a network — what the robot says it applied)
    (``trajectory.npz`` holds these arrays under these names)."""

    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    p_e: np.ndarray
    a_e: np.ndarray
    H: np.ndarray
    base: np.ndarray
    v: np.ndarray
    vy: np.ndarray
    omega: np.ndarray
    wheels: np.ndarray
    u: np.ndarray
    z_error: np.ndarray
    phi_error: np.ndarray
    phase: np.ndarray
    qdot_applied: np.ndarray
    v_applied: np.ndarray
    vy_applied: np.ndarray
    omega_applied: np.ndarray

    OPTIONAL = ("vy", "u", "qdot_applied", "v_applied", "vy_applied", "omega_applied")
    """Arrays a run folder written before they existed lacks (read back as zeros; ``u``
    as the fixed ``(v, ω, steer)`` of then)."""

    @classmethod
    def empty(cls, n: int, nq: int, dt: float, nu: int = 2) -> Trajectory:
        """Room for ``n`` ticks (``n + 1`` rows) of an arm of ``nq`` joints and a base
        whose command has ``nu`` components."""
        return cls(
            t=np.arange(n + 1) * dt,
            q=np.empty((n + 1, nq)),
            qdot=np.zeros((n + 1, nq)),
            p_e=np.empty((n + 1, 3)),
            a_e=np.empty((n + 1, 3)),
            H=np.empty(n + 1),
            base=np.empty((n + 1, 3)),
            v=np.zeros(n + 1),
            vy=np.zeros(n + 1),
            omega=np.zeros(n + 1),
            wheels=np.zeros((n + 1, 2)),
            u=np.zeros((n + 1, nu)),
            z_error=np.empty(n + 1),
            phi_error=np.empty(n + 1),
            phase=np.ones(n + 1, dtype=int),
            qdot_applied=np.zeros((n + 1, nq)),
            v_applied=np.zeros(n + 1),
            vy_applied=np.zeros(n + 1),
            omega_applied=np.zeros(n + 1),
        )

    def to_dict(self) -> dict:
        """The arrays by name, in the order of the files."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def head(self, rows: int) -> Trajectory:
        """The first ``rows`` ticks."""
        return Trajectory(**{k: v[:rows] for k, v in self.to_dict().items()})

    def __len__(self) -> int:
        return len(self.t)


class _TaskStateOnDemand:
    """The :class:`~common.arm.task.TaskState` at ``q``, computed when first read."""

    __slots__ = ("_arm", "_q", "_ts")

    def __init__(self, arm, q):
        self._arm, self._q, self._ts = arm, q, None

    def __getattr__(self, name):
        if self._ts is None:
            self._ts = task_state(self._arm, self._q)
        return getattr(self._ts, name)


class Recorder:
    """Fills a :class:`Trajectory` tick by tick: the states, then the commands."""

    def __init__(self, st: Setup, progress=None, listener=None):
        """``progress(done, total)`` every 100 ticks; ``listener(T, i)`` once row ``i``
        is complete (state and command: when the state of tick i + 1 is recorded, and
        for the last row with its state)."""
        self.st, self.progress, self.listener = st, progress, listener
        from common.base import base_model

        self.n = st.controller.n_steps
        self.model = base_model(st.base_model)
        self.T = Trajectory.empty(self.n, st.arm.nq, st.controller.dt, len(self.model.command))
        self.z_f, self.phi_d = st.sc.task.z_f, st.sc.task.phi_d
        self.radius, self.track = st.sc.base.wheel_radius, st.sc.base.track
        self.rows = 0
        self.kernel = getattr(st.controller, "kernel", None)

    def state(self, i: int, q: np.ndarray, pose):
        """Record both robots' states at tick ``i``; returns the task state at ``q``
        (computed when first read where the compiled ticks run: they need none)."""
        st, T = self.st, self.T
        zd = st.controller.zd[i] if i < self.n else self.z_f
        if self.kernel is not None:  # the compiled ticks' own kinematics
            p, ae, phi, H = self.kernel.state(q)
            self._H = H  # the objective at q, for a command that does not carry it
            ts = _TaskStateOnDemand(st.arm, q)
            T.q[i], T.p_e[i], T.a_e[i] = q, p, ae
            T.z_error[i] = zd - p[2]
        else:
            ts = task_state(st.arm, q)
            T.q[i], T.p_e[i], T.a_e[i] = q, ts.p, ts.ae
            T.z_error[i] = zd - ts.z
            phi = ts.phi
        T.base[i] = pose
        T.phi_error[i] = self.phi_d - phi
        if i == self.n:
            T.H[i] = H if self.kernel is not None else st.objective.value(st.arm, ts)
            T.phase[i] = T.phase[i - 1] if i > 0 else 1
        self.rows = i + 1
        if self.listener is not None:
            if i > 0:
                self.listener(T, i - 1)
            if i == self.n:
                self.listener(T, i)
        if self.progress is not None and (i % 100 == 0 or i == self.n):
            self.progress(i, self.n)
        return ts

    def lazy_state(self, q):
        """Where the compiled ticks run, the task state at ``q`` computed only if read
        (what :meth:`state` returns, without recording): a driver may command first and
        record after; None elsewhere (the controller needs :meth:`state`'s)."""
        return _TaskStateOnDemand(self.st.arm, q) if self.kernel is not None else None

    def command(self, i: int, cmd: Command, ts) -> None:
        """Record the commands computed (or applied) at tick ``i``."""
        T, st = self.T, self.st
        if cmd.H is not None:
            T.H[i] = cmd.H
        else:  # H at the true q (a command over a network carries none)
            T.H[i] = self._H if self.kernel is not None else st.objective.value(st.arm, ts)
        v, vy, w = self.model.twist(cmd.u)
        T.qdot[i], T.v[i], T.vy[i], T.omega[i], T.phase[i] = cmd.qdot, v, vy, w, cmd.phase
        T.u[i] = cmd.u
        T.wheels[i] = diff_drive_wheels(v, w, self.radius, self.track)

    def applied(self, i: int, qdot, u) -> None:
        """Record what the drivers applied of tick ``i``'s commands (the arm's q̇, the
        base's command ``u``)."""
        T = self.T
        T.qdot_applied[i] = qdot
        T.v_applied[i], T.vy_applied[i], T.omega_applied[i] = self.model.twist(u)

    def trajectory(self) -> Trajectory:
        """The rows recorded so far (all of them after a complete run)."""
        return self.T.head(self.rows)
