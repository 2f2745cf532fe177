"""The decentralized mode over Zenoh: each robot runs its half of the scheme
(:class:`~common.control.policies.ArmHalf`, :class:`~common.control.policies.BaseHalf`) on what it
hears of the other, and publishes what the half sends out; the coordinator only ticks
the clock."""

from __future__ import annotations

import threading
import time

import msgpack
import numpy as np

from common.arm.task import task_state
from common.assembly.routing import routes_off_the_tick
from common.control.controllers import EndEffectorInfo
from common.control.policies import ArmHalf, BaseHalf, Stamped
from common.net.messages import ArmState, DecodeError, EEState, PhaseState, decode, encode, now_ns
from common.perception.sensing import sensing_mode
from common.planning.route import route_report

__all__ = ["ArmLocalPolicy", "BaseLocalPolicy"]

SHOT_PAGE = 512 * 1024  # bytes of JPEG a reply of camera frames carries at most


class _Peer:
    """The other robot's messages by tick (the lockstep barrier), a bounded window."""

    WINDOW = 1024  # ticks kept ahead of the oldest wanted
    # the peer's first message comes after its start-up (its first frame, a compiled
    # kernel's load), which a loaded machine may stretch: not a fault, so waited for longer
    STARTUP = 60.0

    def __init__(self, bus, key: str, cls, timeout: float):
        self.cls, self.timeout = cls, timeout
        self.cond = threading.Condition()
        self.by_tick: dict = {}
        self.rejected = 0
        self.heard = False  # any message of the peer yet
        bus.subscribe(key, self._on)

    def _on(self, key, payload):
        try:
            m = decode(payload, self.cls)
        except DecodeError:
            with self.cond:
                self.rejected += 1
            return
        with self.cond:
            self.heard = True
            if len(self.by_tick) < self.WINDOW:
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
            timeout = self.timeout if self.heard else max(self.timeout, self.STARTUP)
            ok = self.cond.wait_for(lambda: tick in self.by_tick, timeout=timeout)
            if not ok:
                return None
            for t in [t for t in self.by_tick if t < tick]:
                del self.by_tick[t]
            return self.by_tick[tick]


class _LocalPolicy:
    """One robot's half of the decentralized scheme over Zenoh: the clocks and barriers;
    subclasses give ``_step(k, now, heard)`` with ``heard`` the peer messages and their
    send times.

    ``barrier_lag``: which of the peer's ticks tick ``k`` waits for under the sim clock
    (the base waits for the arm's end effector of tick k; the arm for the base's phase of
    tick k − 1, so that neither waits for the other within a tick).
    """

    barrier_lag = 0

    def __init__(self, half, peer: _Peer | None, n_steps: int, scope):
        self.half, self.peer, self.n_steps, self.scope = half, peer, n_steps, scope
        self.k0 = None  # wall clock: the agent tick of the coordinator's first tick
        self.t0 = None  # wall clock: the time of that tick
        self.missing = 0
        self.seq = 0

    def lockstep(self, k: int, cmd, dt: float):
        heard = []
        want = k - self.barrier_lag
        if self.peer is not None and want >= 0:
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
            self.k0, self.t0 = k, now
        heard = [] if self.peer is None else [(m, m.stamp * 1e-9) for m in self.peer.drain()]
        return self._step(min(k - self.k0, self.n_steps - 1), now, heard)

    def _step(self, k: int, now: float, heard: list):
        raise NotImplementedError

    def close(self) -> None:
        """The end of the session: its subscriptions and queryables undeclared (the
        next session's policy must not share a key with a stale listener)."""
        self.scope.close()


class ArmLocalPolicy(_LocalPolicy):
    """The arm's half, run by the arm agent (decentralized); offline it also serves the
    meeting point on its queryable."""

    barrier_lag = 1

    def __init__(self, bus, keys, st, read_q, timeout: float = 5.0):
        bus = bus.scope()  # what this session declares ends with it
        half = ArmHalf(st.controller, st.network)
        peer = _Peer(bus, keys.peer("base_phase"), PhaseState, timeout) if half.online else None
        super().__init__(half, peer, st.controller.n_steps, bus)
        self.arm, self.read_q = st.arm, read_q
        self.needs_ts = half.online or st.controller.law_obj.needs_task_state
        # what the base gets of the arm: its end effector, or (a sensing base, which hears
        # nothing) its joints for the simulator that renders what the base films
        self.stream = sensing_mode(st.spec.sensing).arm_stream
        self.pub = bus.publisher(keys.peer(self.stream), "state")
        if not half.online:  # the arm plans and serves the meeting point
            payload = msgpack.packb(st.plan.to_dict(), use_bin_type=True)
            bus.queryable(keys.meeting_point, lambda body, epoch: payload)

    def _step(self, k: int, now: float, heard: list):
        q = self.read_q()
        ts = task_state(self.arm, q) if self.needs_ts else None
        phases = [
            (Stamped(m.tick, (m.hold_x, m.hold_y) if m.switched else None), t) for m, t in heard
        ]
        qdot, info = self.half.step(k, now, q, phases, ts)
        if self.stream == "arm_world":  # the simulator's world: where the base's cameras render
            self.seq += 1
            self.pub(
                encode(
                    ArmState(
                        "arm",
                        self.seq,
                        k,
                        now_ns(),
                        tuple(q.tolist()),
                        tuple(np.asarray(qdot).tolist()),
                    )
                )
            )
        elif info is not None:
            self.seq += 1
            msg = EEState(
                "arm", self.seq, k, now_ns(), info.px, info.py, info.theta, info.vx, info.vy,
                info.theta_dot, info.qdot_norm, int(info.commanded),
            )  # fmt: skip
            self.pub(encode(msg))
        return qdot

    def stats(self) -> dict:
        return {
            "phase_link": self.half.phase_link.stats.to_dict(),
            "missing_peer_ticks": self.missing,
        }


class BaseLocalPolicy(_LocalPolicy):
    """The base's half, run by the base agent (decentralized); offline it asks the
    arm's queryable for the meeting point."""

    def __init__(self, bus, keys, st, read_pose, adapter, timeout: float = 5.0, clock="sim",
                 realtime: bool = False):  # fmt: skip
        bus = bus.scope()  # what this session declares ends with it
        mode = sensing_mode(st.spec.sensing)  # its sensors live here, in the base agent
        self.worker = None
        view = mode.base_view(st.camera, st.controller.dt) if clock == "wall" else None
        if view is not None:  # real time: the frames in a process of their own
            from common.perception.camera_worker import CameraWorker

            ctl = st.controller
            self.worker = CameraWorker(st.camera, mode.name, ctl.dt, ctl.n_steps, view,
                                       realtime=realtime)  # fmt: skip
            self.camera, self.view = self.worker, view
        else:
            self.camera, self.view = mode.base_sensor(st.camera, st.controller.dt) or (None, None)
        routes_off_the_tick(st.controller, clock)
        self.arm, self.controller = st.arm, st.controller
        self.arm_q = None  # wall clock: (tick, q) of the newest arm state heard
        self.last_look = -1  # wall clock: the last tick whose frames were considered
        half = BaseHalf(st.controller, st.network, ask=self._ask, camera_view=self.view)
        peer = None
        if half.online:
            cls = ArmState if mode.arm_stream == "arm_world" else EEState
            peer = _Peer(bus, keys.peer(mode.arm_stream), cls, timeout)
        super().__init__(half, peer, st.controller.n_steps, bus)
        self.bus, self.keys, self.read_pose, self.adapter = bus, keys, read_pose, adapter
        self.pub = bus.publisher(keys.peer("base_phase"), "state") if half.online else None
        self.failed_gets = 0

    def _ask(self):
        """The Zenoh query for the meeting point (the arm's queryable)."""
        for _ in range(3):
            replies = self.bus.query(self.keys.meeting_point, b"", timeout=2.0)
            for reply in replies:
                try:
                    goal = np.asarray(msgpack.unpackb(reply, raw=False)["base_goal"], float)
                except (ValueError, TypeError, KeyError, msgpack.UnpackException):
                    continue  # not a plan
                if goal.shape == (3,) and np.all(np.isfinite(goal)):
                    return goal
            self.failed_gets += 1
            time.sleep(0.05)
        return None

    def _look(self, k: int, now: float, pose, heard: list) -> None:
        """The cameras' frame of tick ``k``, rendered where the arm says its joints are:
        in the tick (the sim clock: the arm's state of tick ``k``), or handed to the
        worker (the wall clock: the newest state heard, a frame due since the last tick)."""
        if self.worker is None:
            for m, _ in heard:
                if m.tick == k and self.camera.due(k):
                    q = np.array(m.q, float)
                    ts = task_state(self.arm, q)
                    self.camera.capture(k, now, q, pose, ts.p, ts.ae, self.view)
            return
        for m, _ in heard:
            if self.arm_q is None or m.tick > self.arm_q[0]:
                self.arm_q = (m.tick, m.q)
        due = any(self.camera.due(j) for j in range(self.last_look + 1, k + 1))
        self.last_look = max(self.last_look, k)
        if due and self.arm_q is not None:
            q = np.array(self.arm_q[1], float)
            ts = task_state(self.arm, q)  # the truth kept beside the frame
            self.worker.submit(k, now, q, pose, ts.p, ts.ae)

    def _step(self, k: int, now: float, heard: list):
        pose = self.read_pose()
        if self.camera is not None:
            if self.t0 is not None:  # the wall clock: the cameras' and the view's times
                now -= self.t0  # count from the session's first tick
            self._look(k, now, pose, heard)
            heard = []
        ees = [
            (Stamped(m.tick, EndEffectorInfo(m.px, m.py, m.theta, m.vx, m.vy, m.theta_dot,
                                             m.qdot_norm, bool(m.commanded))), t)
            for m, t in heard
        ]  # fmt: skip
        (u, phase), hold = self.half.step(k, now, pose, ees)
        if self.pub is not None:
            self.seq += 1
            msg = PhaseState(
                "base", self.seq, k, now_ns(), int(hold is not None),
                0.0 if hold is None else float(hold[0]), 0.0 if hold is None else float(hold[1]),
            )  # fmt: skip
            self.pub(encode(msg))
        if self.half.online or self.half.goal_known:
            self.adapter.phase = phase
        return u

    def shot_page(self, start: int, budget: int = SHOT_PAGE) -> dict:
        """The recorded frames (``camera.record_fps``) from index ``start`` on, as many as
        fit in ``budget`` bytes of JPEG (one at least): ``{"shots": [...], "next": the
        index to ask for next, or None}``. The coordinator pages through them after the
        run for its ``run.mcap``; a page stays well under the bus's 1 MiB."""
        shots = list(getattr(self.camera, "shots", None) or [])
        page, size, i = [], 0, start
        while i < len(shots) and (not page or size + len(shots[i]["jpeg"]) <= budget):
            page.append(shots[i])
            size += len(shots[i]["jpeg"])
            i += 1
        return {"shots": page, "next": i if i < len(shots) else None}

    def close(self) -> None:
        """The end of the session: the cameras' process stopped, the subscriptions gone."""
        if self.worker is not None:
            self.worker.close()
        super().close()

    def stats(self) -> dict:
        return {**self._stats(), "route": route_report(self.controller)}  # (None: no route)

    def _stats(self) -> dict:
        if self.camera is not None:  # its report and frames, as the in-process run gives them
            return {"camera": self.camera.report(self.view), "camera_frames": self.camera.frames,
                    "missing_peer_ticks": self.missing}  # fmt: skip
        if self.half.online:
            return {"ee_link": self.half.ee_view.stats(), "missing_peer_ticks": self.missing}
        return {"meeting_point_queries": self.half.queries, "failed_gets": self.failed_gets}
