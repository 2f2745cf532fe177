"""The wall clock's control threads at a real-time priority, where the OS allows it
(``--realtime`` of ``rendezvous run`` and ``rendezvous agent``).

At 1 kHz on a machine whose cores the three processes and their transport threads
share, a tick's deadline is missed not by the work of the tick but by the thread not
being scheduled in time (a woken thread waits behind others for its core) and by the
garbage collector's full passes over everything the set-up imported. Here the calling
thread — only it: the transport's threads keep their normal priority — is put under
``SCHED_FIFO`` (Linux: root, or ``CAP_SYS_NICE``, or a ``rtprio`` limit), and the objects
alive after the set-up are frozen out of the collector's passes (``gc.freeze``). (A
shorter GIL switch interval was tried: at 0.1 ms the GIL's hand-offs between the control
thread and the transport's callbacks cost more than they save — 1.1 % missed, p99 1.2 ms.)
"""

from __future__ import annotations

import contextlib
import gc
import os

__all__ = [
    "DEFAULT_PRIORITY",
    "fifo_thread",
    "frozen_setup",
    "make_realtime",
    "normal_priority",
    "slow_line",
]

DEFAULT_PRIORITY = 10
"""SCHED_FIFO priority (1–99): above every normal thread, below the kernel's own."""


def make_realtime(priority: int = DEFAULT_PRIORITY) -> str:
    """Put the calling thread at real-time ``priority`` and freeze the set-up's objects
    out of the collector; returns what was applied, for the log (a refusal by the OS is
    said, not raised: the run goes on at normal priority)."""
    gc.collect()
    gc.freeze()
    why = fifo_thread(priority)
    if why is not None:
        return f"normal priority ({why}); garbage collector frozen"
    return f"SCHED_FIFO priority {priority} for the control thread; garbage collector frozen"


@contextlib.contextmanager
def frozen_setup():
    """A session's ticks with the objects alive before them (the imports, the set-up)
    frozen out of the garbage collector's passes, every clock and priority alike: the
    passes a tick's allocations trigger then look at what the ticks made, not at the whole
    heap (the collector's work was ≈ 6 % of a lockstep process's CPU). Unfrozen when the
    session ends, so that what it leaves behind is collected as usual."""
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def fifo_thread(priority: int) -> str | None:
    """Put the calling thread alone under ``SCHED_FIFO`` at ``priority``; None, or why
    the OS refused (the thread then stays as it was)."""
    if not hasattr(os, "sched_setscheduler"):
        return "no SCHED_FIFO on this OS"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        return f"SCHED_FIFO refused: {why}; run as root, or grant CAP_SYS_NICE or an rtprio limit"
    return None


def normal_priority() -> None:
    """Put the calling thread back at normal priority (``SCHED_OTHER``): a thread
    started by a real-time one inherits its ``SCHED_FIFO``, which work longer than a tick
    (a camera's frame) must not have. Nothing to do where the OS has no such policy."""
    if hasattr(os, "sched_setscheduler") and os.sched_getscheduler(0) != os.SCHED_OTHER:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


SLOW_FRACTION = 0.01  # late ticks (missed or dropped) beyond which a process says it is slow
SLOW_AFTER_S = 1.0  # judged after this much of the run


def slow_line(
    dt: float, ticks: int, missed: int, dropped: int, realtime: bool = False
) -> str | None:
    """The one line a wall-clock process says when it does not keep its rate: more than
    1 % of its ``ticks`` so far late (``missed`` their deadline, or ``dropped``: their
    time had passed, skipped rather than caught up in a burst), after the first second;
    else None. ``realtime``: the thread runs under ``--realtime`` already."""
    late = missed + dropped
    if ticks * dt < SLOW_AFTER_S or late <= SLOW_FRACTION * ticks:
        return None
    helps = "fewer busy processes" if realtime else "--realtime, fewer busy processes"
    return (
        f"this machine does not keep {1 / dt:g} Hz: {late} of {ticks} ticks late ({missed} "
        f"missed their deadline, {dropped} dropped, not caught up); {helps} or a lower rate "
        "(sim.dt) would help"
    )
