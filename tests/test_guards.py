"""What a user types, found by trying: each ends in one ``rendezvous: error:`` line and
exit 2 (bad input) or 1 (cannot be done), with nothing half-written — or, for what
misled before, with what is true."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from coordinator.cli import main

SHORT = ["--set", "sim.duration=1"]


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line(err: str) -> bool:
    """One error line — after any progress lines ("rendezvous: writing … ...")."""
    lines = [
        ln for ln in err.splitlines() if not (ln.startswith("rendezvous: ") and ln.endswith(" ..."))
    ]
    return len(lines) == 1 and lines[0].startswith("rendezvous: error:") and err.endswith("\n")


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> Path:
    """A short online run folder to read back."""
    out = tmp_path_factory.mktemp("saved") / "run"
    assert main(["simulate", "online", "--no-plots", "--out", str(out), *SHORT]) == 0
    return out


def test_rendering_needs_no_mujoco_gl_in_the_environment(tmp_path):
    """The common package prepares the backend before anything imports mujoco: a physics
    run with MUJOCO_GL unset renders its scene and keeps its data."""
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    p = subprocess.run(
        [sys.executable, "-m", "coordinator.cli", "simulate", "online", "--plant", "mujoco",
         "--out", str(tmp_path / "r"), *SHORT],
        capture_output=True, text=True, timeout=300, env=env,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    for name in ("trajectory.npz", "summary.json", "run.mcap", "scene_start.png"):
        assert (tmp_path / "r" / name).is_file(), (name, p.stderr)


def test_a_figure_that_fails_loses_nothing_the_run_measured(capsys, tmp_path, monkeypatch):
    import coordinator.figures.plots

    def broken(*a, **k):
        raise RuntimeError("no GL context")

    monkeypatch.setattr(coordinator.figures.plots, "figures_of_run", broken)
    code, _, err = run(capsys, "simulate", "online", "--out", tmp_path / "r", *SHORT)
    assert code == 1 and one_line(err) and "figures could not be drawn" in err, err
    for name in ("trajectory.npz", "trajectory.csv", "scenario.json", "summary.json", "run.mcap"):
        assert (tmp_path / "r" / name).is_file(), name


def test_out_empty_and_reused_folders(capsys, tmp_path):
    code, _, err = run(capsys, "simulate", "online", "--out", "", *SHORT)
    assert code == 2 and one_line(err) and "empty path" in err
    d = tmp_path / "r"
    assert run(capsys, "simulate", "online", "--out", d, *SHORT)[0] == 0
    from coordinator.cli._common import run_files

    written = {p.name for p in d.iterdir()}
    assert {n for n in written if not n.endswith(".png")} <= run_files()  # --force knows them
    (d / "notes.txt").write_text("mine")
    code, _, err = run(capsys, "simulate", "online", "--no-plots", "--out", d, *SHORT)
    assert code == 2 and one_line(err) and "--force" in err
    assert (d / "top_view.png").is_file()  # nothing touched
    code, _, err = run(capsys, "simulate", "online", "--no-plots", "--out", d, "--force", *SHORT)
    assert code == 0 and "removed" in err and "top_view.png" in err
    assert not (d / "top_view.png").exists()  # the old run's figure is gone ...
    assert (d / "notes.txt").read_text() == "mine"  # ... what is not a run's file stays
    assert not json.loads((d / "summary.json").read_text()).get("plots")


@pytest.mark.parametrize(
    "argv",
    [["simulate", "online", "--arm-law", "joint-tracking"], ["simulate", "online", "--planner", "global"],
     ["simulate", "offline", "--variant", "improved"]],
)  # fmt: skip
def test_options_that_do_not_apply_are_refused(capsys, tmp_path, argv):
    code, _, err = run(capsys, *argv, "--out", tmp_path / "r")
    assert code == 2 and one_line(err), err
    assert not (tmp_path / "r").exists() or not any((tmp_path / "r").iterdir())


def test_keys_refuses_an_existing_pair_and_a_long_id_without_writing(capsys, tmp_path):
    d = tmp_path / "keys"
    code, _, err = run(capsys, "keys", d, "--pair", "a" * 53)
    assert code == 2 and one_line(err) and "1-52" in err and not d.exists()
    assert run(capsys, "keys", d, "--pair", "a" * 52)[0] == 0  # the longest fits X.509
    secret = (d / ("a" * 52) / "pair.key").read_bytes()
    code, _, err = run(capsys, "keys", d, "--pair", "a" * 52)
    assert code == 2 and one_line(err) and "--rotate" in err
    assert (d / ("a" * 52) / "pair.key").read_bytes() == secret
    assert run(capsys, "keys", d, "--pair", "a" * 52, "--rotate")[0] == 0
    assert (d / ("a" * 52) / "pair.key").read_bytes() != secret


@pytest.mark.parametrize("ep", ["bogus", "tls/127.0.0.1:7447", "tcp/127.0.0.1:99999", "tcp/:7447"])
def test_router_endpoints_are_checked(capsys, ep):
    code, _, err = run(capsys, "router", "--listen", ep)
    assert code == 2 and one_line(err) and ".rs" not in err, err


def test_the_router_ignores_a_keys_entry_that_is_no_pair_id(tmp_path, capsys):
    from coordinator.cli.agent import pairs_of

    assert main(["keys", str(tmp_path), "--pair", "p1"]) == 0
    (tmp_path / "**").mkdir()
    (tmp_path / "**" / "pair.key").write_bytes((tmp_path / "p1" / "pair.key").read_bytes())
    capsys.readouterr()
    assert pairs_of(tmp_path) == ["p1"]
    assert "'**' is not a pair id" in capsys.readouterr().err


@pytest.mark.parametrize("damage", ["truncated", "garbage", "objects"])
@pytest.mark.parametrize("command", ["plot", "compare", "replay"])
def test_a_damaged_trajectory_is_one_line(capsys, tmp_path, saved, damage, command):
    import shutil

    d = tmp_path / "run"
    shutil.copytree(saved, d)
    npz = d / "trajectory.npz"
    if damage == "truncated":
        npz.write_bytes(npz.read_bytes()[:1000])
    elif damage == "garbage":
        npz.write_bytes(b"not a zip at all")
    else:
        np.savez(npz, t=np.array([object()], dtype=object))
    code, _, err = run(capsys, command, d)
    assert code == 1 and one_line(err) and "allow_pickle" not in err, err


@pytest.mark.parametrize(
    "argv", [["--at", "nan"], ["--at", "1000"], ["--at", "-5"], ["--host", "nosuchhost.invalid"],
             ["--host", "10.255.255.1"]],
)  # fmt: skip
def test_replay_refuses_what_it_cannot_show_or_serve(capsys, saved, argv):
    code, _, err = run(capsys, "replay", saved, *argv)
    assert code in (1, 2) and one_line(err), err


def test_why_not_is_the_measured_reason(capsys, tmp_path):
    """800 ms of delay: the base never reaches the end effector — the reason printed is
    the failed tolerance with its numbers, not the faithful variant's drift."""
    for variant in ("thesis", "improved"):
        code, out, _ = run(capsys, "simulate", "online", "--variant", variant, "--no-plots",
                           "--delay-ms", "800", "--out", tmp_path / variant)  # fmt: skip
        assert code == 0
        assert "why not" in out and "base–end-effector xy" in out and "mm >" in out
        assert "drifts after its switch" not in out
        s = json.loads((tmp_path / variant / "summary.json").read_text())
        assert s["rendezvous"]["success"] is False and s["rendezvous"]["why_not"]
    code, out, _ = run(capsys, "simulate", "online", "--no-plots", "--out", tmp_path / "plain")
    assert "drifts after its switch" in out  # the faithful variant without faults: it did


def test_start_up_is_not_a_fault():
    """The first tick comes after the agents' start-up: the coordinator awaits it as long
    as their join (--wait), the later ticks --tick-timeout; a peer's first message is
    awaited for the start-up, the later ones for the peer timeout."""
    import threading
    import time

    from agents.local import _Peer
    from common.net.messages import PhaseState, encode, now_ns
    from common.net.transport import MemoryBus, MemoryNetwork
    from coordinator.run.central import Coordinator
    from coordinator.run.driver import RunOptions

    c = Coordinator.__new__(Coordinator)
    c.o = RunOptions(wait=30.0, tick_timeout=5.0)
    assert c._tick_limit(0) == (30.0, "the agents' start-up: --wait")
    assert c._tick_limit(1) == (5.0, "--tick-timeout")

    net = MemoryNetwork()
    peer = _Peer(MemoryBus(net), "k", PhaseState, timeout=0.05)
    put = MemoryBus(net).publisher("k", "state")
    late = threading.Timer(0.5, lambda: put(encode(PhaseState("base", 1, 0, now_ns()))))
    late.start()  # ten peer timeouts late: still the start-up
    assert peer.wait(0) is not None
    t0 = time.monotonic()
    assert peer.wait(1) is None  # heard once: now the peer timeout holds
    assert time.monotonic() - t0 < 30
