"""Live views and the replay, tested as a user meets them: ``run --live`` and
``rendezvous view`` through a client speaking Foxglove's WebSocket protocol, the 3D
replay through a real headless Chromium."""

from __future__ import annotations

import contextlib
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from common.net.transport import free_port

pytest.importorskip("websockets", reason="the test client speaks WebSocket")
pytest.importorskip("mcap_protobuf.decoder", reason="mcap-protobuf-support decodes the schemas")
from tests.foxglove_client import collect

PY = sys.executable
JOINTS, POSE = "/arm/joint_states", "/base/pose"


def rv(*args) -> list[str]:
    return [PY, "-m", "coordinator.cli", *args]


def _wait_file(path: Path, timeout=60.0) -> None:
    end = time.monotonic() + timeout
    while not path.exists():
        assert time.monotonic() < end, f"{path} was not written"
        time.sleep(0.1)


def _assert_match(got, run_dir: Path) -> int:
    """Every joint state and base pose heard equals the trajectory's row of its tick."""
    T = np.load(run_dir / "trajectory.npz")
    dt = float(T["t"][1] - T["t"][0])
    for t_ns, m in got[JOINTS]:
        k = round(t_ns * 1e-9 / dt)
        assert np.array_equal([j.position for j in m.joints], T["q"][k]), k
    for t_ns, m in got[POSE]:
        k = round(t_ns * 1e-9 / dt)
        assert [m.pose.position.x, m.pose.position.y] == T["base"][k, :2].tolist(), k
    return len(got[JOINTS])


def test_run_live_serves_the_run_over_foxglove_websocket(tmp_path):
    port = free_port()
    out = tmp_path / "run"
    proc = subprocess.Popen(
        rv(
            "run",
            "online",
            "--clock",
            "wall",
            "--set",
            "sim.duration=3",
            "--live",
            str(port),
            "--no-plots",
            "--out",
            str(out),
        ),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        channels, got = collect(f"ws://127.0.0.1:{port}", [JOINTS, POSE, "/phase"], 30)
        assert proc.wait(timeout=60) == 0, proc.stderr.read()
    finally:
        proc.kill()
    assert {"/tf", JOINTS, POSE, "/scene", "/robot_description", "/arm/command"} <= set(channels)
    assert channels[JOINTS]["schemaName"] == "foxglove.JointStates"
    _wait_file(out / "summary.json")
    heard = _assert_match(got, out)
    assert heard >= 200, heard  # 301 ticks at 100 Hz; the client connects during start-up


@pytest.fixture
def keys(tmp_path):
    from coordinator.cli import main

    d = tmp_path / "keys"
    assert main(["keys", str(d), "--pair", "v1"]) == 0
    return d


def test_view_joins_a_secured_pair_and_serves_what_it_hears(tmp_path, keys):
    """A viewer connected to the coordinator's hub sees every tick of a lockstep run. The
    agents are started once the viewer says it is connected (the coordinator waits for
    them, --no-spawn): a lockstep run of 1801 ticks lasts about 1.5 s, less than a client's
    connection may take on a loaded machine, so this waits for the condition, not a time.
    The backlog holds the whole run: with the default 1024 messages a client slowed by a
    busy machine loses the oldest (on CI beside two other workers: 216 of 1801 ticks)."""
    from tests.test_distributed import StderrLines, agent

    hub, port = free_port(), free_port()
    viewer = subprocess.Popen(
        rv("view", "--pair", "v1", "--keys", str(keys), "--connect", f"tls/127.0.0.1:{hub}",
           "--hub", "coordinator", "--port", str(port), "--for", "90", "--backlog", "100000"),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    said = StderrLines(viewer)
    result = {}
    subscribed = threading.Event()

    def listen():
        result["v"] = collect(
            f"ws://127.0.0.1:{port}", [JOINTS, POSE], 80, until=lambda g: len(g[JOINTS]) >= 1801,
            subscribed=subscribed,
        )  # fmt: skip

    client = threading.Thread(target=listen)
    client.start()
    out = tmp_path / "run"
    agents = []
    try:
        assert subscribed.wait(60), "the view advertised its channels"  # before the run
        run = subprocess.Popen(
            rv("run", "offline", "--keys", str(keys), "--pair", "v1", "--listen",
               f"tls/127.0.0.1:{hub}", "--no-spawn", "--wait", "60", "--no-plots", "--out",
               str(out)),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        # connected to the coordinator's hub, subscribed: the agents may start
        assert said.wait_for("messages checked with the pair's key"), said.text()
        hub_ep = ("--connect", f"tls/127.0.0.1:{hub}", "--hub", "coordinator", "--keys", str(keys))
        agents = [agent(role, "v1", *hub_ep) for role in ("arm", "base")]
        _, err = run.communicate(timeout=120)
        assert run.returncode == 0, err
        client.join(timeout=60)
        viewer.send_signal(signal.SIGINT)  # it says what it heard and published, and ends
        viewer.wait(timeout=20)
        said.thread.join(timeout=20)
    finally:
        for p in (*agents, viewer):
            if p.poll() is None:
                p.terminate()
        for p in (*agents, viewer):
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout=20)
    channels, got = result["v"]
    assert channels[POSE]["schemaName"] == "foxglove.PoseInFrame"
    # every state heard is accounted for: shown (two a tick), re-sent or overtaken, dropped
    # unpaired (a newer tick of both robots came first), or still waiting for its pair
    n = {k: int(v) for k, v in re.findall(r"(heard|published|overtaken|unpaired|robot): (\d+)",
                                          said.text().replace("states, published", "published:")
                                          .replace("heard ", "heard: "))}  # fmt: skip
    assert n["heard"] >= 2 * 1801, said.text()  # lockstep: every state (a few re-sent)
    assert 2 * n["published"] + n["overtaken"] + n["unpaired"] + n["robot"] == n["heard"], n
    # every row served is the run's at its tick; on a busy machine a few ticks go unpaired
    # (seen: 66 of 1801 beside stress-ng --cpu 3, every state heard; why is not understood)
    shown = _assert_match(got, out)
    assert shown == n["published"] and shown >= 0.9 * 1801, (shown, said.text())


class _SpyBus:
    """Records what the viewer declares on the network."""

    def __init__(self):
        self.subs, self.other = {}, []

    def subscribe(self, key, callback):
        self.subs[key] = callback

    def __getattr__(self, name):  # publisher, token, queryable, query, watch ...
        self.other.append(name)
        return lambda *a, **k: None


class _Live:
    def __init__(self):
        self.rows = []

    def publish(self, r):
        self.rows.append(r)

    def new_session(self):
        pass


def test_the_viewer_only_subscribes_and_drops_forged_or_replayed_states():
    from common.assembly.factory import arm_from_scenario, objective_from_scenario
    from common.config.scenario import load_scenario
    from common.net.messages import ArmState, BaseState, encode
    from common.security.auth import Envelope
    from coordinator.views.viewer import PairViewer

    sc = load_scenario("thesis-online")
    arm = arm_from_scenario(sc)
    bus, live = _SpyBus(), _Live()
    secret = b"k" * 32
    PairViewer(bus, "v2", sc, arm, objective_from_scenario(sc), live, secret)
    assert bus.other == [] and sorted(bus.subs) == [
        "rendezvous/v2/arm/state",
        "rendezvous/v2/base/state",
    ]
    good, forged = Envelope(secret), Envelope(b"x" * 32)
    a_key, b_key = "rendezvous/v2/arm/state", "rendezvous/v2/base/state"
    arm_msg = encode(ArmState("arm", 1, 5, 0, tuple(sc.arm.q0), (0.0,) * 7))
    base_msg = encode(BaseState("base", 1, 5, 0, (1.0, 2.0, 0.5), (0.0, 0.0)))
    bus.subs[a_key](a_key, forged.seal(a_key, 7, 1, arm_msg))
    bus.subs[b_key](b_key, good.seal(b_key, 7, 1, base_msg))
    assert live.rows == []  # the forged arm state was dropped
    bus.subs[a_key](a_key, good.seal(a_key, 7, 2, arm_msg))
    assert len(live.rows) == 1 and live.rows[0].t == pytest.approx(0.05)
    assert live.rows[0].base.tolist() == [1.0, 2.0, 0.5]
    bus.subs[a_key](a_key, good.seal(a_key, 7, 2, arm_msg))  # replayed
    bus.subs[b_key](b_key, good.seal(b_key, 7, 1, base_msg))  # replayed
    assert len(live.rows) == 1


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _screenshot(url: str, shot: Path, attempts: int = 3, budget_ms: int = 15000) -> None:
    """A screenshot of ``url`` by headless Chromium after ``budget_ms`` of the page's
    virtual time. Chromium runs in its own process group, ended whole when it is done or
    hangs (a start that hangs was seen once on a loaded machine: killed and tried again),
    so no helper of it outlives the call or keeps writing into its profile."""
    import os
    import signal

    errors = []
    for _ in range(attempts):
        profile = tempfile.mkdtemp(prefix="chromium-")
        argv = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", f"--user-data-dir={profile}",
                "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
                "--window-size=1000,700", f"--virtual-time-budget={budget_ms}",
                f"--timeout={2 * budget_ms}", f"--screenshot={shot}", url]  # fmt: skip
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                start_new_session=True)  # fmt: skip
        try:
            _, err = proc.communicate(timeout=60 + 2 * budget_ms / 1000)
            if proc.returncode == 0:
                return
            errors.append(f"exit {proc.returncode}: {err[-300:]!r}")
        except subprocess.TimeoutExpired:
            errors.append("timed out")
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            shutil.rmtree(profile, ignore_errors=True)
    pytest.fail("headless Chromium gave no screenshot: " + " | ".join(errors))


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium for a headless browser")
def test_replay_draws_both_robots_in_a_real_browser(tmp_path):
    from PIL import Image

    from coordinator.cli import main

    run_dir = tmp_path / "run"
    assert main(["simulate", "online", "--no-plots", "--out", str(run_dir), "--json"]) == 0
    port = free_port()
    server = subprocess.Popen(
        rv("replay", str(run_dir), "--port", str(port), "--at", "20"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    shot = tmp_path / "replay.png"
    try:
        url = f"http://127.0.0.1:{port}/"
        lines = []
        reader = threading.Thread(target=lambda: lines.extend(iter(server.stdout.readline, "")))
        reader.daemon = True
        reader.start()
        end = time.monotonic() + 60
        while not any(url in ln for ln in lines):
            assert time.monotonic() < end and server.poll() is None, lines
            time.sleep(0.1)
        # a loaded machine renders in software slowly (the scene first drawn pale, its
        # lights and materials later): look again with more of the page's time, up to a
        # generous stop guarantee, instead of judging the first picture. A quiet machine
        # draws both robots within 3 s (Chromium then takes 7-8 s of real time); starting
        # at 15 s cost this test 175 s on a busy CI machine
        for budget in (3000, 8000, 20000, 45000, 90000):
            _screenshot(url, shot, budget_ms=budget)
            orange, blue = _robots_drawn(Image.open(shot))
            if orange > 300 and blue > 300:
                break
    finally:
        server.terminate()
        server.wait(timeout=20)
    assert orange > 300, orange  # the iiwa's links
    assert blue > 300, blue  # the base's chassis


def _robots_drawn(image) -> tuple[int, int]:
    """How many pixels of the screenshot are the iiwa's orange and the base's blue."""
    img = np.asarray(image.convert("RGB")).astype(int)
    img[:200, 640:] = 255  # the control panel (top right) is not the scene
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    orange = (r > 170) & (g > 50) & (g < 150) & (b < 80)
    blue = (b > 140) & (r < 110) & (g < 150)
    return int(orange.sum()), int(blue.sum())
