"""The command line: output, exit codes, help and errors (no tracebacks)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from coordinator.cli import build_parser, main
from tests.conftest import DATA


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_plan_json_has_the_contract_keys(capsys):
    code, out, err = run(capsys, "plan", "--json")
    assert code == 0, err
    d = json.loads(out)
    for key in (
        "method",
        "q_f",
        "p_f",
        "a_f",
        "H",
        "z_error",
        "phi_error",
        "iterations",
        "converged",
        "elapsed_s",
    ):
        assert key in d
    assert len(d["q_f"]) == 7 and len(d["p_f"]) == 3 and len(d["a_f"]) == 3
    assert d["converged"] is True and d["method"] == "redundancy"
    assert abs(d["z_error"]) < 1e-6 and abs(d["p_f"][2] - 0.5) < 1e-6


def test_plan_human_table(capsys):
    code, out, _ = run(capsys, "plan", "--scenario", "thesis-offline", "--termination", "adaptive")
    assert code == 0
    assert "converged" in out and "yes" in out and "tolerance" in out


def test_plan_global_reports_the_gap(capsys):
    code, out, _ = run(
        capsys, "plan", "--method", "global", "--set", "planner.global.starts=3", "--json"
    )
    assert code == 0
    d = json.loads(out)
    assert d["method"] == "global" and d["H"] >= d["local_H"] - 1e-9 and "H_gap" in d


def test_lagrange_thesis_run_fails_clearly(capsys):
    code, out, err = run(capsys, "plan", "--scenario", "thesis-lagrange", "--json")
    assert code == 1
    assert json.loads(out)["converged"] is False
    assert err.startswith("rendezvous: error: plan did not converge") and "Traceback" not in err


def test_unreachable_height_fails_clearly(capsys):
    code, out, err = run(capsys, "plan", "--set", "task.z_f=2.5", "--json")
    assert code == 1
    assert json.loads(out)["converged"] is False
    assert "out of reach" in err


@pytest.mark.parametrize(
    "argv",
    [
        ["plan", "--set", "task.zf=1"],
        ["plan", "--set", "arm.active_joints=[2, 8]"],
        ["plan", "--set", "arm.q0=[0, 0, 0]"],
        ["plan", "--scenario", "nope"],
        ["plan", "--config", "/nonexistent/file.toml"],
        ["bench", "plan", "--repeat", "0"],
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv):
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("rendezvous: error:")


def test_config_with_another_urdf(capsys, tmp_path):
    cfg = tmp_path / "arm6.toml"
    cfg.write_text(
        f'[arm]\nurdf = "{DATA / "arm6.urdf"}"\nee_frame = "tool0"\n'
        'active_joints = [2, 3, 5]\nq0 = [0.3, -0.5, 1.0, -0.7, 0.4, 0.6]\nmount = "flat"\n'
        "[task]\nz_f = 0.7\nphi_d = 1.2\n"
    )
    code, out, err = run(
        capsys, "plan", "--config", str(cfg), "--json", "--termination", "adaptive"
    )
    assert code == 0, err
    assert len(json.loads(out)["q_f"]) == 6


def test_every_help_is_complete(capsys):
    parser = build_parser()
    for argv in (
        ["--help"],
        ["plan", "--help"],
        ["simulate", "--help"],
        ["demo", "--help"],
        ["bench", "simulate", "--help"],
        ["bench", "--help"],
        ["bench", "plan", "--help"],
        ["scenarios", "--help"],
    ):
        with pytest.raises(SystemExit) as e:
            parser.parse_args(argv)
        assert e.value.code == 0
        out = capsys.readouterr().out
        assert "usage: rendezvous" in out
    with pytest.raises(SystemExit):
        parser.parse_args(["plan", "--help"])
    out = capsys.readouterr().out
    for flag in ("--scenario", "--config", "--method", "--termination", "--set", "--json"):
        assert flag in out


def test_bench_plan_prints_ratio(capsys):
    code, out, _ = run(capsys, "bench", "plan", "--repeat", "1", "--json")
    assert code == 0
    d = json.loads(out)
    assert d["speedup"] > 0 and d["exact"]["iterations"] == 1800
    assert d["speedup"] == pytest.approx(d["finite_difference"]["seconds"] / d["exact"]["seconds"])


def test_scenarios_lists_shipped(capsys):
    code, out, _ = run(capsys, "scenarios")
    assert code == 0 and "thesis-online" in out
    code, out, _ = run(capsys, "scenarios", "--keys")
    assert code == 0 and "planner.redundancy.k_H" in out and "base.start" in out


def test_console_script_runs_as_a_process():
    p = subprocess.run(
        [sys.executable, "-m", "coordinator.cli", "plan", "--set", "planner.redundancy.steps=abc"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert p.returncode == 2 and "Traceback" not in p.stderr


@pytest.mark.parametrize("command", ["simulate", "run", "sweep", "demo"])
def test_a_bad_output_location_is_refused_before_anything_runs(capsys, tmp_path, command):
    a_file = tmp_path / "a-file"
    a_file.write_text("not a folder")
    argv = {
        "simulate": ["simulate", "online"],
        "run": ["run", "online", "--pair", "badout"],
        "sweep": ["sweep"],
        "demo": ["demo"],
    }[command]
    for out in (a_file, a_file / "below", Path("/proc/no-such-dir/x")):
        code, stdout, err = run(capsys, *argv, "--out", str(out))
        assert code == 2, (out, err)
        assert err.count("\n") == 1 and err.startswith("rendezvous: error: --out"), err
        assert stdout == ""
    assert a_file.read_text() == "not a folder"


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("rendezvous ")


def test_the_faithful_online_variant_says_why_it_does_not_succeed(capsys, tmp_path):
    code, out, _ = run(capsys, "simulate", "online", "--no-plots", "--out", str(tmp_path / "a"))
    assert code == 0
    assert "met                   NO" in out and "drifts after its switch by design" in out
    code, out, _ = run(
        capsys, "simulate", "online", "--variant", "improved", "--no-plots", "--out",
        str(tmp_path / "b"),
    )  # fmt: skip
    assert "met                   yes" in out and "why not" not in out


def test_progress_bar_only_on_a_terminal_and_never_with_json(tmp_path):
    """Under a pseudo-terminal a run longer than the threshold (here 0 s, so that the
    machine's speed cannot decide it) draws its bar; --json keeps stdout a single JSON
    object."""
    import os
    import pty

    cmd = [sys.executable, "-m", "coordinator.cli", "simulate", "online", "--no-plots",
           "--set", "sim.duration=60", "--out", str(tmp_path), "--force"]  # fmt: skip
    pid, fd = pty.fork()
    if pid == 0:  # pragma: no cover - the child
        os.environ["RENDEZVOUS_PROGRESS_AFTER"] = "0"
        os.execv(sys.executable, cmd)
    chunks = []
    while True:
        try:
            data = os.read(fd, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    os.waitpid(pid, 0)
    text = b"".join(chunks).decode(errors="replace")
    assert "simulating [" in text and "/6000" in text
    env = {**os.environ, "RENDEZVOUS_PROGRESS_AFTER": "0"}
    p = subprocess.run([*cmd, "--json"], capture_output=True, text=True, timeout=120, env=env)
    assert p.returncode == 0 and "simulating" not in p.stdout
    json.loads(p.stdout)


@pytest.mark.parametrize(
    ("size", "lost"),
    [("64k", {"trajectory.npz", "trajectory.csv", "run.mcap"}), ("3m", {"run.mcap"})],
)
def test_a_full_disk_leaves_no_half_file_one_line_and_a_summary_that_says_so(tmp_path, size, lost):
    """Outputs go to a temporary name and are renamed: on a small file system the run
    fails with one line, leaves no file that would load with missing arrays, and what
    still fits is written — the summary last, naming what is not there (or, with no room
    for it either, an empty INCOMPLETE marks the folder). At 3 MiB the disk fills within
    run.mcap, whose writer printed a line per message it could not write (19,760)."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    m = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mnt)],
                       capture_output=True, text=True)  # fmt: skip
    if m.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {m.stderr.strip()}")
    try:
        p = subprocess.run(
            [sys.executable, "-m", "coordinator.cli", "simulate", "online", "--variant",
             "improved", "--no-plots", "--out", str(mnt / "run")],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        said = [ln for ln in p.stderr.splitlines() if not ln.endswith(" ...")]  # progress
        assert p.returncode == 1 and len(said) == 1, p.stderr[:2000]
        assert "No space left on device" in p.stderr
        names = {x.name for x in (mnt / "run").iterdir()}
        assert not any(n.endswith(".tmp") for n in names) and not names & lost, names
        if "summary.json" in names:
            s = json.loads((mnt / "run" / "summary.json").read_text())
            assert set(s["incomplete"]["not_written"]) == lost
            assert "No space left on device" in s["incomplete"]["reason"]
            assert set(s["files"]) & {"trajectory_npz", "run_mcap"} == (
                set() if "trajectory.npz" in lost else {"trajectory_npz"}
            )
        else:
            assert "INCOMPLETE" in names
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


def _config(tmp_path, data: bytes) -> str:
    p = tmp_path / "scenario.toml"
    p.write_bytes(data)
    return str(p)


@pytest.mark.parametrize(
    ("data", "said"),
    [
        ("[sim]\nduration = 5.0\n".encode("utf-16"), "UTF-16 text"),
        (bytes(range(256)) * 4, "binary data"),
        (b"[sim]\nduration = 5.0 # \xe9t\xe9 (latin-1)\n", "not UTF-8"),
        (b"v = " + b"[" * 5000 + b"]" * 5000 + b"\n", "nest too deeply"),
        (b"# " + b"x" * (2 << 20) + b"\n", "larger than 1 MiB"),
    ],
    ids=["utf16", "binary", "latin1", "deep", "huge"],
)
def test_a_config_that_is_not_a_toml_file_is_one_line(capsys, tmp_path, data, said):
    code, _out, err = run(capsys, "plan", "--config", _config(tmp_path, data))
    assert code == 2 and said in err and "Traceback" not in err
    assert err.count("\n") == 1 and len(err) < 800, err[:300]


def test_a_config_folder_and_a_long_out_component_are_one_line(capsys, tmp_path):
    code, _out, err = run(capsys, "plan", "--config", str(tmp_path))
    assert code == 2 and "is a folder" in err and err.count("\n") == 1
    long = tmp_path / ("x" * 300) / "run"
    code, _out, err = run(capsys, "simulate", "offline", "--no-plots", "--out", str(long))
    assert code == 2 and "File name too long" in err and err.count("\n") == 1
    assert len(err) < 500  # the 300 characters clipped


def test_a_huge_value_is_named_not_echoed(capsys):
    code, _out, err = run(capsys, "plan", "--set", "sim.duration=" + "9" * 100_000 + "x")
    assert code == 2 and err.count("\n") == 1 and len(err) < 1000 and "more characters" in err


@pytest.mark.parametrize("key", ["base.wheel_radius=1e-320", "base.track=1e-9", "base.wheelbase=0"])
def test_a_robot_smaller_than_any_physical_one_is_refused(capsys, key):
    code, _out, err = run(capsys, "plan", "--set", key)
    assert code == 2 and key.split("=")[0] in err and err.count("\n") == 1


def test_one_verdict_met_on_the_console_and_in_the_summary(capsys, tmp_path):
    """The MuJoCo online run (6.76 mm for b = 5 mm) printed "success NO" while its summary
    said met: one verdict now, the same words and values everywhere."""
    pytest.importorskip("mujoco", reason="the MuJoCo plant needs the mujoco package")
    argv = ["simulate", "online", "--variant", "improved", "--plant", "mujoco", "--no-plots"]
    code, out, err = run(capsys, *argv, "--out", str(tmp_path / "a"))
    assert code == 0, err
    assert "met                   yes" in out and "success" not in out
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert s["rendezvous"]["success"] is s["metrics"]["met"] is True
    assert s["rendezvous"]["why_not"] == []


def test_a_retired_success_key_says_what_replaced_it(capsys):
    code, _out, err = run(capsys, "plan", "--set", "success.xy_tolerance=0.002")
    assert code == 2 and "use success.meet_xy" in err and err.count("\n") == 1


def test_a_refused_run_leaves_no_empty_run_folder(capsys, tmp_path, monkeypatch):
    """simulate --plant ros2 is refused after the output folder is chosen: neither the
    default runs/<time>-… folder nor an --out folder made for it stays behind, empty."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("RENDEZVOUS_RUNS")  # the default runs/ of the current folder
    code, _out, err = run(capsys, "simulate", "online", "--plant", "ros2", "--no-plots")
    assert code == 2, err
    assert (tmp_path / "runs").is_dir() and not any((tmp_path / "runs").iterdir())
    code, _out, err = run(capsys, "simulate", "online", "--plant", "ros2", "--out", "mine")
    assert code == 2 and not (tmp_path / "mine").exists(), err


def test_a_busy_port_and_a_zenoh_config_folder_are_plain_lines(capsys, tmp_path):
    """No Rust source paths in the line (".../tcp.rs:61"), and a folder is not "not found"."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        code, _out, err = run(capsys, "run", "online", "--no-spawn", "--unsigned", "--listen",
                              f"tcp/127.0.0.1:{port}", "--out", str(tmp_path / "a"))  # fmt: skip
    assert code == 1 and "Address already in use" in err and ".rs:" not in err, err
    assert err.count("\n") == 1 and not (tmp_path / "a").exists()
    code, _out, err = run(capsys, "run", "online", "--zenoh-config", str(tmp_path), "--unsigned",
                          "--no-spawn", "--out", str(tmp_path / "b"))  # fmt: skip
    assert code == 2 and "is a folder" in err and err.count("\n") == 1, err


def test_an_unreadable_or_damaged_trajectory_is_named_for_what_it_is(capsys, tmp_path, monkeypatch):
    run_dir = tmp_path / "r"
    assert main(["simulate", "offline", "--no-plots", "--out", str(run_dir)]) == 0
    capsys.readouterr()
    npz = run_dir / "trajectory.npz"
    npz.write_bytes(npz.read_bytes()[:1000])
    code, _out, err = run(capsys, "plot", str(run_dir))
    assert code == 1 and "cut short or not an .npz" in err, err

    def refused(*_a, **_k):  # a file of another user's, mode 600 (root reads anything)
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr("numpy.load", refused)
    code, _out, err = run(capsys, "plot", str(run_dir))
    assert code == 1 and "not readable (permission denied)" in err, err
