"""``rendezvous bench pairs`` and ``bench sweep`` — the benchmarks of scale.

Pairs: how many pairs (a coordinator and its two agents each)
run at 100 Hz under the wall clock through one router on this machine, and what each
process costs.

For each count N: one key folder for all pairs, one secured router (mutual TLS, access
control), and per pair a coordinator (``run online --clock wall --no-spawn``) and its
two agents, all clients of the router. CPU per process is read from
``/proc/PID/stat`` (user + system time) over a window in the steady part of the runs,
after every process's start-up; each coordinator's summary gives its missed deadlines
and tick jitter. The baseline of each row is N = 1 on the same machine, in the same
invocation.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from coordinator.bench import late_ticks

__all__ = ["bench_camera", "bench_pairs", "bench_sweep", "print_pairs", "print_sweep", "run_target"]

TICK = os.sysconf("SC_CLK_TCK")


def _cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of a live process (None once it has exited)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / TICK


def _rv(*args) -> list[str]:
    return [sys.executable, "-m", "coordinator.cli", *args]


def _agent(role: str, *args) -> list[str]:
    return [sys.executable, "-m", f"agents.{role}", *args]


def _launch(n: int, keys: Path, hub: str, duration: float, out: Path) -> dict:
    """The router and ``n`` pairs, every process a client of the router."""
    procs: dict = {
        "router": subprocess.Popen(
            _rv("router", "--listen", hub, "--keys", str(keys)),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    }
    time.sleep(0.5)
    common = ["--keys", str(keys), "--connect", hub, "--set", f"sim.duration={duration}"]
    for k in range(n):
        pair = f"b{k}"
        for role in ("arm", "base"):
            procs[f"{role}.{pair}"] = subprocess.Popen(
                _agent(
                    role,
                    "--pair",
                    pair,
                    "--clock",
                    "wall",
                    "--quiet",
                    "--scenario",
                    "thesis-online",
                    *common,
                ),
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        procs[f"coordinator.{pair}"] = subprocess.Popen(
            _rv(
                "run",
                "online",
                "--clock",
                "wall",
                "--no-spawn",
                "--pair",
                pair,
                "--wait",
                "120",
                "--no-plots",
                "--json",
                "--out",
                str(out / pair),
                *common,
            ),
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
    return procs


def _stop(procs: dict) -> None:
    for p in procs.values():
        if p.poll() is None:
            p.terminate()
    for p in procs.values():
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()


def _measure(procs: dict, settle: float, window: float, duration: float):
    """CPU seconds per second of each process over the window, and the coordinators'
    summaries (None for one that failed)."""
    time.sleep(settle)
    before = {name: _cpu_s(p.pid) for name, p in procs.items()}
    time.sleep(window)
    after = {name: _cpu_s(p.pid) for name, p in procs.items()}
    summaries = []
    for name, p in procs.items():
        if name.startswith("coordinator."):
            text, _ = p.communicate(timeout=duration + 180)
            summaries.append(json.loads(text) if p.returncode == 0 and text else None)
    cpu = {
        name: (after[name] - before[name]) / window
        for name in procs
        if before[name] is not None and after[name] is not None
    }
    return cpu, summaries


def _one_count(n: int, keys: Path, window: float, log) -> dict:
    from common.net.transport import free_port

    hub = f"tls/127.0.0.1:{free_port()}"
    settle = 4.0 + 1.2 * n  # start-up of 3n + 1 Python processes on this machine
    duration = settle + window + 3.0
    procs = _launch(n, keys, hub, duration, Path(tempfile.mkdtemp(prefix="rendezvous-pairs-")))
    try:
        cpu, summaries = _measure(procs, settle, window, duration)
    finally:
        _stop(procs)
    ok = [s for s in summaries if s is not None]
    startup = max((s["distributed"]["startup_s"] for s in ok), default=float("nan"))
    row = {
        "pairs": n,
        "processes": len(procs),
        "completed": len(ok),
        "missed_deadlines": sum(_missed(s) for s in ok),
        "jitter_p99_ms": max(
            (
                1e3 * s["transport"]["coordinator"]["tick_jitter_s"]["p99"]
                for s in ok
                if "tick_jitter_s" in s["transport"]["coordinator"]
            ),
            default=None,
        ),
        "cpu": {
            kind: _mean([v for k, v in cpu.items() if k.split(".")[0] == kind])
            for kind in ("coordinator", "arm", "base", "router")
        },
        "cpu_total": sum(cpu.values()),
        "window_after_startup": startup < settle,
    }
    log(
        f"  {n} pair(s): {row['completed']}/{n} completed, {row['missed_deadlines']} missed "
        f"deadlines, CPU total {100 * row['cpu_total']:.0f} %"
    )
    return row


def _missed(summary: dict) -> int:
    """Missed deadlines of a pair, its coordinator's and its agents': ticks started
    more than a period late or dropped."""
    tr = summary["transport"]
    agents = tr.get("agents") or {}
    return late_ticks(tr["coordinator"]) + sum(late_ticks(a) for a in agents.values())


def _mean(xs):
    return sum(xs) / len(xs) if xs else None


def bench_pairs(counts=(1, 2, 4, 8), window: float = 5.0, log=print) -> dict:
    """The table over ``counts`` pairs (see the module's docstring)."""
    from common.security.pki import make_keys

    keys = Path(tempfile.mkdtemp(prefix="rendezvous-pairs-keys-"))
    make_keys(keys, [f"b{k}" for k in range(max(counts))])
    rows = [_one_count(n, keys, window, log) for n in counts]
    from coordinator.run.pingpong import paced_lockstep

    bare = paced_lockstep(100.0, window, keys, "b0")  # the same keys, TLS and ACL
    log(f"  bare three-process lockstep at 100 Hz: CPU total {100 * bare['total']:.0f} %")
    return {"rate_hz": 100, "window_s": window, "rows": rows, "bare": bare}


def print_pairs(out: dict) -> None:
    base = out["rows"][0]["cpu_total"] / out["rows"][0]["pairs"]
    print(
        f"pairs at {out['rate_hz']} Hz, wall clock, one secured router; CPU in % of one core "
        f"over {out['window_s']:g} s of steady running"
    )
    print(
        "| pairs | processes | completed | missed deadlines | jitter p99 (ms) | coordinator "
        "| arm | base | router | total | per pair vs 1 pair |"
    )
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in out["rows"]:
        c = r["cpu"]

        def pct(v):
            return "—" if v is None else f"{100 * v:.1f}"

        j = "—" if r["jitter_p99_ms"] is None else f"{r['jitter_p99_ms']:.2f}"
        print(
            f"| {r['pairs']} | {r['processes']} | {r['completed']}/{r['pairs']} | "
            f"{r['missed_deadlines']} | {j} | {pct(c['coordinator'])} | {pct(c['arm'])} | "
            f"{pct(c['base'])} | {pct(c['router'])} | {pct(r['cpu_total'])} | "
            f"{r['cpu_total'] / r['pairs'] / base:.2f} |"
        )
    bare = out.get("bare")
    if bare:
        one = out["rows"][0]
        c = one["cpu"]
        pair = sum(c[k] or 0.0 for k in ("coordinator", "arm", "base"))
        print(
            f"bare three-process zenoh lockstep at 100 Hz over TLS, same run (a hub pings two "
            f"processes, each answers; nothing else): hub {100 * bare['hub']:.1f} %, arm "
            f"{100 * bare['arm']:.1f} %, base {100 * bare['base']:.1f} %, total "
            f"{100 * bare['total']:.1f} %; a pair of the run ({one['pairs']} pair(s) row, "
            f"per pair, without the router): {100 * pair / one['pairs']:.1f} % = "
            f"{pair / one['pairs'] / bare['total']:.2f}x the bare lockstep (goal <= 1.3x)"
        )


def bench_sweep(workers: int = 2) -> dict:
    """The default 96-run sweep on ``workers`` local processes: with the compiled arm
    tick (what ``rendezvous sweep`` runs) and on the numpy path (the baseline), in the
    same process, one after the other."""
    from coordinator.sweep.grid import SweepGrid, run_sweep

    out = {"benchmark": "sweep", "workers": workers, "runs": len(SweepGrid().jobs())}
    for name, overrides in (("numpy", ("sim.compiled=false",)), ("compiled", ())):
        t0 = time.perf_counter()
        rows = run_sweep(SweepGrid(overrides=overrides), workers, progress=False)
        out[name] = {
            "wall_s": time.perf_counter() - t0,
            "cpu_s_per_run": sum(r["wall_s"] for r in rows) / len(rows),
            "failed": sum(r["error"] is not None for r in rows),
        }
    out["speedup"] = out["numpy"]["wall_s"] / out["compiled"]["wall_s"]
    out["target"] = "the default 96-run sweep in <= 5 s"
    out["target_met"] = out["compiled"]["wall_s"] <= 5.0
    return out


def print_sweep(out: dict) -> None:
    print(f"default sweep, {out['runs']} runs on {out['workers']} local processes")
    for name in ("numpy", "compiled"):
        r = out[name]
        print(
            f"{name:<9} {r['wall_s']:6.1f} s wall, {r['cpu_s_per_run']:.3f} s per run, "
            f"{r['failed']} failed"
        )
    print(f"compiled arm tick: {out['speedup']:.2f}x the numpy path (the baseline)")
    print(f"target: {out['target']} ({'met' if out['target_met'] else 'not met'})")


def bench_camera(frames: int = 60) -> dict:
    """The cost of one camera frame, per camera, over ``frames`` frames of the
    thesis-online run, from one run: the render (the baseline), the camera's flaws, the
    marker detection and the pose."""
    from common.assembly.run import simulate
    from common.config.scenario import load_scenario
    from common.perception.camera import CAMERAS, CameraRig
    from common.sim.scene import Scene

    sc = load_scenario("thesis-online")
    T = simulate(sc, "online", variant="improved").trajectory
    from common.perception.camera import camera_bodies

    scene = Scene(sc, cameras=camera_bodies(sc.camera))
    rig = CameraRig(scene, sc.camera, sc.network.seed)
    ticks = np.linspace(600, len(T) - 1, frames).round().astype(int)
    out = {
        "benchmark": "camera",
        "frames": frames,
        "size": [sc.camera.width, sc.camera.height],
        "cameras": {},
    }
    for name in CAMERAS:
        cost = dict.fromkeys(("render", "flaws", "detect", "pose"), 0.0)
        seen = 0
        for i in ticks:
            scene.set_state(T.q[i], T.base[i])
            t0 = time.perf_counter()
            img = rig.render(name)
            t1 = time.perf_counter()
            img = rig.model.apply(img, name, int(i), float(T.t[i]), float(T.base[i][2]))
            t2 = time.perf_counter()
            found = rig.find(img)
            t3 = time.perf_counter()
            seen += rig.pose(found, name, T.base[i]) is not None
            t4 = time.perf_counter()
            for key, dt in zip(cost, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
                cost[key] += dt
        total = sum(cost.values())
        out["cameras"][name] = {
            **{f"{k}_ms": 1e3 * v / frames for k, v in cost.items()},
            "frame_ms": 1e3 * total / frames,
            "ratio_to_render": total / cost["render"],
            "detected": seen,
        }
    per = np.mean([c["frame_ms"] for c in out["cameras"].values()])
    out["camera_s_per_30s_run"] = per * 1e-3 * 30.0 * sc.camera.fps
    return out


def bench_camera_wall() -> dict:
    """One 30 s wall-clock camera run over agent processes (decentralized, improved; the
    control threads at SCHED_FIFO where the OS allows): the ticks each agent missed or
    dropped — the base renders and detects in its camera process, so it should lose no
    more than the arm agent, which films nothing (the baseline, on the same machine at the
    same time) — and whether they met. What a loaded machine changes is measured here,
    not asserted in the tests."""
    import os
    import subprocess
    import sys
    import tempfile

    # SCHED_FIFO needs root (or CAP_SYS_NICE); elsewhere the agents say so and go on
    realtime = ["--realtime"] if hasattr(os, "geteuid") and os.geteuid() == 0 else []
    with tempfile.TemporaryDirectory(prefix="rendezvous-bench-camera-") as tmp:
        argv = [sys.executable, "-m", "coordinator.cli", "run", "online", "--variant",
                "improved", "--mode", "decentralized", "--sensing", "camera", "--clock", "wall",
                *realtime, "--pair", f"benchcam{os.getpid()}", "--out", tmp, "--no-plots",
                "--json"]  # fmt: skip
        p = subprocess.run(argv, capture_output=True, text=True, timeout=900)
    if p.returncode != 0 and not p.stdout.strip():
        return {"error": (p.stderr.strip().splitlines() or ["no output"])[-1]}
    s = json.loads(p.stdout)
    agents = s["transport"]["agents"]
    lost = {r: late_ticks(agents[r]) for r in agents}
    return {
        "realtime": bool(realtime),
        "ticks": s["steps"],
        "lost_ticks": lost,
        "base_over_arm": (lost["base"] + 1) / (lost["arm"] + 1),
        "frames": s["network"]["camera"]["frames"],
        "frames_dropped": s["network"]["camera"]["frames_dropped"],
        "met": s["rendezvous"]["success"],
    }


def print_camera(out: dict) -> None:
    w, h = out["size"]
    print(
        f"camera frame cost, {w}x{h}, {out['frames']} frames of thesis-online per camera "
        "(baseline: rendering alone)"
    )
    for name, c in out["cameras"].items():
        print(
            f"{name:<6} render {c['render_ms']:5.1f} ms, the camera's flaws {c['flaws_ms']:4.1f} "
            f"ms, detect {c['detect_ms']:4.1f} ms, pose {c['pose_ms']:4.2f} ms: "
            f"{c['frame_ms']:5.1f} ms a frame ({c['ratio_to_render']:.2f}x the render), "
            f"{c['detected']}/{out['frames']} frames with the cube"
        )
    print(f"a 30 s camera run spends ≈ {out['camera_s_per_30s_run']:.0f} s on its frames")
    w = out.get("wall")
    if w is not None and "error" in w:
        print(f"wall-clock camera run: failed ({w['error']})")
    elif w is not None:
        lost = w["lost_ticks"]
        print(f"wall-clock camera run over agents ({w['ticks']} ticks"
              f"{', SCHED_FIFO' if w['realtime'] else ''}): missed or dropped ticks — base "
              f"{lost['base']}, arm {lost['arm']} (the baseline; (base+1)/(arm+1) = "
              f"{w['base_over_arm']:.2f}); {w['frames']} frames, {w['frames_dropped']} dropped; "
              f"{'met' if w['met'] else 'not met'}")  # fmt: skip


def run_target(args) -> int:
    """``bench pairs``, ``bench sweep`` and ``bench camera`` from their command lines."""
    from common.core.errors import ConfigError

    if args.target == "camera":
        out = bench_camera()
        if args.wall:
            out["wall"] = bench_camera_wall()
        print(json.dumps(out)) if args.json else print_camera(out)
        return 0
    if args.target == "sweep":
        if args.workers < 1:
            raise ConfigError("--workers must be >= 1")
        out = bench_sweep(args.workers)
        print(json.dumps(out)) if args.json else print_sweep(out)
        return 0
    try:
        counts = tuple(int(x) for x in args.pairs.split(","))
    except ValueError:
        raise ConfigError(f"--pairs: comma-separated counts, got {args.pairs!r}") from None
    if not counts or min(counts) < 1 or not args.window > 0:
        raise ConfigError("--pairs needs counts >= 1 and --window > 0")
    log = (lambda m: None) if args.json else (lambda m: print(m, file=sys.stderr, flush=True))
    out = bench_pairs(counts, args.window, log)
    print(json.dumps(out)) if args.json else print_pairs(out)
    return 0
