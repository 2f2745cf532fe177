"""Integration: pytest spawns the real agent processes over Zenoh on loopback, each test
with its own ports and a timeout."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import fields
from pathlib import Path

import msgpack
import numpy as np
import pytest

from common.assembly.run import simulate
from common.config.scenario import load_scenario
from common.core.keys import Keys
from common.net.messages import ArmCommand, ArmState, BaseCommand, BaseState, encode
from common.net.transport import ZenohBus, free_port, open_with_retry, zenoh_config
from common.security.auth import Envelope
from common.sim.recorder import Trajectory

pytestmark = pytest.mark.timeout(120)
PY = sys.executable


def rv(*args) -> list[str]:
    return [PY, "-m", "coordinator.cli", *args]


def agent(role, pair, *args) -> subprocess.Popen:
    """An agent started by hand; without ``--keys`` it runs ``--unsigned`` (loopback)."""
    unsigned = () if "--keys" in args else ("--unsigned",)
    return subprocess.Popen(
        [PY, "-m", f"agents.{role}", "--pair", pair, "--exit-with-coordinator", *unsigned, *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def pids_with(token: str) -> list[int]:
    """Processes whose command line contains ``token`` as whole words (Linux /proc):
    ``--pair sec1`` is not ``--pair sec10``."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            if f" {token} " in f" {cmd} " and int(d.name) != os.getpid():
                out.append(int(d.name))
    return out


def wait_until(pred, timeout=60.0, step=0.05):
    """Wait for a condition; ``timeout`` is only the stop guarantee (generous: a loaded
    machine is slow, never wrong)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return False


class StderrLines:
    """A process's stderr lines as they come (read in a thread), to wait on what the
    process says it did instead of sleeping a fixed time."""

    def __init__(self, proc):
        self.lines: list[str] = []
        self.cond = threading.Condition()
        self.thread = threading.Thread(target=self._read, args=(proc.stderr,), daemon=True)
        self.thread.start()

    def _read(self, stream):
        for line in stream:
            with self.cond:
                self.lines.append(line)
                self.cond.notify_all()

    def count(self, text: str) -> int:
        with self.cond:
            return sum(text in ln for ln in self.lines)

    def wait_for(self, text: str, n: int = 1, timeout: float = 60.0) -> bool:
        with self.cond:
            return self.cond.wait_for(
                lambda: sum(text in ln for ln in self.lines) >= n, timeout=timeout
            )

    def text(self) -> str:
        with self.cond:
            return "".join(self.lines)


def assert_same_trajectory(run_dir: Path, sim):
    got = np.load(run_dir / "trajectory.npz")
    for key, want in sim.trajectory.to_dict().items():
        np.testing.assert_array_equal(got[key], want, err_msg=key)


@pytest.mark.parametrize(
    ("scheme", "extra"),
    [
        ("offline", []),
        ("online", ["--variant", "improved"]),
        ("offline", ["--arm-law", "joint-tracking", "--base", "diff-drive"]),
    ],
)
def test_lockstep_run_equals_simulate_bit_for_bit(tmp_path, scheme, extra):
    p = subprocess.run(
        rv("run", scheme, *extra, "--pair", f"eq{os.getpid()}", "--out", str(tmp_path), "--no-plots", "--json"),
        capture_output=True, text=True, timeout=110,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    variant = "improved" if "improved" in extra else "thesis"
    law = extra[extra.index("--arm-law") + 1] if "--arm-law" in extra else None
    base = extra[extra.index("--base") + 1] if "--base" in extra else None
    sim = simulate(
        load_scenario(f"thesis-{scheme}"), scheme, arm_law=law, base_model=base, variant=variant
    )
    assert_same_trajectory(tmp_path, sim)
    assert summary["rendezvous"] == sim.summary.to_dict()["rendezvous"]
    t = summary["transport"]["coordinator"]
    assert t["rejected"] == 0 and t["received"] >= 2 * summary["steps"]
    assert summary["transport"]["agents"]["arm"]["ticks"] == summary["steps"]
    assert summary["distributed"]["agent_exit_codes"] == {"arm": 0, "base": 0}


def _garbage(keys: Keys) -> list[tuple[str, bytes]]:
    nan7 = [float("nan")] + [0.0] * 6
    bad = [
        b"",
        b"\xff\xfe garbage",
        msgpack.packb([1, 2, 3]),
        msgpack.packb({"schema": 99, "type": "arm_cmd"}),
        msgpack.packb({"schema": 2, "type": "arm_cmd", "sender": "x", "seq": 1, "tick": 0, "stamp": 0, "qdot": nan7, "mode": "run"}),
        msgpack.packb({"schema": 2, "type": "base_cmd", "sender": "x", "seq": 1, "tick": 0, "stamp": 0, "u": [1e400, 0], "mode": "run"}),
        msgpack.packb({"schema": 2, "type": "arm_state", "sender": "x", "seq": 1, "tick": 0, "stamp": 0, "q": [0.0] * 3, "qdot": [0.0] * 3}),
        msgpack.packb({"schema": 2, "type": "base_cmd", "sender": "x", "seq": 1, "tick": 0, "stamp": 0, "u": [1, 0], "mode": "dance"}),
        b"\x00" * 20000,
    ]  # fmt: skip
    # well-formed messages for ticks that never come: counted, never acted on
    far = 10**9
    bad.append(encode(ArmCommand("intruder", 1, far, 0, (5.0,) * 7, "run")))
    bad.append(encode(BaseCommand("intruder", 1, far, 0, (5.0, 5.0), "run")))
    bad.append(encode(ArmState("intruder", 1, far, 0, (0.0,) * 7, (0.0,) * 7)))
    bad.append(encode(BaseState("intruder", 1, far, 0, (9.0, 9.0, 9.0), (0.0, 0.0))))
    out = []
    for key in (keys.state("arm"), keys.state("base"), keys.command("arm"), keys.command("base"),
                keys.stats("arm"), keys.meeting_point):  # fmt: skip
        out += [(key, b) for b in bad]
    return out


def test_queryable_and_garbage_on_every_key(tmp_path):
    """The meeting point is served on a queryable; garbage published on every key while
    the run goes crashes nothing, moves nothing (the run still equals simulate) and is
    counted."""
    pair = f"gb{os.getpid()}"
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    coord = subprocess.Popen(
        rv("run", "offline", "--no-spawn", "--unsigned", "--pair", pair, "--listen", ep, "--out", str(tmp_path), "--no-plots", "--json", "--wait", "60"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    bus = None
    procs = []
    try:
        # an intruder on the coordinator's network, as soon as it listens
        bus = open_with_retry(ZenohBus, lambda: zenoh_config(connect=[ep]), 60, "intruder")
        keys = Keys(pair)
        replies = []
        assert wait_until(
            lambda: bool(replies.extend(bus.query(keys.meeting_point, timeout=1.0)) or replies), 60
        )
        # no keys: the envelope is unsigned, its body the plan
        mp = msgpack.unpackb(Envelope(None).open(keys.meeting_point + "#reply", replies[0])[2])
        sim = simulate(load_scenario("thesis-offline"), "offline")
        assert mp["q_f"] == sim.plan.q_f.tolist() and mp["base_goal"] == sim.plan.base_goal.tolist()
        pubs = {}
        stop = threading.Event()

        def spam():
            items = _garbage(keys)
            for _ in range(1500):  # bounded in count (and by the run's end)
                for key, payload in items:
                    if key not in pubs:
                        pubs[key] = bus.publisher(key, "command")
                    pubs[key](payload)
                if stop.wait(0.05):
                    return

        th = threading.Thread(target=spam)
        th.start()
        procs = [agent(r, pair, "--connect", ep) for r in ("arm", "base")]
        out, err = coord.communicate(timeout=100)
        stop.set()
        th.join()
        assert coord.returncode == 0, err
        summary = json.loads(out)
        assert_same_trajectory(tmp_path, sim)
        assert summary["transport"]["coordinator"]["rejected"] > 0
        for p in procs:
            p.wait(timeout=20)
            assert p.returncode == 0
        assert (
            summary["transport"]["agents"]["arm"]["rejected"]
            + summary["transport"]["agents"]["arm"]["stale"]
            > 0
        )
    finally:
        if bus is not None:
            bus.close()
        for p in [coord, *procs]:
            if p.poll() is None:
                p.kill()


def test_killing_an_agent_mid_run_stops_the_other_and_fails_cleanly(tmp_path):
    pair = f"kill{os.getpid()}"
    ep = f"tcp/127.0.0.1:{free_port()}"
    coord = subprocess.Popen(
        rv("run", "online", "--clock", "wall", "--set", "sim.duration=20", "--no-spawn", "--unsigned", "--pair", pair,
           "--listen", ep, "--out", str(tmp_path), "--no-plots", "--json"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    same = ("--clock", "wall", "--scenario", "thesis-online", "--set", "sim.duration=20")
    arm = agent("arm", pair, "--connect", ep, *same)
    base = agent("base", pair, "--connect", ep, *same)
    watch = [StderrLines(arm), StderrLines(base)]
    try:
        # joined and running in real time
        assert all(w.wait_for("moving") for w in watch), [w.text() for w in watch]
        time.sleep(0.5)  # some ticks of the run behind us (the real-time clock runs on)
        assert coord.poll() is None
        base.send_signal(signal.SIGKILL)
        out, err = coord.communicate(timeout=30)
        assert coord.returncode == 1
        assert "base agent disappeared" in err and "Traceback" not in err
        summary = json.loads(out)
        assert summary["failure"]["agent"] == "base" and summary["rendezvous"]["success"] is False
        assert 0 < summary["steps"] < 2000
        assert json.loads((tmp_path / "summary.json").read_text())["failure"]["agent"] == "base"
        arm.wait(timeout=20)  # told to stop, then the coordinator left: the arm exits
        assert arm.returncode == 0
    finally:
        for p in (coord, arm, base):
            if p.poll() is None:
                p.kill()


def test_agents_started_late_are_waited_for(tmp_path):
    """The coordinator says it is waiting; agents that come only then still run."""
    pair = f"late{os.getpid()}"
    ep = f"tcp/127.0.0.1:{free_port()}"
    coord = subprocess.Popen(
        rv("run", "online", "--no-spawn", "--unsigned", "--pair", pair, "--listen", ep, "--wait", "60",
           "--out", str(tmp_path), "--no-plots"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(coord.stderr), daemon=True)
    reader.start()
    procs = []
    try:
        assert wait_until(
            lambda: any("waiting for the arm and base agent(s)" in ln for ln in lines), 30
        )
        assert coord.poll() is None
        procs = [
            agent(r, pair, "--connect", ep, "--scenario", "thesis-online") for r in ("arm", "base")
        ]
        coord.wait(timeout=100)
        reader.join(timeout=5)
        assert coord.returncode == 0, "".join(lines)
    finally:
        for p in [coord, *procs]:
            if p.poll() is None:
                p.kill()


def test_no_agent_times_out_with_a_clear_message(tmp_path):
    p = subprocess.run(
        rv("run", "online", "--no-spawn", "--unsigned", "--pair", f"none{os.getpid()}", "--wait", "1.5", "--out", str(tmp_path)),
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert p.returncode == 1
    assert "no arm and no base agent joined pair" in p.stderr and "Traceback" not in p.stderr


@pytest.mark.parametrize("how", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_no_orphans_when_the_coordinator_is_interrupted_or_killed(tmp_path, how):
    pair = f"orph{how.value}x{os.getpid()}"
    coord = subprocess.Popen(
        rv("run", "online", "--clock", "wall", "--set", "sim.duration=30", "--pair", pair, "--out", str(tmp_path), "--no-plots", "-v"),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    lines = StderrLines(coord)
    try:
        assert lines.wait_for("both agents joined"), lines.text()
        time.sleep(0.5)  # some ticks of the run behind us (the real-time clock runs on)
        coord.send_signal(how)
        coord.wait(timeout=30)
        assert wait_until(lambda: not pids_with(f"--pair {pair}"), 15), pids_with(f"--pair {pair}")
        if how != signal.SIGKILL:
            lines.thread.join(timeout=30)
            err = lines.text()
            assert coord.returncode == 128 + how.value and "Traceback" not in err, err
            # nothing lost: the partial trajectory and a summary that says why
            s = json.loads((tmp_path / "summary.json").read_text())
            assert s["failure"]["reason"] == f"interrupted by {how.name}"
            assert s["rendezvous"]["success"] is False and s["steps"] > 10
            T = np.load(tmp_path / "trajectory.npz")
            assert T.files == [f.name for f in fields(Trajectory)]  # every array written
            assert T["q"].shape[0] == s["steps"] + 1
    finally:
        for pid in pids_with(f"--pair {pair}"):
            os.kill(pid, signal.SIGKILL)


def test_wall_clock_reports_jitter(tmp_path):
    p = subprocess.run(
        rv("run", "online", "--clock", "wall", "--set", "sim.duration=2", "--pair", f"wall{os.getpid()}",
           "--out", str(tmp_path), "--no-plots", "--json"),
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    t = s["transport"]["coordinator"]
    # every tick run, or dropped for being more than a period late (a busy machine)
    assert t["tick_jitter_s"]["n"] + t["dropped_late_ticks"] == 201 and "missed_deadlines" in t
    assert s["transport"]["agents"]["arm"]["tick_jitter_s"]["n"] > 100
    # real time: 200 ticks of 10 ms cannot take less than 2 s (no upper bound: the
    # machine may be busy)
    assert s["steps"] == 200 and s["distributed"]["run_s"] >= 1.99


def test_router_topology_with_two_pairs_and_no_crosstalk(tmp_path):
    """compose.yaml's topology as local processes: a router, and client-mode agents and
    coordinators of two pairs on distinct endpoints, running at the same time."""
    port = free_port()
    router = subprocess.Popen(
        rv("router", "--listen", f"tcp/127.0.0.1:{port}"), stderr=subprocess.PIPE, text=True
    )
    cfg = tmp_path / "client.json5"
    cfg.write_text(json.dumps({"mode": "client", "connect": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
                               "scouting": {"multicast": {"enabled": False}}}))  # fmt: skip
    procs, coords = [], {}
    try:  # the agents and coordinators wait for the router to listen
        for pair, scheme in (("pA", "online"), ("pB", "offline")):
            scen = f"thesis-{scheme}"
            for role in ("arm", "base"):
                procs.append(
                    agent(
                        role, f"{pair}{os.getpid()}", "--zenoh-config", str(cfg), "--scenario", scen
                    )
                )
            coords[scheme] = subprocess.Popen(
                rv("run", scheme, "--no-spawn", "--unsigned", "--zenoh-config", str(cfg), "--pair", f"{pair}{os.getpid()}",
                   "--out", str(tmp_path / pair), "--no-plots"),
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            )  # fmt: skip
        for c in coords.values():
            _, err = c.communicate(timeout=100)
            assert c.returncode == 0, err
        assert_same_trajectory(tmp_path / "pA", simulate(load_scenario("thesis-online"), "online"))
        assert_same_trajectory(
            tmp_path / "pB", simulate(load_scenario("thesis-offline"), "offline")
        )
    finally:
        for p in [*procs, *coords.values(), router]:
            if p.poll() is None:
                p.terminate()
        for p in [*procs, *coords.values(), router]:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()


def test_the_paced_bare_lockstep_counts_every_tick_and_its_cpu():
    """``bench pairs``' baseline: the bare three-process lockstep at 100 Hz runs every
    tick of its window and reports each process's CPU as a fraction of a core."""
    from coordinator.run.pingpong import paced_lockstep

    out = paced_lockstep(100.0, 1.0)
    assert out["ticks"] == 100 and out["hz"] == 100.0, out
    assert 0.0 < out["hub"] < 2.0, out  # its own process time: busy, within the cores
    for who in ("arm", "base"):  # /proc's clock ticks (10 ms): a quiet second may read 0
        assert 0.0 <= out[who] < 2.0, out
    assert out["total"] == pytest.approx(out["hub"] + out["arm"] + out["base"])


def test_bench_run_reports_the_loop(capsys):
    from coordinator.cli import main

    assert main(["bench", "run", "--seconds", "5", "--wall-seconds", "1", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    lk = d["lockstep"]  # the first 5 s of thesis-online: 500 ticks
    assert lk["equal_to_simulate"] is True and lk["ticks"] == 500
    assert lk["ticks_per_s"] > 0 and lk["round_trip_s"]["arm"]["n"] >= 499
    assert d["wall"]["coordinator_jitter_s"]["n"] == 101
    pp = d["pingpong"]  # the ceiling, measured beside it over the same secured transport
    assert pp["tls"] and pp["round_trips"] >= 490 and pp["per_s"] > 0
    assert d["lockstep_fraction_of_pingpong"] == pytest.approx(lk["ticks_per_s"] / pp["per_s"])
    # the bare three-process lockstep (a hub, two robots), every tick answered by both
    for name, tls in (("lockstep_tls", True), ("lockstep_tcp", False)):
        assert pp[name]["tls"] is tls and pp[name]["ticks"] == 500 and pp[name]["per_s"] > 0
    bare = pp["lockstep_tls"]["per_s"]
    assert d["lockstep_fraction_of_bare_lockstep"] == pytest.approx(lk["ticks_per_s"] / bare)
    assert d["auth"]["signed"]["seal_us"] > 0


def test_agent_help_through_the_main_cli():
    p = subprocess.run(rv("agent", "arm", "--help"), capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and "--watchdog" in p.stdout and "rendezvous agent arm" in p.stdout
    p = subprocess.run(
        rv("agent", "base", "--watchdog", "-1"), capture_output=True, text=True, timeout=60
    )
    assert p.returncode == 2 and "must be > 0" in p.stderr and "Traceback" not in p.stderr


FAULTED = [
    [
        "online",
        "--variant",
        "improved",
        "--estimator",
        "kf",
        "--delay-ms",
        "200",
        "--drop",
        "0.3",
        "--jitter-ms",
        "20",
    ],
    [
        "online",
        "--variant",
        "improved",
        "--mode",
        "decentralized",
        "--estimator",
        "kf",
        "--delay-ms",
        "200",
        "--drop",
        "0.3",
        "--duplicate",
        "0.1",
        "--reorder",
        "0.1",
    ],
    ["offline", "--mode", "decentralized", "--delay-ms", "200", "--drop", "0.5", "--burst", "4"],
]


@pytest.mark.parametrize(
    "args", FAULTED, ids=["centralized-kf", "decentralized-kf", "decentralized-offline"]
)
def test_faulted_runs_over_processes_equal_the_in_process_run(tmp_path, args):
    """A centralized and a decentralized run over real agent processes with faults: with
    the same seeds they give the in-process networked run's trajectory exactly."""
    from coordinator.cli import main

    p = subprocess.run(
        rv("run", *args, "--pair", f"flt{os.getpid()}", "--out", str(tmp_path / "run"), "--no-plots", "--json"),
        capture_output=True, text=True, timeout=110,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert main(["simulate", *args, "--out", str(tmp_path / "sim"), "--no-plots", "--json"]) == 0
    got, want = (
        np.load(tmp_path / "run" / "trajectory.npz"),
        np.load(tmp_path / "sim" / "trajectory.npz"),
    )
    for key in want.files:
        np.testing.assert_array_equal(got[key], want[key], err_msg=key)
    assert s["network"]["mode"] == ("decentralized" if "decentralized" in args else "centralized")
    assert s["network"]["links"]
    if "kf" in args:
        assert s["metrics"]["met"]


def test_decentralized_under_the_wall_clock(tmp_path):
    """Real time, faults in real time: the robots exchange their streams directly."""
    p = subprocess.run(
        rv("run", "online", "--variant", "improved", "--mode", "decentralized", "--clock", "wall",
           "--set", "sim.duration=3", "--estimator", "kf", "--delay-ms", "100", "--drop", "0.3",
           "--pair", f"wdec{os.getpid()}", "--out", str(tmp_path), "--no-plots", "--json"),
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    ee = s["network"]["links"]["base:ee_link"]
    # 300 ticks; a busy machine drops some of the base's late ticks (CI: 166 offered)
    assert ee["offered"] > 100 and 0.2 < ee["drop_rate"] < 0.4 and ee["used"] > 50
    assert s["steps"] == 300 and "failure" not in s
    # the base moved towards the end effector on what it heard of it
    T = np.load(tmp_path / "trajectory.npz")
    d = np.hypot(*(T["base"][:, :2] - T["p_e"][:, :2]).T)
    assert d[-1] < d[0] - 0.5


def test_a_late_coordinator_drops_the_ticks_whose_time_passed(monkeypatch):
    """Wall clock: a coordinator 5.5 periods late skips to the first tick still due (no
    burst of commands computed from the same states), counting 5 dropped; on time, it runs
    the tick asked. Then the one line a slow process says: after the first second, beyond
    1 % of the ticks late."""
    from collections import deque
    from types import SimpleNamespace

    from common.core.realtime import slow_line
    from coordinator.run import wall

    now = [100.0]
    monkeypatch.setattr(wall.time, "monotonic", lambda: now[0])
    monkeypatch.setattr(wall.time, "sleep", lambda s: now.__setitem__(0, now[0] + s))
    loop = wall.WallLoop()
    loop.st = SimpleNamespace(controller=SimpleNamespace(dt=0.01))
    loop.jitter, loop.missed, loop.dropped = deque(), 0, 0
    now[0] = 100.0 + 7 * 0.01 + 0.055  # tick 7 due 5.5 periods ago
    assert loop._tick_wall(7, 100.0) == 12 and loop.dropped == 5 and loop.missed == 0
    assert now[0] == 100.125 and loop.jitter[-1] == pytest.approx(0.005)  # 12: half late
    now[0] = 100.0 + 13 * 0.01 - 0.004  # early: sleeps until due
    assert loop._tick_wall(13, 100.0) == 13 and now[0] == pytest.approx(100.13)
    assert slow_line(0.01, 50, 10, 10) is None  # judged after the first second only
    assert slow_line(0.001, 2000, 10, 10) is None  # 1 % late: keeps its rate
    line = slow_line(0.001, 2000, 15, 10)
    assert line.startswith("this machine does not keep 1000 Hz: 25 of 2000 ticks late")
    assert "--realtime" in line and "--realtime" not in slow_line(0.001, 2000, 15, 10, True)


def _freeze_in_a_wall_run(tmp_path, pair, seconds, victim, freeze_s):
    """A wall-clock online run of ``seconds``; a second after both agents joined, the
    process ``victim(coord, pair)`` names is SIGSTOPped for ``freeze_s`` s. Returns the
    coordinator (ended), its stderr lines and its stdout (the summary)."""
    coord = subprocess.Popen(
        rv("run", "online", "--variant", "improved", "--clock", "wall", "--set",
           f"sim.duration={seconds}", "--pair", pair, "--out", str(tmp_path), "--no-plots",
           "--json", "-v"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    lines = StderrLines(coord)
    try:
        assert lines.wait_for("both agents joined"), lines.text()
        time.sleep(1.0)  # a second of the run behind us (the real-time clock runs on)
        pid = victim(coord, pair)
        os.kill(pid, signal.SIGSTOP)
        time.sleep(freeze_s)
        os.kill(pid, signal.SIGCONT)
        out = coord.stdout.read()  # the summary, read before waiting (a full pipe blocks)
        coord.wait(timeout=60)
    finally:
        for p in pids_with(f"--pair {pair}"):
            os.kill(p, signal.SIGKILL)
    return coord, lines, out


def test_a_frozen_coordinator_records_every_row_and_says_it_fell_behind(tmp_path):
    """SIGSTOP of the coordinator for 0.5 s under the wall clock: resumed, it drops the
    ticks whose time passed (their rows hold the newest states) rather than catching up,
    says in one line that the machine did not keep the rate, and the run completes with
    every row."""
    coord, lines, out = _freeze_in_a_wall_run(
        tmp_path, f"cfrz{os.getpid()}", 4, lambda coord, pair: coord.pid, 0.5
    )
    assert coord.returncode == 0, lines.text()
    s = json.loads(out)
    t = s["transport"]["coordinator"]
    assert t["dropped_late_ticks"] >= 40, t  # the freeze's 50 ticks, less a loaded stop
    assert "this machine does not keep 100 Hz" in lines.text()
    T = np.load(tmp_path / "trajectory.npz")
    assert s["steps"] == 400 and len(T["t"]) == 401 and np.all(np.isfinite(T["q"]))


@pytest.mark.parametrize("freeze_s", [0.4, 3.0])
def test_a_frozen_agent_stops_the_other_robot_under_the_wall_clock(tmp_path, freeze_s):
    """SIGSTOP of the base for 0.4 s: within 3 periods the arm is commanded to zero, the
    gap is recorded and the run goes on — and the base, resumed, drops the ticks whose
    time passed instead of running them with its last command (no jump); for 3 s: its
    session's lease (1 s) runs out and the run fails with the partial trajectory
    written."""

    def the_base(coord, pair):
        (base,) = pids_with(f"agents.base --pair {pair}")
        return base

    coord, _, _ = _freeze_in_a_wall_run(
        tmp_path, f"frz{int(freeze_s * 10)}x{os.getpid()}", 5, the_base, freeze_s
    )
    s = json.loads((tmp_path / "summary.json").read_text())
    # the freeze's gap (a loaded machine may add a short spurious one)
    gaps = [g for g in s["transport"]["coordinator"]["stale_gaps"] if g["agent"] == "base"]
    gap = max(gaps, key=lambda g: g["ticks"])
    # the gap lasts the freeze, or until the lease ends the run
    assert gap["agent"] == "base" and gap["ticks"] >= 0.5 * min(freeze_s, 1.0) / 0.01
    T = np.load(tmp_path / "trajectory.npz")
    i = gap["from_tick"]
    # the last command before the gap moved the arm; every one in the gap is zero
    assert np.all(T["qdot"][i : i + min(gap["ticks"], len(T["qdot"]) - i - 1)] == 0.0)
    if freeze_s < 1.0:
        assert coord.returncode == 0 and "failure" not in s
        base = s["transport"]["agents"]["base"]
        assert base["dropped_late_ticks"] >= 0.5 * freeze_s / 0.01
        # where: the freeze is the longest stall listed, a second or more into the run
        tick, ticks = max(base["stalls"], key=lambda st: st[1])
        assert ticks >= 0.5 * freeze_s / 0.01 and tick >= 100
        # where a jump would come from: the rows of the freeze and of the resume. A tick moves
        # the base ≤ 1 cm; the jump (the stale ticks run at once after the resume) was
        # 0.15-0.22 m. A loaded coordinator may hear none of the base's states for a few rows
        # (rows that do not move it) and then several ticks' motion in one (0.05-0.06 m seen
        # beside a busy process): each row may move it 1 cm for itself and for every
        # unmoved row since the last that moved — counted after the freeze only, whose own
        # unmoved rows are what a jump would make up for
        after, end = i + gap["ticks"], i + gap["ticks"] + 20
        step = np.hypot(*np.diff(T["base"][i:end, :2], axis=0).T)
        unmoved = 0
        for row, st in enumerate(step, start=i + 1):
            assert st < 0.01 * (1 + unmoved) + 0.02, (row, st, unmoved, step.tolist())
            unmoved = unmoved + 1 if st == 0.0 and row > after else 0
    else:
        assert coord.returncode == 1 and "base agent disappeared" in s["failure"]["reason"]


def test_lockstep_waits_for_a_frozen_agent_and_still_equals_simulate(tmp_path):
    """Lockstep has no deadline: an agent stopped (SIGSTOP) for 2.5 s — longer than the wall
    clock's 1 s lease, as a process starved on a busy machine may be — is waited for, and
    the run ends as the in-process one, bit for bit (before, "the arm agent disappeared")."""
    pair = f"lsfrz{os.getpid()}"
    coord = subprocess.Popen(
        rv("run", "online", "--variant", "improved", "--pair", pair, "--out", str(tmp_path),
           "--no-plots", "--json", "-v"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    lines = StderrLines(coord)
    try:
        assert lines.wait_for("both agents joined"), lines.text()
        (arm,) = pids_with(f"agents.arm --pair {pair}")
        os.kill(arm, signal.SIGSTOP)
        time.sleep(2.5)  # the freeze itself (what is injected), not a wait for a result
        assert coord.poll() is None, "the run ended before the freeze"
        os.kill(arm, signal.SIGCONT)
        out = coord.stdout.read()
        coord.wait(timeout=100)
    finally:
        for pid in pids_with(f"--pair {pair}"):
            os.kill(pid, signal.SIGKILL)
    assert coord.returncode == 0, lines.text()
    assert "failure" not in json.loads(out)
    sim = simulate(load_scenario("thesis-online"), "online", variant="improved")
    assert_same_trajectory(tmp_path, sim)


def test_make_realtime_says_when_the_os_refuses(monkeypatch):
    from common.core import realtime

    def refuse(*_):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(realtime.os, "sched_setscheduler", refuse)
    said = realtime.make_realtime()
    assert said.startswith("normal priority") and "Operation not permitted" in said
    assert "CAP_SYS_NICE" in said


@pytest.mark.skipif(os.geteuid() != 0, reason="SCHED_FIFO needs root or CAP_SYS_NICE here")
def test_realtime_puts_every_wall_clock_control_thread_at_sched_fifo(tmp_path):
    """``run --realtime --clock wall``: the coordinator's control thread and each
    spawned agent's (their main threads) run under SCHED_FIFO while the run goes on;
    the transport's threads are left as they were."""
    pair = f"rt{os.getpid()}"
    coord = subprocess.Popen(
        rv("run", "online", "--variant", "improved", "--clock", "wall", "--realtime",
           "--pair", pair, "--out", str(tmp_path), "--no-plots", "--set", "sim.duration=60"),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    lines = StderrLines(coord)
    try:
        assert lines.wait_for("realtime: SCHED_FIFO", timeout=120), lines.text()

        def policies():
            agents = pids_with(f"agents.arm --pair {pair}") + pids_with(
                f"agents.base --pair {pair}"
            )
            got = {}
            for pid in [coord.pid, *agents]:
                with contextlib.suppress(OSError):  # gone meanwhile
                    got[pid] = os.sched_getscheduler(pid)  # the main thread's
            return got

        def all_fifo():
            got = policies()
            return len(got) == 3 and set(got.values()) == {os.SCHED_FIFO}

        assert wait_until(all_fifo, timeout=60), policies()
        others = [int(t.name) for t in Path(f"/proc/{coord.pid}/task").iterdir()]
        normal = [t for t in others if t != coord.pid and os.sched_getscheduler(t) != os.SCHED_FIFO]
        assert normal, "the transport's threads keep their normal priority"
    finally:
        coord.kill()
        coord.wait(timeout=60)
        for pid in pids_with(f"--pair {pair}"):
            os.kill(pid, signal.SIGKILL)


def test_a_signal_raised_within_a_compiled_kernel_is_still_an_interruption():
    """A signal handler's exception raised while a numba kernel calls back into Python
    reaches the caller as a SystemError caused by it: it is found behind it."""
    from coordinator.run.driver import Interrupted, signal_cause

    def kernel_call():
        try:
            raise Interrupted(signal.SIGTERM)
        except Interrupted as exc:
            raise SystemError("returned a result with an exception set") from exc

    with pytest.raises(SystemError) as info:
        kernel_call()
    assert signal_cause(info.value, Interrupted).signum == signal.SIGTERM
    assert signal_cause(SystemError("other"), Interrupted) is None
