"""``rendezvous bench``: performance measured as ratios against a baseline run in the
same process (never as timed assertions in tests)."""

from __future__ import annotations

import json
import time

from common.errors import ConfigError

__all__ = ["bench_plan", "run"]


def _best(fn, repeat: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def bench_plan(sc, repeat: int = 5) -> dict:
    """Time the scenario's redundancy planning with FD and exact gradients."""
    from common.arm.objectives import make_objective
    from common.factory import arm_from_scenario, plan_from_scenario

    arm = arm_from_scenario(sc)
    o = sc.objective
    results = {}
    for grad in ("finite-difference", "exact"):
        obj = make_objective(o.kind, gradient=grad, fd_step=o.fd_step)
        plan_from_scenario(sc, arm, obj, "redundancy", "fixed")  # warm-up
        t, res = _best(
            lambda obj=obj: plan_from_scenario(sc, arm, obj, "redundancy", "fixed"), repeat
        )
        results[grad] = {
            "seconds": t,
            "iterations": res.iterations,
            "us_per_iteration": 1e6 * t / max(res.iterations, 1),
            "H": res.H,
        }
    fd, ex = results["finite-difference"], results["exact"]
    return {
        "benchmark": "plan",
        "scenario": sc.source,
        "repeat": repeat,
        "baseline": "finite-difference",
        "finite_difference": fd,
        "exact": ex,
        "speedup": fd["seconds"] / ex["seconds"],
        "target_seconds": 0.020,
    }


def run(args) -> int:
    from coordinator.cli import _scenario

    if args.repeat < 1:
        raise ConfigError("--repeat must be >= 1")
    sc = _scenario(args)
    if args.target == "plan":
        out = bench_plan(sc, args.repeat)
        if args.json:
            print(json.dumps(out))
            return 0
        fd, ex = out["finite_difference"], out["exact"]
        print(
            f"redundancy planning, {sc.source}, {ex['iterations']} iterations, "
            f"best of {args.repeat}"
        )
        print(f"{'gradient':<20} {'total':>10} {'per iteration':>15} {'H':>10}")
        for name, r in (("finite-difference", fd), ("exact", ex)):
            print(
                f"{name:<20} {r['seconds'] * 1e3:>8.1f} ms {r['us_per_iteration']:>12.1f} µs "
                f"{r['H']:>10.6f}"
            )
        print(f"speed-up exact / finite-difference: {out['speedup']:.2f}x")
        print(
            f"target: {out['target_seconds'] * 1e3:.0f} ms with the exact gradient "
            f"({'met' if ex['seconds'] <= out['target_seconds'] else 'not met'})"
        )
        return 0
    raise ConfigError(f"unknown benchmark {args.target!r}")
