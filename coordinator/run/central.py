"""The coordinator of a distributed run (thesis 1.2: a central unit receives both
robots' states every instant and sends commands to both).

It computes the commands with the very controllers and policies of the in-process
simulation and records with the same :class:`~common.sim.recorder.Recorder`, so a lockstep
run reproduces ``rendezvous simulate`` bit for bit. Decentralized, it only ticks the
clock and records what the robots report.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import msgpack
import numpy as np

from common.control.controllers import Command, OnlineController
from common.control.policies import CentralUnit
from common.control.run import Setup
from common.core.errors import RendezvousError
from common.core.keys import ROLES, Keys
from common.core.stats import percentiles
from common.net import messages as msgs
from common.net.messages import ArmState, BaseState, DecodeError, decode, encode, now_ns
from common.net.session import HEARTBEAT, claim, skew_refusal
from common.sim.recorder import Recorder
from coordinator.run.wall import WallLoop

__all__ = ["Coordinator", "RunFailedError"]

SAMPLES = 65536  # latency and jitter samples kept (the newest)


class RunFailedError(RendezvousError):
    """A distributed run could not complete (an agent left, went silent or never came)."""


@dataclass
class _Robot:
    """What the coordinator knows of one agent: its states by tick, the newest one, its
    liveliness, and the latencies measured on its stream."""

    publish: object  # put function of the agent's command key
    states: dict = field(default_factory=dict)  # tick -> state message
    latest: object = None
    alive: bool = False
    seen: bool = False
    latency_ns: deque = field(default_factory=lambda: deque(maxlen=SAMPLES))
    rtt: deque = field(default_factory=lambda: deque(maxlen=SAMPLES))
    sent_at: dict = field(default_factory=dict)  # tick -> perf_counter of its command
    t_recv: float = 0.0  # monotonic time of the newest valid state


class Coordinator(WallLoop):
    """Both robots' commands every tick from their published states."""

    STALE_PERIODS = 2.5  # wall clock: a state older than this many periods is stale
    WINDOW = 8  # states kept for ticks at most this far ahead of the current one

    def __init__(self, st: Setup, bus, opts):
        self.st, self.bus, self.o = st, bus, opts
        self.keys = Keys(opts.pair)
        self.log = opts.log or (lambda m: print(f"[coordinator] {m}", file=sys.stderr, flush=True))
        self.cond = threading.Condition()
        cfg = st.network
        # plain: both loops close on the states as they come; central: through the
        # faulted links and estimators; decentralized: the robots run their own halves
        self.plain, self.central = cfg.plain, cfg.central
        self.unit = None if cfg.plain or not cfg.central else CentralUnit(
            st.controller, cfg, st.arm.nq, st.base
        )  # fmt: skip
        self.robots = {r: _Robot(bus.publisher(self.keys.command(r), "command")) for r in ROLES}
        self.lost: str | None = None
        self.counts = {"sent": 0, "received": 0, "rejected": 0, "stale": 0, "retransmits": 0,
                       "out_of_window": 0}  # fmt: skip
        self.tick = 0  # the tick being waited for or run (bounds the states kept)
        self.lockstep = opts.clock == "sim"
        self.reject_reasons: dict = {}
        self.jitter: deque = deque(maxlen=SAMPLES)
        self.missed = 0
        self.dropped = 0  # wall clock: ticks whose time had passed, recorded, not run
        self.slow_said = False
        self.gaps: list = []  # wall clock: stretches of ticks with a stale robot
        self.open_gaps: dict = {}
        self.seq = 0
        self.running = False
        self.claimed = False  # both agents took this session: from then on, one gone is lost
        self.clocks: dict = {}  # role -> (its clock's offset s, round trip s), at the claim
        self.nq = st.arm.nq
        self.nu = len(st.base.command)  # the components of the base's command
        bus.subscribe(self.keys.state("arm"), self._on_state("arm", ArmState))
        bus.subscribe(self.keys.state("base"), self._on_state("base", BaseState))
        bus.watch(self.keys.alive_any, self._on_alive)
        if st.plan is not None and cfg.central:  # decentralized: the arm serves it
            bus.queryable(
                self.keys.meeting_point,
                lambda body, epoch: msgpack.packb(self.st.plan.to_dict(), use_bin_type=True),
            )
        bus.token(self.keys.coordinator_alive(bus.epoch))
        # the signed heartbeat that proves this coordinator alive to the agents it claims
        # (a liveliness token alone is not proof: anyone allowed could declare one)
        self._beat = bus.publisher(self.keys.heartbeat, "state-latest")
        self.closed = threading.Event()
        threading.Thread(target=self._heartbeat, name="heartbeat", daemon=True).start()

    def _heartbeat(self) -> None:
        while not self.closed.wait(HEARTBEAT):
            try:
                self._beat(b"")
            except Exception:  # the bus closed under it: the run is over
                return

    def close(self) -> None:
        """Stop the heartbeat (before the bus closes)."""
        self.closed.set()

    # ----------------------------------------------------------- callbacks
    def _on_state(self, role, cls):
        robot = self.robots[role]

        def cb(key, payload):
            t_recv = now_ns()
            try:
                msg = decode(payload, cls, nq=self.nq if role == "arm" else self.nu)
            except DecodeError as exc:
                with self.cond:
                    self.counts["rejected"] += 1
                    r = str(exc).split(":")[0][:60]
                    self.reject_reasons[r] = self.reject_reasons.get(r, 0) + 1
                return
            with self.cond:
                self.counts["received"] += 1
                robot.latency_ns.append(t_recv - msg.stamp)
                sent = robot.sent_at.pop(msg.tick - 1, None)
                if sent is not None:
                    robot.rtt.append(time.perf_counter() - sent)
                # real time: each tick takes what arrived since the last one; a flood, or states
                # piling up before the first tick (a slow peer), drop the oldest, not the newest
                if not self.lockstep and len(robot.states) >= self.WINDOW * 8:
                    robot.states.pop(min(robot.states))
                    self.counts["out_of_window"] += 1
                elif self.lockstep and not self.tick - 1 <= msg.tick <= self.tick + self.WINDOW:
                    self.counts["out_of_window"] += 1  # a stale or far-future tick
                    return
                if msg.tick in robot.states:
                    self.counts["stale"] += 1
                robot.states[msg.tick] = msg
                if robot.latest is None or msg.seq > robot.latest.seq:
                    robot.latest = msg
                    robot.t_recv = time.monotonic()
                self.cond.notify_all()

        return cb

    def _on_alive(self, key, alive):
        role = self.keys.role_of(key)
        if role not in ROLES:
            return
        robot = self.robots[role]
        with self.cond:
            robot.alive = alive
            if alive:
                robot.seen = True
            elif robot.seen and (self.running or self.claimed) and self.lost is None:
                self.lost = role
            self.cond.notify_all()

    # -------------------------------------------------------------- sending
    def _send(self, role: str, tick: int, cmd=None, mode: str = "run") -> None:
        self.seq += 1
        msg = msgs.command_message(role, self.seq, tick, cmd, mode,
                                   self.nq if role == "arm" else self.nu)  # fmt: skip
        with self.cond:
            if mode in ("run", "tick") and self.o.clock == "sim":  # round trips: lockstep only
                self.robots[role].sent_at[tick] = time.perf_counter()
            self.counts["sent"] += 1
        self.robots[role].publish(encode(msg))

    def stop_all(self, mode: str = "stop", roles=ROLES) -> None:
        for role in roles:
            self._send(role, 0, None, mode)

    # ---------------------------------------------------------------- phases
    def wait_for_agents(self, timeout: float, procs=None) -> None:
        deadline = time.monotonic() + timeout
        announced = False
        with self.cond:
            while not all(r.alive for r in self.robots.values()):
                missing = [n for n, r in self.robots.items() if not r.alive]
                if procs:
                    dead = [(r, p.returncode) for r, p in procs.items() if p.poll() is not None]
                    if dead:
                        r, code = dead[0]
                        raise RunFailedError(
                            f"the {r} agent exited with code {code} before joining"
                        )
                now = time.monotonic()
                if now >= deadline:
                    raise RunFailedError(
                        f"no {' and no '.join(missing)} agent joined pair {self.o.pair!r} within "
                        f"{timeout:g} s (start them with 'rendezvous agent ROLE --pair "
                        f"{self.o.pair} ...', or drop --no-spawn)"
                    )
                if not announced and now > deadline - timeout + 3.0:
                    who = " and ".join(missing)
                    self.log(f"waiting for the {who} agent(s) on pair {self.o.pair} ...")
                    announced = True
                self.cond.wait(timeout=min(0.2, deadline - now))
        self._claim(deadline)

    def _claim(self, deadline: float) -> None:
        """Claim both agents for this session (:func:`common.net.session.claim`); one
        that does not answer by ``deadline`` fails the run with one line."""
        missing = claim(self.bus, self.keys, ROLES, self.o.describe, deadline, self.clocks)
        if missing:
            raise RunFailedError(
                f"the {' and '.join(missing)} agent did not answer the session claim"
            )
        line = skew_refusal(self.clocks, self.o.clock)  # a wall-clock run, a clock far off
        if line is not None:
            self.stop_all("stop", list(ROLES))
            raise RunFailedError(line)
        with self.cond:  # one that left between its answer and now is lost already
            self.claimed = True
            self.lost = self.lost or next((n for n, r in self.robots.items() if not r.alive), None)

    def _fail(self, rec: Recorder, message: str) -> dict:
        self.log(message)
        other = [r for r in ROLES if r != self.lost]
        self.stop_all("stop", other)
        return {"reason": message, "agent": self.lost, "tick": rec.rows}

    def interrupted(self, rec: Recorder, signum: int) -> dict:
        """SIGINT/SIGTERM: stop both robots; the failure record of the partial run."""
        import signal

        name = signal.Signals(signum).name
        self.log(f"interrupted by {name} at tick {rec.rows}: stopping both robots")
        self.stop_all("stop")
        return {"reason": f"interrupted by {name}", "agent": None, "tick": rec.rows,
                "signal": signum}  # fmt: skip

    def _command(self, i: int, t: float, q, pose, ts) -> Command:
        """The central unit's commands at tick ``i`` (plain: from the states as they
        came; central: the states of tick ``i`` heard through the faulted links)."""
        if self.plain:
            return self.st.controller.step(i, q, pose, ts)
        self.unit.hear("arm", i, q.copy(), t)
        self.unit.hear("base", i, pose, t)
        return self.unit.step(i, t)

    def run_lockstep(self, rec: Recorder) -> dict | None:
        """Lockstep ticks driven by the coordinator; returns a failure record or None.

        With faults (centralized) the agents pass the commands through their links; the
        trajectory records the true states and the velocities the agents really applied
        (sent back with their next state). Decentralized, the coordinator only ticks the
        clock (mode ``tick``) and records.
        """
        n, dt = rec.n, self.st.controller.dt
        self.running = True
        last = {"arm": None, "base": None}
        mode = "run" if self.central else "tick"
        prev = None  # (tick, task state, phase) waiting for the applied velocities
        for i in range(n + 1):
            self.tick = i
            got = self._wait_states(i, rec, last, mode)
            if isinstance(got, dict):
                return got
            a, b = got
            q = np.array(a.q)
            early = rec.lazy_state(q) if self.plain and i < n else None
            if early is not None:  # the compiled ticks read no task state: the commands
                cmd = self._command(i, i * dt, q, b.pose, early)  # leave first, and the
                self._send("arm", i, cmd, mode)  # tick is recorded while the robots step
                self._send("base", i, cmd, mode)
            if prev is not None:  # the tick whose commands these states say were applied
                j, ts_j, phase_j = prev
                rec.applied(j, np.array(a.qdot), b.u)
                if not self.plain:  # faulted or decentralized: record what really ran
                    applied = Command(np.array(a.qdot), b.u, phase_j if self.central else b.phase)
                    rec.command(j, applied, ts_j)
            ts = rec.state(i, q, b.pose)
            if i == n:
                break
            if early is None:
                cmd = self._command(i, i * dt, q, b.pose, ts) if self.central else None
            if self.plain:
                rec.command(i, cmd, ts)
            prev = (i, ts, cmd.phase if self.central else 1)
            last = {"arm": cmd, "base": cmd}
            if early is None:
                self._send("arm", i, cmd, mode)
                self._send("base", i, cmd, mode)
        self._finish(rec)
        return None

    def _finish(self, rec: Recorder) -> None:
        """Decentralized online: the switching instant is the base's, read from the phase
        its states reported (the coordinator's own controller did not run)."""
        self.running = False
        ctl = self.st.controller
        if not self.central and isinstance(ctl, OnlineController):
            sw = np.flatnonzero(rec.T.phase[: rec.rows] == 2)
            ctl.t_switch = float(sw[0] * ctl.dt) if sw.size else None

    def _wait_states(self, i: int, rec: Recorder, last: dict, mode: str):
        """Both agents' states of tick ``i`` (re-sending the previous tick's messages when
        they are late), or a failure record."""
        t_wait = time.monotonic()
        last_resend = t_wait
        arm, base = self.robots["arm"], self.robots["base"]
        limit, why = self._tick_limit(i)
        with self.cond:
            while not (i in arm.states and i in base.states):
                if self.lost is not None:
                    return self._fail(rec, f"the {self.lost} agent disappeared at tick {i}")
                now = time.monotonic()
                if now - t_wait > limit:
                    silent = [n for n, r in self.robots.items() if i not in r.states]
                    self.lost = silent[0]
                    return self._fail(
                        rec, f"no state for tick {i} from the {', '.join(silent)} agent within "
                        f"{limit:g} s ({why})"
                    )  # fmt: skip
                if i > 0 and now - last_resend > self.o.retransmit:
                    # a command may have been lost: send the previous tick's again
                    self.cond.release()
                    try:
                        for role, robot in self.robots.items():
                            if i not in robot.states:
                                self._send(role, i - 1, last[role], mode)
                                self.counts["retransmits"] += 1
                    finally:
                        self.cond.acquire()
                    last_resend = now
                self.cond.wait(timeout=self.o.retransmit)
            a, b = arm.states.pop(i), base.states.pop(i)
            for robot in self.robots.values():  # forget older ticks (duplicates)
                for t in [t for t in robot.states if t < i]:
                    del robot.states[t]
        return a, b

    def _tick_limit(self, i: int) -> tuple[float, str]:
        """How long tick ``i``'s states may take, and the option that says so: the first
        tick comes after the agents' start-up (their first frame, a compiled kernel's
        load), which a loaded machine stretches — awaited as long as their join."""
        if i == 0 and self.o.wait > self.o.tick_timeout:
            return self.o.wait, "the agents' start-up: --wait"
        return self.o.tick_timeout, "--tick-timeout"

    def start_states(self):
        """Where the robots stand as the session begins: ``(q, pose)`` of their first
        states, awaited as long as the first tick is, or None when one does not say
        (or left)."""
        with self.cond:
            ok = self.cond.wait_for(
                lambda: all(r.latest for r in self.robots.values()) or self.lost,
                timeout=self._tick_limit(0)[0],
            )
            if not ok or self.lost:
                return None
            return np.array(self.robots["arm"].latest.q), self.robots["base"].latest.pose

    def retarget(self, st: Setup) -> None:
        """Run set-up ``st`` instead (a take-over re-planned from where the robots are)."""
        self.st = st
        if self.unit is not None:
            self.unit = CentralUnit(st.controller, st.network, st.arm.nq, st.base)

    def _wait_first_states(self, rec: Recorder) -> dict | None:
        if self.start_states() is not None:
            return None
        with self.cond:
            if self.lost is not None:  # its process ended: what it said is above
                return self._fail(rec, f"the {self.lost} agent left before its first state")
            self.lost = next(n for n, r in self.robots.items() if r.latest is None)
        return self._fail(rec, f"no state from the {self.lost} agent")

    def query_stats(self) -> dict:
        out = {}
        for role in ROLES:
            try:
                replies = self.bus.query(self.keys.stats(role), b"", timeout=1.0)
                out[role] = msgpack.unpackb(replies[0], raw=False) if replies else None
            except Exception as exc:  # a departed agent: report it, do not fail the run
                out[role] = {"error": str(exc)}
        return out

    def transport_stats(self) -> dict:
        with self.cond:
            d = dict(self.counts)
            d["reject_reasons"] = dict(self.reject_reasons)
            for reason, n in self.bus.rejected.items():  # refused before decoding
                d["rejected"] += n
                d["reject_reasons"][reason] = d["reject_reasons"].get(reason, 0) + n
            d["state_latency_s"] = {
                n: percentiles(np.asarray(r.latency_ns) * 1e-9) for n, r in self.robots.items()
            }
            d["round_trip_s"] = {n: percentiles(r.rtt) for n, r in self.robots.items()}
            d["clock_offset_s"] = {n: round(o, 6) for n, (o, _) in self.clocks.items()}
            if self.jitter:
                d["tick_jitter_s"] = percentiles(np.abs(self.jitter), (50, 99))
                d["missed_deadlines"] = self.missed
                d["dropped_late_ticks"] = self.dropped
                d["stale_gaps"] = [dict(g) for g in self.gaps]
        return d
