"""Integration: the autonomous pair — two agent processes over Zenoh and no coordinator.
pytest spawns the agents (or the launcher, which only spawns and collects them)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import msgpack
import numpy as np
import pytest

from common.io.agent_record import read_session, sessions
from common.net.transport import free_port
from tests.test_distributed import PY, StderrLines, pids_with, rv, wait_until

pytestmark = pytest.mark.timeout(300)
ONLINE = ["--scenario", "thesis-online", "--variant", "improved"]
FAULTS = ["--estimator", "kf", "--delay-ms", "200", "--drop", "0.3"]


def _frames(folder, role) -> int:
    """The newest tick agent ``role`` has recorded a state of (0: none yet)."""
    try:
        found = sessions(folder / role)
    except Exception:
        return 0
    ticks = [
        msgpack.unpackb(p)["tick"] for d in found.values() for _, p in read_session(d)["states"]
    ]
    return max(ticks, default=0)


def _same(got_dir, want_dir) -> None:
    got, want = np.load(got_dir / "trajectory.npz"), np.load(want_dir / "trajectory.npz")
    for key in want.files:
        np.testing.assert_array_equal(got[key], want[key], err_msg=key)


def test_the_launcher_is_not_in_the_loop(tmp_path):
    """``run --mode autonomous`` with 200 ms delay and 30 % loss: the base frozen for
    1 s (SIGSTOP; twice the arm's 0.5 s watchdog, so that the arm's wait sees the silence
    however late a loaded machine wakes it — frozen for just the watchdog's 0.5 s, the
    arm saw it only when it happened to wake within the last milliseconds before the
    base's next state, and on CI beside stress-ng it did not), then the launcher SIGKILLed mid-run — both robots still finish and
    record every tick, and their records collected give ``simulate --mode
    decentralized``'s trajectory bit for bit, met."""
    pair = f"aut{os.getpid()}"
    out = tmp_path / "run"
    launcher = subprocess.Popen(
        rv("run", "online", *ONLINE[2:], "--mode", "autonomous", *FAULTS, "--pair", pair,
           "--out", str(out), "--no-plots", "--json"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    said = StderrLines(launcher)
    records = out / "agents"
    try:
        assert wait_until(lambda: _frames(records, "base") > 500, 120), said.text()
        (base,) = pids_with(f"agents.base --pair {pair}")
        os.kill(base, signal.SIGSTOP)
        try:
            frozen = _frames(records, "arm")
            wait_until(lambda: False, 1.0)  # the freeze's length: what is being tested
            # lockstep: the arm waited for it — at most the base's states in flight as it
            # froze (one ahead of the arm's) let it run on, to two ticks beyond
            assert _frames(records, "arm") <= frozen + 2
        finally:
            os.kill(base, signal.SIGCONT)
        assert wait_until(lambda: _frames(records, "arm") > 1500, 120), said.text()
        launcher.kill()
        launcher.wait(timeout=30)
        assert wait_until(lambda: not pids_with(f"--pair {pair}"), 120), said.text()
    finally:
        if launcher.poll() is None:
            launcher.kill()
        for pid in pids_with(f"--pair {pair}"):
            os.kill(pid, signal.SIGKILL)
    assert not (out / "summary.json").exists()  # the launcher died before collecting
    p = subprocess.run(rv("collect", str(records / "arm"), str(records / "base"), "--out",
                          str(tmp_path / "collected"), "--no-plots", "--json"),
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["metrics"]["met"] and s["distributed"]["mode"] == "autonomous"
    assert all(o["completed"] for o in s["distributed"]["outcomes"].values())
    assert s["transport"]["agents"]["arm"]["watchdog_trips"] >= 1  # the freeze, seen
    from coordinator.cli import main

    sim = tmp_path / "sim"
    argv = ["simulate", "online", *ONLINE, "--mode", "decentralized", *FAULTS]
    assert main([*argv, "--out", str(sim), "--no-plots"]) == 0
    _same(tmp_path / "collected", sim)


def _agent(role, pair, record, *args):
    return subprocess.Popen(
        [PY, "-m", f"agents.{role}", "--pair", pair, "--autonomous", "--unsigned", "--record",
         str(record), "--set", 'network.mode="decentralized"', *ONLINE, *args],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def test_a_peer_killed_midway_stops_the_other_and_a_restarted_one_resumes(tmp_path):
    """The arm SIGKILLed at half the run: the base stops within its watchdog, says so,
    closes its record as incomplete and waits; a restarted arm pairs again only through
    a fresh handshake (a new epoch) and the pair resumes from where both stand — met."""
    pair = f"rst{os.getpid()}"
    ep = f"tcp/127.0.0.1:{free_port()}"
    base = _agent("base", pair, tmp_path / "base", "--listen", ep)
    said = StderrLines(base)
    arm = _agent("arm", pair, tmp_path / "arm", "--connect", ep, "--once")
    again = None
    try:
        assert wait_until(lambda: _frames(tmp_path, "arm") > 1500, 120), said.text()
        arm.kill()
        arm.wait(timeout=30)
        assert said.wait_for("holding zero velocity until a fresh handshake", timeout=60), (
            said.text()
        )
        (first,) = sessions(tmp_path / "base").values()
        outcome = read_session(first)["meta"]["outcome"]
        assert not outcome["completed"] and "the arm agent" in outcome["reason"]
        p = subprocess.run(rv("collect", str(tmp_path / "arm"), str(tmp_path / "base"), "--out",
                              str(tmp_path / "partial"), "--no-plots", "--json"),
                           capture_output=True, text=True, timeout=120)  # fmt: skip
        assert p.returncode == 1 and "did not complete" in p.stderr, p.stderr
        assert (
            1500 < json.loads((tmp_path / "partial" / "summary.json").read_text())["steps"] < 3000
        )
        again = _agent("arm", pair, tmp_path / "arm", "--connect", ep, "--once")
        assert again.wait(timeout=180) == 0
        assert said.wait_for("session", n=2, timeout=60), said.text()
    finally:
        for p in (base, arm, again):
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGINT)
                p.wait(timeout=30)
    assert len(sessions(tmp_path / "base")) == 2  # a fresh epoch
    p = subprocess.run(rv("collect", str(tmp_path / "arm"), str(tmp_path / "base"), "--out",
                          str(tmp_path / "resumed"), "--no-plots", "--json"),
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["metrics"]["met"] and "resumed" in s["scenario"]
    start = s["distributed"]["start"]
    assert np.hypot(start["base"][0] - 2.3, start["base"][1] + 2.3) > 0.1  # not the old start


def test_the_launched_pair_under_the_wall_clock_meets(tmp_path):
    """Each robot on its own clock from the agreed start; the collected run says how the
    two clocks related."""
    p = subprocess.run(
        rv("run", "online", "--variant", "improved", "--mode", "autonomous", "--clock", "wall",
           "--set", "sim.duration=20", "--pair", f"awl{os.getpid()}", "--out", str(tmp_path), "--no-plots", "--json"),
        capture_output=True, text=True, timeout=200,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["metrics"]["met"] and s["distributed"]["clock"] == "wall"
    clocks = s["distributed"]["clocks"]
    assert abs(clocks["handshake"]["offset_s"]) < 0.1
    # each robot ran or dropped (its time passed, on a loaded machine) each of the 2000
    # ticks; the stamps compared are those of the states both sent: the first, and one
    # after each tick both ran
    states = {}
    for role, st in s["transport"]["agents"].items():
        assert st["tick_jitter_s"]["n"] + st["dropped_late_ticks"] == 2000, (role, st)
        states[role] = 1 + st["tick_jitter_s"]["n"]
    both = clocks["stamp_difference_s"]["n"]
    assert states["arm"] + states["base"] - 2001 <= both <= min(states.values()), (both, states)


def test_an_agent_refuses_autonomy_without_the_decentralized_scheme():
    p = subprocess.run([sys.executable, "-m", "agents.arm", "--autonomous", "--unsigned"],
                       capture_output=True, text=True, timeout=60)  # fmt: skip
    assert p.returncode == 2 and "network.mode = decentralized" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr


def test_a_viewer_certificate_cannot_pose_as_either_robot(tmp_path):
    """Through a router with the pair's keys: a client holding the viewer's (valid)
    certificate answers the base's handshake key, asks it as the arm would, and puts
    forged arm states — the router's access control drops all of it (the agents see none:
    nothing refused at their end), and the pair's run equals the in-process one."""
    import zenoh

    from tests.test_trust3 import _client, _keys, _stop_router

    pair = f"vw{os.getpid()}"
    keys = _keys(tmp_path / "k", pair)
    ep = f"tls/127.0.0.1:{free_port()}"
    router = subprocess.Popen(rv("router", "--keys", str(keys), "--listen", ep),
                              stderr=subprocess.PIPE, text=True)  # fmt: skip
    said = StderrLines(router)
    procs = []
    try:
        assert said.wait_for("rendezvous router listening"), said.text()
        viewer, asker = (_client(ep, keys, keys, "viewer") for _ in range(2))
        prefix = f"rendezvous/{pair}"
        viewer.declare_queryable(f"{prefix}/base/join", lambda q: q.reply(q.key_expr, b"\0" * 64))
        forged = msgpack.packb({"schema": 2, "type": "arm_state", "sender": "arm",
                                "seq": 2**62 - 1, "tick": 0, "stamp": 0, "q": [9.0] * 7,
                                "qdot": [9.0] * 7})  # fmt: skip
        put = viewer.declare_publisher(f"{prefix}/arm/state")
        asked = []  # the viewer's own queryable, or the base's, asked as the arm would
        common = [
            "--pair",
            pair,
            "--autonomous",
            "--once",
            "--keys",
            str(keys),
            "--connect",
            ep,
            "--set",
            'network.mode="decentralized"',
            *ONLINE,
            "--set",
            "sim.duration=5",
        ]
        for role in ("base", "arm"):
            procs.append(subprocess.Popen(
                [PY, "-m", f"agents.{role}", *common, "--record", str(tmp_path / role)],
                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))  # fmt: skip
        lines = [StderrLines(p) for p in procs]
        deadline = time.monotonic() + 240  # the stop guarantee, not a timing
        while any(p.poll() is None for p in procs):
            assert time.monotonic() < deadline, [ln.text() for ln in lines]
            put.put(forged)
            asked += [r for r in asker.get(f"{prefix}/base/join", payload=b"\0" * 64,
                                           timeout=0.2) if r.ok is not None]  # fmt: skip
        assert [p.returncode for p in procs] == [0, 0], [ln.text() for ln in lines]
        assert not asked  # neither the base nor the viewer's own queryable answered
        viewer.close()
        asker.close()
    except zenoh.ZError as exc:
        pytest.fail(f"the viewer could not connect to the router: {exc}")
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
        _stop_router(router, said)
    out = tmp_path / "collected"
    p = subprocess.run(rv("collect", str(tmp_path / "arm"), str(tmp_path / "base"), "--out",
                          str(out), "--no-plots", "--json"),
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    agents = s["transport"]["agents"]  # the forged states and replies never came
    assert agents["base"]["rejected"] == 0 and agents["arm"]["rejected"] == 0
    from coordinator.cli import main

    sim = tmp_path / "sim"
    assert main(["simulate", "online", *ONLINE, "--mode", "decentralized", "--set",
                 "sim.duration=5", "--out", str(sim), "--no-plots"]) == 0  # fmt: skip
    _same(out, sim)
