"""``rendezvous bench run``: the three-process loop — the message envelope's cost, the
transport's ceilings (a bare two-process ping-pong and a bare three-process lockstep),
the default secured lockstep run against them and against ``simulate``, and a wall-clock
run's tick jitter and missed deadlines at every process."""

from __future__ import annotations

import time

import numpy as np

from coordinator.bench import best_of as _best
from coordinator.bench import late_ticks
from coordinator.cli.report import ms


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


def _pingpong(n: int) -> dict:
    """The ceilings over the same transport as the default run (mutual TLS with access
    control, ephemeral keys), ``n`` round trips or ticks each: the bare two-process
    ping-pong, and the bare three-process lockstep over TLS and over plain tcp."""
    import shutil
    import tempfile
    from pathlib import Path

    from common.security.pki import make_keys
    from coordinator.run.pingpong import lockstep_ceiling, pingpong

    folder = Path(tempfile.mkdtemp(prefix="rendezvous-keys-"))
    try:
        make_keys(folder, ["pingpong"], viewer=False)
        out = pingpong(n, folder)
        out["lockstep_tls"] = lockstep_ceiling(n, folder)
        out["lockstep_tcp"] = lockstep_ceiling(n)
        return out
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _lockstep(seconds: float | None):
    """thesis-online (its 30 s, or the first ``seconds``) in process, best of 3, and in
    lockstep over three processes: ``(simulate's time, its result, the run's trajectory,
    its summary)``."""
    from common.assembly.run import simulate
    from common.assembly.setup import setup
    from common.config.cliargs import scenario_argv
    from common.config.scenario import load_scenario
    from coordinator.run.driver import RunOptions, run_distributed

    lock_set = [] if seconds is None else [f"sim.duration={seconds!r}"]
    sc = load_scenario("thesis-online", overrides=lock_set)
    simulate(sc, "online")
    t, sim = _best(lambda: simulate(sc, "online"), 3)
    opts = RunOptions(clock="sim", pair="benchrun",
                      agent_args=scenario_argv("thesis-online", overrides=lock_set))  # fmt: skip
    return (t, sim, *run_distributed(setup(sc, "online"), opts))


def bench_run(wall_seconds: float = 3.0, wall_hz: float | None = None,
              realtime: bool = False, seconds: float | None = None) -> dict:  # fmt: skip
    """The three-process loop: lockstep ticks/s and round trips of the online scenario
    (its 30 s, or the first ``seconds``; the bare ceilings then as many ticks), the
    in-process simulation's rate as the baseline, and a short wall-clock run at
    ``wall_hz`` (default 1/dt) for tick jitter, ``realtime`` as ``run --realtime``."""
    from common.assembly.setup import setup
    from common.config.cliargs import scenario_argv
    from common.config.scenario import load_scenario
    from coordinator.run.driver import RunOptions, run_distributed

    t, sim, T_lock, lock = _lockstep(seconds)
    steps = sim.summary.steps
    d = lock.distributed
    tr = lock.transport["coordinator"]
    wall_set = [f"sim.duration={wall_seconds}"]
    if wall_hz is not None:
        wall_set.append(f"sim.dt={1.0 / wall_hz!r}")
    wall_sc = load_scenario("thesis-online", overrides=wall_set)
    wopts = RunOptions(
        clock="wall",
        pair="benchwall",
        agent_args=scenario_argv("thesis-online", overrides=wall_set),
        realtime=realtime,
    )
    _, wall = run_distributed(setup(wall_sc, "online"), wopts)
    wt = wall.transport
    pp = _pingpong(steps)
    procs = {"coordinator": wt["coordinator"], "arm": wt["agents"].get("arm"),
             "base": wt["agents"].get("base")}  # fmt: skip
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
            # missed their deadline: started more than a period late, or dropped
            "coordinator_missed": late_ticks(procs["coordinator"]),
            "arm_jitter_s": (wt["agents"].get("arm") or {}).get("tick_jitter_s"),
            "base_jitter_s": (wt["agents"].get("base") or {}).get("tick_jitter_s"),
            "arm_missed": late_ticks(procs["arm"]),
            "base_missed": late_ticks(procs["base"]),
            "dropped": {who: (st or {}).get("dropped_late_ticks", 0) for who, st in procs.items()},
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


def print_bench_run(out: dict) -> None:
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
    print(f"  coordinator tick jitter: {ms(cj, detail=True)}; missed {w['coordinator_missed']} "
          "(late or dropped)")  # fmt: skip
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
        # of the ticks due: those run (each a jitter sample) and those dropped
        missed, dropped = w[f"{who}_missed"] or 0, (w.get("dropped") or {}).get(who, 0)
        n = (j.get("n") or 0) + dropped
        frac = missed / n if n else 1.0
        good = frac <= t["khz_missed_fraction"] and j.get("p99", 1.0) <= t["khz_jitter_p99_s"]
        ok = ok and good
        p99 = j.get("p99", float("nan")) * 1e3
        parts.append(f"{who} {100 * frac:.2f} % missed, p99 {p99:.3f} ms")
    return f"{'met' if ok else 'not met'} ({'; '.join(parts)})"
