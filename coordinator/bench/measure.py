"""``rendezvous bench``: performance measured as ratios against a baseline run in the
same process (never as timed assertions in tests)."""

from __future__ import annotations

import json
import time

import numpy as np

from common.core.errors import ConfigError
from coordinator.cli.report import ms

__all__ = ["bench_plan", "run"]


def _best(fn, repeat: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def bench_plan(sc, repeat: int = 5) -> dict:
    """Time the scenario's redundancy planning: the thesis's forward differences (the
    baseline), the exact gradient on the numpy path, and the exact gradient in the
    compiled kernel, best of ``repeat`` each, in this process."""
    from common.arm.factory import arm_from_scenario, plan_from_scenario
    from common.arm.objectives import make_objective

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
    from common.compiled import fastsim
    from common.config.scenario import load_scenario
    from common.sim.simulate import simulate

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

    from common.arm.factory import arm_from_scenario
    from common.arm.task import task_state
    from common.config.scenario import load_scenario
    from common.sim.simulate import simulate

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
    from common.config.scenario import load_scenario
    from common.sim.simulate import simulate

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
        "effector distance (b = 5 mm by design); met: within 1 cm and 0.02 rad"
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


def bench_auth(n: int = 20000) -> dict:
    """The cost of the message envelope per message (seal + open of a command): signed
    (HMAC-SHA256) against unsigned as the baseline, and the msgpack encode + decode of
    the same message beside it."""
    from common.net.messages import ArmCommand, decode, encode
    from common.net.transport import MemoryBus, MemoryNetwork
    from common.security.auth import SecureBus, new_epoch, new_secret

    msg = ArmCommand("coordinator", 1, 0, 0, (0.1,) * 7, "run")
    body = encode(msg)
    key = "rendezvous/pair0/arm/cmd"
    out = {"n": n, "payload_bytes": len(body)}
    for name, secret in (("unsigned", None), ("signed", new_secret())):
        bus = SecureBus(MemoryBus(MemoryNetwork()), secret, new_epoch())
        sealed = [bus.seal(key, body) for _ in range(n)]
        t0 = time.perf_counter()
        for _ in range(n):
            bus.seal(key, body)
        seal = (time.perf_counter() - t0) / n
        t0 = time.perf_counter()
        for p in sealed:
            bus.open(key, p)
        opened = (time.perf_counter() - t0) / n
        out[name] = {"seal_us": seal * 1e6, "open_us": opened * 1e6}
    t0 = time.perf_counter()
    for _ in range(n):
        decode(encode(msg), ArmCommand, nq=7)
    out["codec_us"] = (time.perf_counter() - t0) / n * 1e6
    base = out["unsigned"]["seal_us"] + out["unsigned"]["open_us"]
    out["signed_over_unsigned"] = (out["signed"]["seal_us"] + out["signed"]["open_us"]) / base
    return out


def _pingpong() -> dict:
    """The ceilings over the same transport as the default run (mutual TLS with access
    control, ephemeral keys): the bare two-process ping-pong, and the bare three-process
    lockstep over TLS and over plain tcp."""
    import shutil
    import tempfile
    from pathlib import Path

    from common.security.pki import make_keys
    from coordinator.run.pingpong import lockstep_ceiling, pingpong

    folder = Path(tempfile.mkdtemp(prefix="rendezvous-keys-"))
    try:
        make_keys(folder, ["pingpong"], viewer=False)
        out = pingpong(3000, folder)
        out["lockstep_tls"] = lockstep_ceiling(3000, folder)
        out["lockstep_tcp"] = lockstep_ceiling(3000)
        return out
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def bench_run(wall_seconds: float = 3.0, wall_hz: float | None = None,
              realtime: bool = False) -> dict:  # fmt: skip
    """The three-process loop: lockstep ticks/s and round trips of the 30 s online
    scenario, the in-process simulation's rate as the baseline, and a short wall-clock
    run at ``wall_hz`` (default 1/dt) for tick jitter, ``realtime`` as ``run
    --realtime``."""
    from common.config.scenario import load_scenario
    from common.control.setup import setup
    from common.sim.simulate import simulate
    from coordinator.run.driver import RunOptions, run_distributed

    sc = load_scenario("thesis-online")
    simulate(sc, "online")
    t, sim = _best(lambda: simulate(sc, "online"), 3)
    steps = sim.summary.steps
    opts = RunOptions(clock="sim", pair="benchrun", agent_args=["--scenario", "thesis-online"])
    T_lock, lock = run_distributed(setup(sc, "online"), opts)
    d = lock.distributed
    tr = lock.transport["coordinator"]
    wall_set = [f"sim.duration={wall_seconds}"]
    if wall_hz is not None:
        wall_set.append(f"sim.dt={1.0 / wall_hz!r}")
    wall_sc = load_scenario("thesis-online", overrides=wall_set)
    wopts = RunOptions(
        clock="wall",
        pair="benchwall",
        agent_args=["--scenario", "thesis-online", *(a for o in wall_set for a in ("--set", o))],
        realtime=realtime,
    )
    _, wall = run_distributed(setup(wall_sc, "online"), wopts)
    wt = wall.transport
    pp = _pingpong()
    return {
        "benchmark": "run",
        "auth": bench_auth(),
        "pingpong": pp,
        "lockstep_fraction_of_pingpong": d["ticks_per_s"] / pp["per_s"] if pp["per_s"] else None,
        # the measure: the run against the bare three-process lockstep over TLS
        "lockstep_fraction_of_bare_lockstep": (
            d["ticks_per_s"] / pp["lockstep_tls"]["per_s"] if pp["lockstep_tls"]["per_s"] else None
        ),
        "baseline": "in-process simulate (thesis-online, best of 3)",
        "simulate_steps_per_s": steps / t,
        "lockstep": {
            "ticks": lock.steps,
            "run_s": d["run_s"],
            "startup_s": d["startup_s"],
            "ticks_per_s": d["ticks_per_s"],
            "ratio_to_simulate": d["ticks_per_s"] / (steps / t),
            "round_trip_s": tr["round_trip_s"],
            "state_latency_s": tr["state_latency_s"],
            "retransmits": tr["retransmits"],
            "equal_to_simulate": all(
                np.array_equal(getattr(T_lock, k), v) for k, v in sim.trajectory.to_dict().items()
            ),
        },
        "wall": {
            "seconds": wall_seconds,
            "hz": 1.0 / wall_sc.sim.dt,
            "realtime": realtime,
            "coordinator_jitter_s": wt["coordinator"].get("tick_jitter_s"),
            "coordinator_missed": wt["coordinator"].get("missed_deadlines"),
            "arm_jitter_s": (wt["agents"].get("arm") or {}).get("tick_jitter_s"),
            "base_jitter_s": (wt["agents"].get("base") or {}).get("tick_jitter_s"),
            "arm_missed": (wt["agents"].get("arm") or {}).get("missed_deadlines"),
            "base_missed": (wt["agents"].get("base") or {}).get("missed_deadlines"),
        },
        "targets": {
            "lockstep_ticks_per_s": 1000,
            "online_30s_run_s": 3.0,
            "wall_jitter_p99_s": 1e-3,
            # at 1 kHz (the KUKA FRI's rate), every process
            "khz_missed_fraction": 1e-3,
            "khz_jitter_p99_s": 2e-4,
        },
    }


def _print_run(out: dict) -> None:
    lk, w, a = out["lockstep"], out["wall"], out["auth"]
    print("three-process loop: coordinator + arm agent + base agent over Zenoh (loopback),")
    print("mutual TLS with access control, every message signed (the default spawned run)")
    print(
        f"message envelope ({a['payload_bytes']} B command): signed seal + open "
        f"{a['signed']['seal_us'] + a['signed']['open_us']:.2f} µs, unsigned "
        f"{a['unsigned']['seal_us'] + a['unsigned']['open_us']:.2f} µs (baseline, "
        f"{a['signed_over_unsigned']:.1f}x); msgpack encode + decode {a['codec_us']:.2f} µs"
    )
    print(f"baseline, in-process simulate:  {out['simulate_steps_per_s']:>8.0f} steps/s")
    pp = out["pingpong"]
    print(
        f"ceiling, bare zenoh ping-pong:  {pp['per_s']:>8.0f} round trips/s between two processes "
        f"(same payload sizes and QoS, TLS; p50 {pp['p50_s'] * 1e3:.3f} ms)"
    )
    print(
        f"ceiling, bare zenoh lockstep:   {pp['lockstep_tls']['per_s']:>8.0f} ticks/s, a hub and "
        f"two processes, TLS ({pp['lockstep_tcp']['per_s']:.0f} over tcp)"
    )
    print(
        f"lockstep run (thesis-online):   {lk['ticks_per_s']:>8.0f} ticks/s "
        f"({lk['ratio_to_simulate']:.2f}x the baseline, "
        f"{out['lockstep_fraction_of_bare_lockstep']:.2f} of the bare lockstep, "
        f"{out['lockstep_fraction_of_pingpong']:.2f} of the ping-pong), {lk['ticks']} ticks in "
        f"{lk['run_s']:.2f} s + {lk['startup_s']:.2f} s start-up; "
        f"equal to simulate: {lk['equal_to_simulate']}"
    )
    print(f"  round trip command→state, arm:  {ms(lk['round_trip_s']['arm'], detail=True)}")
    print(f"  round trip command→state, base: {ms(lk['round_trip_s']['base'], detail=True)}")
    print(f"  state latency (one way), arm:   {ms(lk['state_latency_s']['arm'], detail=True)}")
    how = ", --realtime" if w.get("realtime") else ""
    print(f"wall clock at {w['hz']:.0f} Hz for {w['seconds']:g} s{how}:")
    cj = w["coordinator_jitter_s"]
    print(f"  coordinator tick jitter: {ms(cj, detail=True)}; missed {w['coordinator_missed']}")
    print(
        f"  arm tick jitter:         {ms(w['arm_jitter_s'], detail=True)}; missed {w['arm_missed']}"
    )
    print(
        f"  base tick jitter:        {ms(w['base_jitter_s'], detail=True)}; "
        f"missed {w['base_missed']}"
    )
    t = out["targets"]
    jitter_ok = (cj or {}).get("p99", 1.0) <= t["wall_jitter_p99_s"]
    frac = out["lockstep_fraction_of_bare_lockstep"] or 0.0
    print(
        f"target: >= 0.6 of the bare lockstep ({'met' if frac >= 0.6 else 'not met'}: {frac:.2f})"
    )
    print(
        f"targets: >= {t['lockstep_ticks_per_s']} lockstep ticks/s "
        f"({'met' if lk['ticks_per_s'] >= t['lockstep_ticks_per_s'] else 'not met'}), "
        f"30 s online run <= {t['online_30s_run_s']:g} s plus start-up "
        f"({'met' if lk['run_s'] <= t['online_30s_run_s'] else 'not met'}), "
        f"wall jitter p99 <= 1 ms "
        f"({'met' if jitter_ok else 'not met'})"
    )
    if w["hz"] >= 1000:
        print(f"1 kHz target, every process: {_khz_verdict(w, t)}")


def _khz_verdict(w: dict, t: dict) -> str:
    """Whether every process of the wall run missed at most 0.1 % of its deadlines with
    tick jitter p99 <= 0.2 ms, with each one's figures."""
    parts, ok = [], True
    for who in ("coordinator", "arm", "base"):
        j = w[f"{who}_jitter_s"] or {}
        n, missed = j.get("n") or 0, w[f"{who}_missed"] or 0
        frac = missed / n if n else 1.0
        good = frac <= t["khz_missed_fraction"] and j.get("p99", 1.0) <= t["khz_jitter_p99_s"]
        ok = ok and good
        p99 = j.get("p99", float("nan")) * 1e3
        parts.append(f"{who} {100 * frac:.2f} % missed, p99 {p99:.3f} ms")
    return f"{'met' if ok else 'not met'} ({'; '.join(parts)})"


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
    elif args.target == "simulate":
        out, show = bench_simulate(args.repeat), _print_simulate
    elif args.target == "run":
        if not args.wall_seconds > 0:
            raise ConfigError("--wall-seconds must be > 0")
        out, show = bench_run(args.wall_seconds, args.wall_hz, args.realtime), _print_run
    else:
        raise ConfigError(f"unknown benchmark {args.target!r}")
    if args.json:
        print(json.dumps(out))
    else:
        show(out)
    return 0
