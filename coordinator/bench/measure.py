"""``rendezvous bench``: performance measured as ratios against a baseline run in the
same process (never as timed assertions in tests)."""

from __future__ import annotations

import json
import math
import time

from common.core.errors import ConfigError
from coordinator.bench import best_of as _best

__all__ = ["bench_plan", "run"]


def bench_plan(sc, repeat: int = 5) -> dict:
    """Time the scenario's redundancy planning: the thesis's forward differences (the
    baseline), the exact gradient on the numpy path, and the exact gradient in the
    compiled kernel, best of ``repeat`` each, in this process."""
    from common.arm.objectives import make_objective
    from common.assembly.factory import arm_from_scenario, plan_from_scenario

    arm = arm_from_scenario(sc)
    o = sc.objective
    results = {}
    variants = (
        ("finite_difference", "finite-difference", "numpy"),
        ("exact", "exact", "numpy"),
        ("exact_compiled", "exact", "compiled"),
    )
    for name, grad, kernel in variants:
        obj = make_objective(o.kind, gradient=grad, fd_step=o.fd_step)
        kw = {"kernel": kernel}
        try:
            res = plan_from_scenario(sc, arm, obj, "redundancy", "fixed", **kw)  # warm-up
        except ConfigError as exc:  # the compiled kernel cannot take this scenario
            results[name] = {"unavailable": str(exc)}
            continue
        t, res = _best(
            lambda obj=obj, kw=kw: plan_from_scenario(sc, arm, obj, "redundancy", "fixed", **kw),
            repeat,
        )
        results[name] = {
            "seconds": t,
            "iterations": res.iterations,
            "us_per_iteration": 1e6 * t / max(res.iterations, 1),
            "H": res.H,
            "kernel": res.info.get("kernel"),
        }
    fd = results["finite_difference"]
    for r in results.values():
        if "seconds" in r:
            r["speedup_vs_fd"] = fd["seconds"] / r["seconds"]
    best = min(r["seconds"] for r in results.values() if "seconds" in r)
    return {
        "benchmark": "plan",
        "scenario": sc.source,
        "repeat": repeat,
        "baseline": "finite_difference",
        **results,
        "speedup": fd["seconds"] / results["exact"]["seconds"],
        "target_seconds": 0.020,
        "target_met": best <= 0.020,
    }


def _row(scheme: str, res, wall_s: float, fk: float) -> dict:
    """One row of ``bench simulate``: the run's size, wall time, rate, real-time factor
    and the cost of a step against one FK + Jacobian (``fk`` seconds)."""
    steps = res.summary.steps
    return {
        "scheme": scheme,
        "simulated_s": res.summary.t_final,
        "wall_s": wall_s,
        "steps": steps,
        "steps_per_s": steps / wall_s,
        "real_time_factor": res.summary.t_final / wall_s,
        "step_cost_ratio_to_baseline": (wall_s / steps) / fk,
    }


def _compiled_rows(out: dict, fk: float, repeat: int) -> float:
    """The compiled kernel's rows of ``bench simulate``, each with the numpy path's time
    in the same process; returns the kernel's one-time load."""
    from common.assembly.run import simulate
    from common.compiled import fastsim
    from common.config.scenario import load_scenario

    load_s = fastsim.load()  # the one-time load (or compile), reported apart
    compiled_runs = {}
    for name, scheme, variant in (
        ("thesis-offline", "offline", "thesis"),
        ("thesis-online thesis", "online", "thesis"),
        ("thesis-online improved", "online", "improved"),
    ):
        sc = load_scenario(f"thesis-{scheme}")  # the default: compiled
        ref = load_scenario(f"thesis-{scheme}", overrides=["sim.compiled=false"])
        t, res = _best(lambda sc=sc, s=scheme, v=variant: simulate(sc, s, variant=v), repeat)
        numpy_t, _ = _best(lambda r=ref, s=scheme, v=variant: simulate(r, s, variant=v), repeat)
        compiled_runs[f"{name}, compiled"] = {
            **_row(scheme, res, t, fk),
            "numpy_wall_s": numpy_t,
            "speedup_vs_numpy": numpy_t / t,
        }
    out["runs"].update(compiled_runs)
    return load_s


def bench_simulate(repeat: int = 3) -> dict:
    """Wall time of the thesis's offline (18 s) and online (30 s) simulations."""
    import timeit

    from common.arm.task import task_state
    from common.assembly.factory import arm_from_scenario
    from common.assembly.run import simulate
    from common.config.scenario import load_scenario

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
        sc = load_scenario(name, overrides=["sim.compiled=false"])
        simulate(sc, scheme)  # warm-up
        t, res = _best(lambda sc=sc, scheme=scheme: simulate(sc, scheme), repeat)
        out["runs"][f"{name}, numpy path"] = _row(scheme, res, t, fk)
    out["compiled_load_s"] = _compiled_rows(out, fk, repeat)
    physics = load_scenario("thesis-online", overrides=['sim.plant="mujoco"'])
    simulate(physics, "online")  # warm-up
    t, res = _best(lambda: simulate(physics, "online"), repeat)
    kin = out["runs"]["thesis-online, numpy path"]  # the physics plant runs numpy
    out["runs"]["thesis-online, mujoco plant"] = {
        **_row("online", res, t, fk),
        "wall_ratio_to_kinematic": t / kin["wall_s"],
    }
    fast = [
        r
        for k, r in out["runs"].items()
        if k.startswith("thesis-online") and k.endswith("compiled")
    ]
    out["target"] = (
        "thesis-online (30 s) compiled in <= 30 ms wall (>= 1000x real time) and >= 8x the "
        "numpy path"
    )
    out["target_met"] = all(r["wall_s"] <= 0.03 and r["speedup_vs_numpy"] >= 8 for r in fast)
    return out


PLANT_RUNS = (
    ("offline, law 1 task-space", "offline", {"arm_law": "task-space"}),
    ("offline, law 2 z-nullspace", "offline", {"arm_law": "z-nullspace"}),
    ("offline, law 3 redundancy", "offline", {"arm_law": "redundancy"}),
    ("offline, law 4 joint-tracking", "offline", {"arm_law": "joint-tracking"}),
    ("online, thesis", "online", {"variant": "thesis"}),
    ("online, improved", "online", {"variant": "improved"}),
)


def bench_plants() -> dict:
    """The thesis's schemes on the kinematic plant (the baseline) and on the MuJoCo
    physics plant, side by side: final errors, rendezvous, time to rendezvous, peak
    torques against the iiwa's limits, wheel slip, and the wall time."""
    from common.assembly.run import simulate
    from common.config.scenario import load_scenario

    rows = []
    for label, scheme, kw in PLANT_RUNS:
        for plant in ("kinematic", "mujoco"):
            sc = load_scenario(f"thesis-{scheme}", overrides=[f'sim.plant="{plant}"'])
            t0 = time.perf_counter()
            s = simulate(sc, scheme, **kw).summary
            wall = time.perf_counter() - t0
            if scheme == "offline":
                xy, head = s.base.goal_error["xy"], s.base.goal_error["heading"]
            else:
                xy, head = s.rendezvous.xy_distance, s.rendezvous.heading_error
            ph = s.physics or {}
            rows.append(
                {
                    "run": label,
                    "plant": plant,
                    "z_error": s.arm.z_error,
                    "phi_error": s.arm.phi_error,
                    "xy": xy,
                    "heading": head,
                    "time_to_rendezvous": s.metrics.time_to_rendezvous,
                    "met": s.metrics.met,
                    "torque_ratio": ph.get("arm_torque_ratio_max"),
                    "slip": ph.get("wheel_slip_peak"),
                    "wall_s": wall,
                    "real_time_factor": s.t_final / wall,
                }
            )
    return {"benchmark": "plants", "baseline": "kinematic", "rows": rows}


def _print_plants(out: dict) -> None:
    print(
        "| run | plant | z error (m) | φ error (rad) | base xy (mm) | heading (rad) "
        "| time to rendezvous (s) | met | peak torque / limit | wheel slip (m/s) | × real time |"
    )
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | --- | ---: | ---: | ---: |")
    for r in out["rows"]:
        ttr = "—" if r["time_to_rendezvous"] is None else f"{r['time_to_rendezvous']:.2f}"
        tq = "—" if r["torque_ratio"] is None else f"{r['torque_ratio']:.2f}"
        slip = "—" if r["slip"] is None else f"{r['slip']:.3f}"
        print(
            f"| {r['run']} | {r['plant']} | {r['z_error']:.1e} | {r['phi_error']:.1e} | "
            f"{r['xy'] * 1e3:.2f} | {r['heading']:.1e} | {ttr} | {'yes' if r['met'] else 'NO'} | "
            f"{tq} | {slip} | {r['real_time_factor']:.0f} |"
        )
    print(
        "base xy: offline the base's distance to its planned goal, online the base–end-"
        "effector distance (b = 5 mm by design); met: the run's one verdict — the base within "
        "1 cm (beyond b) and 0.02 rad, the arm's z and φ within 1e-3"
    )


def _print_simulate(out: dict) -> None:
    print(
        f"simulation benchmark, best of {out['repeat']}; baseline: one FK + Jacobian "
        f"(task_state) = {out['baseline_us']:.1f} µs"
    )
    print(
        f"{'scenario':<34} {'simulated':>9} {'wall':>9} {'steps/s':>9} {'× real time':>12} "
        f"{'step / baseline':>16}"
    )
    for name, r in out["runs"].items():
        print(
            f"{name:<34} {r['simulated_s']:>7.1f} s {r['wall_s']:>7.3f} s {r['steps_per_s']:>9.0f} "
            f"{r['real_time_factor']:>11.0f}x {r['step_cost_ratio_to_baseline']:>15.1f}x"
        )
    for name, r in out["runs"].items():
        if "speedup_vs_numpy" in r:
            print(
                f"{name}: {r['speedup_vs_numpy']:.1f}x the numpy path ({r['numpy_wall_s']:.3f} s) "
                "in the same process"
            )
    print(
        f"compiled kernel: loaded in {out['compiled_load_s']:.2f} s once per process (not in "
        "the times above; compiled once per installation)"
    )
    ph = out["runs"].get("thesis-online, mujoco plant")
    if ph is not None:
        print(
            f"physics plant: {ph['wall_ratio_to_kinematic']:.1f}x the kinematic plant's wall "
            f"time ({ph['real_time_factor']:.0f}x real time; target >= 20x)"
        )
    print(f"target: {out['target']} ({'met' if out['target_met'] else 'not met'})")


def _print_plan(out: dict, source: str, repeat: int) -> None:
    iters = out["exact"]["iterations"]
    print(f"redundancy planning, {source}, {iters} iterations, best of {repeat}")
    print(f"{'gradient / path':<28} {'total':>10} {'per iteration':>15} {'vs FD':>8} {'H':>10}")
    for key, label in (
        ("finite_difference", "finite-difference / numpy"),
        ("exact", "exact / numpy"),
        ("exact_compiled", "exact / compiled kernel"),
    ):
        r = out[key]
        if "seconds" not in r:
            print(f"{label:<28} unavailable: {r['unavailable']}")
            continue
        print(
            f"{label:<28} {r['seconds'] * 1e3:>8.1f} ms {r['us_per_iteration']:>12.1f} µs "
            f"{r['speedup_vs_fd']:>7.1f}x {r['H']:>10.6f}"
        )
    print(
        f"target: {out['target_seconds'] * 1e3:.0f} ms with the exact gradient "
        f"({'met' if out['target_met'] else 'not met'})"
    )


QP_CASES = (
    ("law 2 alone (baseline)", []),
    ("law 2 + QP, limits", ['arm_control.joint_limits="qp"']),
    ("law 2 + QP, limits + lamp", ['arm_control.joint_limits="qp"', 'obstacles=[{name="lamp", '
                                   'shape="cylinder", pose=[0.72, 0.42, 0.0], size=[0.05, 0.4], '
                                   "z=0.75}]"]),
)  # fmt: skip


def bench_qp(repeat: int) -> dict:
    """The cost of an arm tick through the velocity QP (joint_limits = qp): the thesis
    offline law's tick alone (the baseline, its compiled kernel), with the QP, and with the
    QP's dampers on a lamp — each over the 1800 postures of the thesis run, best of
    ``repeat``."""
    from common.assembly.run import simulate
    from common.assembly.setup import setup
    from common.config.scenario import load_scenario

    qs = simulate(load_scenario("thesis-offline"), "offline").trajectory.q[:-1]
    rows = []
    for label, overrides in QP_CASES:
        best = math.inf
        for _ in range(repeat):
            ctl = setup(load_scenario("thesis-offline", overrides=overrides), "offline").controller
            t0 = time.perf_counter()
            for i, q in enumerate(qs):
                ctl.arm_step(i, q)
            best = min(best, time.perf_counter() - t0)
        rows.append({"case": label, "us_per_tick": best / len(qs) * 1e6})
    for r in rows:
        r["ratio"] = r["us_per_tick"] / rows[0]["us_per_tick"]
    return {"benchmark": "qp", "baseline": rows[0]["case"], "ticks": len(qs), "rows": rows}


def _print_qp(out: dict) -> None:
    print(f"arm ticks over the thesis-offline run ({out['ticks']} postures), best of the repeats")
    for r in out["rows"]:
        print(f"{r['case']:<28} {r['us_per_tick']:>9.1f} µs/tick {r['ratio']:>7.1f}x")


def run(args) -> int:
    import functools

    from common.config.cliargs import scenario_from_args

    if getattr(args, "repeat", 1) < 1:
        raise ConfigError("--repeat must be >= 1")
    if args.target in ("pairs", "sweep", "camera"):
        from coordinator.bench.scale import run_target

        return run_target(args)
    if args.target == "plan":
        sc = scenario_from_args(args)
        out = bench_plan(sc, args.repeat)
        show = functools.partial(_print_plan, source=sc.source, repeat=args.repeat)
    elif args.target == "plants":
        out, show = bench_plants(), _print_plants
    elif args.target == "qp":
        out, show = bench_qp(args.repeat), _print_qp
    elif args.target == "simulate":
        out, show = bench_simulate(args.repeat), _print_simulate
    elif args.target == "run":
        from coordinator.bench.loop import bench_run, print_bench_run

        for name in ("wall_seconds", "seconds"):
            v = getattr(args, name)
            if v is not None and not v > 0:
                raise ConfigError(f"--{name.replace('_', '-')} must be > 0")
        out = bench_run(args.wall_seconds, args.wall_hz, args.realtime, args.seconds)
        show = print_bench_run
    else:
        raise ConfigError(f"unknown benchmark {args.target!r}")
    if args.json:
        print(json.dumps(out))
    else:
        show(out)
    return 0
