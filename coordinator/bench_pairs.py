"""``rendezvous bench pairs``: how many pairs (a coordinator and its two agents each)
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

__all__ = ["bench_pairs", "print_pairs"]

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


def _one_count(n: int, keys: Path, window: float, log) -> dict:
    from common.transport import free_port

    port = free_port()
    hub = f"tls/127.0.0.1:{port}"
    settle = 4.0 + 1.2 * n  # start-up of 3n + 1 Python processes on this machine
    duration = settle + window + 3.0
    procs: dict = {
        "router": subprocess.Popen(
            _rv("router", "--listen", hub, "--keys", str(keys)),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    }
    time.sleep(0.5)
    out = Path(tempfile.mkdtemp(prefix="rendezvous-pairs-"))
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
    t0 = time.monotonic()
    try:
        time.sleep(settle)
        before = {name: _cpu_s(p.pid) for name, p in procs.items()}
        time.sleep(window)
        after = {name: _cpu_s(p.pid) for name, p in procs.items()}
        summaries = []
        for name, p in procs.items():
            if name.startswith("coordinator."):
                text, _ = p.communicate(timeout=duration + 180)
                summaries.append(json.loads(text) if p.returncode == 0 and text else None)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.terminate()
        for p in procs.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
    cpu = {
        name: (after[name] - before[name]) / window
        for name in procs
        if before[name] is not None and after[name] is not None
    }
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
        "window_after_startup": time.monotonic() - t0 > 0 and startup < settle,
    }
    log(
        f"  {n} pair(s): {row['completed']}/{n} completed, {row['missed_deadlines']} missed "
        f"deadlines, CPU total {100 * row['cpu_total']:.0f} %"
    )
    return row


def _missed(summary: dict) -> int:
    """Missed deadlines of a pair: its coordinator's and its agents'."""
    tr = summary["transport"]
    agents = tr.get("agents") or {}
    return tr["coordinator"].get("missed_deadlines", 0) + sum(
        (a or {}).get("missed_deadlines", 0) for a in agents.values()
    )


def _mean(xs):
    return sum(xs) / len(xs) if xs else None


def bench_pairs(counts=(1, 2, 4, 8), window: float = 5.0, log=print) -> dict:
    """The table over ``counts`` pairs (see the module's docstring)."""
    from coordinator.cli import main as cli

    keys = Path(tempfile.mkdtemp(prefix="rendezvous-pairs-keys-"))
    argv = ["keys", str(keys)]
    for k in range(max(counts)):
        argv += ["--pair", f"b{k}"]
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        if cli(argv) != 0:
            raise RuntimeError("cannot make the key material")
    rows = [_one_count(n, keys, window, log) for n in counts]
    return {"rate_hz": 100, "window_s": window, "rows": rows}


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
