"""Trust, round 3: key folders nobody else controls, rotation that revokes, the one hub
identity configured — each tried as the attacker of docs/security.md's table did."""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import subprocess
import time

import msgpack
import pytest
import zenoh

from common.core.errors import ConfigError
from common.core.keys import Keys
from common.net.messages import ArmCommand, ArmState
from common.net.transport import free_port
from common.security.policy import Security
from tests.test_distributed import StderrLines, agent, rv, wait_until

K = Keys("t")

pytestmark = pytest.mark.timeout(180)
PY = os.sys.executable
NOBODY = 65534
root_only = pytest.mark.skipif(os.geteuid() != 0, reason="giving a file to another user needs root")


def _keys(d, *pairs):
    p = subprocess.run(rv("keys", str(d), *[a for q in pairs for a in ("--pair", q)]),
                       capture_output=True, text=True, timeout=60)  # fmt: skip
    assert p.returncode == 0, p.stderr
    return d


def _agent_refuses(keys, pair, needle):
    """An arm agent given ``keys`` refuses to start: exit 2, one line containing ``needle``."""
    p = subprocess.run([PY, "-m", "agents.arm", "--pair", pair, "--keys", str(keys), "--connect",
                        "tls/127.0.0.1:1"], capture_output=True, text=True, timeout=60)  # fmt: skip
    assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    assert needle in p.stderr, p.stderr
    return p.stderr


# ------------------------------------------------------- 1: a folder another user controls


@root_only
def test_a_keys_folder_another_user_made_is_refused(tmp_path):
    """Attack 1a: an unprivileged user pre-creates the keys folder (755, in a 1777
    parent): ``keys`` refuses to write into it, naming the folder and its owner; had it
    been written, an agent given it refuses too (the user could swap ``lab1/`` and
    ``ca.pem``)."""
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o1777)
    theirs = shared / "keys"
    theirs.mkdir(mode=0o755)
    os.chown(theirs, NOBODY, NOBODY)
    p = subprocess.run(rv("keys", str(theirs), "--pair", "lab1"), capture_output=True,
                       text=True, timeout=60)  # fmt: skip
    assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    assert f"{theirs} belongs to" in p.stderr and "uid 65534" in p.stderr, p.stderr
    assert not any(theirs.iterdir())
    # what today's main let happen: the material written there, the folder the user's
    mine = _keys(shared / "mine", "lab1")
    os.chown(mine, NOBODY, NOBODY)
    _agent_refuses(mine, "lab1", f"--keys {mine} belongs to")
    os.chown(mine, 0, 0)  # the folder back, but a file in it swapped by the user
    os.chown(mine / "ca.pem", NOBODY, NOBODY)
    _agent_refuses(mine, "lab1", f"{mine / 'ca.pem'} belongs to")
    os.chown(mine / "ca.pem", 0, 0)
    os.chown(mine / "lab1", NOBODY, NOBODY)
    _agent_refuses(mine, "lab1", f"{mine / 'lab1'} belongs to")


def test_a_keys_folder_under_a_folder_others_can_write_is_refused(tmp_path):
    """Attack 1b: the keys folder is the operator's, but the folder above it is
    world-writable without the sticky bit (anyone could rename ours away and put theirs
    in its place): refused by ``keys`` and by every process given it, naming that folder;
    with the sticky bit (as /tmp) it is accepted."""
    open_dir = tmp_path / "open"
    keys = _keys(open_dir / "keys", "lab1")
    open_dir.chmod(0o777)
    try:
        _agent_refuses(keys, "lab1", f"the folder above it, {open_dir}, is writable by other")
        p = subprocess.run(rv("keys", str(open_dir / "more"), "--pair", "lab2"),
                           capture_output=True, text=True, timeout=60)  # fmt: skip
        assert p.returncode == 2 and "writable by other users without the sticky" in p.stderr
        assert not (open_dir / "more").exists()
        open_dir.chmod(0o1777)  # sticky: nobody can rename what is not theirs
        Security("arm", "lab1", keys).check()
    finally:
        open_dir.chmod(0o700)


def test_an_ancestor_of_another_user_is_refused(tmp_path, monkeypatch):
    """Ownership as ssh's StrictModes has it: the keys folder and every folder above it
    must be the running user's or root's — a folder above it owned by another user, who
    could rename ours away, is refused, naming it. As root the folder above is given to
    another user; as anyone else the test's own folders are seen as another user's."""
    above = tmp_path / "above"
    keys = _keys(above / "k", "lab1")
    Security("arm", "lab1", keys).check()
    if os.geteuid() == 0:
        os.chown(above, NOBODY, NOBODY)
        needle = f"the folder above it, {above}, belongs to"
    else:
        monkeypatch.setattr(os, "geteuid", lambda: os.stat(keys).st_uid + 4242)
        needle = "belongs to"
    with pytest.raises(ConfigError, match=needle):
        Security("arm", "lab1", keys).check()


# ---------------------------------------------------------------- 4: readable secrets


@pytest.mark.parametrize("name", ["lab1/pair.key", "lab1/arm.key"])
def test_secrets_readable_by_others_are_refused(tmp_path, name):
    """Attack 4: a pair secret or a private key at 0644 (or 0640): refused with one line
    naming the file and the chmod that fixes it; 0600 again: accepted."""
    keys = _keys(tmp_path / "k", "lab1")
    for mode in (0o644, 0o640):
        (keys / name).chmod(mode)
        _agent_refuses(keys, "lab1", f"{keys / name} is readable by other users")
    (keys / name).chmod(0o600)
    Security("arm", "lab1", keys).check()


def test_a_ca_key_readable_by_others_is_refused_by_keys(tmp_path):
    keys = _keys(tmp_path / "k", "lab1")
    (keys / "ca.key").chmod(0o644)
    p = subprocess.run(rv("keys", str(keys), "--pair", "lab2"), capture_output=True, text=True,
                       timeout=60)  # fmt: skip
    assert p.returncode == 2 and f"{keys / 'ca.key'} is readable by other users" in p.stderr
    assert not (keys / "lab2").exists()


# ------------------------------------------------------------------ 3: rotation revokes


def _client(ep, keys, cert_dir, name):
    c = zenoh.Config()
    c.insert_json5("mode", '"client"')
    c.insert_json5("connect/endpoints", json.dumps([ep]))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("connect/timeout_ms", "3000")
    tls = {"root_ca_certificate": str(keys / "ca.pem"), "verify_name_on_connect": False,
           "enable_mtls": True, "connect_certificate": str(cert_dir / f"{name}.pem"),
           "connect_private_key": str(cert_dir / f"{name}.key")}  # fmt: skip
    c.insert_json5("transport/link/tls", json.dumps(tls))
    return zenoh.open(c)


def _stop_router(router, said) -> None:
    """SIGTERM ``router`` and wait for it; one that does not stop fails with what it said
    (its threads' stacks, dumped by its own shutdown guard)."""
    router.terminate()
    try:
        router.wait(timeout=30)
    except subprocess.TimeoutExpired:
        router.kill()
        router.wait(timeout=30)
        pytest.fail(f"the router did not stop on SIGTERM: {said.text()[-4000:]}")
    said.thread.join(timeout=5)


def test_rotation_revokes_the_old_identities(tmp_path):
    """Attack 3: after ``keys --rotate`` the arm certificate of before (a stolen
    ``arm.key``) no longer connects to the router given the rotated folder; the new one
    does; another pair of the folder is issued anew under the new CA and keeps its
    secret."""
    keys = _keys(tmp_path / "k", "lab1", "lab2")
    old = tmp_path / "old"
    old.mkdir(mode=0o700)
    for f in ("arm.pem", "arm.key"):
        shutil.copy2(keys / "lab1" / f, old / f)
    lab2_secret = (keys / "lab2" / "pair.key").read_bytes()
    lab1_secret = (keys / "lab1" / "pair.key").read_bytes()
    p = subprocess.run(rv("keys", str(keys), "--pair", "lab1", "--rotate"), capture_output=True,
                       text=True, timeout=60)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "revoked" in p.stdout
    assert (keys / "lab2" / "pair.key").read_bytes() == lab2_secret
    assert (keys / "lab1" / "pair.key").read_bytes() != lab1_secret
    ep = f"tls/127.0.0.1:{free_port()}"
    router = subprocess.Popen(rv("router", "--keys", str(keys), "--listen", ep),
                              stderr=subprocess.PIPE, text=True)  # fmt: skip
    said = StderrLines(router)  # read as it comes: a full pipe would block the router
    try:
        new = None
        for _ in range(100):  # the router is up once the new identity opens a session
            try:
                new = _client(ep, keys, keys / "lab1", "arm")
                break
            except zenoh.ZError:
                assert router.poll() is None, said.text()
        assert new is not None, "the rotated identity connects"
        new.close()
        for cert_dir in (old,):
            with pytest.raises(zenoh.ZError):
                _client(ep, keys, cert_dir, "arm").close()
        lab2 = _client(ep, keys, keys / "lab2", "base")  # the other pair: issued anew
        lab2.close()
    finally:
        _stop_router(router, said)


# -------------------------------------------------------------- 9: the hub's one identity


def _raw_hub(ep, keys, cert):
    """A plain zenoh router at ``ep`` presenting ``cert`` (a certificate of the CA)."""
    c = zenoh.Config()
    c.insert_json5("mode", '"router"')
    c.insert_json5("listen/endpoints", json.dumps([ep]))
    c.insert_json5("scouting/multicast/enabled", "false")
    tls = {"root_ca_certificate": str(keys / "ca.pem"), "enable_mtls": True,
           "listen_certificate": str(keys / f"{cert}.pem"),
           "listen_private_key": str(keys / f"{cert}.key")}  # fmt: skip
    c.insert_json5("transport/link/tls", json.dumps(tls))
    return zenoh.open(c)


@pytest.mark.parametrize(
    ("cert", "who", "hub"),
    [
        ("lab1/base", "arm", "router"),  # the base posing as the router
        ("lab1/base", "coordinator", "router"),
        ("router", "arm", "coordinator"),  # where the coordinator is the hub, not the router
        ("lab1/arm", "base", "coordinator"),
    ],
)
def test_only_the_configured_identity_may_be_the_hub(tmp_path, cert, who, hub):
    """Attack 9: a raw zenoh router presenting a member of the pair (or the router where
    the coordinator is configured as the hub) is refused with one line naming what it
    presented and what was expected — before, any identity of the pair was taken, and
    heard every token and heartbeat."""
    keys = _keys(tmp_path / "k", "lab1")
    ep = f"tls/127.0.0.1:{free_port()}"
    rogue = _raw_hub(ep, keys, cert)
    try:
        if who == "coordinator":
            argv = rv("run", "online", "--no-spawn", "--keys", str(keys), "--pair", "lab1",
                      "--connect", ep, "--hub", hub, "--no-plots", "--out", str(tmp_path / "o"))  # fmt: skip
        else:
            argv = [PY, "-m", f"agents.{who}", "--pair", "lab1", "--keys", str(keys),
                    "--connect", ep, "--hub", hub]  # fmt: skip
        p = subprocess.run(argv, capture_output=True, text=True, timeout=60)
        presented = cert.replace("lab1/", "") + (".lab1" if "/" in cert else "")
        expected = "router" if hub == "router" else f"{hub}.lab1"
        assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
        assert f"presents the certificate of {presented!r}, not {expected!r}" in p.stderr
    finally:
        rogue.close()


def test_a_process_is_not_its_own_hub(tmp_path):
    keys = _keys(tmp_path / "k", "lab1")
    with pytest.raises(ConfigError, match="not its own hub"):
        Security("arm", "lab1", keys, hub="arm").check()


# ---------------------------------------- 5, 6: challenges across epochs, and a flood


def _challenge_requests(net, n):
    """The sealed challenge requests of ``n`` real coordinators (17 epochs), recorded by
    a hub in the middle, and the agent they went to."""
    from tests.test_agent_logic import Coordinator, arm_agent, start
    from tests.test_security import _tap_queries

    agent, _ = arm_agent(net)
    th = start(agent)
    recorded = _tap_queries(net, K.join("arm"))
    from common.net.session import challenge_request

    for _ in range(n):
        c = Coordinator(net, "arm", ArmState, nq=7)
        assert c.bus.query(K.join("arm"), challenge_request())
        c.bus.close()
    return agent, th, list(recorded)


def _replay_queries(net, payloads) -> list:
    from common.net.transport import MemoryBus
    from common.security.auth import peek

    raw, answers = MemoryBus(net), []
    for payload in payloads:
        for reply in raw.query(K.join("arm"), payload=payload):
            answers.append(msgpack.unpackb(peek(reply)[2], raw=False))
    return answers


def test_challenge_requests_replayed_across_epochs_get_no_fresh_nonce():
    """Attack 5: recorded challenge requests of 17 epochs, replayed alternating 200
    times: an envelope of another epoch no longer resets the key's replay window —
    every one is refused as replayed (before: 3517 of 3518 got a fresh nonce)."""
    from common.net.transport import MemoryNetwork

    net = MemoryNetwork()
    agent, th, recorded = _challenge_requests(net, 17)
    assert len(recorded) == 17
    before = agent.bus.rejected.get("replayed", 0)
    answers = _replay_queries(net, [recorded[i % 17] for i in range(200)])
    assert answers == []  # no nonce for any of them
    assert agent.bus.rejected.get("replayed", 0) - before == 200
    agent._stop("test")
    th.join(timeout=3)


def test_a_flood_of_challenge_requests_does_not_evict_the_real_claim():
    """Attack 6: a fresh agent (its replay window empty, as after a restart) flooded with
    recorded challenge requests of 40 old epochs between the real coordinator's
    challenge and its claim: the claim still lands — the agent stores no challenge, so
    none can be pushed out (before: 16 slots, the claim refused as 'a replayed claim?')."""
    from common.net.session import challenge_request, claim_request
    from common.net.transport import MemoryNetwork
    from tests.test_agent_logic import Coordinator, arm_agent, start

    net = MemoryNetwork()
    first, th0, recorded = _challenge_requests(net, 40)
    first._stop("test")
    th0.join(timeout=3)
    net2 = MemoryNetwork()  # the restarted agent, on a hub that replays the recording
    agent, _ = arm_agent(net2)
    th = start(agent)
    real = Coordinator(net2, "arm", ArmState, nq=7)
    nonce = msgpack.unpackb(real.bus.query(K.join("arm"), challenge_request())[0])["nonce"]
    flood = _replay_queries(net2, recorded)
    assert len(flood) == 40  # a fresh agent answers them (it cannot know them) ...
    reply = real.bus.query(K.join("arm"), claim_request({}, nonce))
    assert msgpack.unpackb(reply[0], raw=False)["ok"]  # ... and the real claim lands
    real.send(ArmCommand("c", 1, 0, 0, (0.0,) * 7, "shutdown"))
    th.join(timeout=3)


def test_a_claim_whose_challenge_is_gone_is_asked_again_not_blamed():
    """The agent restarted between the challenge and the claim: the refusal says so
    with the code ``challenge`` (not 'a replayed claim?'), and :func:`claim` asks for a
    new challenge instead of failing the run."""
    from common.net.session import SessionGate, challenge_request, claim, claim_request
    from common.net.transport import MemoryNetwork
    from tests.test_agent_logic import Coordinator, arm_agent, start

    gate = SessionGate("t", "arm", {})
    nonce = msgpack.unpackb(gate.answer(challenge_request(), 7, set())[0])["nonce"]
    restarted = SessionGate("t", "arm", {})
    answer = msgpack.unpackb(restarted.answer(claim_request({}, nonce), 7, set())[0])
    assert not answer["ok"] and answer["code"] == "challenge"
    assert "replayed" not in answer["reason"] and "before it restarted" in answer["reason"]
    # the coordinator's claim: a first claim refused that way is simply asked again
    net = MemoryNetwork()
    agent, _ = arm_agent(net)
    th = start(agent)
    c = Coordinator(net, "arm", ArmState, nq=7)
    real_answer = agent.gate.answer
    calls = []

    def restart_once(body, epoch, alive):  # the first claim meets a restarted gate
        if b"nonce" in body and not calls:
            calls.append(1)
            return restarted.answer(body, epoch, alive)
        return real_answer(body, epoch, alive)

    agent.gate.answer = restart_once
    clocks: dict = {}
    missing = claim(c.bus, K, ["arm"], lambda r: {}, time.monotonic() + 10, clocks)
    assert missing == [] and calls == [1] and agent.bound == c.bus.epoch
    assert abs(clocks["arm"][0]) < 0.05  # one host: the offset is its round trip's
    c.send(ArmCommand("c", 1, 0, 0, (0.0,) * 7, "shutdown"))
    th.join(timeout=3)


# ----------------------------------------------------------------------- 7: clock skew


@pytest.mark.parametrize("offset", [2.0, -2.0])
def test_a_skewed_agent_clock_is_refused_at_the_claim(tmp_path, offset):
    """Attack 7: the base's clock 2 s ahead (it never moved, exit 0) or behind (every
    command 2 s late, 3.31 m off, exit 0): the coordinator measures the offset on the
    challenge's round trip and refuses the wall-clock run with one line naming the base
    and the offset; nothing moved."""
    pair = f"skew{os.getpid()}{int(offset > 0)}"
    ep = f"tcp/127.0.0.1:{free_port()}"
    coord = subprocess.Popen(
        rv("run", "online", "--no-spawn", "--unsigned", "--pair", pair, "--listen", ep,
           "--clock", "wall", "--out", str(tmp_path), "--no-plots", "--wait", "60"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    procs = [agent("arm", pair, "--connect", ep, "--clock", "wall", "--scenario", "thesis-online",
                   "--exit-with-coordinator"),
             agent("base", pair, "--connect", ep, "--clock", "wall", "--scenario",
                   "thesis-online", "--exit-with-coordinator", "--clock-offset", str(offset))]  # fmt: skip
    try:
        _, err = coord.communicate(timeout=120)
        way = "ahead of" if offset > 0 else "behind"
        assert coord.returncode == 1 and err.count("\n") == 1, err
        got = re.search(rf"the base's clock is (\d+\.\d+) s {way} the coordinator's", err)
        assert got and abs(float(got.group(1)) - 2.0) < 0.05, err  # within its round trip
        assert not (tmp_path / "trajectory.npz").exists()
        for p in procs:
            p.wait(timeout=30)
            assert "moving" not in p.stderr.read()
    finally:
        for p in [coord, *procs]:
            if p.poll() is None:
                p.kill()


def test_commands_stamped_in_the_future_or_too_old_are_refused_saying_so():
    """Beside the claim's check (a clock that drifts later): under the wall clock the
    agent refuses a run command stamped more than 0.1 s ahead of its clock or older than
    its watchdog, counts it and says so once; a fresh one is applied."""
    from common.net.messages import now_ns
    from common.net.transport import MemoryNetwork
    from tests.test_agent_logic import Coordinator, arm_agent, start

    net = MemoryNetwork()
    said = []
    agent, _ = arm_agent(net, clock="wall", watchdog=0.5)
    agent.log = said.append
    th = start(agent)
    c = Coordinator(net, "arm", ArmState, nq=7)
    assert c.claim()["ok"]
    fast = (1.0,) + (0.0,) * 6
    for k, skew in enumerate((3.0, 3.0, -3.0)):
        c.send(ArmCommand("c", k + 1, 0, now_ns() + int(skew * 1e9), fast, "run"))
    reasons = agent.stats.reject_reasons
    assert wait_until(lambda: reasons.get("stamp older than the watchdog") == 1, 10)
    assert reasons.get("stamp from the future") == 2
    assert sum("refusing commands: stamp from the future" in s for s in said) == 1
    assert agent.stats.received == 0
    c.send(ArmCommand("c", 9, 0, now_ns(), fast, "run"))
    assert wait_until(lambda: agent.stats.received == 1, 10)
    c.send(ArmCommand("c", 10, 0, now_ns(), fast, "shutdown"))
    th.join(timeout=5)


# ---------------------------------------------------------- 8: who may open a live view


def _handshake(port, origin=None, host=None, path="/"):
    """The status line a WebSocket upgrade gets from ``127.0.0.1:port``."""
    import socket

    lines = [f"GET {path} HTTP/1.1", f"Host: {host or f'127.0.0.1:{port}'}",
             "Upgrade: websocket", "Connection: Upgrade",
             "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==", "Sec-WebSocket-Version: 13",
             "Sec-WebSocket-Protocol: foxglove.sdk.v1"]  # fmt: skip
    if origin is not None:
        lines.append(f"Origin: {origin}")
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        return s.recv(4096).split(b"\r\n", 1)[0].decode()


def test_a_live_view_refuses_foreign_web_pages():
    """Attack 8: ``rendezvous view``'s Foxglove WebSocket took a connection from
    ``Origin: http://evil.example`` and streamed the robots' states. Now a web page of
    another origin, or a name rebound to 127.0.0.1, gets 403; Foxglove's app, the desktop
    app (no Origin) and the URL's token pass."""
    from common.assembly.factory import arm_from_scenario
    from common.config.scenario import load_scenario
    from coordinator.views.live import LiveServer

    sc = load_scenario("thesis-online")
    live = LiveServer(sc, arm_from_scenario(sc), port=0)
    try:
        port, token = live.port, live.gate.token
        assert live.url == f"ws://127.0.0.1:{port}/?token={token}"
        assert "403" in _handshake(port, "http://evil.example")
        assert "403" in _handshake(port, None, host=f"evil.example:{port}")  # DNS rebinding
        assert "403" in _handshake(port, "http://evil.example", path="/?token=wrong")
        assert "101" in _handshake(port, None)  # the desktop app, a script
        assert "101" in _handshake(port, "https://app.foxglove.dev")
        assert "101" in _handshake(port, "http://evil.example", path=f"/?token={token}")
        assert live.gate.refused == 3
    finally:
        live.close()


def test_a_replay_served_beyond_loopback_warns_and_wants_the_token(tmp_path):
    """``replay --host 0.0.0.0`` says, in one line, that anyone who reaches the host
    with the URL's token can watch; without the token a request by the host's address
    is refused; its own page (same origin, on loopback) is served."""
    import urllib.error
    import urllib.request

    from coordinator.cli import main

    run_dir = tmp_path / "run"
    assert main(["simulate", "online", "--no-plots", "--out", str(run_dir)]) == 0
    port = free_port()
    server = subprocess.Popen(rv("replay", str(run_dir), "--host", "0.0.0.0", "--port", str(port)),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        first = server.stdout.readline()
        assert "?token=" in first, first
        token = first.split("?token=")[1].split()[0]
        assert wait_until(lambda: _handshake(port, None) != "", 30)
        assert "403" in _handshake(port, None, host=f"10.1.2.3:{port}")  # by address, no token
        assert "101" in _handshake(port, None, host=f"10.1.2.3:{port}", path=f"/?token={token}")
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as page:
            assert page.status == 200
        with pytest.raises(urllib.error.HTTPError, match="403"):
            req = urllib.request.Request(f"http://127.0.0.1:{port}/",
                                         headers={"Origin": "http://evil.example"})  # fmt: skip
            urllib.request.urlopen(req, timeout=10)
    finally:
        server.terminate()
        _, err = server.communicate(timeout=30)
    assert "warning: serving on 0.0.0.0, beyond this machine" in err, err


# ------------------------------------------------- 10: one identity cannot fill the router


def test_a_viewer_certificate_cannot_fill_the_router(tmp_path):
    """Attack 10: a viewer certificate opening session after session (before: 351 in
    1.3 s, then no new session opened and both agents failed 'cannot open a zenoh
    session'). The router's door lets one identity hold at most --sessions-per-identity
    (here 4): the rest are closed, said once; the pair's identities still connect."""
    keys = _keys(tmp_path / "k", "lab1")
    ep = f"tls/127.0.0.1:{free_port()}"
    router = subprocess.Popen(rv("router", "--keys", str(keys), "--listen", ep,
                                 "--sessions-per-identity", "4"),
                              stderr=subprocess.PIPE, text=True)  # fmt: skip
    said = StderrLines(router)
    flood, mine = [], []
    try:
        for _ in range(100):  # the router is up once a session opens
            try:
                flood.append(_client(ep, keys, keys, "viewer"))
                break
            except zenoh.ZError:
                assert router.poll() is None, said.text()
        while len(flood) < 12:
            with contextlib.suppress(zenoh.ZError):  # one may meet the door closing it
                flood.append(_client(ep, keys, keys, "viewer"))
        assert said.wait_for("refusing sessions of 'viewer' beyond 4"), said.text()
        connected = lambda: sum(bool(s.info.routers_zid()) for s in flood)  # noqa: E731
        assert wait_until(lambda: connected() <= 4, 30), connected()
        for name in ("arm", "base", "coordinator"):  # room kept for the pair
            s = _client(ep, keys, keys / "lab1", name)
            mine.append(s)
            assert wait_until(lambda s=s: bool(s.info.routers_zid()), 30), name
        assert said.text().count("refusing sessions of") == 1  # said once per identity
    finally:
        for s in flood + mine:
            s.close()
        _stop_router(router, said)


# --------------------------------------------- a signal that lands on one of zenoh's threads
def _signal_another_thread(pid: int) -> None:
    """SIGTERM one thread of ``pid`` other than its main one (``tgkill``, x86-64)."""
    import ctypes

    tids = [int(t) for t in os.listdir(f"/proc/{pid}/task") if int(t) != pid]
    assert tids, "zenoh runs threads of its own"
    libc = ctypes.CDLL(None, use_errno=True)
    assert libc.syscall(234, pid, tids[-1], 15) == 0, ctypes.get_errno()


def test_the_router_stops_on_a_signal_to_any_of_its_threads(tmp_path):
    """A process-wide SIGTERM is delivered to any thread that does not block it, at times
    one of zenoh's: the router's main thread must still wake and stop (a wait without a
    timeout never woke: a CI run's router outlived its test by 30 s)."""
    keys = _keys(tmp_path / "k", "lab1")
    ep = f"tls/127.0.0.1:{free_port()}"
    router = subprocess.Popen(rv("router", "--keys", str(keys), "--listen", ep),
                              stderr=subprocess.PIPE, text=True)  # fmt: skip
    said = StderrLines(router)
    try:
        assert said.wait_for("rendezvous router listening"), said.text()
        _signal_another_thread(router.pid)
        router.wait(timeout=30)
        assert router.returncode == 0, said.text()
    finally:
        if router.poll() is None:
            router.kill()
            router.wait()


def test_an_unclaimed_agent_stops_on_a_signal_to_any_of_its_threads():
    """The same for an agent waiting for a coordinator's claim (its inbox was read
    without a timeout)."""
    port = free_port()
    p = agent("arm", "sig1", "--listen", f"tcp/127.0.0.1:{port}", "--scenario", "thesis-online")
    said = StderrLines(p)
    try:
        assert said.wait_for("until a coordinator claims pair sig1"), said.text()
        _signal_another_thread(p.pid)
        p.wait(timeout=30)
        assert "signal SIGTERM" in said.text(), said.text()
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
