"""The autonomous pair (``rendezvous agent ROLE --autonomous``): two agents and no
coordinator (thesis 7.2's "two entirely autonomous and independent entities").

The agents find each other by liveliness and agree on a session with the peer-to-peer
handshake of :mod:`common.net.pairing` (the arm asks, the base answers). Then each runs
its half of the decentralized scheme (:mod:`agents.local`):

- ``--clock sim``: lockstep on each other's messages — tick ``k`` is run once the peer's
  state of tick ``k`` has arrived (its own state of ``k`` re-sent while it waits), so the
  pair reproduces ``simulate --mode decentralized`` bit for bit;
- ``--clock wall``: each on its own clock from the start time agreed in the handshake.

Each records itself as it runs (:class:`~common.io.agent_record.SessionRecord`):
its states, the peer's states it accepted, the session's outcome and statistics;
``rendezvous collect`` merges the two records into a run folder.

Safety without a third party: a peer silent for ``--watchdog`` seconds stops this
robot (zero velocity) until it speaks again; one whose liveliness goes, or that stays
silent for ``--peer-timeout``, ends the session — said, recorded, and the robot held at
zero. The ended epoch is never accepted again: a restarted peer rejoins only through a
fresh handshake, and the pair then re-plans from where both robots stand.
"""

from __future__ import annotations

import threading
import time

from agents.runtime import Agent
from common.core.realtime import frozen_setup
from common.net.messages import ArmState, BaseState, DecodeError, decode, now_ns
from common.net.pairing import START_DELAY, PairGate, PairingRefusedError, pair_with
from common.net.session import skew_refusal

__all__ = ["AutonomousAgent"]

PEER_WINDOW = 1024  # peer states kept ahead of the tick waited for
STARTUP = 60.0  # s the peer's first state of a session may take (its set-up, a plan)
PAIR_RETRY = 0.2  # s between the arm's handshake attempts


class AutonomousAgent(Agent):
    """One robot of an autonomous pair.

    Args:
        make_session: ``make_session(start) -> (policy, meta)``: the robot's half of the
            scheme re-planned from ``start = (arm q, base pose)`` (None: the scenario's
            own start), and what the record says of the run (``scenario``, ``n_steps``...).
        replans: ``replans(start) -> bool``: whether ``start`` is away from the
            scenario's (then the session is set up anew after the handshake; else the
            one prepared before it runs).
        record: the folder this agent records its sessions in (None: none).
        peer_timeout: seconds of the peer's silence that end the session.
        once: exit after the first session, however it ended (a launched pair).
    """

    def __init__(self, adapter, bus, opts, make_session, log=None, record=None,
                 peer_timeout: float = 5.0, once: bool = False, replans=None):  # fmt: skip
        self.peer_role = "base" if opts.role == "arm" else "arm"
        self.peer_cond = threading.Condition()
        self.peer_states: dict = {}
        self.peer_alive = False
        self.peer_departures = 0  # times the peer's liveliness went (a quick restart too)
        self._departures_at_start = 0
        self._in_session = False  # a session runs: the base refuses claims ("held")
        self.peer_heard = -float("inf")  # monotonic time of its newest state this session
        self.record = None
        self.record_root, self.peer_timeout, self.once = record, peer_timeout, once
        self.session_info: dict = {}
        self.peer_nq = None  # the peer's vectors' length (the session's set-up says)
        self._unrecorded: list = []  # the peer's states heard before the record opened
        super().__init__(adapter, bus, opts, lambda: None, log)
        self.make_session = make_session
        self.replans = replans or (lambda start: True)
        self._prepared = None  # the first session, set up before the handshake
        self.setup_s = 0.0  # how long the last set-up took (the wall clock's start allows for it)
        publish = self._publish

        def publish_and_record(payload: bytes) -> None:
            publish(payload)
            if self.record is not None:
                self.record.own(payload, now_ns())

        self._publish = publish_and_record

    # ------------------------------------------------------------- the bus
    def _declare_session(self) -> None:
        keys = self.keys
        self.bus.subscribe(keys.state(self.peer_role), self._on_peer_state)
        self.bus.watch(keys.alive(self.peer_role), self._on_peer_alive)
        if self.o.role == "base":
            self.gate = PairGate(self.o.pair, self.o.description, self.a.plant.read,
                                 lambda: self.setup_s)  # fmt: skip
            self.bus.queryable(keys.join("base"), self._on_join, any_epoch=True)

    def _on_peer_state(self, key: str, body: bytes) -> None:
        """A signed state of the peer, of this session (the bus drops every other)."""
        cls = ArmState if self.peer_role == "arm" else BaseState
        try:
            m = decode(body, cls, nq=self.peer_nq)
        except DecodeError as exc:
            with self._lock:
                self.stats.reject(str(exc).split(":")[0][:60])
            return
        if self.gate.bound is None or self.bus.epoch != self.gate.bound:
            return
        with self._lock:
            self.stats.received += 1
            self.gate.heard(self.gate.bound)  # the pair is held while its peer speaks
        with self.peer_cond:
            if self.record is not None:
                self.record.peer(body, now_ns())
            elif len(self._unrecorded) < PEER_WINDOW:  # before this side's set-up is done
                self._unrecorded.append((body, now_ns()))
            self.peer_heard = time.monotonic()
            if len(self.peer_states) < PEER_WINDOW:
                self.peer_states.setdefault(m.tick, m)
            self.peer_cond.notify_all()

    def _on_peer_alive(self, key: str, alive: bool) -> None:
        with self.peer_cond:
            self.peer_alive = alive
            self.peer_departures += not alive
            self.peer_cond.notify_all()
        if not alive and self.gate.bound is not None:
            self.log(f"the {self.peer_role} agent's liveliness is gone")

    claimant, claimed = "arm", "base"  # the base is claimed by its arm (PairGate)

    def _holding(self) -> set:
        """Held while a session runs (a second claimant waits)."""
        bound = self.gate.bound
        return {bound} if bound is not None and self._in_session else set()

    def _claimed(self) -> None:
        self._in_session = True

    def _joined(self, epoch: int) -> None:
        claim = self.gate.claim
        self.session_info = {
            "epoch": epoch, "arm": claim["arm"], "base": list(self.a.plant.read()),
            "start_ns": claim["start_ns"],
        }  # fmt: skip

    # ------------------------------------------------------------ sessions
    def _wait_claim(self) -> bool:
        """Hold zero velocity until the pair has agreed on a session (True)."""
        self.a.zero()
        with self.peer_cond:  # before a bind can happen: the peer starts at once after it
            self.peer_states.clear()
            self._unrecorded.clear()
            self.peer_heard = -float("inf")
        if self.stats.sessions == 0 and self._prepared is None:
            self._prepare()
        if self.o.role == "base":
            self.gate.ready = True  # it answers challenges from now on
            return super()._wait_claim()
        while not self.stop_event.is_set():
            if self.peer_alive:
                try:
                    got = pair_with(self.bus, self.keys, self.o.description, self.a.plant.read(),
                                    self._start_delay)  # fmt: skip
                except PairingRefusedError as exc:
                    self.log(f"error: the base refused the session: {exc}")
                    self.exit_code = 2
                    self._stop("refused by the base")
                    return False
                if got is not None and self._bound(*got):
                    return True
            self.stop_event.wait(PAIR_RETRY)
        return False

    def _prepare(self) -> None:
        """Set up the first session before the handshake (a plan, the cameras): under the
        wall clock the agreed start is then a second away, not a set-up away."""
        t0 = time.perf_counter()
        self._prepared = self.make_session(None)
        self.setup_s = time.perf_counter() - t0

    def _start_delay(self, base_pose, base_setup_s: float) -> float | None:
        """The arm: seconds from its claim to the wall clock's start (None: lockstep) —
        a second, and twice the longer set-up when the pair must re-plan from where it
        stands (both set up again after the handshake)."""
        if self.o.clock != "wall":
            return None
        start = (list(self.a.plant.read()), list(base_pose))
        if self._prepared is not None and not self.replans(start):
            return START_DELAY
        return START_DELAY + 2.0 * max(self.setup_s, base_setup_s)

    def _bound(self, epoch: int, reply: dict, clock) -> bool:
        """The arm: the base answered; under the wall clock the clocks must agree."""
        base = reply.get("base")
        if not (isinstance(base, list) and len(base) == 3):
            self.bus.set_epoch(0)
            return False
        clocks = {"base": clock} if clock is not None else {}
        why = skew_refusal(clocks, self.o.clock)
        if why is not None:
            self.log(f"error: {why.replace('coordinator', 'arm')}")
            self.bus.set_epoch(0)
            self.exit_code = 2
            self._stop("clocks apart")
            return False
        with self._lock:
            self.gate.bound = epoch
            self.stats.sessions += 1
            self._in_session = True
        self.session_info = {"epoch": epoch, "arm": [float(x) for x in self.a.plant.read()],
                             "base": [float(x) for x in base], "start_ns": reply["start_ns"],
                             "clock": {"offset_s": clock[0], "round_trip_s": clock[1]}
                             if clock else None}  # fmt: skip
        return True

    def run(self) -> int:
        self.log(f"ready: zero velocity until the {self.peer_role} agent of pair "
                 f"{self.o.pair} agrees on a session")  # fmt: skip
        try:
            while not self.stop_event.is_set():
                if not self._wait_claim():
                    break
                with frozen_setup():
                    outcome = self._session()
                if outcome["completed"]:
                    self._stop("the run is complete")
                elif self.once:
                    self.exit_code = self.exit_code or 1
                    self._stop(outcome["reason"])
                else:
                    self.log(f"{outcome['reason']}: holding zero velocity until a fresh "
                             "handshake")  # fmt: skip
        finally:
            self.a.zero()
        st = self.stats
        self.log(
            f"stopped ({self.exit_reason or 'shutdown'}): {st.ticks} ticks, sent {st.sent}, "
            f"received {st.received}, watchdog trips {st.watchdog_trips}"
        )
        return self.exit_code

    def _session(self) -> dict:
        """One session, recorded; returns its outcome."""
        info = self.session_info
        epoch = info["epoch"]
        self._in_session = True
        with self.peer_cond:
            self._departures_at_start = self.peer_departures
        start = (info["arm"], info["base"])
        prepared, self._prepared = self._prepared, None
        if prepared is not None and not self.replans(start):
            self.policy, meta = prepared
        else:
            if prepared is not None:
                getattr(prepared[0], "close", lambda: None)()
            t0 = time.perf_counter()
            self.policy, meta = self.make_session(start)
            self.setup_s = time.perf_counter() - t0
        self.n = meta["n_steps"]
        self.peer_nq = meta["nq"] if self.peer_role == "arm" else meta["nu"]
        self._moving = False
        from common.core.watchdog import Watchdog

        self.watchdog = Watchdog(self.o.watchdog)
        if self.record_root is not None:
            from common.io.agent_record import SessionRecord

            self.record = SessionRecord(self.record_root, epoch, {
                **meta, "role": self.o.role, "pair": self.o.pair, "clock": self.o.clock,
                "description": self.o.description, "start": info,
                "started_ns": now_ns()}, self.log)  # fmt: skip
            with self.peer_cond:
                for body, t in self._unrecorded:
                    self.record.peer(body, t)
                self._unrecorded.clear()
        self.log(f"session {epoch:016x} with the {self.peer_role} agent: {self.n} ticks, "
                 f"{self.o.clock} clock")  # fmt: skip
        try:
            k, reason = self._lockstep_pair() if self.o.clock == "sim" else self._wall_pair()
        finally:
            getattr(self.policy, "close", lambda: None)()
            self.a.zero()
        completed = reason is None
        outcome = {"completed": completed, "reason": reason or "complete", "ticks": k,
                   "ended_ns": now_ns(), "stats": self.stats_dict()}  # fmt: skip
        if self.record is not None:
            self.record.close(outcome)
            self.record = None
        with self._lock:  # no claim binds between these: the base holds the pair until now
            self.gate.end(epoch)  # never again: a rejoin is a fresh handshake
            self.bus.set_epoch(0)
            self._in_session = False
        return outcome

    def _lost(self, k: int, silent_since: float, timeout: float | None = None) -> str | None:
        """Why the session with the peer is over at tick ``k`` (None: it is not);
        ``timeout``: the silence that ends it (default ``--peer-timeout``)."""
        if self.stop_event.is_set():
            return self.exit_reason or "stopped"
        if not self.peer_alive or self.peer_departures != self._departures_at_start:
            return f"the {self.peer_role} agent left at tick {k}"
        limit = self.peer_timeout if timeout is None else timeout
        limit = limit if self.peer_heard > -float("inf") else STARTUP
        if time.monotonic() - silent_since > limit:
            return f"the {self.peer_role} agent was silent for {limit:g} s at tick {k}"
        return None

    def _await_peer(self, k: int, timeout: float | None = None) -> str | None:
        """Lockstep: wait for the peer's state of tick ``k`` (re-sending this one's),
        zero velocity once it has been silent for the watchdog; None when it came, else
        why the session is over."""
        start = time.monotonic()
        last_send = start
        with self.peer_cond:
            while k not in self.peer_states:
                now = time.monotonic()
                silent_since = max(self.peer_heard, start)
                why = self._lost(k, silent_since, timeout)
                if why is not None:
                    return why
                if not self.watchdog.fresh(now):  # counted and said; no zero commanded:
                    # under the sim clock no tick runs while it waits — the robot is still —
                    # and a zero would reset its driver's ramp (the acceleration limit), so
                    # the run would no longer be the one the pair computes
                    self._say_silent(k)
                if now - last_send >= self.o.retransmit:
                    self.peer_cond.release()
                    try:
                        self._send_state(k, again=True)
                        with self._lock:
                            self.stats.retransmits += 1
                    finally:
                        self.peer_cond.acquire()
                    last_send = now
                self.peer_cond.wait(self.o.retransmit)
            for t in [t for t in self.peer_states if t < k]:
                del self.peer_states[t]
        self.watchdog.feed(time.monotonic())
        return None

    def _say_silent(self, k: int) -> None:
        with self._lock:
            first = self.watchdog.trips > self.stats.watchdog_trips
            self.stats.watchdog_trips = self.watchdog.trips
        if first:
            self.log(f"the {self.peer_role} agent is silent at tick {k}: the robot waits, "
                     "stopped")  # fmt: skip

    def _lockstep_pair(self) -> tuple[int, str | None]:
        k, dt = 0, self.o.dt
        self._last_state = None
        self.watchdog.feed(time.monotonic())
        self._send_state(k)
        while k < self.n:
            if self.stop_event.is_set():
                return k, self.exit_reason or "stopped"
            why = self._await_peer(k)
            if why is not None:
                return k, why
            t_peer = time.monotonic()  # judged when the peer's state came, not after the
            # policy's own wait (a freeze within it is no silence of the peer's)
            self._apply(self.policy.lockstep(k, None, dt), t_peer)
            k = self._tick(k)
        # the peer's last state: then it has had all of this one's (bounded: a peer that
        # left after its last tick does not make this run incomplete)
        self._await_peer(k, min(self.peer_timeout, 2.0))
        return k, None

    def _wall_pair(self) -> tuple[int, str | None]:
        """Real time from the agreed start, on this host's clock."""
        dt = self.o.dt
        start_ns = self.session_info["start_ns"]
        t0 = time.monotonic() + (start_ns - now_ns()) * 1e-9
        self.policy.k0, self.policy.t0 = 0, start_ns * 1e-9
        if self.o.realtime and not self._realtime:
            from common.core.realtime import make_realtime

            self._realtime = True
            self.log(f"realtime: {make_realtime()}")
        if self.stop_event.wait(max(0.0, t0 - time.monotonic())):
            return 0, self.exit_reason or "stopped"
        k = 0
        self.watchdog.feed(time.monotonic())
        self._send_state(k)
        while k < self.n:
            k, target = self._drop_late(k, t0 + (k + 1) * dt, [])
            if k >= self.n:
                break
            if self.stop_event.wait(max(0.0, target - time.monotonic())):
                return k, self.exit_reason or "stopped"
            jitter = time.monotonic() - target
            if jitter > dt:
                with self._lock:
                    self.stats.missed_deadlines += 1
            with self.peer_cond:
                heard = self.peer_heard
                why = self._lost(k, max(heard, t0))
            if why is not None:
                return k, why
            if heard > -float("inf"):
                self.watchdog.feed(heard)  # stale once the peer is silent
            self._apply(self.policy.wall([], now_ns() * 1e-9, k))
            k = self._tick(k, jitter)
        return k, None
