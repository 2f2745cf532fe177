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


def bench_simulate(repeat: int = 3) -> dict:
    """Wall time of the thesis's offline (18 s) and online (30 s) simulations."""
    import timeit

    from common.arm.task import task_state
    from common.factory import arm_from_scenario
    from common.scenario import load_scenario
    from common.sim import simulate

    arm = arm_from_scenario(load_scenario("thesis-offline"))
    n = 2000
    fk = min(timeit.repeat(lambda: task_state(arm, arm.q0), number=n, repeat=3)) / n
    out = {
        "benchmark": "simulate",
        "repeat": repeat,
        "baseline": "task_state (FK + Jacobian)",
        "baseline_us": fk * 1e6,
        "runs": {},
    }
    for name, scheme in (("thesis-offline", "offline"), ("thesis-online", "online")):
        sc = load_scenario(name)
        simulate(sc, scheme)  # warm-up
        t, res = _best(lambda sc=sc, scheme=scheme: simulate(sc, scheme), repeat)
        steps = res.summary["steps"]
        out["runs"][name] = {
            "scheme": scheme,
            "simulated_s": res.summary["t_final"],
            "wall_s": t,
            "steps": steps,
            "steps_per_s": steps / t,
            "real_time_factor": res.summary["t_final"] / t,
            "step_cost_ratio_to_baseline": (t / steps) / fk,
        }
    out["target"] = "thesis-online (30 s) in <= 0.3 s wall (>= 100x real time)"
    out["target_met"] = out["runs"]["thesis-online"]["wall_s"] <= 0.3
    return out


def _print_simulate(out: dict) -> None:
    print(
        f"simulation benchmark, best of {out['repeat']}; baseline: one FK + Jacobian "
        f"(task_state) = {out['baseline_us']:.1f} µs"
    )
    print(
        f"{'scenario':<16} {'simulated':>9} {'wall':>9} {'steps/s':>9} {'× real time':>12} "
        f"{'step / baseline':>16}"
    )
    for name, r in out["runs"].items():
        print(
            f"{name:<16} {r['simulated_s']:>7.1f} s {r['wall_s']:>7.3f} s {r['steps_per_s']:>9.0f} "
            f"{r['real_time_factor']:>11.0f}x {r['step_cost_ratio_to_baseline']:>15.1f}x"
        )
    print(f"target: {out['target']} ({'met' if out['target_met'] else 'not met'})")


def run(args) -> int:
    from coordinator.cli import _scenario

    if args.repeat < 1:
        raise ConfigError("--repeat must be >= 1")
    if args.target == "plan":
        sc = _scenario(args)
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
    if args.target == "simulate":
        out = bench_simulate(args.repeat)
        if args.json:
            print(json.dumps(out))
        else:
            _print_simulate(out)
        return 0
    raise ConfigError(f"unknown benchmark {args.target!r}")
