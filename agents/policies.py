"""What an agent applies each tick, given the coordinator's message for that tick.

- :class:`DirectPolicy`: the command as it came (the plain centralized run);
- :class:`InboxPolicy`: the command stream passes the faulted link of
  :class:`~common.network.CommandInbox` (newest fresh command, watchdog in the run's
  clock);
- :class:`ArmLocalPolicy`, :class:`BaseLocalPolicy`: the decentralized mode — the
  coordinator only ticks the clock; each robot runs its half of the scheme from what
  it hears of the other, over faulted links, exactly as the in-process networked
  simulation does (same seeds, same draws, same trajectory).
"""

from __future__ import annotations

import threading
import time

import msgpack
import numpy as np

from common.arm.task import task_state
from common.messages import DecodeError, EEState, PhaseState, decode, encode, now_ns
from common.network import CommandInbox, _ee_view, _Msg, make_link
from common.sim import EndEffectorInfo, OfflineController, OnlineController

__all__ = ["ArmLocalPolicy", "BaseLocalPolicy", "DirectPolicy", "InboxPolicy"]


def _payload(role: str, cmd):
    if role == "arm":
        return np.array(cmd.qdot)
    return (cmd.v, cmd.w, cmd.steer)


class DirectPolicy:
    """Apply the command of the tick as it came."""

    def __init__(self, role: str):
        self.role = role

    def lockstep(self, k: int, cmd, dt: float):
        return _payload(self.role, cmd)

    def stats(self) -> dict:
        return {}


class InboxPolicy:
    """The command stream through its faulted link (see :class:`CommandInbox`)."""

    def __init__(self, role: str, cfg, dt: float):
        self.role = role
        self.inbox = CommandInbox(make_link(cfg, f"{role}_cmd"), dt, cfg.watchdog)

    def lockstep(self, k: int, cmd, dt: float):
        self.inbox.offer(_payload(self.role, cmd), cmd.tick * dt)
        return self.inbox.current(k * dt)

    def wall(self, cmds: list, now: float, k: int = 0):
        """Real time: every command that arrived since the last tick enters the link."""
        for cmd in cmds:
            if cmd.mode == "run":
                self.inbox.offer(_payload(self.role, cmd), cmd.stamp * 1e-9)
        return self.inbox.current(now)

    def stats(self) -> dict:
        return {"link": self.inbox.stats()}


class _Peer:
    """Physical messages from the other robot, by tick (the lockstep barrier)."""

    def __init__(self, bus, key: str, cls, timeout: float):
        self.cls, self.timeout = cls, timeout
        self.cond = threading.Condition()
        self.by_tick: dict = {}
        self.rejected = 0
        bus.subscribe(key, self._on)

    def _on(self, key, payload):
        try:
            m = decode(payload, self.cls)
        except DecodeError:
            with self.cond:
                self.rejected += 1
            return
        with self.cond:
            self.by_tick.setdefault(m.tick, m)
            self.cond.notify_all()

    def drain(self) -> list:
        """Wall clock: every message not handed out yet, in tick order."""
        with self.cond:
            out = [self.by_tick[t] for t in sorted(self.by_tick)]
            self.by_tick.clear()
        return out

    def wait(self, tick: int):
        """The peer's message of ``tick``, or None when it does not come in time."""
        with self.cond:
            ok = self.cond.wait_for(lambda: tick in self.by_tick, timeout=self.timeout)
            if not ok:
                return None
            for t in [t for t in self.by_tick if t < tick]:
                del self.by_tick[t]
            return self.by_tick[tick]


class _LocalPolicy:
    """One robot's half of the decentralized scheme: the clocks and barriers; subclasses
    give ``_step(k, now, heard)`` with ``heard`` the peer messages and their send times.

    ``barrier_lag``: which of the peer's ticks tick ``k`` waits for under the sim clock
    (the base waits for the arm's end effector of tick k; the arm for the base's phase of
    tick k − 1, so that neither waits for the other within a tick).
    """

    barrier_lag = 0
    online: bool
    peer: _Peer
    k0 = None  # wall clock: the agent tick of the coordinator's first tick

    def lockstep(self, k: int, cmd, dt: float):
        heard = []
        want = k - self.barrier_lag
        if self.online and want >= 0:
            m = self.peer.wait(want)
            if m is None:
                self.missing += 1
            else:
                heard = [(m, m.tick * dt)]
        return self._step(k, k * dt, heard)

    def wall(self, cmds: list, now: float, k: int):
        """Real time: the robot starts on the coordinator's first tick, then runs its
        half every tick on what has arrived."""
        if self.k0 is None:
            if not any(c.mode == "tick" for c in cmds):
                return None
            self.k0 = k
        heard = [(m, m.stamp * 1e-9) for m in self.peer.drain()] if self.online else []
        return self._step(min(k - self.k0, self.ctl.n_steps - 1), now, heard)


class ArmLocalPolicy(_LocalPolicy):
    """The arm's half, run by the arm agent (decentralized)."""

    barrier_lag = 1

    def __init__(self, bus, keys, st, cfg, read_q, timeout: float = 5.0):
        self.st, self.cfg, self.read_q = st, cfg, read_q
        self.ctl = st.controller
        self.online = isinstance(self.ctl, OnlineController)
        self.pub = bus.publisher(keys.peer("ee_state"), "state")
        self.phase_link = make_link(cfg, "base_phase")
        self.hold = None
        self.missing = 0
        self.seq = 0
        if self.online:
            self.peer = _Peer(bus, keys.peer("base_phase"), PhaseState, timeout)
        else:  # the arm plans and serves the meeting point
            plan = {k: v for k, v in st.plan.to_dict().items()}
            payload = msgpack.packb(plan, use_bin_type=True)
            bus.queryable(keys.meeting_point, lambda: payload)

    def _step(self, k: int, now: float, heard: list):
        q = self.read_q()
        needs_ts = self.online or self.ctl.law != "joint-tracking"
        ts = task_state(self.st.arm, q) if needs_ts else None
        if not self.online:
            return self.ctl.arm_step(k, q, ts)[0]
        for m, t_sent in heard:
            hold = (m.hold_x, m.hold_y) if m.switched else None
            self.phase_link.offer(_Msg(m.tick, hold), t_sent)
        for m in self.phase_link.ready(now):
            if self.hold is None and m.data is not None:
                self.hold = np.asarray(m.data)
        qdot, _, info = self.ctl.arm_step(k, q, ts, self.hold)
        self.seq += 1
        msg = EEState(
            "arm", self.seq, k, now_ns(), info.px, info.py, info.theta, info.vx, info.vy,
            info.theta_dot, info.qdot_norm, int(info.commanded),
        )  # fmt: skip
        self.pub(encode(msg))
        return qdot

    def stats(self) -> dict:
        return {"phase_link": self.phase_link.stats.to_dict(), "missing_peer_ticks": self.missing}


class BaseLocalPolicy(_LocalPolicy):
    """The base's half, run by the base agent (decentralized)."""

    def __init__(self, bus, keys, st, cfg, read_pose, adapter, dt: float, timeout: float = 5.0):
        self.st, self.cfg, self.read_pose, self.adapter = st, cfg, read_pose, adapter
        self.bus, self.keys = bus, keys
        self.ctl = st.controller
        self.online = isinstance(self.ctl, OnlineController)
        self.missing = 0
        self.seq = 0
        if self.online:
            self.peer = _Peer(bus, keys.peer("ee_state"), EEState, timeout)
            self.ee_view = _ee_view(cfg, dt)
            self.pub = bus.publisher(keys.peer("base_phase"), "state")
        else:
            assert isinstance(self.ctl, OfflineController)
            self.req_link, self.rep_link = make_link(cfg, "base_phase"), make_link(cfg, "ee_state")
            self.goal = None
            self.goal_known = False
            self.next_query = 0.0
            self.queries = 0
            self.failed_gets = 0

    def _ask(self):
        """The Zenoh query for the meeting point (the arm's queryable)."""
        for _ in range(3):
            replies = self.bus.query(self.keys.meeting_point, timeout=2.0)
            if replies:
                return np.asarray(msgpack.unpackb(replies[0], raw=False)["base_goal"])
            self.failed_gets += 1
            time.sleep(0.05)
        return None

    def _step(self, k: int, t: float, heard: list):
        pose = self.read_pose()
        if self.online:
            for m, t_sent in heard:
                info = EndEffectorInfo(
                    m.px, m.py, m.theta, m.vx, m.vy, m.theta_dot, m.qdot_norm, bool(m.commanded)
                )
                self.ee_view.offer(_Msg(m.tick, info), t_sent)
            ee = self.ee_view.estimate(t)
            if ee is None:
                v, w, phase = 0.0, 0.0, 1
            else:
                v, w, phase = self.ctl.base_step(k, pose, ee)
            hold = self.ctl.hold_xy if self.ctl.switched else None
            self.seq += 1
            msg = PhaseState(
                "base", self.seq, k, now_ns(), int(hold is not None),
                0.0 if hold is None else float(hold[0]), 0.0 if hold is None else float(hold[1]),
            )  # fmt: skip
            self.pub(encode(msg))
            self.adapter.phase = phase
            return (v, w, 0.0)
        # offline: ask for the meeting point (virtual faults on the request and the reply,
        # the answer itself through the arm's queryable), retry, then drive to it
        for _ in self.req_link.ready(t):
            answer = self._ask()
            if answer is not None:
                self.rep_link.offer(_Msg(k, answer), t)
        for m in self.rep_link.ready(t):
            self.goal = m.data if self.goal is None else self.goal
        if self.goal is None and t >= self.next_query - 1e-9:
            self.req_link.offer(_Msg(k, None), t)
            self.queries += 1
            self.next_query = t + self.cfg.query_retry
        if self.goal is not None and not self.goal_known:
            self.ctl.set_goal(self.goal)
            self.goal_known = True
        if not self.goal_known:
            return (0.0, 0.0, 0.0)
        v, w, phase, steer = self.ctl.base_step(pose)
        self.adapter.phase = phase
        return (v, w, steer)

    def stats(self) -> dict:
        if self.online:
            return {"ee_link": self.ee_view.stats(), "missing_peer_ticks": self.missing}
        return {"meeting_point_queries": self.queries, "failed_gets": self.failed_gets}
