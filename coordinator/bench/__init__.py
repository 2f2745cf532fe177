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
