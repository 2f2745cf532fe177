"""Trust on the wire, tried as a hostile participant would: a rogue written with plain
zenoh and msgpack (no project code on its side of the wire but the envelope format it
replays), against real agent and coordinator processes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from common.assembly.run import simulate
from common.config.scenario import load_scenario
from common.core.keys import Keys
from common.net.messages import ArmCommand, ArmState, BaseCommand, encode
from common.net.transport import free_port
from tests.test_distributed import (
    StderrLines,
    assert_same_trajectory,
    pids_with,
    rv,
    wait_until,
)

pytestmark = pytest.mark.timeout(180)
PY = os.sys.executable


@pytest.fixture(scope="module")
def keys(tmp_path_factory):
    d = tmp_path_factory.mktemp("keys")
    pairs = ["sec1", "sec2", "sec3", "sec4", "sec5", "sec6"]
    subprocess.run(rv("keys", str(d), *[a for p in pairs for a in ("--pair", p)]), check=True,
                   capture_output=True)  # fmt: skip
    return d


@pytest.fixture(scope="module")
def online_sim():
    return simulate(load_scenario("thesis-online"), "online", variant="improved")


def session(connect: str, keys=None, cert=None) -> zenoh.Session:
    """A plain zenoh client — with a certificate of the CA when ``cert`` is given."""
    c = zenoh.Config()
    c.insert_json5("mode", '"client"')
    c.insert_json5("connect/endpoints", json.dumps([connect]))
    c.insert_json5("scouting/multicast/enabled", "false")
    if keys is not None:
        tls = {"root_ca_certificate": str(keys / "ca.pem"), "verify_name_on_connect": False}
        if cert is not None:
            tls.update(enable_mtls=True, connect_certificate=str(keys / f"{cert}.pem"),
                       connect_private_key=str(keys / f"{cert}.key"))  # fmt: skip
        c.insert_json5("transport/link/tls", json.dumps(tls))
    return zenoh.open(c)


def session_when_up(connect: str, keys=None, cert=None, timeout=30.0) -> zenoh.Session:
    """:func:`session`, retried while the coordinator is still starting (a loaded
    machine takes seconds to import it)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return session(connect, keys, cert)
        except zenoh.ZError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def agent(role, pair, *args) -> subprocess.Popen:
    return subprocess.Popen([PY, "-m", f"agents.{role}", "--pair", pair, *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)  # fmt: skip


def kill_all(pair, *procs):
    """The test's processes, then any agent of ``pair`` left behind — agents only: another
    worker's ``rendezvous keys --pair sec1 …`` names the same pair and is not ours."""
    for p in procs:
        if p is not None and p.poll() is None:
            p.kill()
    for role in ("arm", "base"):
        for pid in pids_with(f"agents.{role} --pair {pair}"):
            os.kill(pid, signal.SIGKILL)


def test_keys_command_writes_the_material(keys):
    from cryptography import x509

    for name in ("ca.pem", "router.pem", "viewer.pem", "sec1/arm.pem", "sec1/pair.key"):
        assert (keys / name).is_file()
    for secret in ("ca.key", "sec1/arm.key", "sec1/pair.key"):
        assert (keys / secret).stat().st_mode & 0o777 == 0o600
    cert = x509.load_pem_x509_certificate((keys / "sec1" / "coordinator.pem").read_bytes())
    assert cert.subject.rfc4514_string() == "CN=coordinator.sec1"


def test_a_client_without_certificate_or_with_the_wrong_role_moves_nothing(
    tmp_path, keys, online_sim
):
    """mTLS + access control: a client without a certificate (tcp or tls) cannot
    connect; one with a valid certificate of the wrong role (the base's, and a viewer's)
    connects and hears the states, but its forged commands and states, its flood of
    future ticks and its spoofed liveliness token are dropped by the coordinator's node:
    the run equals simulate."""
    pair, port = "sec1", free_port()
    ep = f"tls/127.0.0.1:{port}"
    coord = subprocess.Popen(
        rv("run", "online", "--variant", "improved", "--keys", str(keys), "--pair", pair, "--listen",
           ep, "--out", str(tmp_path), "--no-plots", "--json"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    k = Keys(pair)
    rogues = []
    try:
        heard = []
        for cert in (f"{pair}/base", "viewer"):
            s = session_when_up(ep, keys, cert)
            rogues.append(s)
            s.declare_subscriber(k.state("arm"), lambda sample: heard.append(1))
        for url, tls in ((f"tcp/127.0.0.1:{port}", False), (ep, True)):
            with pytest.raises(zenoh.ZError):
                session(url, keys if tls else None)  # up, but no certificate: refused
        stop = threading.Event()

        def attack():
            evil = encode(ArmCommand("coordinator", 2**62 - 1, 0, 0, (1e6,) * 7, "run"))
            state = encode(ArmState("arm", 2**62 - 1, 0, 0, (13.0,) * 7, (0.0,) * 7))
            for s in rogues:
                s.liveliness().declare_token(k.alive("arm"))
            n = 0
            while not stop.is_set() and n < 20000:
                for s in rogues:
                    s.put(k.command("arm"), evil)
                    s.put(
                        k.command("base"),
                        encode(BaseCommand("c", 2**62 - 1, 0, 0, (1e6, 1e6), "shutdown")),
                    )
                    s.put(k.state("arm"), state)
                    s.put(
                        k.state("arm"),
                        encode(ArmState("arm", n, 10_000 + n, 0, (0.0,) * 7, (0.0,) * 7)),
                    )
                n += 1
                time.sleep(0.0005)

        th = threading.Thread(target=attack)
        th.start()
        _, err = coord.communicate(timeout=120)
        stop.set()
        th.join()
        assert coord.returncode == 0, err
        assert heard, "the rogues were connected (they heard the states)"
        assert_same_trajectory(tmp_path, online_sim)
    finally:
        for s in rogues:
            s.close()
        kill_all(pair, coord)


def _capture_and_replay(session_, keys_, stop, log):
    """Record every envelope on the pair's keys, then play each back, and send forged
    envelopes with the session's epoch and huge sequence numbers, unsigned."""
    from common.security.auth import Envelope

    captured = []
    sub = session_.declare_subscriber(f"rendezvous/{keys_.pair}/**",
                                      lambda s: captured.append((str(s.key_expr), s.payload.to_bytes())))  # fmt: skip
    # from the run's first command on (not a fixed time: the agents' start-up varies)
    command = keys_.command("arm")
    while not stop.is_set() and not any(k == command for k, _ in list(captured)):
        time.sleep(0.005)
    sent = 0
    while not stop.is_set() and sent < 30000:
        for key, payload in list(captured[-50:]):
            session_.put(key, payload)  # a replay
            epoch = int.from_bytes(payload[2:10], "big") if len(payload) > 10 else 1
            body = encode(ArmCommand("coordinator", 2**62 - 1, 0, 0, (1e6,) * 7, "shutdown"))
            session_.put(
                keys_.command("arm"), Envelope(None).seal(keys_.command("arm"), epoch, 2**62, body)
            )
            sent += 2
        time.sleep(0.002)
    sub.undeclare()
    log.append(sent)


@pytest.mark.parametrize("material", ["keys", "ephemeral"])
def test_forged_and_replayed_messages_inside_an_insecure_deployment(
    tmp_path, keys, online_sim, material
):
    """Plain tcp (--insecure) but every message signed — with a keys folder's secret, or
    (attack 4) with the ephemeral one a spawned run makes itself, which --insecure no
    longer switches off: a rogue on the bus replays every envelope it hears and forges
    unsigned ones with the session's epoch — nothing it sends is acted on, the run
    equals simulate, and the refusals are counted."""
    pair, port = ("sec2", free_port()) if material == "keys" else (f"eph{os.getpid()}", free_port())
    ep = f"tcp/127.0.0.1:{port}"
    given = ["--keys", str(keys)] if material == "keys" else []
    coord = subprocess.Popen(
        rv("run", "online", "--variant", "improved", *given, "--insecure", "--pair",
           pair, "--listen", ep, "--out", str(tmp_path), "--no-plots", "--json"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    rogue = None
    try:
        rogue = session_when_up(ep)
        stop, log = threading.Event(), []
        th = threading.Thread(target=_capture_and_replay, args=(rogue, Keys(pair), stop, log))
        th.start()
        out, err = coord.communicate(timeout=120)
        stop.set()
        th.join()
        assert coord.returncode == 0, err
        assert log and log[0] > 100
        s = json.loads(out)
        assert_same_trajectory(tmp_path, online_sim)
        arm = s["transport"]["agents"]["arm"]["reject_reasons"]
        assert arm.get("replayed", 0) + arm.get("wrong epoch", 0) > 0, arm
        assert arm.get("unsigned", 0) > 0, arm
    finally:
        if rogue is not None:
            rogue.close()
        kill_all(pair, coord)


def _agents(pair, ep, keys, *extra):
    return [agent(r, pair, "--keys", str(keys), "--connect", ep, "--scenario", "thesis-online",
                  *extra) for r in ("arm", "base")]  # fmt: skip


def test_a_second_coordinator_is_refused_and_moves_nothing(tmp_path, keys):
    """Through a router (compose's topology) a second coordinator with a valid
    certificate reaches the agents: they refuse its claim (one line, exit 2) and the
    first run still equals simulate."""
    pair, port = "sec3", free_port()
    ep = f"tls/127.0.0.1:{port}"
    router = subprocess.Popen(rv("router", "--keys", str(keys), "--listen", ep),
                              stderr=subprocess.PIPE, text=True)  # fmt: skip
    first, procs = None, []
    try:  # the agents and the coordinator wait for the router to listen
        procs = _agents(pair, ep, keys, "--set", "sim.duration=40")
        first = subprocess.Popen(
            rv("run", "online", "--no-spawn", "--keys", str(keys), "--pair", pair, "--connect", ep,
               "--out", str(tmp_path / "first"), "--no-plots", "--json", "--set",
               "sim.duration=40"),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        watch = [StderrLines(p) for p in procs]
        # the first coordinator holds the pair and runs (40 s of lockstep: seconds more)
        assert all(w.wait_for("moving") for w in watch), [w.text() for w in watch]
        second = subprocess.run(
            rv("run", "online", "--no-spawn", "--keys", str(keys), "--pair", pair, "--connect", ep,
               "--out", str(tmp_path / "second"), "--no-plots", "--wait", "20"),
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert second.returncode == 2, second.stderr
        assert second.stderr.count("\n") == 1 and "held by another coordinator" in second.stderr
        _, err = first.communicate(timeout=120)
        assert first.returncode == 0, err
        sc = load_scenario("thesis-online", overrides=["sim.duration=40"])
        assert_same_trajectory(tmp_path / "first", simulate(sc, "online"))
    finally:
        kill_all(pair, first, *procs, router)


def test_a_restarted_coordinator_claims_the_agents_again(tmp_path, keys):
    """SIGKILL of the coordinator mid-run: the agents (not bound to exit with it) hold
    zero velocity, and a new coordinator claims them and runs to the end."""
    pair, port = "sec4", free_port()
    ep = f"tls/127.0.0.1:{port}"
    args = ["--no-spawn", "--keys", str(keys), "--pair", pair, "--listen", ep, "--no-plots",
            "--clock", "wall", "--set", "sim.duration=3"]  # fmt: skip
    first = subprocess.Popen(rv("run", "online", *args, "--out", str(tmp_path / "a")),
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    procs = []
    try:
        procs = _agents(
            pair, ep, keys, "--hub", "coordinator", "--clock", "wall", "--set", "sim.duration=3"
        )
        watch = [StderrLines(p) for p in procs]
        assert all(w.wait_for("moving") for w in watch), [w.text() for w in watch]
        first.kill()
        first.wait()
        # beyond the 1 s lease: the agents say the coordinator left and hold zero velocity
        assert all(w.wait_for("the coordinator left") for w in watch), [w.text() for w in watch]
        assert all(p.poll() is None for p in procs), "the agents wait for a new coordinator"
        second = subprocess.run(rv("run", "online", *args, "--out", str(tmp_path / "b"), "--json"),
                                capture_output=True, text=True, timeout=60)  # fmt: skip
        assert second.returncode == 0, second.stderr
        s = json.loads(second.stdout)
        assert s["transport"]["agents"]["arm"]["sessions"] == 2
        T = np.load(tmp_path / "b" / "trajectory.npz")
        # took over from where the arm stood: it moved (one tick at least) under the first
        assert not np.array_equal(T["q"][0], load_scenario("thesis-online").arm.q0)
    finally:
        kill_all(pair, first, *procs)


def test_an_agent_with_another_scenario_fails_both_ends(tmp_path, keys):
    pair, port = "sec5", free_port()
    ep = f"tls/127.0.0.1:{port}"
    coord = subprocess.Popen(
        rv("run", "online", "--no-spawn", "--keys", str(keys), "--pair", pair, "--listen", ep,
           "--out", str(tmp_path), "--no-plots", "--wait", "120"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    procs = []
    try:  # the agents wait for the coordinator to listen
        procs = [agent("arm", pair, "--keys", str(keys), "--connect", ep, "--hub", "coordinator",
                       "--connect-timeout", "120", "--scenario", "thesis-online",
                       "--set", "sim.dt=0.02"),
                 agent("base", pair, "--keys", str(keys), "--connect", ep, "--hub", "coordinator",
                       "--connect-timeout", "120", "--scenario", "thesis-online")]  # fmt: skip
        _, err = coord.communicate(timeout=180)
        # one error line; on a loaded machine the agents may come after the coordinator's
        # "[coordinator] waiting for ..." line (said after 3 s), which is no error
        lines = [line for line in err.splitlines() if not line.startswith("[coordinator] waiting")]
        assert coord.returncode == 2 and len(lines) == 1, err
        assert "sim.dt = 0.01 at the coordinator, 0.02 at the agent" in err
        procs[0].wait(timeout=10)
        assert procs[0].returncode == 2 and "sim.dt" in procs[0].stderr.read()
        assert not (tmp_path / "trajectory.npz").exists()  # nothing ran
    finally:
        kill_all(pair, coord, *procs)


def _rss_kb(pid: int) -> int:
    text = open(f"/proc/{pid}/status").read()  # noqa: SIM115 - a /proc file, read at once
    return int(text.split("VmRSS:")[1].split()[0])


def test_agents_memory_stays_flat_over_a_long_wall_clock_run(tmp_path):
    pair = f"mem{os.getpid()}"
    coord = subprocess.Popen(
        rv("run", "online", "--variant", "improved", "--clock", "wall", "--set", "sim.duration=20",
           "--pair", pair, "--out", str(tmp_path), "--no-plots", "-v"),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    lines = StderrLines(coord)
    try:

        def agent_pids():
            return pids_with(f"agents.arm --pair {pair}") + pids_with(f"agents.base --pair {pair}")

        assert lines.wait_for("both agents joined"), lines.text()
        time.sleep(4.0)  # the measurement's window, in the run's real time: past the warm-up
        pids = agent_pids()
        early = {p: _rss_kb(p) for p in pids}
        time.sleep(13.0)  # 1300 ticks later
        late = {p: _rss_kb(p) for p in pids}
        coord.wait(timeout=60)
        assert coord.returncode == 0, lines.text()
        for p in pids:  # 1300 ticks later: no more than 2 MB more (a command every tick)
            assert late[p] - early[p] < 2048, (early, late)
    finally:
        kill_all(pair, coord)


# ---------------------------------------------------------------- round 2: fresh claims
# The claim, over the in-memory bus (the agents' logic, no processes): a participant with
# no key material that records a whole session — the join queries (the hub sees them)
# and the signed commands — and plays it back.


def _tap_queries(net, key):
    """What a hub in the middle records of the queries on ``key``."""
    seen, handler = [], net.queryables[key]

    def tap(payload):
        seen.append(payload)
        return handler(payload)

    net.queryables[key] = tap
    return seen


def _recorded_session(net):
    """A whole real session of ``role_agent`` (ticks 0-1 at 1 rad/s), recorded: the
    sealed claim queries and every sealed command."""
    from tests.test_agent_logic import Coordinator

    coord = Coordinator(net, "arm", ArmState, nq=7)
    claims = _tap_queries(net, Keys("t").join("arm"))
    cmds: list = []
    from common.net.transport import MemoryBus

    MemoryBus(net).subscribe(Keys("t").command("arm"), lambda k, p: cmds.append(p))
    assert coord.claim()["ok"]
    coord.wait(lambda g: any(m.tick == 0 for m in g))
    coord.send(ArmCommand("c", 1, 0, 0, (1.0,) + (0.0,) * 6, "run"))
    coord.wait(lambda g: any(m.tick == 1 for m in g))
    coord.send(ArmCommand("c", 2, 1, 0, (1.0,) + (0.0,) * 6, "run"))
    coord.wait(lambda g: any(m.tick == 2 for m in g))
    return coord, claims, cmds


def _replay(net, claims, cmds) -> list:
    """Play a recording back: every claim query (the answers, opened), then every
    command; returns the answers."""
    import msgpack

    from common.net.transport import MemoryBus
    from common.security.auth import peek

    raw = MemoryBus(net)
    answers = []
    for payload in list(claims):  # (the tap records the replay too)
        for reply in raw.query(Keys("t").join("arm"), payload=payload):
            answers.append(msgpack.unpackb(peek(reply)[2], raw=False))
    put = raw.publisher(Keys("t").command("arm"), "command")
    for payload in list(cmds):
        put(payload)
    return answers


def test_a_recorded_session_replayed_into_restarted_agents_moves_nothing():
    """Attack 1 (fresh agents): the recorded claim answers a challenge this agent never
    issued, so it is refused; the recorded commands are of no session it joined."""
    from common.net.transport import MemoryNetwork
    from tests.test_agent_logic import Coordinator, arm_agent, start

    net = MemoryNetwork()
    first, _ = arm_agent(net)
    th = start(first)
    coord, claims, cmds = _recorded_session(net)
    coord.send(ArmCommand("c", 3, 0, 0, (0.0,) * 7, "shutdown"))
    th.join(timeout=3)
    coord.bus.close()  # the session is over; the operator starts the agents again
    agent, arm = arm_agent(net)
    th = start(agent)
    n_cmds = len(cmds)
    answers = _replay(net, claims, cmds)
    claimed = [a for a in answers if "nonce" not in a]
    assert claimed and not any(a["ok"] for a in claimed), answers
    assert all("challenge" in a["reason"] for a in claimed), claimed
    time.sleep(0.1)
    assert agent.bound is None and np.all(arm.q == 0.0)
    assert agent.bus.rejected.get("wrong epoch", 0) == n_cmds
    # a real coordinator still claims it
    fresh = Coordinator(net, "arm", ArmState, nq=7)
    assert fresh.claim()["ok"]
    fresh.send(ArmCommand("c", 1, 0, 0, (0.0,) * 7, "shutdown"))
    th.join(timeout=3)


def test_a_recorded_session_replayed_into_long_lived_agents_moves_nothing():
    """Attack 1 (after the coordinator died): the agent left that session for good — its
    claim is refused and its commands are no longer accepted, from where it stands."""
    from common.net.transport import MemoryNetwork
    from tests.test_agent_logic import Coordinator, arm_agent, start

    net = MemoryNetwork()
    agent, arm = arm_agent(net)
    th = start(agent)
    coord, claims, cmds = _recorded_session(net)
    coord.bus.close()  # SIGKILL: its token goes; the agent holds zero velocity
    where, n_cmds = arm.q.copy(), len(cmds)
    answers = _replay(net, claims, cmds)
    assert not any(a["ok"] and "nonce" not in a for a in answers), answers
    assert agent.bus.rejected.get("replayed", 0) >= len(claims) // 2  # seen in the session
    time.sleep(0.1)
    assert np.array_equal(arm.q, where) and agent.bound is None
    assert agent.bus.rejected.get("wrong epoch", 0) == n_cmds  # no session now
    # a fake liveliness token of the old session locks nobody out
    from common.net.transport import MemoryBus

    MemoryBus(net).token(Keys("t").coordinator_alive(coord.bus.epoch))
    fresh = Coordinator(net, "arm", ArmState, nq=7)
    assert fresh.claim()["ok"]
    fresh.send(ArmCommand("c", 9, 0, 0, (0.0,) * 7, "shutdown"))
    th.join(timeout=3)


def test_an_agent_never_rejoins_a_session_it_has_left():
    """Even a claim that answers a fresh challenge (a coordinator restarted with its old
    epoch, or a forger with the secret) does not bring back an ended session."""
    import msgpack

    from common.net.session import SessionGate, challenge_request, claim_request

    gate = SessionGate("t", "arm", {"k": 1})
    nonce = msgpack.unpackb(gate.answer(challenge_request(), 7, set())[0])["nonce"]
    assert gate.answer(claim_request({"k": 1}, nonce), 7, set())[1] == "bound"
    gate.end()
    nonce = msgpack.unpackb(gate.answer(challenge_request(), 7, set())[0])["nonce"]
    reply, what, _ = gate.answer(claim_request({"k": 1}, nonce), 7, set())
    assert what is None and "has ended" in msgpack.unpackb(reply)["reason"]
    reply, _, _ = gate.answer(claim_request({"k": 1}, nonce), 8, set())  # another epoch's nonce
    assert msgpack.unpackb(reply)["code"] == "challenge"  # answers no challenge of epoch 8


def test_a_liveliness_token_without_a_fresh_heartbeat_holds_no_pair():
    """A coordinator that is heard (its heartbeat) holds the pair; one whose token is up
    but that says nothing signed for HELD_FOR s does not — a token alone proves nothing."""
    from common.net.session import HELD_FOR
    from common.net.transport import MemoryNetwork
    from tests.test_agent_logic import Coordinator, arm_agent, start

    net = MemoryNetwork()
    agent, _ = arm_agent(net)
    now = [1000.0]
    agent.gate.clock = lambda: now[0]
    th = start(agent)
    first = Coordinator(net, "arm", ArmState, nq=7)
    assert first.claim()["ok"]
    now[0] += HELD_FOR * 0.9
    first.heartbeat()
    now[0] += HELD_FOR * 0.9  # heard 0.9 HELD_FOR ago: held
    second = Coordinator(net, "arm", ArmState, nq=7)
    answer = second.claim()
    assert not answer["ok"] and "held by another coordinator" in answer["reason"]
    now[0] += HELD_FOR * 0.2  # silent for longer than HELD_FOR, its token still up
    assert second.claim()["ok"]
    assert agent.bound == second.bus.epoch
    second.send(ArmCommand("c", 1, 0, 0, (0.0,) * 7, "shutdown"))
    th.join(timeout=3)


# -------------------------------------------- round 2: no unsigned footgun, no leftovers


@pytest.mark.parametrize(
    "argv",
    [
        ["agent", "arm", "--pair", "u1", "--connect", "tcp/127.0.0.1:1"],
        ["run", "online", "--no-spawn", "--pair", "u1"],
        ["run", "online", "--unsigned", "--insecure", "--listen", "tcp/0.0.0.0:17999"],
        ["agent", "base", "--pair", "u1", "--unsigned", "--insecure", "--connect",
         "tcp/10.1.2.3:7447"],
    ],
)  # fmt: skip
def test_unsigned_messages_need_the_flag_and_stay_on_loopback(argv):
    """Attack 4: a robot process with no key material refuses to start unless told
    --unsigned, and --unsigned is refused beyond loopback, --insecure or not."""
    p = subprocess.run(rv(*argv), capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    assert "--unsigned" in p.stderr and "Traceback" not in p.stderr


def test_the_default_run_leaves_no_key_material_even_when_killed(tmp_path):
    """The spawned run's ephemeral keys are made in memory and handed to the agents on
    their stdin: no folder in the temporary directory while it runs or after a
    SIGKILL, and no secret in any process's arguments or environment."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    pair = f"left{os.getpid()}"
    env = {**os.environ, "TMPDIR": str(tmp)}
    coord = subprocess.Popen(
        rv("run", "online", "--clock", "wall", "--set", "sim.duration=30", "--pair", pair,
           "--out", str(tmp_path / "out"), "--no-plots", "-v"),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    lines = StderrLines(coord)
    try:
        assert lines.wait_for("both agents joined"), lines.text()
        assert not list(tmp.iterdir())  # nothing on the disk while it runs
        for pid in pids_with(f"--pair {pair}"):
            proc = Path(f"/proc/{pid}")
            cmdline = (proc / "cmdline").read_bytes().replace(b"\0", b" ")
            environ = (proc / "environ").read_bytes()
            assert b"BEGIN" not in cmdline + environ and b"--keys " not in cmdline
            if b"agents." in cmdline:
                assert b"--keys-stdin" in cmdline
        coord.kill()
        coord.wait(timeout=30)
        assert wait_until(lambda: not pids_with(f"--pair {pair}"), 15)
        assert not list(tmp.iterdir())  # and nothing after a SIGKILL
    finally:
        kill_all(pair, coord)


# ---------------------------------------------------------- round 2: writes, on purpose


def test_planted_links_in_a_keys_folder_catch_no_secret(tmp_path):
    """Attack 5: links planted at every name a writer used to open (NAME.tmp) and at the
    final names themselves: the pair secret and the CA key land in the keys folder as
    new 0600 files, the files the links point to are untouched."""
    d = tmp_path / "keys"
    (d / "p1").mkdir(parents=True, mode=0o700)
    d.chmod(0o700)
    victim = tmp_path / "victim.txt"
    victim.write_text("theirs")
    for name in ("ca.key", "ca.key.tmp", "p1/pair.key", "p1/pair.key.tmp", "p1/arm.key.tmp"):
        (d / name).symlink_to(victim)
    p = subprocess.run(rv("keys", str(d), "--pair", "p1", "--rotate"), capture_output=True,
                       text=True, timeout=60)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert victim.read_text() == "theirs"
    for name in ("ca.key", "p1/pair.key", "p1/arm.key"):
        f = d / name
        assert not f.is_symlink() and f.stat().st_mode & 0o777 == 0o600, name


@pytest.mark.parametrize("mode", [0o777, 0o770, 0o1777])
def test_a_keys_folder_others_can_write_is_refused(tmp_path, mode):
    d = tmp_path / "keys"
    d.mkdir()
    d.chmod(mode)
    p = subprocess.run(rv("keys", str(d), "--pair", "p1"), capture_output=True, text=True,
                       timeout=60)  # fmt: skip
    assert p.returncode == 2 and "writable by other users" in p.stderr, p.stderr
    assert not any(d.iterdir())
    d.chmod(0o700)
    assert subprocess.run(rv("keys", str(d), "--pair", "p1"), capture_output=True).returncode == 0
    d.chmod(mode)  # and a process given it refuses to start
    p = subprocess.run([PY, "-m", "agents.arm", "--pair", "p1", "--keys", str(d), "--connect",
                        "tls/127.0.0.1:1"], capture_output=True, text=True, timeout=60)  # fmt: skip
    assert p.returncode == 2 and "writable by other users" in p.stderr, p.stderr
    d.chmod(0o700)


def test_a_run_folder_write_never_follows_a_planted_link(tmp_path):
    """Attack 5 (--out): the run's files are written through fresh, exclusively created
    temporary files — links at the old temporary names and at the final names are
    replaced, never written through."""
    from common.io.output import atomic_write

    victim = tmp_path / "victim.txt"
    victim.write_text("theirs")
    out = tmp_path / "out"
    out.mkdir()
    for name in ("summary.json", "summary.json.tmp", "trajectory.npz.tmp"):
        (out / name).symlink_to(victim)
    atomic_write(out / "summary.json", lambda f: f.write(b"{}"))
    atomic_write(out / "trajectory.npz", lambda f: f.write(b"npz"))
    assert victim.read_text() == "theirs"
    assert (out / "summary.json").read_bytes() == b"{}" and not (out / "summary.json").is_symlink()
    assert {p.name for p in out.iterdir()} == {"summary.json", "summary.json.tmp",
                                               "trajectory.npz.tmp", "trajectory.npz"}  # fmt: skip


# --------------------------------------------- round 2: every listening process guards


def test_an_agent_that_listens_enforces_the_pairs_access_control(tmp_path, keys):
    """Attack 3: the arm listens (the hub of its pair); a viewer connects to it directly
    and puts on both robots' command keys and declares a coordinator token. The arm's
    access control lets nothing of it in: neither agent ever sees those puts (they
    would be counted as refused), and the pair runs to the end."""
    pair, port = "sec5", free_port()
    ep = f"tls/127.0.0.1:{port}"
    same = ("--keys", str(keys), "--scenario", "thesis-online", "--set", "sim.duration=8")
    arm = agent("arm", pair, "--listen", ep, "--exit-with-coordinator", *same)
    base = agent("base", pair, "--connect", ep, "--hub", "arm", "--exit-with-coordinator", *same)
    coord, rogue, stop = None, None, threading.Event()
    try:
        rogue = session_when_up(ep, keys, "viewer")
        k = Keys(pair)

        def attack():
            token = rogue.liveliness().declare_token(k.coordinator_alive(7))
            while not stop.is_set():
                for role in ("arm", "base"):
                    rogue.put(k.command(role), b"R0" + bytes(16) + b"garbage")
                time.sleep(0.005)
            token.undeclare()

        th = threading.Thread(target=attack)
        th.start()
        time.sleep(0.5)  # the rogue's puts are flowing before the session
        coord = subprocess.run(
            rv("run", "online", "--no-spawn", "--keys", str(keys), "--pair", pair, "--connect",
               ep, "--hub", "arm", "--out", str(tmp_path), "--no-plots", "--json", "--set",
               "sim.duration=8"),
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        stop.set()
        th.join()
        assert coord.returncode == 0, coord.stderr
        s = json.loads(coord.stdout)
        for role in ("arm", "base"):
            assert s["transport"]["agents"][role]["reject_reasons"] == {}, role
        assert s["steps"] == 800
    finally:
        stop.set()
        if rogue is not None:
            rogue.close()
        kill_all(pair, arm, base)


def test_a_hub_with_another_identity_is_refused(keys):
    """Attack 2: a plain zenoh router serving the hub's address with a certificate of
    the CA that is not a hub's (the viewer's): the agents and the coordinator refuse to
    connect, with one line naming the identity it presented — so it records nothing."""
    port = free_port()
    ep = f"tls/127.0.0.1:{port}"
    c = zenoh.Config()
    c.insert_json5("mode", '"router"')
    c.insert_json5("listen/endpoints", json.dumps([ep]))
    c.insert_json5("scouting/multicast/enabled", "false")
    tls = {"root_ca_certificate": str(keys / "ca.pem"), "enable_mtls": True,
           "listen_certificate": str(keys / "viewer.pem"),
           "listen_private_key": str(keys / "viewer.key")}  # fmt: skip
    c.insert_json5("transport/link/tls", json.dumps(tls))
    rogue = zenoh.open(c)
    try:
        for argv in (
            [PY, "-m", "agents.arm", "--pair", "sec6", "--keys", str(keys), "--connect", ep],
            rv("run", "online", "--no-spawn", "--keys", str(keys), "--pair", "sec6",
               "--connect", ep, "--no-plots"),
        ):  # fmt: skip
            p = subprocess.run(argv, capture_output=True, text=True, timeout=60)
            assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
            assert "presents the certificate of 'viewer'" in p.stderr, p.stderr
    finally:
        rogue.close()


def test_a_coordinator_that_takes_over_replans_from_where_the_robots_stand(tmp_path, keys):
    """Safe resumption: the first coordinator of a time-indexed law (law 4, replaying
    the planner's run) dies mid-run; the second re-plans from where the robots stand
    instead of restarting the reference at t = 0 (which commanded up to 31.4 rad/s back
    toward the start): its velocities stay those of a run (≤ 1.8 rad/s here) and the
    arm's driver never clamps one."""
    pair, port = "sec1", free_port()
    ep = f"tls/127.0.0.1:{port}"
    same = ["--set", "sim.duration=30", "--arm-law", "joint-tracking"]
    args = ["--no-spawn", "--keys", str(keys), "--pair", pair, "--listen", ep, "--no-plots",
            "--tick-timeout", "60", *same]  # fmt: skip
    first = subprocess.Popen(rv("run", "offline", *args, "--out", str(tmp_path / "a")),
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    procs = []
    try:
        procs = [agent(r, pair, "--keys", str(keys), "--connect", ep, "--hub", "coordinator",
                       "--scenario", "thesis-offline", *same) for r in ("arm", "base")]  # fmt: skip
        watch = [StderrLines(p) for p in procs]
        assert all(w.wait_for("moving") for w in watch), [w.text() for w in watch]
        time.sleep(0.5)  # a part of the run behind us
        first.kill()
        first.wait()
        assert all(w.wait_for("the coordinator left") for w in watch), [w.text() for w in watch]
        second = subprocess.run(rv("run", "offline", *args, "--out", str(tmp_path / "b"), "--json"),
                                capture_output=True, text=True, timeout=120)  # fmt: skip
        assert second.returncode in (0, 1), second.stderr  # the meeting may not be reached
        assert "taking over" in second.stderr, second.stderr
        s = json.loads(second.stdout)
        T = np.load(tmp_path / "b" / "trajectory.npz")
        q0 = load_scenario("thesis-offline").arm.q0
        assert not np.array_equal(T["q"][0], q0)  # it took over from where the arm stood
        assert np.abs(T["qdot"]).max() < 2.0, np.abs(T["qdot"]).max()
        assert s["transport"]["agents"]["arm"]["safety"]["clamped"] == 0
        saved = json.loads((tmp_path / "b" / "scenario.json").read_text())
        assert np.allclose(saved["scenario"]["arm"]["q0"], T["q"][0])  # what it ran from
    finally:
        kill_all(pair, first, *procs)


# ------------------------------------------------------ round 2: cheap refusal


def test_a_flood_of_replays_and_other_epochs_costs_no_signature_check(monkeypatch):
    """Bad traffic on an allowed key is refused on its clear header before it costs a
    signature check — replays, other epochs, oversized payloads — counted; only a
    message that could be fresh is authenticated."""
    from common.net.transport import MemoryBus, MemoryNetwork
    from common.security import auth

    net = MemoryNetwork()
    secret = auth.new_secret()
    rx = auth.SecureBus(MemoryBus(net), secret, epoch=5)
    tx = auth.SecureBus(MemoryBus(net), secret, epoch=5)
    got = []
    rx.subscribe("k", lambda k, b: got.append(b))
    good = tx.seal("k", b"state")
    put = MemoryBus(net).publisher("k", "state")
    put(good)
    other = auth.Envelope(secret).seal("k", 6, 10**9, b"state")
    fresh = tx.seal("k", b"next")
    checks = []  # the receiver's own signature checks (other threads of this process
    real = rx.env._tag  # may be sealing with theirs)
    monkeypatch.setattr(rx.env, "_tag", lambda *a: checks.append(1) or real(*a))
    for _ in range(5000):
        put(good)  # a replay
        put(other)  # another session's
    put(b"R1" + bytes(16) + b"x" * (auth.MAX_PAYLOAD + 1))
    assert got == [b"state"] and checks == []
    assert rx.rejected == {"replayed": 5000, "wrong epoch": 5000, "oversized": 1}
    put(fresh)  # a fresh one is checked, and taken
    assert got == [b"state", b"next"] and len(checks) == 1


def test_the_hub_closes_connections_that_do_not_authenticate():
    """Idle unauthenticated connections do not pile up: a listener's embedded config
    closes a connection that has not opened a Zenoh session within 2 s (Zenoh's
    default: 10 s)."""
    from common.net.transport import ACCEPT_TIMEOUT_MS, zenoh_config
    from common.security.policy import Security

    conf = zenoh_config(
        ["tcp/127.0.0.1:0"], (), security=Security("coordinator", "p", unsigned=True)
    )
    assert (
        json.loads(conf.get_json("transport/unicast/accept_timeout")) == ACCEPT_TIMEOUT_MS == 2000
    )
