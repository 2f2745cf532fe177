"""The autonomous pair over the in-memory bus: no Zenoh, no processes — the two-party
handshake, its replay and forgery refusals, lockstep on each other's states, a peer lost
and a fresh session, each agent's record."""

import threading
import time

import msgpack
import numpy as np
import pytest

from agents.adapters import ArmAdapter, BaseAdapter
from agents.autonomous import AutonomousAgent
from agents.runtime import AgentOptions
from common.core.keys import Keys
from common.io.agent_record import read_session, sessions
from common.net.messages import ArmState, BaseState, decode
from common.net.pairing import description_digest, pair_epoch, pair_with
from common.net.session import challenge_request
from common.net.transport import MemoryBus, MemoryNetwork
from common.security.auth import SecureBus, new_secret
from common.sim.plant import SimulatedArm, SimulatedBase

K = Keys("t")
SECRET = new_secret()
RUN = {"sim.dt": 0.1, "run.clock": "sim", "run.autonomous": True}
QDOT = (0.5,) + (0.0,) * 6


class Policy:
    """A half that drives at a constant rate (the tests' scheme)."""

    def __init__(self, values):
        self.values, self.steps = values, []

    def lockstep(self, k, cmd, dt):
        self.steps.append(k)
        return self.values

    def wall(self, cmds, now, k):
        return self.values

    def stats(self):
        return {"steps": len(self.steps)}


def agent(net, role, tmp_path=None, n=20, description=None, secret=SECRET, **kw):
    opts = AgentOptions(role, "t", "sim", dt=0.1, retransmit=0.02, watchdog=0.3,
                        description=description or RUN)  # fmt: skip
    if role == "arm":
        plant = SimulatedArm(np.zeros(7))
        adapter, values = ArmAdapter(plant), np.array(QDOT)
    else:
        plant = SimulatedBase((0.0, 0.0, 0.0))
        adapter, values = BaseAdapter(plant, plant.model), (0.2, 0.0)
    starts = []

    def make_session(start):
        starts.append(start)
        return Policy(values), {"n_steps": n, "dt": 0.1, "nq": 7, "nu": 2, "scenario": {}}

    def replans(start):  # away from the tests' start: the origin, the arm at zero
        return any(start[0]) or any(start[1])

    a = AutonomousAgent(adapter, SecureBus(MemoryBus(net), secret), opts, make_session,
                        log=lambda m: None, record=tmp_path / role if tmp_path else None,
                        replans=replans, **kw)  # fmt: skip
    a.starts, a.plant = starts, plant
    if role == "base":  # a base the test does not run answers challenges all the same
        a.gate.ready = True
    return a


def at_tick(a, k_at, action):
    """``action()`` in agent ``a``'s policy step of tick ``k_at`` (each session's)."""
    real = a.make_session

    def session(start):
        policy, meta = real(start)
        orig = policy.lockstep

        def lockstep(k, cmd, dt):
            if k == k_at:
                action()
            return orig(k, cmd, dt)

        policy.lockstep = lockstep
        return policy, meta

    a.make_session = session


def start(a):
    th = threading.Thread(target=a.run, daemon=True)
    th.start()
    return th


def test_the_pair_agrees_on_a_fresh_epoch_runs_in_lockstep_and_records_itself(tmp_path):
    net = MemoryNetwork()
    base, arm = agent(net, "base", tmp_path), agent(net, "arm", tmp_path)
    tb, ta = start(base), start(arm)
    ta.join(10), tb.join(10)
    assert not ta.is_alive() and not tb.is_alive()
    assert arm.exit_code == 0 and base.exit_code == 0
    assert arm.plant.q[0] == pytest.approx(20 * 0.05) and base.plant.read()[0] == pytest.approx(
        20 * 0.02
    )
    # one epoch, the same on both ends, and neither accepts it any more
    (ea,), (eb,) = sessions(tmp_path / "arm"), sessions(tmp_path / "base")
    assert ea == eb and base.gate.bound is None and int(ea, 16) in base.gate.ended
    rec = read_session(sessions(tmp_path / "arm")[ea])
    ticks = sorted({decode(p, ArmState, nq=7).tick for _, p in rec["states"]})
    assert ticks == list(range(21))  # its own states 0..n
    assert {decode(p, BaseState, nq=2).tick for _, p in rec["peer"]} >= set(range(21))
    assert rec["meta"]["outcome"]["completed"] and rec["meta"]["outcome"]["ticks"] == 20
    # each side set up before the handshake, and ran that: both stood at the start
    assert arm.starts == base.starts == [None]


def test_the_epoch_is_fresh_as_either_side_s_nonce():
    d = description_digest(RUN)
    a, b = b"a" * 32, b"b" * 32
    assert pair_epoch(a, b, d) == pair_epoch(a, b, d) & (2**63 - 1) and pair_epoch(a, b, d) & 1
    assert len({pair_epoch(a, b, d), pair_epoch(b"c" * 32, b, d), pair_epoch(a, b"c" * 32, d),
                pair_epoch(a, b, description_digest({**RUN, "sim.dt": 0.2}))}) == 4  # fmt: skip
    assert description_digest(dict(reversed(list(RUN.items())))) == d  # key order: no matter


def _claim_of_a_first_session(net):
    """An arm's handshake with a base, as an eavesdropper records it."""
    seen = []
    bus = SecureBus(MemoryBus(net), SECRET)
    raw = bus.bus.query

    def tap(key, timeout=2.0, payload=None):
        seen.append((key, payload))
        return raw(key, timeout=timeout, payload=payload)

    bus.bus.query = tap
    got = pair_with(bus, K, RUN, [0.0] * 7, None)
    assert got is not None
    return got[0], seen


def test_a_recorded_handshake_replayed_into_fresh_agents_binds_nothing():
    net = MemoryNetwork()
    base = agent(net, "base")
    epoch, seen = _claim_of_a_first_session(net)
    assert base.gate.bound == epoch
    (key, claim) = seen[-1]
    # the same base, once that session has ended: the envelope is a replay, dropped unread
    base.gate.end(epoch)
    assert MemoryBus(net).query(key, payload=claim) == []
    assert base.bus.rejected == {"replayed": 1} and base.gate.bound is None
    # a restarted base (another boot key): the claim answers no challenge it issued
    fresh_net = MemoryNetwork()
    fresh = agent(fresh_net, "base")
    (reply,) = MemoryBus(fresh_net).query(key, payload=claim)
    answer = msgpack.unpackb(SecureBus(MemoryBus(fresh_net), SECRET, epoch).open(
        key + "#reply", reply)[1])  # fmt: skip
    assert not answer["ok"] and answer["code"] == "challenge"
    assert fresh.gate.bound is None and fresh.gate.refused == 1


def test_an_identity_without_the_pair_secret_cannot_pose_as_the_arm():
    """The viewer's certificate reaches the bus but holds no pair secret: its handshake
    is refused before it is read, with any secret but the pair's, or none."""
    net = MemoryNetwork()
    base = agent(net, "base")
    for secret in (None, new_secret()):
        bus = SecureBus(MemoryBus(net), secret)
        assert pair_with(bus, K, RUN, [0.0] * 7, None) is None
    assert base.gate.bound is None and base.gate.refused == 0
    assert base.bus.rejected == {"unsigned": 1, "bad signature": 1}


def test_a_claim_sealed_with_an_epoch_not_made_of_both_nonces_is_refused():
    net = MemoryNetwork()
    base = agent(net, "base")
    bus = SecureBus(MemoryBus(net), SECRET)
    nonce = msgpack.unpackb(bus.query(K.join("base"), challenge_request())[0])["nonce"]
    mine = b"m" * 32
    claim = {"run": RUN, "nonce": nonce, "mine": mine, "arm": [0.0] * 7, "start_ns": None}
    bus.set_epoch(pair_epoch(mine, nonce, description_digest(RUN)) ^ 2)  # chosen, not derived
    (reply,) = bus.query(K.join("base"), msgpack.packb(claim))
    answer = msgpack.unpackb(reply)
    assert not answer["ok"] and "both nonces" in answer["reason"] and base.gate.bound is None


def test_a_pair_running_different_runs_stops_both_naming_the_key():
    net = MemoryNetwork()
    base = agent(net, "base", description={**RUN, "sim.dt": 0.2})
    arm = agent(net, "arm")
    tb, ta = start(base), start(arm)
    ta.join(5), tb.join(5)
    assert arm.exit_code == 2 and base.exit_code == 2
    assert np.all(arm.plant.q == 0.0) and base.plant.read()[0] == 0.0


def test_a_peer_lost_mid_run_stops_the_robot_and_a_fresh_handshake_resumes(tmp_path):
    """The arm leaves at tick 10: the base stops (zero velocity), records the session as
    ended, and pairs again only through a new handshake — a new epoch, re-planned from
    where both robots stand."""
    net = MemoryNetwork()
    base = agent(net, "base", tmp_path, n=40)
    arm = agent(net, "arm", tmp_path, n=40)
    tb = start(base)

    def killed():
        arm.bus.close()  # its process gone: liveliness withdrawn, nothing more said
        arm._stop("killed")

    at_tick(arm, 10, killed)
    ta = start(arm)
    ta.join(5)
    deadline = time.monotonic() + 5
    while base.gate.bound is not None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert base.gate.bound is None and tb.is_alive()  # waits for a fresh handshake
    x_stopped = base.plant.read()[0]
    assert base.plant.u == (0.0, 0.0) and 10 * 0.02 <= x_stopped <= 12 * 0.02 + 1e-12
    (first,) = sessions(tmp_path / "base")
    outcome = read_session(sessions(tmp_path / "base")[first])["meta"]["outcome"]
    assert not outcome["completed"] and "the arm agent left" in outcome["reason"]
    # the arm restarted: a fresh process, a fresh handshake, the pair resumes
    again = agent(net, "arm", tmp_path, n=40)
    ta = start(again)
    ta.join(10)
    assert again.exit_code == 0
    assert set(sessions(tmp_path / "base")) - {first}  # a new epoch
    prepared, resumed = again.starts  # set up before the handshake, and again after it
    assert prepared is None and resumed[1][0] == pytest.approx(x_stopped)  # where it stood
    base._stop("test over")
    tb.join(5)


def test_a_second_arm_is_refused_while_the_session_runs_and_pairs_after_it():
    """Another arm with the pair's secret (a second process of the pair) claims while a
    session runs: refused as held, the session goes on; once it is over it may pair."""
    net = MemoryNetwork()
    base, arm = agent(net, "base", n=20), agent(net, "arm", n=20)
    tried = []

    def intrude():
        bound = base.gate.bound
        tried.append(pair_with(SecureBus(MemoryBus(net), SECRET), K, RUN, [0.0] * 7))
        assert base.gate.bound == bound  # the running session's epoch still

    at_tick(arm, 5, intrude)
    tb, ta = start(base), start(arm)
    ta.join(10), tb.join(10)
    assert tried == [None] and arm.exit_code == 0 and base.exit_code == 0
    assert arm.plant.q[0] == pytest.approx(20 * 0.05)
    assert base.gate.refused == 1  # held
