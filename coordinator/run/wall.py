"""The coordinator's wall-clock loop (``--clock wall``), a part of
:class:`~coordinator.run.central.Coordinator`.

Every ``dt`` of real time the newest states in, both commands out. A tick that starts
more than a period late misses its deadline (counted once per tick). When the process
falls further behind (a stall, a machine that cannot keep the rate), the ticks whose
time has passed are not run in a burst to catch up — a burst of commands computed from
the same states, whose cost on a loaded machine made the debt grow: their rows are
recorded (the newest states, the command in force) and counted as dropped, and the next
tick runs on time. When more than 1 % of the ticks so far were late, the coordinator
says so once, with the rate and what to do about it.
"""

from __future__ import annotations

import time

import numpy as np

from common.control.controllers import Command
from common.core.realtime import slow_line
from common.sim.recorder import Recorder


class WallLoop:
    """The wall-clock loop; mixed into the coordinator."""

    def _stale(self, i: int, now: float) -> tuple[list, str | None]:
        """Wall clock: the robots whose newest state is older than ``STALE_PERIODS``
        periods (their gaps recorded), and a failure message when one has been silent
        longer than ``--tick-timeout``."""
        stale = []
        for role, robot in self.robots.items():
            age = now - robot.t_recv
            if age > self.STALE_PERIODS * self.st.controller.dt:
                stale.append(role)
                if role not in self.open_gaps:
                    self.open_gaps[role] = {"agent": role, "from_tick": i, "ticks": 0}
                    self.gaps.append(self.open_gaps[role])
                self.open_gaps[role]["ticks"] += 1
                if age > self.o.tick_timeout:
                    return stale, (
                        f"no state from the {role} agent for {age:.1f} s (tick {i}; "
                        f"--tick-timeout {self.o.tick_timeout:g} s)"
                    )
            else:
                self.open_gaps.pop(role, None)
        return stale, None

    def _tick_wall(self, i: int, t0: float) -> int:
        """Sleep until tick ``i`` is due and return it; more than a period late, the
        ticks whose time has passed are skipped: returns the first one still due."""
        dt = self.st.controller.dt
        late = time.monotonic() - (t0 + i * dt)
        if late > dt:
            skip = int(late // dt)
            self.dropped += skip
            i += skip
        target = t0 + i * dt
        while (remaining := target - time.monotonic()) > 0:
            time.sleep(remaining)
        jit = time.monotonic() - target
        self.jitter.append(jit)
        if jit > dt:
            self.missed += 1
        return i

    def _say_slow(self, i: int) -> None:
        """Once a run: the machine does not keep the rate."""
        if not self.slow_said:
            line = slow_line(self.st.controller.dt, i, self.missed, self.dropped, self.o.realtime)
            if line is not None:
                self.slow_said = True
                self.log(line)

    def _hold_rows(self, rec: Recorder, start: int, stop: int, held) -> None:
        """The rows of the dropped ticks ``start … stop − 1``: the newest states, what
        the robots say they apply, the command in force (``held``; decentralized: theirs)."""
        with self.cond:
            a, b = self.robots["arm"].latest, self.robots["base"].latest
        q = np.array(a.q)
        for j in range(start, min(stop, rec.n + 1)):
            ts = rec.state(j, q, b.pose)
            if j > 0:
                rec.applied(j - 1, np.array(a.qdot), b.u)
            if j < rec.n:
                cmd = held if self.central else Command(np.array(a.qdot), b.u, b.phase)
                rec.command(j, cmd, ts)

    def run_wall(self, rec: Recorder) -> dict | None:
        """Real time at 1/dt: the newest states in, both commands out, every tick. With
        faults, every state received passes its faulted link and the estimator (in real
        time, from its send timestamp) before the controller sees it. A robot whose
        newest state is stale gets the other one commanded to zero until it speaks
        again (centralized); the gap is recorded, and a silence longer than
        ``--tick-timeout`` fails the run."""
        n = rec.n
        self.running = True
        failed = self._wait_first_states(rec)
        if failed is not None:
            return failed
        if self.o.realtime:
            from common.core.realtime import make_realtime

            self.log(f"realtime: {make_realtime()}")
        t0 = time.monotonic()
        zero = Command(np.zeros(self.nq), self.st.base.zero())
        held = zero  # the command in force (the robots apply it until the next one)
        i = 0
        while i <= n:
            due = self._tick_wall(i, t0)
            if due > i:
                self._hold_rows(rec, i, due, held)
                if due > n:
                    break
                i = due
            self.tick = i
            with self.cond:
                if self.lost is not None:
                    return self._fail(rec, f"the {self.lost} agent disappeared at tick {i}")
                stale, silent = self._stale(i, time.monotonic())
                if silent is not None:
                    self.lost = stale[0]
                    return self._fail(rec, silent)
                a, b = self.robots["arm"].latest, self.robots["base"].latest
                fresh = {}
                for role, robot in self.robots.items():
                    fresh[role] = sorted(robot.states.values(), key=lambda m: m.seq)
                    robot.states.clear()
            q = np.array(a.q)
            ts = rec.state(i, q, b.pose)
            if i > 0:  # what the robots say they apply now: the last tick's commands
                rec.applied(i - 1, np.array(a.qdot), b.u)
            if i == n:
                break
            self._say_slow(i)
            if not self.central:  # decentralized: record what the robots do, keep ticking
                rec.command(i, Command(np.array(a.qdot), b.u, b.phase), ts)
                self._send("arm", i, None, "tick")
                self._send("base", i, None, "tick")
                i += 1
                continue
            if self.plain:
                cmd = zero if stale else self.st.controller.step(i, q, b.pose, ts)
            else:
                for m in fresh["arm"]:
                    self.unit.hear("arm", m.tick, np.array(m.q), m.stamp * 1e-9)
                for m in fresh["base"]:
                    self.unit.hear("base", m.tick, m.pose, m.stamp * 1e-9)
                cmd = self.unit.step(i, time.time())
                cmd = zero if stale else cmd
            rec.command(i, cmd, ts)
            held = cmd
            self._send("arm", i, cmd)
            self._send("base", i, cmd)
            i += 1
        self._finish(rec)
        return None
