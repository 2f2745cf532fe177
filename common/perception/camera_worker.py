"""The base's cameras off the control loop (the wall clock).

Under the sim clock a frame is rendered and detected inside its tick (the run waits for
it). Under the wall clock a frame costs 30–40 ms here — more than a 100 Hz tick — so
the base agent hands its frames to :class:`CameraWorker`: a **process** of its own that
builds the sensor, renders, detects and sends back what it saw; a thread of the agent
offers each fix to the view (:class:`~common.perception.camera_view.CameraEEView`,
under its lock). The control thread never waits for a frame: it submits the newest state
it has, and a frame still waiting when the next is due is replaced by it (counted as
dropped), so the estimate is always built on the latest picture the cameras could take.

A process, not a thread: a camera thread shares the interpreter's lock with the
control thread, and when the machine is loaded the OS may preempt it while it holds
the lock — the real-time control thread then waits for a normal-priority thread (seen:
2 missed deadlines in a 30 s run beside the test suite). The worker runs at normal
priority even when the control thread is real-time (a frame longer than a tick must not
starve the other processes of a core).
"""

from __future__ import annotations

import multiprocessing
import signal
import threading
import time

import numpy as np

from common.core.errors import RendezvousError

__all__ = ["CameraWorker"]


class _Offers:
    """The view the sensor sees in the worker process: what it offers is kept to be sent
    back; every other attribute is the real view's (``near``, ``dt``, … — and, for a
    report, the parent's counts)."""

    def __init__(self, view):
        self._view, self.made = view, []

    def offer(self, t_capture, det, rng) -> None:
        self.made.append((t_capture, det, rng))

    def __getattr__(self, name):
        return getattr(self._view, name)


def _serve(conn, setup, sensing: str, dt: float, n_ticks: int) -> None:
    """The worker process: build the sensor, say which ticks are due, then render and
    detect each frame asked for until told to stop (or the agent is gone)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the agent decides when this ends
    from common.core.realtime import normal_priority

    normal_priority()
    try:
        from common.perception.sensing import sensing_mode

        built = sensing_mode(sensing).base_sensor(setup, dt)
        if built is None:
            raise RendezvousError(f"sensing mode {sensing!r} builds no sensor for the base")
        sensor, view = built
        due = [j for j in range(n_ticks + 1) if sensor.due(j)]
    except Exception as exc:  # said to the agent, which says it in one line
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("ready", due))
    try:
        while True:
            msg = conn.recv()
            if msg[0] == "frame":
                _, tick, t, q, pose, truth_p, truth_a = msg
                offers = _Offers(view)
                n_frames, n_shots = len(sensor.frames), len(getattr(sensor, "shots", ()))
                sensor.capture(tick, t, q, pose, truth_p, truth_a, offers)
                shots = list(getattr(sensor, "shots", ())[n_shots:])
                conn.send(("done", sensor.frames[n_frames:], offers.made, shots))
            elif msg[0] == "report":
                offers = _Offers(view)
                offers.counts = msg[1]
                conn.send(("report", sensor.report(offers)))
            else:
                return
    except (EOFError, OSError, BrokenPipeError):
        return  # the agent is gone


class CameraWorker:
    """A sensing mode's sensor (``due``/``capture``/``report``/``frames``, as
    :meth:`~common.perception.sensing.SensingMode.base_sensor` gives) run in a process of
    its own, with the view it feeds here.

    Args:
        setup: the camera set-up (:class:`~common.perception.camera_view.CameraSetup`);
            ``sensing``: the mode's name; ``dt``: the tick (s);
        n_ticks: the run's ticks (which of them are due is asked once).
        view: the view the fixes go to (in this process).
        startup: how long the sensor's set-up may take (s) before it is an error.
        realtime: the agent's control thread is real-time (``--realtime``).
    """

    def __init__(self, setup, sensing: str, dt: float, n_ticks: int, view, startup: float = 120.0,
                 realtime: bool = False):  # fmt: skip
        self.view, self.latency = view, float(setup.cam.latency)
        self.realtime = realtime
        self.frames: list = []  # as the sensor recorded them, mirrored here
        self.shots: list = []
        self.frames_dropped = 0  # superseded by a newer frame before the worker took it
        self.delays: list[float] = []  # submitted → fix offered here (s), every frame
        self._cond = threading.Condition()
        self._send_lock = threading.Lock()
        self._busy = None  # the frame being processed: its submit time
        self._waiting = None  # the newest frame submitted meanwhile
        self._report = None
        self._closed = False
        ctx = multiprocessing.get_context("spawn")  # no fork of a process with threads
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(
            target=_serve,
            args=(child, setup, sensing, dt, n_ticks),  # the camera set-up, pickled
            name="rendezvous-camera",
            daemon=True,
        )
        self._proc.start()
        child.close()
        if not self._conn.poll(startup):
            self.close()
            raise RendezvousError(f"the cameras were not ready within {startup:g} s")
        try:
            kind, value = self._conn.recv()
        except EOFError:
            self.close()
            raise RendezvousError("the cameras' process ended while starting") from None
        if kind == "error":
            self.close()
            raise RendezvousError(f"the cameras could not start: {value}")
        self._due = frozenset(value)
        self._reader = threading.Thread(target=self._read, name="camera-fixes", daemon=True)
        self._reader.start()

    def due(self, tick: int) -> bool:
        return tick in self._due

    def submit(self, tick: int, t: float, q, pose, truth_p, truth_a) -> None:
        """A frame at tick ``tick`` (time ``t``) of the arm at ``q`` (its end effector
        truly at ``truth_p``, ``truth_a``), the base at ``pose``; a frame still waiting is
        replaced by this one."""
        job = ("frame", tick, t, np.array(q, float), np.array(pose, float),
               np.array(truth_p, float), np.array(truth_a, float))  # fmt: skip
        with self._cond:
            if self._closed:
                return
            if self._busy is not None:  # the worker is at a frame: this one waits
                self.frames_dropped += self._waiting is not None
                self._waiting = (job, time.perf_counter())
                return
            self._busy = time.perf_counter()
        self._send(job)

    def _send(self, msg) -> None:
        try:
            with self._send_lock:
                self._conn.send(msg)
        except (OSError, ValueError):  # the worker is gone: no more frames
            with self._cond:
                self._closed = True
                self._cond.notify_all()

    def idle(self) -> bool:
        """No frame waiting or being processed (for tests and the end of a run)."""
        with self._cond:
            return self._busy is None and self._waiting is None

    def _read(self) -> None:
        """The worker's replies: each frame's fixes offered to the view, the next
        waiting frame sent; a report handed to whoever asked. Under ``--realtime`` this
        thread is real-time too, just below the control thread: it holds the interpreter's
        lock for moments, and preempted there by the machine's other work it would hold
        the control thread up (seen: 3 ticks dropped beside the test suite)."""
        if self.realtime:
            from common.core.realtime import DEFAULT_PRIORITY, fifo_thread

            fifo_thread(DEFAULT_PRIORITY - 1)  # a refusal: the thread stays as it is
        while True:
            try:
                msg = self._conn.recv()
            except (EOFError, OSError):
                break
            if msg[0] == "report":
                with self._cond:
                    self._report = msg[1]
                    self._cond.notify_all()
                continue
            _, frames, offers, shots = msg
            for t, det, rng in offers:
                self.view.offer(t, det, rng)
            nxt = None
            with self._cond:
                self.frames.extend(frames)
                self.shots.extend(shots)
                self.delays.append(time.perf_counter() - self._busy)
                self._busy = None
                if self._waiting is not None and not self._closed:
                    (nxt, self._busy), self._waiting = self._waiting, None
                self._cond.notify_all()
            if nxt is not None:
                self._send(nxt)
        with self._cond:
            self._closed, self._busy, self._waiting = True, None, None
            self._cond.notify_all()

    def report(self, view) -> dict:
        """The sensor's report (asked of the worker, with the view's counts), with what
        the worker adds: frames dropped, the delay from a frame's submission to its fix,
        and how many came later than ``camera.latency``."""
        from common.core.stats import percentiles

        with self._cond:
            alive = not self._closed
            self._report = None if alive else self._report
        if alive:
            self._send(("report", dict(view.counts)))
            with self._cond:
                self._cond.wait_for(lambda: self._report is not None or self._closed, 30.0)
        with self._cond:
            out = dict(self._report or {"frames": len(self.frames)})
            out.update(view.counts)  # the view's counts as they are now
            delays, dropped = list(self.delays), self.frames_dropped
        out["frames_dropped"] = dropped
        out["fix_delay_ms"] = percentiles([1e3 * d for d in delays])
        out["late_fixes"] = sum(d > self.latency for d in delays)
        return out

    def close(self, timeout: float = 10.0) -> None:
        """Stop the worker: the frame in hand is finished first (its fix offered), the
        sensor's final report kept for :meth:`report`."""
        reader = getattr(self, "_reader", None)
        if reader is not None and self._proc.is_alive():
            end = time.monotonic() + timeout
            with self._cond:
                self._cond.wait_for(lambda: self._busy is None or self._closed, timeout)
            if not self._closed:
                self.report(self.view)  # kept in self._report
            self._send(("stop",))
            reader.join(max(0.0, end - time.monotonic()))
        with self._cond:
            self._closed = True
        self._proc.join(timeout)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout)
        self._conn.close()
