"""The agent process shell shared by the arm and the base: a plant, a bus, a session,
a clock, a watchdog, liveliness and statistics. No control law lives here.

Session: the agent declares its liveliness and waits. A coordinator claims it for a
session (epoch) through the ``join`` queryable with the description of its run; the
agent joins when the description matches its own and no other live coordinator holds
it, and from then on accepts only that epoch's messages (authenticated, fresh:
:class:`~common.security.auth.SecureBus`). When its coordinator's liveliness token goes, the
agent holds zero velocity until a coordinator claims it again (or exits, with
``--exit-with-coordinator``).

Lockstep (``--clock sim``): :mod:`agents.lockstep` (tick k's command applied, tick k + 1
published; retransmissions while it waits; stepped in the transport's callback where the
policy allows). Wall clock (``--clock wall``): every ``dt`` of real
time it hands the commands that arrived to its policy, applies what the policy says,
advances and publishes; it measures its tick jitter and missed deadlines.

Watchdog: when no valid command was applied for ``watchdog`` seconds the agent commands
zero velocity (and counts the trip) until a valid command arrives again. A bad message
is counted and dropped: it never moves the robot.
"""

from __future__ import annotations

import contextlib
import os
import queue
import signal
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field, replace

import msgpack

from agents.lockstep import LockstepSession
from common.core.keys import Keys
from common.core.realtime import frozen_setup, slow_line
from common.core.stats import percentiles
from common.core.watchdog import Watchdog
from common.net.messages import DecodeError, decode, encode, now_ns
from common.net.session import CLOCK_OFFSET_MAX, SessionGate
from common.security.auth import SecureBus

__all__ = ["Agent", "AgentOptions"]

INBOX_SIZE = 4096  # commands waiting for the loop; beyond, newer ones are dropped
SIGNAL_POLL_S = 0.2  # how often a blocked main thread looks for a signal delivered elsewhere
SAMPLES = 65536  # jitter samples kept (the newest)


@dataclass
class AgentOptions:
    """How an agent runs (units: seconds); ``description``: what its run is, compared
    with a claiming coordinator's (:func:`common.net.session.describe`)."""

    role: str
    pair: str = "pair0"
    clock: str = "sim"
    dt: float = 0.01
    watchdog: float = 0.5
    retransmit: float = 0.05
    exit_with_coordinator: bool = False
    realtime: bool = False  # wall clock: the control thread at SCHED_FIFO
    description: dict = field(default_factory=dict)


STALLS = 20  # the stalls an agent's stats list, the first ones


def _say(line: str) -> None:
    """One line on stderr — a pipe to a coordinator that may be gone (SIGKILL): a line
    that cannot be written is lost, the agent's shutdown goes on."""
    with contextlib.suppress(OSError, ValueError):
        print(line, file=sys.stderr, flush=True)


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
    dropped_late_ticks: int = 0  # wall clock: ticks whose time had passed (a frozen process)
    # wall clock: where they were dropped, the first STALLS: [tick, ticks dropped]
    stalls: list = field(default_factory=list)
    dropped_full_inbox: int = 0
    sessions: int = 0
    refused_claims: int = 0
    reject_reasons: dict = field(default_factory=dict)
    jitter: deque = field(default_factory=lambda: deque(maxlen=SAMPLES))

    def reject(self, reason: str) -> None:
        self.rejected += 1
        self.reject_reasons[reason] = self.reject_reasons.get(reason, 0) + 1

    def to_dict(self) -> dict:
        d = {k: v for k, v in self.__dict__.items() if k != "jitter"}
        d["reject_reasons"] = dict(self.reject_reasons)
        d["tick_jitter_s"] = percentiles([abs(j) for j in self.jitter], (50, 99))
        return d


class Agent(LockstepSession):
    """One robot's process logic over a bus (wrapped in a :class:`SecureBus`).

    ``make_policy()`` builds what the agent applies each tick; it is called anew for
    every session, so a new coordinator starts from a clean policy.
    """

    def __init__(self, adapter, bus, opts: AgentOptions, make_policy, log=None):
        self.a, self.o = adapter, opts
        self.bus = bus if isinstance(bus, SecureBus) else SecureBus(bus, None)
        self.make_policy = make_policy
        self.policy = None
        self.keys = Keys(opts.pair)
        self.stats = Stats()
        # the coordinator's liveness: real seconds since its last applied command
        self.watchdog = Watchdog(opts.watchdog)
        self.inbox: queue.Queue = queue.Queue(maxsize=INBOX_SIZE)
        self.stop_event = threading.Event()
        self.exit_reason = ""
        self._realtime = False
        self.exit_code = 0
        # the session claim: the epoch joined, its challenges, the sessions left
        self.gate = SessionGate(opts.pair, opts.role, opts.description)
        self.alive_epochs: set = set()  # coordinators whose liveliness token is up
        self.log = log or (lambda msg: _say(f"[{opts.role}] {msg}"))
        self._lock = threading.Lock()
        self._moving = False
        # the agent process (not an agent in a test's process): once told to stop it is
        # gone within this many seconds, whatever its shutdown waits on — never an orphan
        self.exit_guarantee: float | None = None
        self.seq = 0
        self._last_state = None  # the newest state sent (lockstep retransmits say it again)
        self._init_lockstep()
        role = opts.role
        self._publish = self.bus.publisher(
            self.keys.state(role), "state" if opts.clock == "sim" else "state-latest"
        )
        self._declare_session()
        self.bus.queryable(self.keys.stats(role), self._stats_reply)
        self.bus.token(self.keys.alive(role))

    def _declare_session(self) -> None:
        """What the agent hears of whoever runs its session: a coordinator's commands,
        its heartbeat and liveliness, its claim."""
        role = self.o.role
        self.bus.subscribe(self.keys.command(role), self._on_command)
        self.bus.subscribe(self.keys.heartbeat, self._on_heartbeat, quiet=True)
        self.bus.watch(self.keys.coordinator_alive_any, self._on_coordinator)
        self.bus.queryable(self.keys.join(role), self._on_join, any_epoch=True)

    # ------------------------------------------------------------ callbacks
    def _put(self, item) -> None:
        try:
            self.inbox.put_nowait(item)
        except queue.Full:
            with self._lock:
                self.stats.dropped_full_inbox += 1

    @property
    def bound(self) -> int | None:
        """The epoch of the session joined (None: none)."""
        return self.gate.bound

    def _on_heartbeat(self, key: str, body: bytes) -> None:
        with self._lock:  # the bus delivers only the bound session's, authentic, fresh
            self.gate.heard(self.bus.epoch)

    def _on_command(self, key: str, body: bytes) -> None:
        try:
            cmd = decode(body, self.a.command_type, nq=self.a.nq)
        except DecodeError as exc:
            with self._lock:
                self.stats.reject(str(exc).split(":")[0][:60])
            return
        if self.o.clock == "wall" and cmd.mode == "run":
            why = self._stamp_refusal(cmd.stamp)
            if why is not None:
                with self._lock:
                    self.stats.reject(why)
                    first = self.stats.reject_reasons[why] == 1
                if first:  # said once: the count follows in the stats
                    self.log(f"refusing commands: {why} (is this host's clock off the "
                             "coordinator's? chrony, NTP)")  # fmt: skip
                return
        with self._lock:
            self.stats.received += 1
            self.gate.heard(self.bus.epoch)
        if not self._inline_step(cmd):
            self._put(cmd)

    def _stamp_refusal(self, stamp: int) -> str | None:
        """Why a wall-clock command's stamp is not believable here: from the future, or
        older than the watchdog (then this clock and the coordinator's disagree)."""
        age = (now_ns() - stamp) * 1e-9
        if age < -CLOCK_OFFSET_MAX:  # the bound the claim holds the clocks to
            return "stamp from the future"
        if age > self.o.watchdog:
            return "stamp older than the watchdog"
        return None

    def _on_coordinator(self, key: str, alive: bool) -> None:
        epoch = Keys.epoch_of(key)
        with self._lock:
            if alive:
                self.alive_epochs.add(epoch)
                return
            self.alive_epochs.discard(epoch)
            ours = epoch is not None and epoch == self.gate.bound
            if ours:
                self.gate.end(epoch)
        if not ours:
            return
        self.bus.set_epoch(0)  # nothing of the ended session is accepted any more
        if self.o.exit_with_coordinator:
            self._stop("the coordinator left")
        else:
            self.log("the coordinator left: holding zero velocity until one claims the pair")
            self._put(("unbind", epoch))

    def _on_join(self, body: bytes | None, epoch: int):
        """A coordinator asks for a challenge, or claims this agent for session ``epoch``
        with the answer to one (:class:`~common.net.session.SessionGate`)."""
        with self._lock:
            before = self.gate.bound
            reply, what, diff = self.gate.answer(body, epoch, self._holding())
            self.stats.refused_claims = self.gate.refused
            if what == "bound":
                self.stats.sessions += 1
                self._claimed()
                if before is not None:
                    self.gate.end(before)  # the one it followed is gone
        if what == "mismatch":
            self.log(f"error: the {self.claimant}'s run differs from this {self.claimed}'s: {diff}")
            self.exit_code = 2
            self._stop("scenario mismatch")
        elif what == "bound":
            self.bus.set_epoch(epoch)
            self._joined(epoch)
            self._put(("bind", epoch))
        return reply

    claimant, claimed = "coordinator", "agent"
    """Who claims this agent for a session, and what it is to it (a mismatch's line)."""

    def _holding(self) -> set:
        """The epochs whose claimant may still hold the pair (under the lock): those of
        the coordinators whose liveliness token is up."""
        return self.alive_epochs

    def _claimed(self) -> None:
        """A claim bound this agent (under the lock)."""

    def _joined(self, epoch: int) -> None:
        """A claim bound this agent, its epoch now the bus's."""

    def _stats_reply(self, body, epoch) -> bytes | None:
        """The agent's counts and its policy's report; a body ``{"camera_shots": i}``
        asks instead for a page of the base's recorded camera frames from ``i`` on."""
        if body:
            return self._shots_reply(body)
        return msgpack.packb(self.stats_dict(), use_bin_type=True)

    def stats_dict(self) -> dict:
        """The agent's counts, its policy's report, its robot's safety and physics."""
        with self._lock:
            d = self.stats.to_dict()
        for reason, n in dict(self.bus.rejected).items():  # refused before decoding
            d["rejected"] += n
            d["reject_reasons"][reason] = d["reject_reasons"].get(reason, 0) + n
        d["policy"] = type(self.policy).__name__
        d["network"] = self.policy.stats() if self.policy is not None else {}
        d["safety"] = self.a.safety()
        d["physics"] = self.a.physics()
        d["role"] = self.o.role
        d["clock"] = self.o.clock
        return d

    def _shots_reply(self, body: bytes) -> bytes | None:
        try:
            start = int(msgpack.unpackb(body, raw=False)["camera_shots"])
        except (ValueError, TypeError, KeyError, OverflowError, msgpack.UnpackException):
            return None  # not a request this agent answers
        page = getattr(self.policy, "shot_page", None)
        reply = page(max(0, start)) if page is not None else {"shots": [], "next": None}
        return msgpack.packb(reply, use_bin_type=True)

    # ---------------------------------------------------------------- output
    def _send_state(self, tick: int, again: bool = False) -> None:
        """Publish the state of ``tick``. With ``again`` (lockstep: a retransmission of the
        tick's state) it says what it said the first time — the velocities applied during
        the tick, not the zero a watchdog may have set since, as the coordinator records
        them — with a new sequence number and stamp."""
        last = self._last_state
        if again and last is not None and last.tick == tick:
            msg = replace(last, seq=self.seq, stamp=now_ns())
        else:
            msg = self.a.state(self.seq, tick)
        self._last_state = msg
        self.seq += 1
        self._publish(encode(msg))
        with self._lock:
            self.stats.sent += 1

    # ------------------------------------------------------------------ loops
    def _stop(self, reason: str) -> None:
        self.exit_reason = self.exit_reason or reason
        if self.exit_guarantee is not None and not self.stop_event.is_set():
            guard = threading.Timer(self.exit_guarantee, self._hard_exit)
            guard.daemon = True
            guard.start()
        self.stop_event.set()
        self._put(None)

    def _hard_exit(self) -> None:  # pragma: no cover - only when a shutdown hangs
        with contextlib.suppress(Exception):
            self.a.zero()
        self.log(f"stopped ({self.exit_reason}): shutdown took over {self.exit_guarantee:g} s")
        os._exit(self.exit_code or 1)

    def install_signal_handlers(self) -> None:
        def handler(signum, frame):
            self._stop(f"signal {signal.Signals(signum).name}")

        signal.signal(signal.SIGINT, handler)
        signal.signal(signal.SIGTERM, handler)

    def run(self) -> int:
        """Run sessions until a shutdown command, a signal, a refused scenario, or the
        coordinator leaving (with ``exit_with_coordinator``); returns the exit code."""
        session = self._lockstep if self.o.clock == "sim" else self._wall
        self.log(f"ready: zero velocity until a coordinator claims pair {self.o.pair}")
        try:
            while not self.stop_event.is_set():
                if self._wait_claim():
                    self.log(f"joined session {self.bound}")
                    self._moving = False
                    self.policy = self.make_policy()
                    self.watchdog = Watchdog(self.o.watchdog)
                    try:
                        with frozen_setup():
                            session()
                    finally:  # the policy's own threads (a base's cameras) stopped
                        getattr(self.policy, "close", lambda: None)()
        finally:
            self.a.zero()
        st = self.stats
        self.log(
            f"stopped ({self.exit_reason or 'shutdown'}): {st.ticks} ticks, sent {st.sent}, "
            f"received {st.received}, rejected {st.rejected + sum(self.bus.rejected.values())}, "
            f"watchdog trips {st.watchdog_trips}"
        )
        return self.exit_code

    def _wait_claim(self) -> bool:
        """Hold zero velocity until a coordinator claims the agent (True) or it stops."""
        self.a.zero()
        while not self.stop_event.is_set():
            try:  # a signal that lands on one of zenoh's threads wakes no blocked get
                item = self.inbox.get(timeout=SIGNAL_POLL_S)
            except queue.Empty:
                continue
            if item is None:
                return False
            if isinstance(item, tuple) and item[0] == "bind":
                return True
        return False

    def _apply(self, values, t_cmd: float | None = None) -> None:
        """Apply a policy's values, or zero velocity for None or a stale coordinator —
        judged now, or (lockstep) when the tick's command came: the policy's wait for its
        peer's message of the tick is the run's barrier, not the coordinator's silence."""
        now = time.monotonic() if t_cmd is None else t_cmd
        if values is None or not self.watchdog.fresh(now):
            self.a.zero()
        else:
            self.a.set(values)
            if not self._moving:  # once a session: the operator sees when the robot moves
                self._moving = True
                self.log("moving: the session's first command applied")
        with self._lock:
            self.stats.watchdog_trips = self.watchdog.trips

    def _tick(self, k: int, jitter: float | None = None) -> int:
        """Advance the plant one ``dt``, publish tick ``k + 1``; returns it."""
        self.a.plant.advance(self.o.dt)
        k += 1
        with self._lock:
            self.stats.ticks += 1
            if jitter is not None:
                self.stats.jitter.append(jitter)
        self._send_state(k)
        return k

    def _control(self, item) -> None:
        """A session event in the inbox ends the session: a stop, the coordinator gone,
        or a new claim (which starts the next session)."""
        if item is not None and item[0] == "bind":
            self._put(item)

    def _ends_session(self, item) -> bool:
        """Whether an inbox item ends the session (a session event, a shutdown command);
        handled when it does."""
        if item is None or isinstance(item, tuple):
            self._control(item)
            return True
        if item.mode == "shutdown":
            self._stop("shutdown command")
            return True
        return False

    def _drop_late(self, k: int, target: float, batch: list) -> tuple[int, float]:
        """Wall clock: ``(k, target)`` of the next tick to run. Frozen (SIGSTOP, a stall),
        the ticks whose time has passed are dropped, not run in a burst with an old
        command or peer message; the next one waits for what is said now."""
        dt = self.o.dt
        late = time.monotonic() - target
        if late <= dt:
            return k, target
        skip = int(late // dt) + 1
        self.a.zero()
        batch.clear()
        with self._lock:
            self.stats.dropped_late_ticks += skip
            if len(self.stats.stalls) < STALLS:
                self.stats.stalls.append([k, skip])
        return k + skip, target + skip * dt

    def _wall(self) -> None:
        dt = self.o.dt
        k = 0
        if self.o.realtime and not self._realtime:  # once: the thread keeps it
            from common.core.realtime import make_realtime

            self._realtime = True
            self.log(f"realtime: {make_realtime()}")
        batch: list = []  # every command since the last tick, handed to the policy
        slow_said = False  # said once a session: this machine does not keep the rate
        t0 = time.monotonic()
        self._send_state(k)
        while not self.stop_event.is_set():
            k, target = self._drop_late(k, t0 + (k + 1) * dt, batch)
            # wait for the next tick, taking commands as they come
            while (remaining := target - time.monotonic()) > 0:
                try:
                    cmd = self.inbox.get(timeout=remaining)
                except queue.Empty:
                    break
                if self._ends_session(cmd):
                    return
                batch.append(cmd)
                self.watchdog.feed(time.monotonic())
            jitter = time.monotonic() - target
            if jitter > dt:  # this tick missed its deadline (counted once per tick)
                with self._lock:
                    self.stats.missed_deadlines += 1
            self._apply(self.policy.wall(batch, now_ns() * 1e-9, k))
            batch.clear()
            k = self._tick(k, jitter)
            if not slow_said:
                st = self.stats
                line = slow_line(dt, k, st.missed_deadlines, st.dropped_late_ticks, self.o.realtime)
                if line is not None:
                    slow_said = True
                    self.log(line)
