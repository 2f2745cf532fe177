"""The centralized coordinator of a distributed run (thesis 1.2: a central unit receives
both robots' states every instant and sends commands to both), and the orchestration of
``rendezvous run``: spawn the agents, wait for their liveliness, run, write, tear down.

The coordinator computes the commands with the very controllers of the in-process
simulation (:func:`common.sim.setup`) and records with the same
:class:`~common.sim.Recorder`, so a lockstep run reproduces ``rendezvous simulate``
bit for bit.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import msgpack
import numpy as np

from common.errors import RendezvousError
from common.keys import ROLES, Keys
from common.messages import (
    ArmCommand,
    ArmState,
    BaseCommand,
    BaseState,
    DecodeError,
    decode,
    encode,
    now_ns,
)
from common.sim import Command, OnlineController, Recorder, Setup, summarize
from common.stats import percentiles

__all__ = ["Coordinator", "RunFailedError", "RunOptions", "run_distributed"]


class RunFailedError(RendezvousError):
    """A distributed run could not complete (an agent left, went silent or never came)."""


@dataclass
class RunOptions:
    """How ``rendezvous run`` runs (seconds)."""

    clock: str = "sim"
    pair: str = "pair0"
    zenoh_config: Path | None = None
    spawn: bool = True
    listen: list = field(default_factory=list)
    connect: list = field(default_factory=list)
    wait: float = 30.0  # for the agents' liveliness
    tick_timeout: float = 5.0  # lockstep: silence after which the run fails
    retransmit: float = 0.05
    watchdog: float = 0.5
    agent_args: list = field(default_factory=list)  # scenario arguments for spawned agents
    log: object = None
    network: object = None  # common.network.NetworkConfig of the scenario


class Coordinator:
    """Both robots' commands every tick from their published states."""

    def __init__(self, st: Setup, bus, opts: RunOptions):
        self.st, self.bus, self.o = st, bus, opts
        self.keys = Keys(opts.pair)
        self.log = opts.log or (lambda m: print(f"[coordinator] {m}", file=sys.stderr, flush=True))
        self.cond = threading.Condition()
        self.states = {"arm": {}, "base": {}}
        self.latest = {"arm": None, "base": None}
        self.alive = {"arm": False, "base": False}
        self.seen = {"arm": False, "base": False}
        self.lost: str | None = None
        self.counts = {"sent": 0, "received": 0, "rejected": 0, "stale": 0, "retransmits": 0}
        self.reject_reasons: dict = {}
        self.latency_ns = {"arm": [], "base": []}
        self.rtt = {"arm": [], "base": []}
        self.sent_at: dict = {}
        self.jitter: list = []
        self.missed = 0
        self.seq = 0
        self.running = False
        self.nq = st.arm.nq
        self.pub = {
            "arm": bus.publisher(self.keys.command("arm"), "command"),
            "base": bus.publisher(self.keys.command("base"), "command"),
        }
        bus.subscribe(self.keys.state("arm"), self._on_state("arm", ArmState))
        bus.subscribe(self.keys.state("base"), self._on_state("base", BaseState))
        bus.watch(self.keys.alive_any, self._on_alive)
        decentral = opts.network is not None and opts.network.mode == "decentralized"
        if st.plan is not None and not decentral:  # decentralized: the arm serves it
            plan = {k: v for k, v in st.plan.to_dict().items()}
            payload = msgpack.packb(plan, use_bin_type=True)
            bus.queryable(self.keys.meeting_point, lambda: payload)
        bus.token(self.keys.alive("coordinator"))

    # ----------------------------------------------------------- callbacks
    def _on_state(self, role, cls):
        def cb(key, payload):
            t_recv = now_ns()
            try:
                msg = decode(payload, cls, nq=self.nq if role == "arm" else None)
            except DecodeError as exc:
                with self.cond:
                    self.counts["rejected"] += 1
                    r = str(exc).split(":")[0][:60]
                    self.reject_reasons[r] = self.reject_reasons.get(r, 0) + 1
                return
            with self.cond:
                self.counts["received"] += 1
                self.latency_ns[role].append(t_recv - msg.stamp)
                sent = self.sent_at.pop((role, msg.tick - 1), None)
                if sent is not None:
                    self.rtt[role].append(time.perf_counter() - sent)
                if msg.tick in self.states[role]:
                    self.counts["stale"] += 1
                self.states[role][msg.tick] = msg
                if self.latest[role] is None or msg.seq > self.latest[role].seq:
                    self.latest[role] = msg
                self.cond.notify_all()

        return cb

    def _on_alive(self, key, alive):
        role = self.keys.role_of(key)
        if role not in ROLES:
            return
        with self.cond:
            self.alive[role] = alive
            if alive:
                self.seen[role] = True
            elif self.seen[role] and self.running and self.lost is None:
                self.lost = role
            self.cond.notify_all()

    # -------------------------------------------------------------- sending
    def _send(self, role: str, tick: int, cmd=None, mode: str = "run") -> None:
        self.seq += 1
        if role == "arm":
            qdot = tuple(cmd.qdot.tolist()) if cmd is not None else (0.0,) * self.nq
            msg = ArmCommand("coordinator", self.seq, tick, now_ns(), qdot, mode)
        else:
            v, w, steer = (cmd.v, cmd.w, cmd.steer) if cmd is not None else (0.0, 0.0, 0.0)
            msg = BaseCommand(
                "coordinator", self.seq, tick, now_ns(), float(v), float(w), float(steer), mode
            )
        with self.cond:
            if mode in ("run", "tick") and self.o.clock == "sim":  # round trips: lockstep only
                self.sent_at[(role, tick)] = time.perf_counter()
            self.counts["sent"] += 1
        self.pub[role](encode(msg))

    def stop_all(self, mode: str = "stop", roles=ROLES) -> None:
        for role in roles:
            self._send(role, 0, None, mode)

    # ---------------------------------------------------------------- phases
    def wait_for_agents(self, timeout: float, procs=None) -> None:
        deadline = time.monotonic() + timeout
        announced = False
        with self.cond:
            while not all(self.alive.values()):
                missing = [r for r in ROLES if not self.alive[r]]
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

    def _fail(self, rec: Recorder, message: str) -> dict:
        self.log(message)
        other = [r for r in ROLES if r != self.lost]
        self.stop_all("stop", other)
        return {"reason": message, "agent": self.lost, "tick": rec.rows}

    def run_lockstep(self, rec: Recorder) -> dict | None:
        """Lockstep ticks driven by the coordinator; returns a failure record or None.

        With no network in the loop the coordinator closes both loops on the states as
        they come (bit-for-bit ``simulate``). With faults (centralized), the states pass
        their faulted links and the estimator before the controller sees them, and the
        agents pass the commands through theirs; the trajectory records the true states
        and the velocities the agents really applied (sent back with their next state).
        Decentralized, the coordinator only ticks the clock (mode ``tick``) and records.
        """
        from common.network import _Msg, central_command

        ctl, n, dt = self.st.controller, rec.n, self.st.controller.dt
        plain, central = self._loop_kind()
        self.running = True
        last = {"arm": None, "base": None}
        mode = "run" if central else "tick"
        prev = None  # (tick, task state, phase) waiting for the applied velocities
        for i in range(n + 1):
            got = self._wait_states(i, rec, last, mode)
            if isinstance(got, dict):
                return got
            a, b = got
            q = np.array(a.q)
            pose = b.pose
            if prev is not None:
                j, ts_j, phase_j = prev
                applied = Command(
                    np.array(a.qdot), b.v, b.w, phase_j if central else b.phase, b.steer
                )
                rec.command(j, applied, ts_j)
            ts = rec.state(i, q, pose)
            if i == n:
                break
            t = i * dt
            if plain:
                cmd = ctl.step(i, q, pose, ts)
                rec.command(i, cmd, ts)
            elif central:
                self.views[0].offer(_Msg(i, q.copy()), t)
                self.views[1].offer(_Msg(i, pose), t)
                cmd, _ = central_command(ctl, i, self.views, t, np.zeros_like(q))
                prev = (i, ts, cmd.phase)
            else:
                cmd = None
                prev = (i, ts, 1)
            last = {"arm": cmd, "base": cmd}
            self._send("arm", i, cmd, mode)
            self._send("base", i, cmd, mode)
        if not central:
            self._switch_from_phases(rec)
        self.running = False
        return None

    def _loop_kind(self) -> tuple[bool, bool]:
        """``(plain, central)`` of this run's network, building the coordinator's views
        of the robots when the centralized loop closes through faulted links."""
        from common.network import _views

        cfg = self.o.network
        plain = cfg is None or cfg.plain
        central = plain or cfg.mode == "centralized"
        if not plain and central:
            self.views = _views(cfg, self.st, self.st.controller.dt)
        return plain, central

    def _switch_from_phases(self, rec: Recorder) -> None:
        """Decentralized online: the switching instant is the base's, read from the phase
        its states reported (the coordinator's own controller did not run)."""
        ctl = self.st.controller
        if isinstance(ctl, OnlineController):
            sw = np.flatnonzero(rec.T["phase"][: rec.rows] == 2)
            ctl.t_switch = float(sw[0] * ctl.dt) if sw.size else None

    def _wait_states(self, i: int, rec: Recorder, last: dict, mode: str):
        """Both agents' states of tick ``i`` (re-sending the previous tick's messages when
        they are late), or a failure record."""
        t_wait = time.monotonic()
        last_resend = t_wait
        with self.cond:
            while not (i in self.states["arm"] and i in self.states["base"]):
                if self.lost is not None:
                    return self._fail(rec, f"the {self.lost} agent disappeared at tick {i}")
                now = time.monotonic()
                if now - t_wait > self.o.tick_timeout:
                    silent = [r for r in ROLES if i not in self.states[r]]
                    self.lost = silent[0]
                    return self._fail(
                        rec, f"no state for tick {i} from the {', '.join(silent)} agent within "
                        f"{self.o.tick_timeout:g} s"
                    )  # fmt: skip
                if i > 0 and now - last_resend > self.o.retransmit:
                    # a command may have been lost: send the previous tick's again
                    self.cond.release()
                    try:
                        for role in ROLES:
                            if i not in self.states[role]:
                                self._send(role, i - 1, last[role], mode)
                                self.counts["retransmits"] += 1
                    finally:
                        self.cond.acquire()
                    last_resend = now
                self.cond.wait(timeout=self.o.retransmit)
            a = self.states["arm"].pop(i)
            b = self.states["base"].pop(i)
            for role in ROLES:  # forget older ticks (duplicates)
                for t in [t for t in self.states[role] if t < i]:
                    del self.states[role][t]
        return a, b

    def run_wall(self, rec: Recorder) -> dict | None:
        """Real time at 1/dt: the newest states in, both commands out, every tick. With
        faults, every state received passes its faulted link and the estimator (in real
        time, from its send timestamp) before the controller sees it."""
        from common.network import _Msg, central_command

        ctl, n, dt = self.st.controller, rec.n, self.st.controller.dt
        plain, central = self._loop_kind()
        self.running = True
        with self.cond:
            ok = self.cond.wait_for(
                lambda: all(self.latest.values()) or self.lost, timeout=self.o.tick_timeout
            )
        if not ok or self.lost:
            self.lost = self.lost or next(r for r in ROLES if self.latest[r] is None)
            return self._fail(rec, f"no state from the {self.lost} agent")
        t0 = time.monotonic()
        for i in range(n + 1):
            target = t0 + i * dt
            while (remaining := target - time.monotonic()) > 0:
                time.sleep(remaining)
            jit = time.monotonic() - target
            self.jitter.append(jit)
            if jit > dt:
                self.missed += int(jit // dt)
            with self.cond:
                if self.lost is not None:
                    return self._fail(rec, f"the {self.lost} agent disappeared at tick {i}")
                a, b = self.latest["arm"], self.latest["base"]
                fresh = {r: sorted(self.states[r].values(), key=lambda m: m.seq) for r in ROLES}
                for r in ROLES:
                    self.states[r].clear()
            q = np.array(a.q)
            pose = b.pose
            ts = rec.state(i, q, pose)
            if i == n:
                break
            if not central:  # decentralized: record what the robots do, keep ticking
                rec.command(i, Command(np.array(a.qdot), b.v, b.w, b.phase, b.steer), ts)
                self._send("arm", i, None, "tick")
                self._send("base", i, None, "tick")
                continue
            if plain:
                cmd = ctl.step(i, q, pose, ts)
            else:
                for m in fresh["arm"]:
                    self.views[0].offer(_Msg(m.tick, np.array(m.q)), m.stamp * 1e-9)
                for m in fresh["base"]:
                    self.views[1].offer(_Msg(m.tick, m.pose), m.stamp * 1e-9)
                cmd, _ = central_command(ctl, i, self.views, time.time(), np.zeros_like(q))
            rec.command(i, cmd, ts)
            self._send("arm", i, cmd)
            self._send("base", i, cmd)
        if not central:
            self._switch_from_phases(rec)
        self.running = False
        return None

    def query_stats(self) -> dict:
        out = {}
        for role in ROLES:
            try:
                replies = self.bus.query(self.keys.stats(role), timeout=1.0)
                out[role] = msgpack.unpackb(replies[0], raw=False) if replies else None
            except Exception as exc:  # a departed agent: report it, do not fail the run
                out[role] = {"error": str(exc)}
        return out

    def transport_stats(self) -> dict:
        with self.cond:
            d = dict(self.counts)
            d["reject_reasons"] = dict(self.reject_reasons)
            d["state_latency_s"] = {
                r: percentiles(np.asarray(v) * 1e-9) for r, v in self.latency_ns.items()
            }
            d["round_trip_s"] = {r: percentiles(v) for r, v in self.rtt.items()}
            if self.jitter:
                d["tick_jitter_s"] = percentiles(np.abs(self.jitter), (50, 99))
                d["missed_deadlines"] = self.missed
        return d


# ------------------------------------------------------------------ processes
def _die_with_parent():  # pragma: no cover - runs in the child before exec
    """Linux: the child gets SIGTERM when the coordinator dies, even by SIGKILL."""
    with contextlib.suppress(Exception):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def spawn_agent(role: str, opts: RunOptions, endpoint: str | None, base_model: str | None):
    cmd = [sys.executable, "-m", f"agents.{role}", "--pair", opts.pair, "--clock", opts.clock]
    cmd += [
        "--exit-with-coordinator",
        "--quiet",
        "--watchdog",
        str(opts.watchdog),
        "--retransmit",
        str(opts.retransmit),
    ]
    if opts.zenoh_config is not None:
        cmd += ["--zenoh-config", str(opts.zenoh_config)]
    elif endpoint is not None:
        cmd += ["--connect", endpoint]
    if role == "base" and base_model:
        cmd += ["--base", base_model]
    cmd += list(opts.agent_args)
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return subprocess.Popen(
        cmd,
        stdin=subprocess.DEVNULL,
        preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        env=env,
    )


def terminate(procs: dict, grace: float = 3.0) -> dict:
    """Wait for the agents to exit, then SIGTERM, then SIGKILL; returns exit codes."""
    deadline = time.monotonic() + grace
    for p in procs.values():
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(timeout=max(0.0, deadline - time.monotonic()))
    for p in procs.values():
        if p.poll() is None:
            p.terminate()
    for p in procs.values():
        try:
            p.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
    return {r: p.returncode for r, p in procs.items()}


def run_distributed(st: Setup, opts: RunOptions):
    """Spawn (or join) the agents, run the scheme, tear everything down.

    Returns ``(trajectory, summary)``; the summary has ``failure`` set when the run
    could not complete (its trajectory then stops at the failing tick).
    """
    from common.network import network_config
    from common.transport import ZenohBus, free_port, zenoh_config

    t0 = time.perf_counter()
    if opts.network is None:
        opts.network = network_config(st.sc)
    endpoint = None
    listen = list(opts.listen)
    if opts.zenoh_config is None and not listen and not opts.connect:
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        listen = [endpoint]
    elif listen:
        endpoint = listen[0]
    bus = ZenohBus(zenoh_config(listen, opts.connect, opts.zenoh_config))
    procs: dict = {}
    failure = None
    rec = Recorder(st)
    try:
        coord = Coordinator(st, bus, opts)
        if opts.spawn:
            for role in ROLES:
                procs[role] = spawn_agent(role, opts, endpoint, st.base_model)
        t_join = time.perf_counter()
        coord.wait_for_agents(opts.wait, procs)
        startup = time.perf_counter() - t_join
        t_run = time.perf_counter()
        failure = coord.run_lockstep(rec) if opts.clock == "sim" else coord.run_wall(rec)
        run_s = time.perf_counter() - t_run
        agent_stats = coord.query_stats()
        coord.stop_all("shutdown")
        transport = coord.transport_stats()
    finally:
        codes = terminate(procs) if procs else {}
        bus.close()
    T = rec.trajectory()
    if rec.rows == 0:
        raise RunFailedError(failure["reason"] if failure else "no state was received")
    summary = summarize(st, T, time.perf_counter() - t0)
    summary["distributed"] = {
        "clock": opts.clock,
        "pair": opts.pair,
        "spawned": opts.spawn,
        "startup_s": startup,
        "run_s": run_s,
        "ticks_per_s": (rec.rows - 1) / run_s if run_s > 0 else None,
        "agent_exit_codes": codes,
    }
    summary["transport"] = {"coordinator": transport, "agents": agent_stats}
    if not opts.network.plain:
        links = {}
        if getattr(coord, "views", None) is not None:
            links = {"arm_state": coord.views[0].stats(), "base_state": coord.views[1].stats()}
        for role in ROLES:
            agent = agent_stats.get(role) or {}
            links.update({f"{role}:{k}": v for k, v in (agent.get("network") or {}).items()})
        summary["network"] = {**opts.network.to_dict(), "links": links}
        trips = sum(
            ((agent_stats.get(r) or {}).get("network") or {})
            .get("link", {})
            .get("watchdog_trips", 0)
            for r in ROLES
        )
        summary["network"]["watchdog_trips"] = trips
        summary.setdefault("metrics", {})["stalled"] = trips > 0
    if failure is not None:
        summary["failure"] = failure
        summary["rendezvous"]["success"] = False
    return T, summary
