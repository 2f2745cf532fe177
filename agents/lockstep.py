"""The agent's lockstep session (``--clock sim``), a part of :class:`~agents.runtime.Agent`.

The agent publishes its state for tick k, waits for the coordinator's command for tick k,
applies it for one ``dt`` and publishes tick k + 1. While it waits it re-publishes its
state every ``retransmit`` seconds (a lost state or command cannot stall the pair).

Where the policy computes its values from the command alone (``inline``: the
coordinator's plain and faulted-link policies, not the decentralized ones, which wait
for their peer's message of the tick), the command of the awaited tick is applied, the
plant stepped and the next state published inside the transport's callback: no hand-off
to the control thread, whose wake-up on a busy 2-core machine was a large part of a
tick's round trip. Everything else — a stop, a shutdown, a duplicate, a command for
another tick, the retransmissions and the watchdog — stays with the control thread. The
same computation runs in the same order either way, so the trajectory is bit for bit the
same (tests/test_distributed.py).
"""

from __future__ import annotations

import queue
import threading
import time


class LockstepSession:
    """The lockstep loop and its in-callback step; mixed into the agent, whose
    ``_apply``, ``_tick``, ``_send_state`` and ``_ends_session`` it calls."""

    def _init_lockstep(self) -> None:
        self._step_lock = threading.Lock()  # the tick awaited, its step, its state sent
        self._k = 0
        self._inline = False  # a lockstep session with an inline policy is running
        self._last_send = 0.0

    def _inline_step(self, cmd) -> bool:
        """The transport's callback: step here when ``cmd`` is the awaited tick's run
        command of an inline session (True), else leave it to the control thread."""
        if not self._inline or cmd.mode != "run":
            return False
        with self._step_lock:  # told to stop (a signal, a shutdown): nothing moves here
            if not self._inline or cmd.tick != self._k or self.stop_event.is_set():
                return False
            self._step(cmd)
        return True

    def _step(self, cmd) -> None:
        """Apply the command of tick ``self._k`` and publish the next state (under
        ``_step_lock``)."""
        t_cmd = time.monotonic()
        self.watchdog.feed(t_cmd)  # accepted and applied
        self._apply(self.policy.lockstep(self._k, cmd, self.o.dt), t_cmd)
        self._k = self._tick(self._k)
        self._last_send = time.monotonic()

    def _lockstep(self) -> None:
        with self._step_lock:  # inline from before state 0 leaves: its answer is stepped here
            self._k = 0
            self._inline = bool(getattr(self.policy, "inline", False))
            self._last_state = None  # a new session's tick 0 is not the last one's
            self.watchdog.feed(time.monotonic())
            self._send_state(0)
            self._last_send = time.monotonic()
        try:
            while not self.stop_event.is_set():
                try:
                    cmd = self.inbox.get(timeout=self.o.retransmit)
                except queue.Empty:
                    self._quiet(time.monotonic())
                    continue
                if self._ends_session(cmd):
                    return
                with self._step_lock:
                    self._handle(cmd)
        finally:
            with self._step_lock:
                self._inline = False

    def _quiet(self, now: float) -> None:
        """Nothing came for ``retransmit`` seconds: say the state again; the watchdog."""
        with self._step_lock:
            if now - self._last_send >= self.o.retransmit:
                self._send_state(self._k, again=True)
                self._last_send = now
                with self._lock:
                    self.stats.retransmits += 1
            if not self.watchdog.fresh(now):
                self.a.zero()
                with self._lock:
                    self.stats.watchdog_trips = self.watchdog.trips

    def _handle(self, cmd) -> None:
        """A command the control thread took (under ``_step_lock``)."""
        k = self._k
        if cmd.mode == "stop":
            self.watchdog.feed(time.monotonic())
            self.a.zero()
            self._send_state(k)
        elif cmd.tick == k:
            self._step(cmd)
        else:  # a duplicate or a command for another tick: do not act on it
            with self._lock:
                self.stats.stale += 1
            if cmd.tick < k:
                self._send_state(k, again=True)  # the coordinator may have missed it
                self._last_send = time.monotonic()
