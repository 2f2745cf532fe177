"""The benchmarks: each prints ratios against a baseline run in the same process."""

import time


def best_of(fn, repeat: int) -> tuple[float, object]:
    """``(the fastest of repeat calls of fn, in seconds, the last call's result)``."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def late_ticks(stats: dict | None) -> int:
    """The ticks of a wall-clock process (its transport statistics) that missed their
    deadline: started more than a period late (``missed_deadlines``) or, their time
    passed, dropped rather than run (``dropped_late_ticks``)."""
    s = stats or {}
    return (s.get("missed_deadlines") or 0) + (s.get("dropped_late_ticks") or 0)
