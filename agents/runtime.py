"""The agent process shell shared by the arm and the base: a plant, a Zenoh bus, a
clock, a watchdog, liveliness and statistics. No control law lives here.

Lockstep (``--clock sim``): the agent publishes its state for tick k, waits for the
coordinator's command for tick k, applies it for one ``dt`` and publishes tick k + 1.
While it waits it re-publishes its state every ``retransmit`` seconds (a lost state
or command cannot stall the pair). Wall clock (``--clock wall``): every ``dt`` of real
time it applies the newest valid command, advances and publishes; it measures its tick
jitter and missed deadlines.

Watchdog: when no valid command arrived for ``watchdog`` seconds the agent commands
zero velocity (and counts the trip) until a valid command arrives again. A bad message
is counted and dropped: it never moves the robot.
"""

from __future__ import annotations

import argparse
import queue
import signal
import sys
import threading
import time
from dataclasses import dataclass, field

import msgpack
import numpy as np

from common.keys import Keys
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
from common.plant import ArmPlant, BasePlant
from common.policies import Watchdog
from common.stats import percentiles

__all__ = ["Agent", "AgentOptions", "ArmAdapter", "BaseAdapter", "agent_parser"]


@dataclass
class AgentOptions:
    """How an agent runs (units: seconds)."""

    role: str
    pair: str = "pair0"
    clock: str = "sim"
    dt: float = 0.01
    watchdog: float = 0.5
    retransmit: float = 0.05
    exit_with_coordinator: bool = False


class ArmAdapter:
    """Messages of the arm: ArmCommand in, ArmState out."""

    role = "arm"
    command_type = ArmCommand

    def __init__(self, plant: ArmPlant):
        self.plant = plant
        self.nq = plant.nq
        self.applied = np.zeros(self.nq)

    def set(self, qdot) -> None:
        self.applied = np.asarray(qdot, dtype=float)
        self.plant.command(self.applied)

    def zero(self) -> None:
        self.applied = np.zeros(self.nq)
        self.plant.command(self.applied)

    def state(self, seq: int, tick: int) -> ArmState:
        return ArmState(
            "arm",
            seq,
            tick,
            now_ns(),
            tuple(self.plant.read().tolist()),
            tuple(self.applied.tolist()),
        )


class BaseAdapter:
    """Messages of the base: BaseCommand in, BaseState out."""

    role = "base"
    command_type = BaseCommand
    nq = None

    def __init__(self, plant: BasePlant):
        self.plant = plant
        self.v = self.w = self.steer = 0.0
        self.phase = 1

    def set(self, values) -> None:
        self.v, self.w, self.steer = (float(x) for x in values)
        self.plant.command(self.v, self.w, self.steer)

    def zero(self) -> None:
        self.v = self.w = self.steer = 0.0
        self.plant.command(0.0, 0.0, 0.0)

    def state(self, seq: int, tick: int) -> BaseState:
        pose = tuple(self.plant.read())
        return BaseState("base", seq, tick, now_ns(), pose, self.v, self.w, self.steer, self.phase)


@dataclass
class Stats:
    sent: int = 0
    received: int = 0
    rejected: int = 0
    stale: int = 0
    retransmits: int = 0
    watchdog_trips: int = 0
    ticks: int = 0
    missed_deadlines: int = 0
    reject_reasons: dict = field(default_factory=dict)
    jitter: list = field(default_factory=list)

    def to_dict(self) -> dict:
        d = {k: v for k, v in self.__dict__.items() if k != "jitter"}
        d["tick_jitter_s"] = percentiles([abs(j) for j in self.jitter], (50, 99))
        return d


class Agent:
    """One robot's process logic over a :class:`~common.transport.Bus`."""

    def __init__(self, adapter, bus, opts: AgentOptions, policy, log=None):
        self.a, self.bus, self.o = adapter, bus, opts
        self.policy = policy
        self.keys = Keys(opts.pair)
        self.stats = Stats()
        # the coordinator's liveness: real seconds since its last valid message
        self.watchdog = Watchdog(opts.watchdog)
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self.stop_event = threading.Event()
        self.coordinator_seen = False
        self.exit_reason = ""
        self.log = log or (lambda msg: print(f"[{opts.role}] {msg}", file=sys.stderr, flush=True))
        self._lock = threading.Lock()
        self.seq = 0
        role = opts.role
        self._publish = bus.publisher(
            self.keys.state(role), "state" if opts.clock == "sim" else "state-latest"
        )
        bus.subscribe(self.keys.command(role), self._on_command)
        bus.watch(self.keys.alive("coordinator"), self._on_coordinator)
        bus.queryable(self.keys.stats(role), self._stats_reply)
        bus.token(self.keys.alive(role))

    # ------------------------------------------------------------ callbacks
    def _on_command(self, key: str, payload: bytes) -> None:
        try:
            cmd = decode(payload, self.a.command_type, nq=self.a.nq)
        except DecodeError as exc:
            with self._lock:
                self.stats.rejected += 1
                reason = str(exc).split(":")[0][:60]
                self.stats.reject_reasons[reason] = self.stats.reject_reasons.get(reason, 0) + 1
            return
        with self._lock:
            self.stats.received += 1
        self.inbox.put(cmd)

    def _on_coordinator(self, key: str, alive: bool) -> None:
        if alive:
            self.coordinator_seen = True
        elif self.coordinator_seen and self.o.exit_with_coordinator:
            self.exit_reason = "the coordinator left"
            self.stop_event.set()
            self.inbox.put(None)

    def _stats_reply(self) -> bytes:
        with self._lock:
            d = self.stats.to_dict()
        d["policy"] = type(self.policy).__name__
        d["network"] = self.policy.stats()
        d["role"] = self.o.role
        d["clock"] = self.o.clock
        return msgpack.packb(d, use_bin_type=True)

    # ---------------------------------------------------------------- output
    def _send_state(self, tick: int) -> None:
        msg = self.a.state(self.seq, tick)
        self.seq += 1
        self._publish(encode(msg))
        with self._lock:
            self.stats.sent += 1

    # ------------------------------------------------------------------ loops
    def install_signal_handlers(self) -> None:
        def handler(signum, frame):
            self.exit_reason = f"signal {signal.Signals(signum).name}"
            self.stop_event.set()
            self.inbox.put(None)

        signal.signal(signal.SIGINT, handler)
        signal.signal(signal.SIGTERM, handler)

    def run(self) -> int:
        """Run until a shutdown command, a signal, or the coordinator leaving (when
        ``exit_with_coordinator``). Returns the process exit code."""
        try:
            if self.o.clock == "sim":
                self._run_lockstep()
            else:
                self._run_wall()
        finally:
            self.a.zero()
        st = self.stats
        self.log(
            f"stopped ({self.exit_reason or 'shutdown'}): {st.ticks} ticks, sent {st.sent}, "
            f"received {st.received}, rejected {st.rejected}, watchdog trips {st.watchdog_trips}"
        )
        return 0

    def _apply(self, values) -> None:
        """Apply a policy's values, or zero velocity for None or a stale coordinator."""
        if values is None or not self.watchdog.fresh(time.monotonic()):
            self.a.zero()
        else:
            self.a.set(values)
        with self._lock:
            self.stats.watchdog_trips = self.watchdog.trips

    def _tick(self, k: int, jitter: float | None = None) -> int:
        """Advance the plant one ``dt``, publish tick ``k + 1``; returns it."""
        self.a.plant.advance(self.o.dt)
        k += 1
        with self._lock:
            self.stats.ticks = k
            if jitter is not None:
                self.stats.jitter.append(jitter)
        self._send_state(k)
        return k

    def _run_lockstep(self) -> None:
        k = 0
        self.watchdog.feed(time.monotonic())
        self._send_state(k)
        last_send = time.monotonic()
        while not self.stop_event.is_set():
            try:
                cmd = self.inbox.get(timeout=self.o.retransmit)
            except queue.Empty:
                cmd = None
            if cmd is None:
                if self.stop_event.is_set():
                    break
                now = time.monotonic()
                if now - last_send >= self.o.retransmit:
                    self._send_state(k)
                    last_send = now
                    with self._lock:
                        self.stats.retransmits += 1
                if not self.watchdog.fresh(now):
                    self.a.zero()
                    with self._lock:
                        self.stats.watchdog_trips = self.watchdog.trips
                continue
            if cmd.mode == "shutdown":
                self.exit_reason = "shutdown command"
                break
            self.watchdog.feed(time.monotonic())
            if cmd.mode == "stop":
                self.a.zero()
                self._send_state(k)
                continue
            if cmd.tick == k:
                self._apply(self.policy.lockstep(k, cmd, self.o.dt))
                k = self._tick(k)
                last_send = time.monotonic()
            else:  # a duplicate or a command for another tick: do not act on it
                with self._lock:
                    self.stats.stale += 1
                if cmd.tick < k:
                    self._send_state(k)  # the coordinator may have missed our state
                    last_send = time.monotonic()

    def _run_wall(self) -> None:
        dt = self.o.dt
        k = 0
        batch: list = []  # every command since the last tick, handed to the policy
        t0 = time.monotonic()
        self._send_state(k)
        while not self.stop_event.is_set():
            target = t0 + (k + 1) * dt
            # wait for the next tick, taking commands as they come
            while (remaining := target - time.monotonic()) > 0:
                try:
                    cmd = self.inbox.get(timeout=remaining)
                except queue.Empty:
                    break
                if cmd is None:
                    return
                if cmd.mode == "shutdown":
                    self.exit_reason = "shutdown command"
                    return
                batch.append(cmd)
                self.watchdog.feed(time.monotonic())
            start = time.monotonic()
            jitter = start - target
            if jitter > dt:  # this tick missed its deadline (counted once per tick)
                with self._lock:
                    self.stats.missed_deadlines += 1
            self._apply(self.policy.wall(batch, time.time(), k))
            batch.clear()
            k = self._tick(k, jitter)


def agent_parser(role: str) -> argparse.ArgumentParser:
    from common.cliargs import add_scenario_args, add_zenoh_args

    p = argparse.ArgumentParser(
        prog=f"rendezvous agent {role}",
        description=f"The {role} agent: owns the simulated {role}, publishes its state every "
        "tick on rendezvous/<pair>/" + role + "/state, applies the latest valid command from "
        "rendezvous/<pair>/" + role + "/cmd, declares its liveliness and stops the robot when "
        "commands stop coming (watchdog). Exits on a shutdown command, SIGINT or SIGTERM.",
    )
    add_scenario_args(p, "thesis-offline")
    add_zenoh_args(
        p,
        listen_help="endpoint to listen on, e.g. tcp/127.0.0.1:7448 (repeatable; default none: "
        "the agent is then a Zenoh client of the endpoint it connects to)",
        connect_help="endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    p.add_argument(
        "--clock", choices=("sim", "wall"), default="sim", help="lockstep (sim) or real time (wall)"
    )
    if role == "base":
        p.add_argument(
            "--base",
            choices=("unicycle", "diff-drive", "car"),
            help="vehicle model (default: base.model); all are driven through (v, ω)",
        )
    p.add_argument(
        "--watchdog",
        type=float,
        default=0.5,
        help="seconds without a valid command before zero velocity (default 0.5)",
    )
    p.add_argument(
        "--retransmit",
        type=float,
        default=0.05,
        help="lockstep: re-publish the state after this many seconds of silence (default 0.05)",
    )
    g = p.add_argument_group(
        "decentralized mode (network.mode = decentralized): the scheme this robot runs"
    )
    g.add_argument(
        "--scheme", choices=("offline", "online"), default="online", help="default online"
    )
    g.add_argument(
        "--variant", choices=("thesis", "improved"), default="thesis", help="online variant"
    )
    g.add_argument(
        "--arm-law",
        choices=("task-space", "z-nullspace", "redundancy", "joint-tracking"),
        help="offline arm law",
    )
    g.add_argument(
        "--planner", choices=("redundancy", "lagrange", "global"), help="offline planner"
    )
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=30.0,
        help="seconds to keep trying to reach the --connect endpoint (default 30)",
    )
    p.add_argument("--quiet", action="store_true", help="do not log the end-of-run line")
    p.add_argument(
        "--exit-with-coordinator",
        action="store_true",
        help="exit when the coordinator's liveliness token disappears",
    )
    return p


def main(role: str, make_adapter, argv=None) -> int:
    """Entry point of ``rendezvous agent ROLE`` / ``python -m agents.ROLE``."""
    from common.cliargs import scenario_from_args
    from common.errors import ConfigError, RendezvousError
    from common.transport import ZenohBus, zenoh_config

    args = agent_parser(role).parse_args(argv)
    try:
        if not args.watchdog > 0 or not args.retransmit > 0:
            raise ConfigError("--watchdog and --retransmit must be > 0")
        sc = scenario_from_args(args)
        adapter = make_adapter(sc, args)
        opts = AgentOptions(
            role=role,
            pair=args.pair,
            clock=args.clock,
            dt=sc.sim.dt,
            watchdog=args.watchdog,
            retransmit=args.retransmit,
            exit_with_coordinator=args.exit_with_coordinator,
        )
        # an agent that only connects is a client of what it connects to (the coordinator
        # or a router), which then routes between the agents too; one that listens is a peer
        mode = "peer" if args.listen else "client"
        conf = lambda: zenoh_config(args.listen, args.connect, args.zenoh_config, mode=mode)  # noqa: E731
        bus = _open_with_retry(ZenohBus, conf, args.connect_timeout, role)
    except ConfigError as exc:
        print(f"rendezvous agent {role}: error: {exc}", file=sys.stderr)
        return 2
    except RendezvousError as exc:
        print(f"rendezvous agent {role}: error: {exc}", file=sys.stderr)
        return 1
    try:
        policy = make_policy(role, sc, args, bus, Keys(args.pair), adapter)
        log = (lambda msg: None) if args.quiet else None
        agent = Agent(adapter, bus, opts, policy, log=log)
        agent.install_signal_handlers()
        return agent.run()
    except RendezvousError as exc:
        print(f"rendezvous agent {role}: error: {exc}", file=sys.stderr)
        return 2
    finally:
        bus.close()


def _open_with_retry(bus_cls, conf, timeout: float, role: str):
    """Open the session, retrying while the endpoint it connects to is not up yet (a
    client cannot open without it): the agent may start before its coordinator."""
    from common.transport import TransportError

    deadline = time.monotonic() + timeout
    said = False
    while True:
        try:
            return bus_cls(conf())
        except TransportError:
            if time.monotonic() >= deadline:
                raise
            if not said and time.monotonic() > deadline - timeout + 3.0:
                print(
                    f"[{role}] waiting for the endpoint to come up ...", file=sys.stderr, flush=True
                )
                said = True
            time.sleep(0.2)


def make_policy(role: str, sc, args, bus, keys, adapter):
    """What the agent applies each tick: the command as it came (no network in the
    loop), the command through its faulted link (centralized), or its own half of the
    scheme (decentralized)."""
    from agents.policies import ArmLocalPolicy, BaseLocalPolicy, DirectPolicy, InboxPolicy
    from common.netconfig import network_config

    cfg = network_config(sc)
    if cfg.plain:
        return DirectPolicy(role)
    if cfg.central:
        return InboxPolicy(role, cfg)
    from common.setup import setup

    base = getattr(args, "base", None)
    st = setup(sc, args.scheme, args.arm_law, base, args.planner, args.variant)
    if role == "arm":
        return ArmLocalPolicy(bus, keys, st, adapter.plant.read)
    return BaseLocalPolicy(bus, keys, st, adapter.plant.read, adapter)
