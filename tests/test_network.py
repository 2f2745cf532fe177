"""The networked simulation: faults, estimators, modes (seeded, in one process)."""

import json
import re

import numpy as np
import pytest

from common.assembly.network import network_config
from common.assembly.run import simulate
from common.config.scenario import load_scenario
from common.control.policies import CommandInbox
from common.core.errors import ConfigError
from common.net.faults import FaultSpec, FaultyLink
from coordinator.cli import main

FAULTY = ["faults.delay=0.2", "faults.drop=0.3"]


def run(scheme, *ov, variant="improved"):
    return simulate(load_scenario(f"thesis-{scheme}", overrides=list(ov)), scheme, variant=variant)


@pytest.fixture(scope="module")
def plain_online():
    return run("online")


def test_no_faults_keeps_the_plain_path(plain_online):
    """Zero faults with kf or decentralized still reach the same rendezvous."""
    for ov in (
        ['network.estimator="kf"'],
        ['network.mode="decentralized"'],
        ['network.mode="decentralized"', 'network.estimator="kf"'],
    ):
        r = run("online", *ov)
        assert r.summary.to_dict()["rendezvous"]["success"]
        assert (
            r.summary.to_dict()["rendezvous"]["t_switch"]
            == plain_online.summary.to_dict()["rendezvous"]["t_switch"]
        )
        assert (
            abs(
                r.summary.to_dict()["rendezvous"]["xy_distance"]
                - plain_online.summary.to_dict()["rendezvous"]["xy_distance"]
            )
            < 1e-5
        )


def test_decentralized_without_faults_equals_centralized_exactly(plain_online):
    r = run("online", 'network.mode="decentralized"')
    for key in ("q", "base", "v", "omega"):
        np.testing.assert_array_equal(
            r.trajectory.to_dict()[key], plain_online.trajectory.to_dict()[key]
        )


@pytest.mark.parametrize("scheme", ["online", "offline"])
@pytest.mark.parametrize("mode", ["centralized", "decentralized"])
def test_with_the_estimator_both_modes_meet_at_200ms_30pct(scheme, mode):
    base = run(scheme, f'network.mode="{mode}"', 'network.estimator="kf"')
    r = run(scheme, f'network.mode="{mode}"', 'network.estimator="kf"', *FAULTY)
    m, m0 = r.summary.to_dict()["metrics"], base.summary.to_dict()["metrics"]
    assert m["met"], m  # within 1 cm and 0.02 rad
    assert m["time_to_rendezvous"] <= 1.2 * m0["time_to_rendezvous"]
    assert r.summary.to_dict()["network"]["links"]


def test_naive_centralized_online_falls_behind():
    m = run("online", *FAULTY).summary.to_dict()["metrics"]
    assert not m["met"] and m["final_xy_error"] > 0.1


def test_runs_are_seeded():
    a = run("online", 'network.estimator="kf"', *FAULTY, "faults.jitter=0.05")
    b = run("online", 'network.estimator="kf"', *FAULTY, "faults.jitter=0.05")
    c = run("online", 'network.estimator="kf"', *FAULTY, "faults.jitter=0.05", "network.seed=3")
    np.testing.assert_array_equal(a.trajectory.base, b.trajectory.base)
    assert not np.array_equal(a.trajectory.base, c.trajectory.base)


def test_a_dead_command_link_trips_the_watchdog():
    r = run("online", 'faults.links=["base_cmd:drop=1"]')
    s = r.summary.to_dict()
    assert s["metrics"]["stalled"] is False  # never any command: the base never moves
    np.testing.assert_array_equal(r.trajectory.base[-1], r.trajectory.base[0])
    r = run("online", 'faults.links=["base_cmd:delay=0.8"]', "network.watchdog=0.5")
    assert (
        r.summary.to_dict()["network"]["watchdog_trips"] >= 1
        and r.summary.to_dict()["metrics"]["stalled"]
    )


def test_command_inbox_applies_only_the_newest_fresh_command():
    from common.control.policies import Stamped

    inbox = CommandInbox(FaultyLink(FaultSpec(), 0), watchdog=0.05)
    inbox.offer(Stamped(5, "new"), 0.05)
    assert inbox.current(0.05).data == "new"
    inbox.offer(Stamped(3, "old"), 0.03)  # arrives late, behind a newer one
    inbox.offer(Stamped(5, "new"), 0.05)  # a duplicate
    assert inbox.current(0.05).data == "new" and inbox.ignored == 2
    assert inbox.current(0.10).data == "new"
    assert inbox.current(0.11) is None and inbox.trips == 1  # too old: zero velocity


def test_network_config_overrides_and_errors():
    sc = load_scenario(
        "thesis-online",
        overrides=["faults.drop=0.1", 'faults.links=["arm_cmd:drop=0.5", "ee_state:delay=0.3"]'],
    )
    cfg = network_config(sc)
    assert cfg.links["arm_cmd"].drop == 0.5 and cfg.links["base_cmd"].drop == 0.1
    assert cfg.links["ee_state"].delay == 0.3
    for bad, said in (
        ('faults.links=["nolink:drop=1"]', "unknown link 'nolink'"),
        ('faults.links=["arm_cmd:speed=1"]', "unknown key 'speed' in 'arm_cmd:speed=1'"),
        ('faults.links=["arm_cmd:color=red"]', "unknown key 'color'"),  # it is LINK:key=value
        ('faults.links=["arm_cmd:drop=lots"]', "arm_cmd:drop takes a number, got 'lots'"),
        ('faults.links=["arm_cmd"]', "expected 'LINK:key=value'"),
        ("faults.drop=2", "faults.drop"),
    ):
        with pytest.raises(ConfigError, match=re.escape(said)):
            network_config(load_scenario("thesis-online", overrides=[bad]))


def test_sweep_writes_its_table(tmp_path, capsys):
    code = main(["sweep", "--schemes", "online", "--modes", "centralized,decentralized", "--delays-ms", "0,200",
                 "--drops", "0,0.3", "--estimators", "none,kf", "--seeds", "0", "--out", str(tmp_path), "--json"])  # fmt: skip
    assert code == 0
    d = json.loads(capsys.readouterr().out)
    assert d["runs"] == 16 and len(d["rows"]) == 16
    assert (tmp_path / "sweep.csv").read_text().count("\n") == 17
    assert (tmp_path / "heatmap_online.png").stat().st_size > 10_000
    row = next(
        r
        for r in d["rows"]
        if r["mode"] == "centralized"
        and r["estimator"] == "kf"
        and r["delay_ms"] == 200
        and r["drop"] == 0.3
    )
    assert row["met"] and row["ttr_ratio"] <= 1.2
    assert "| online | centralized | kf | 200 | 0.3 |" in (tmp_path / "table.md").read_text()


def test_sweep_no_plots_says_it_wrote_the_table_only(tmp_path, capsys):
    code = main(["sweep", "--schemes", "online", "--modes", "centralized", "--delays-ms", "0",
                 "--drops", "0", "--estimators", "none", "--seeds", "0", "--no-plots",
                 "--out", str(tmp_path)])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0 and "; table in" in out and "heatmaps" not in out.splitlines()[-1]
    assert not list(tmp_path.glob("heatmap_*.png"))


def test_ctrl_c_on_a_sweep_keeps_the_finished_runs_and_resume_runs_only_the_rest(tmp_path):
    """Ctrl-C (SIGINT) after some runs finished: exit 130, the finished rows in
    sweep.partial.json and the command that goes on; --resume runs only the rest, and the
    table then holds every run, as an uninterrupted sweep's."""
    import signal
    import subprocess
    import sys

    from tests.test_distributed import StderrLines

    grid = ["--schemes", "offline", "--modes", "centralized", "--delays-ms", "0,100,200",
            "--drops", "0,0.3", "--estimators", "none", "--seeds", "0,1", "--no-plots",
            "--workers", "1"]  # fmt: skip
    cmd = [sys.executable, "-m", "coordinator.cli", "sweep", *grid]
    p = subprocess.Popen([*cmd, "--out", str(tmp_path)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)  # fmt: skip
    lines = StderrLines(p)
    try:
        assert lines.wait_for("] 2/12 runs"), lines.text()
        p.send_signal(signal.SIGINT)
        p.stdout.read()
        assert p.wait(timeout=60) == 130, lines.text()
    finally:
        p.kill()
    err = lines.text()
    assert "Traceback" not in err and "sweep interrupted" in err, err
    kept = json.loads((tmp_path / "sweep.partial.json").read_text())
    assert 2 <= len(kept) < 12 and not (tmp_path / "table.md").exists()
    hint = err.split("go on with: rendezvous ", 1)[1].split()
    assert hint[0] == "sweep" and hint[-2:] == ["--resume", str(tmp_path)]
    r = subprocess.run([*cmd[:3], *hint], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"sweep: 12 runs ({len(kept)} kept from" in r.stderr
    rows = json.loads((tmp_path / "sweep.json").read_text())
    assert len(rows) == 12 and not (tmp_path / "sweep.partial.json").exists()
    by_key = {tuple(x[k] for k in ("delay_ms", "drop", "seed")): x for x in rows}
    for x in kept:  # the kept rows are in the table as they finished
        key = (x["delay_ms"], x["drop"], x["seed"])
        assert by_key[key]["final_xy_error"] == x["final_xy_error"]


def test_sweep_bad_arguments(capsys):
    assert main(["sweep", "--drops", "0.3,,0.5"]) == 2
    assert "an empty item" in capsys.readouterr().err
    assert main(["sweep", "--drops", "2"]) == 2
    assert main(["sweep", "--modes", "anarchic"]) == 2
    assert main(["sweep", "--delays-ms", "x"]) == 2
