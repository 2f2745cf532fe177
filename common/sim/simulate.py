"""Deterministic in-process simulation of the offline and online schemes (the baseline
the distributed agents must reproduce).

The in-process driver of the code the agents run: the same plants
(:mod:`common.sim.plant`), the same controllers (:mod:`common.control.controllers`) and, with a
network between the robots, the same policies (:mod:`common.control.policies`). Fixed step
``dt``, simulated time, no wall clock. With no fault, ``estimator = none`` and the
centralized mode, the plain loop runs: both commands from both true states.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from common.control.controllers import Command
from common.control.policies import ArmHalf, BaseHalf, CentralUnit, CommandInbox, Stamped
from common.control.run import Setup
from common.net.netconfig import make_link
from common.planning.plan import PlanResult
from common.sim.plant import ArmPlant, BasePlant, SimulatedArm
from common.sim.plants import plant
from common.sim.recorder import Recorder, Trajectory
from common.sim.robots import make_arm_plant, make_base_plant, measured
from common.sim.summary import RunSummary, physics_report, summarize

__all__ = ["SimResult", "simulate_setup"]


@dataclass
class SimResult:
    scheme: str
    trajectory: Trajectory
    summary: RunSummary
    plan: PlanResult | None = None
    arm: object = None  # the run's ArmModel (what run.mcap draws the arm with)


def simulate_setup(st: Setup, t0: float | None = None, progress=None) -> SimResult:
    """Run a set-up scheme in one process.

    Args:
        st: the run (:func:`~common.assembly.setup.setup`).
        t0: when the run's wall time started (``time.perf_counter()``; None: now).
        progress: ``progress(done, total)``, called every 100 ticks.

    Returns:
        The :class:`SimResult`: trajectory, summary and set-up.
    """
    t0 = time.perf_counter() if t0 is None else t0
    if not plant(st.sc.sim.plant).in_process:
        from common.core.errors import ConfigError

        name = st.sc.sim.plant
        raise ConfigError(
            f"sim.plant = {name}: these robots move in real time by themselves; drive them "
            f"with 'rendezvous run --plant {name}' (agents, wall clock), not in one process"
        )
    cfg = st.network
    arm = make_arm_plant(st.sc, st.arm, st.limits)
    base = make_base_plant(st.sc, st.base_model)
    rec = Recorder(st, progress)
    if cfg.plain:
        _plain(st, rec, arm, base)
        extra = None
    elif cfg.central:
        extra = _centralized(st, rec, arm, base)
    else:
        extra = _decentralized(st, rec, arm, base)
    T = rec.trajectory()
    summary = summarize(st, T, time.perf_counter() - t0)
    if extra is not None:
        frames = extra.pop("camera_frames", None)
        summary.camera_shots = extra.pop("camera_shots", None)
        summary.network = {**cfg.to_dict(), **extra}
        summary.camera_frames = frames
        summary.metrics.stalled = extra.get("watchdog_trips", 0) > 0
    summary.physics = physics_report(measured(arm), measured(base))
    return SimResult(st.scheme, T, summary, st.plan, st.arm)


def _advance(st: Setup, arm: ArmPlant, base: BasePlant, cmd: Command, rec: Recorder, i: int):
    arm.command(cmd.qdot)
    base.command(cmd.u)
    rec.applied(i, arm.qdot, base.u)  # what the drivers let through
    arm.advance(st.controller.dt)
    base.advance(st.controller.dt)


def _ticks(st: Setup, rec: Recorder, arm: ArmPlant, base: BasePlant):
    """Record both robots' states every tick; ``(i, t, q, pose, task state)`` for every
    tick that commands (all but the last)."""
    for i in range(rec.n + 1):
        q, pose = arm.read(), base.read()
        ts = rec.state(i, q, pose)
        if i == rec.n:
            return
        yield i, i * st.controller.dt, q, pose, ts


def _plain(st: Setup, rec: Recorder, arm: ArmPlant, base: BasePlant) -> None:
    ctl = st.controller
    compiled_plants = getattr(arm, "ticks", None) is not None and getattr(base, "ticks", None)
    if rec.listener is None and isinstance(arm, SimulatedArm) and compiled_plants:
        from common.compiled import fastsim

        if fastsim.applies(st) is None and fastsim.run(st, rec, arm, base):
            return  # the compiled kernel ran every tick
    for i, _, q, pose, ts in _ticks(st, rec, arm, base):
        cmd = ctl.step(i, q, pose, ts)
        rec.command(i, cmd, ts)
        _advance(st, arm, base, cmd, rec, i)


def _centralized(st: Setup, rec: Recorder, arm: ArmPlant, base: BasePlant) -> dict:
    """The loop closes through the network: stale states in, late or lost commands out;
    the trajectory records the true states and the velocities really applied."""
    cfg = st.network
    central = CentralUnit(st.controller, cfg, st.arm.nq, st.base)
    arm_in = CommandInbox(make_link(cfg, "arm_cmd"), cfg.watchdog)
    base_in = CommandInbox(make_link(cfg, "base_cmd"), cfg.watchdog)
    for i, t, q, pose, ts in _ticks(st, rec, arm, base):
        # the robots publish their state; the coordinator hears what the network delivers
        central.hear("arm", i, q, t)
        central.hear("base", i, pose, t)
        cmd = central.step(i, t)
        # the commands travel to the agents, which apply the newest fresh one
        arm_in.offer(Stamped(i, cmd.qdot), t)
        base_in.offer(Stamped(i, cmd.u), t)
        a, b = arm_in.current(t), base_in.current(t)
        qdot = a.data if a is not None else central.zero_q
        applied = Command(qdot, b.data if b is not None else rec.model.zero(), cmd.phase)
        rec.command(i, applied, ts)
        _advance(st, arm, base, applied, rec, i)
    return {
        "blind_ticks": central.blind,
        "links": {**central.stats(), "arm_cmd": arm_in.stats(), "base_cmd": base_in.stats()},
        "watchdog_trips": arm_in.trips + base_in.trips,
    }


def _decentralized(st: Setup, rec: Recorder, arm: ArmPlant, base: BasePlant) -> dict:
    """No central unit: each robot runs its half from what it hears of the other. The
    objective is recorded at q, as a distributed coordinator does."""
    ctl, plan = st.controller, st.plan
    arm_half = ArmHalf(ctl, st.network)
    # a sensing base sees the arm (it hears nothing of it)
    camera, view = st.sensing.base_sensor(st.camera, ctl.dt) or (None, None)
    base_half = BaseHalf(ctl, st.network, ask=lambda: plan.base_goal, camera_view=view)
    to_arm: list = []  # what the base told the arm last tick
    for i, t, q, pose, ts in _ticks(st, rec, arm, base):
        qdot, info = arm_half.step(i, t, q, to_arm, ts)
        to_base = [] if info is None or camera else [(Stamped(i, info), t)]
        if camera is not None and camera.due(i):
            camera.capture(i, t, q, pose, ts.p, ts.ae, view)
        (u, phase), hold = base_half.step(i, t, pose, to_base)
        to_arm = [(Stamped(i, hold), t)]
        cmd = Command(qdot, u, phase)
        rec.command(i, cmd, ts)
        _advance(st, arm, base, cmd, rec, i)
    if camera is not None:
        return {"links": {"base_phase": arm_half.phase_link.stats.to_dict()},
                "camera": camera.report(view), "camera_frames": camera.frames,
                "camera_shots": getattr(camera, "shots", None)}  # fmt: skip
    if arm_half.online:
        return {
            "links": {
                "ee_state": base_half.ee_view.stats(),
                "base_phase": arm_half.phase_link.stats.to_dict(),
            }
        }
    return {
        "meeting_point_queries": base_half.queries,
        "goal_received": base_half.goal is not None,
        "links": {
            "query": base_half.req_link.stats.to_dict(),
            "reply": base_half.rep_link.stats.to_dict(),
        },
    }
