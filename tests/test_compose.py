"""compose.yaml for real: the deployment in containers (podman and podman-compose, the
OCI runtime runc), each service its own host on the project's network, over mutual TLS
with access control — run by ``deploy/compose_demo.py`` (``make compose-demo``).
Skipped, with the reason, where the containers cannot run."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from common.assembly.run import simulate
from common.config.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
KEYS = ROOT / "build" / "compose" / "keys"
IMAGE = "localhost/rendezvous:latest"
NETWORK = "rendezvous_default"

# one deployment for the module (a machine-wide project name, network and build folder):
# its tests run in one worker, one after the other
pytestmark = [pytest.mark.timeout(900), pytest.mark.xdist_group("compose")]


def _missing() -> str | None:
    for tool in ("podman", "runc"):
        if shutil.which(tool) is None:
            return f"{tool} is not installed (apt install podman runc mmdebstrap)"
    if not (Path(sys.executable).parent / "podman-compose").exists():
        return "podman-compose is not installed (it is in the lock's dev extra)"
    if os.geteuid() != 0:
        return "rootless podman cannot run these containers here"
    return None


if (why := _missing()) is not None:
    pytest.skip(why, allow_module_level=True)


def _env() -> dict:
    return {**os.environ, "CONTAINERS_CONF": str(ROOT / "build" / "compose" / "containers.conf")}


def _podman(*args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(["podman", *args], capture_output=True, text=True, env=_env(),
                          timeout=kw.pop("timeout", 300), **kw)  # fmt: skip


def _compose(*args) -> subprocess.CompletedProcess:
    env = {**_env(), "KEYS": str(KEYS), "RUNS": str(ROOT / "build" / "compose" / "runs")}
    return subprocess.run([str(Path(sys.executable).parent / "podman-compose"), "-f",
                           "compose.yaml", *args], cwd=ROOT, capture_output=True, text=True,
                          env=env, timeout=300)  # fmt: skip


def _mount(*files) -> list:
    out = []
    for rel in files:
        out += ["-v", f"{KEYS / rel}:/keys/{rel}:ro"]
    return out


@pytest.fixture(scope="module")
def deployment():
    """``make compose-demo`` with the deployment left up (router and agents): its
    summary line; torn down after the module."""
    p = subprocess.run([sys.executable, "deploy/compose_demo.py"], cwd=ROOT, capture_output=True,
                       text=True, env={**os.environ, "COMPOSE_DEMO_KEEP": "1"}, timeout=900)  # fmt: skip
    try:
        if p.returncode == 2:
            pytest.skip(f"containers cannot run here: {p.stderr.strip().splitlines()[-1]}")
        assert p.returncode == 0, p.stderr
        yield json.loads(p.stdout.strip().splitlines()[-1])
    finally:
        _compose("down", "-t", "2")


def test_the_compose_run_meets_and_equals_simulate_bit_for_bit(deployment):
    out = Path(deployment["out"])
    assert deployment["met"] and out.is_relative_to(os.environ["RENDEZVOUS_RUNS"])
    sim = simulate(load_scenario(path=ROOT / "deploy" / "scenario.toml"), "online",
                   variant="improved")  # fmt: skip
    got = np.load(out / "trajectory.npz")
    for key, want in sim.trajectory.to_dict().items():
        np.testing.assert_array_equal(got[key], want, err_msg=key)


def test_a_viewer_container_hears_the_states_and_moves_nothing(deployment, tmp_path):
    """A container with the viewer's identity on the network during a second run: it
    hears the states; the run still equals simulate (it moved nothing)."""
    from tests.test_distributed import StderrLines

    name = f"rv-viewer-{os.getpid()}"
    scenario = f"{ROOT / 'deploy' / 'scenario.toml'}:/etc/rendezvous/scenario.toml:ro"
    viewer = subprocess.Popen(
        ["podman", "run", "--rm", "--name", name, "--network", NETWORK, "-v", scenario,
         *_mount("ca.pem", "viewer.pem", "viewer.key"), IMAGE,
         "rendezvous", "view", "--pair", "pair0", "--keys", "/keys", "--connect",
         "tls/router:7447", "--config", "/etc/rendezvous/scenario.toml", "--for", "300"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=_env(),
    )  # fmt: skip
    lines = StderrLines(viewer)
    try:
        assert lines.wait_for("viewing pair"), lines.text()
        # the agents left with the first run's shutdown: start them again, and run the
        # coordinator without letting compose recreate the router under the viewer
        # (`podman start` of one still on its way out would do nothing: wait for the exit)
        agents = ("rendezvous_arm_1", "rendezvous_base_1")
        gone = _podman("wait", "--condition", "exited", *agents, timeout=120)
        assert gone.returncode == 0, f"the first run's agents did not exit: {gone.stderr}"
        assert _podman("start", *agents).returncode == 0
        run = _compose("run", "--rm", "--no-deps", "coordinator")
        assert run.returncode == 0, run.stderr
        _podman("kill", "--signal", "INT", name)
        viewer.wait(timeout=60)
        lines.thread.join(timeout=30)
    finally:
        _podman("rm", "-f", name)
    err = lines.text()
    heard = [ln for ln in err.splitlines() if ln.startswith("heard ")]
    assert heard and int(heard[0].split()[1]) > 1000, err
    sim = simulate(load_scenario(path=ROOT / "deploy" / "scenario.toml"), "online",
                   variant="improved")  # fmt: skip
    got = np.load(ROOT / "build" / "compose" / "runs" / "compose" / "trajectory.npz")
    np.testing.assert_array_equal(got["q"], sim.trajectory.q)


def test_a_container_without_a_certificate_cannot_connect(deployment):
    code = (
        "import json, zenoh\n"
        "c = zenoh.Config()\n"
        "c.insert_json5('mode', '\"client\"')\n"
        "c.insert_json5('connect/endpoints', json.dumps(['tls/router:7447']))\n"
        "c.insert_json5('transport/link/tls', json.dumps({'root_ca_certificate': "
        "'/keys/ca.pem', 'verify_name_on_connect': False}))\n"
        "try:\n    zenoh.open(c)\nexcept Exception:\n    raise SystemExit(3)\n"
    )
    p = _podman("run", "--rm", "--network", NETWORK, *_mount("ca.pem"), IMAGE, "python", "-c", code)
    assert p.returncode == 3, (p.returncode, p.stderr[-500:])


@pytest.mark.parametrize("extra", [[], ["--unsigned"]])
def test_insecure_is_refused_beyond_loopback_in_a_container(deployment, extra):
    p = _podman("run", "--rm", "--network", NETWORK, IMAGE, "rendezvous", "agent", "arm",
                "--pair", "pair0", "--insecure", *extra, "--connect", "tcp/router:7447")  # fmt: skip
    assert p.returncode == 2 and "--unsigned" in p.stderr, p.stderr


def test_the_autonomous_profile_meets_with_no_coordinator(deployment, tmp_path):
    """The compose profile ``autonomous``: the two agents in their containers and the
    router, no coordinator service; their records collected on the host give the
    in-process decentralized run bit for bit."""
    from coordinator.cli import main

    runs = ROOT / "build" / "compose" / "runs" / "autonomous"
    shutil.rmtree(runs, ignore_errors=True)
    names = ("rendezvous_arm-autonomous_1", "rendezvous_base-autonomous_1")
    # the pair's coordinator-driven agents off the network: one base per pair
    _podman("stop", "-t", "5", "rendezvous_arm_1", "rendezvous_base_1", timeout=120)
    try:
        up = _compose("--profile", "autonomous", "up", "-d", "--no-deps", "arm-autonomous",
                      "base-autonomous")  # fmt: skip
        assert up.returncode == 0, up.stderr
        try:
            done = _podman("wait", *names, timeout=600)
        except subprocess.TimeoutExpired:  # say what the robots said, not only that they hung
            logs = [_podman("logs", "--tail", "40", n, timeout=60) for n in names]
            pytest.fail("the autonomous containers did not end in 600 s:\n" + "\n".join(
                f"--- {n}:\n{lg.stdout[-3000:]}{lg.stderr[-3000:]}"
                for n, lg in zip(names, logs, strict=True)))  # fmt: skip
        assert done.stdout.split() == ["0", "0"], (done.stdout, _podman("logs", *names).stderr)
    finally:
        _podman("rm", "-f", *names)
    out = tmp_path / "collected"
    assert main(["collect", str(runs / "arm"), str(runs / "base"), "--out", str(out),
                 "--no-plots"]) == 0  # fmt: skip
    sc = load_scenario(path=ROOT / "deploy" / "scenario.toml",
                       overrides=['network.mode="decentralized"'])  # fmt: skip
    sim = simulate(sc, "online", variant="improved")
    got = np.load(out / "trajectory.npz")
    for key, want in sim.trajectory.to_dict().items():
        np.testing.assert_array_equal(got[key], want, err_msg=key)
