"""Agent logic over the in-memory bus: no Zenoh, no processes — sessions, forged and
replayed messages, a second coordinator, a mismatching scenario, the driver's limits."""

import threading
import time

import msgpack
import numpy as np
import pytest

from agents.adapters import ArmAdapter, BaseAdapter
from agents.policies import DirectPolicy
from agents.runtime import Agent, AgentOptions
from common.core.keys import Keys
from common.net.messages import (
    ArmCommand,
    ArmState,
    BaseCommand,
    BaseState,
    decode,
    encode,
    now_ns,
)
from common.net.session import challenge_request, claim_request
from common.net.transport import MemoryBus, MemoryNetwork
from common.security.auth import Envelope, SecureBus, new_epoch, new_secret
from common.sim.plant import ArmLimits, BaseLimits, SimulatedArm, SimulatedBase

K = Keys("t")
SECRET = new_secret()


class Coordinator:
    """The coordinator's side of the memory network: claims the agent, records what it
    publishes, sends sealed commands."""

    def __init__(self, net, role, cls, nq=None, secret=SECRET, run=None):
        self.bus = SecureBus(MemoryBus(net), secret, new_epoch())
        self.role, self.run = role, run or {}
        self.got = []
        self.cond = threading.Condition()
        self.cls, self.nq = cls, nq
        self.bus.subscribe(K.state(role), self._cb)
        self.send_body = self.bus.publisher(K.command(role), "command")
        self.bus.token(K.coordinator_alive(self.bus.epoch))

    def claim(self) -> dict:
        """The two steps of a claim: the agent's challenge, then the claim with it."""
        for _ in range(100):
            replies = self.bus.query(K.join(self.role), challenge_request())
            if replies:
                nonce = msgpack.unpackb(replies[0], raw=False)["nonce"]
                break
            time.sleep(0.01)
        else:
            raise AssertionError("no reply to the challenge request")
        replies = self.bus.query(K.join(self.role), claim_request(self.run, nonce))
        assert replies, "no reply to the claim"
        return msgpack.unpackb(replies[0], raw=False)

    def heartbeat(self) -> None:
        self.bus.publisher(K.heartbeat, "state-latest")(b"")

    def send(self, msg) -> None:
        self.send_body(encode(msg))

    def _cb(self, key, body):
        with self.cond:
            self.got.append(decode(body, self.cls, nq=self.nq))
            self.cond.notify_all()

    def wait(self, pred, timeout=3.0):
        with self.cond:
            assert self.cond.wait_for(lambda: pred(self.got), timeout=timeout), self.got[-3:]


def start(agent):
    th = threading.Thread(target=agent.run, daemon=True)
    th.start()
    return th


def arm_agent(net, clock="sim", description=None, plant=None, **kw):
    opts = AgentOptions("arm", "t", clock, dt=0.1, retransmit=0.02, description=description or {},
                        **kw)  # fmt: skip
    plant = plant if plant is not None else SimulatedArm(np.zeros(7))
    bus = SecureBus(MemoryBus(net), SECRET)
    return Agent(ArmAdapter(plant), bus, opts, lambda: DirectPolicy("arm")), plant


def test_lockstep_arm_applies_each_tick_once_and_ignores_garbage():
    net = MemoryNetwork()
    probe = Coordinator(net, "arm", ArmState, nq=7)
    agent, arm = arm_agent(net)
    th = start(agent)
    assert probe.claim()["ok"]
    probe.wait(lambda g: any(m.tick == 0 for m in g))
    qdot = (1.0,) + (0.0,) * 6
    probe.send_body(b"garbage")  # sealed but not a command: rejected, never applied
    probe.send(ArmCommand("c", 1, 5, 0, qdot, "run"))  # a future tick: not acted on
    probe.send(ArmCommand("c", 2, 0, 0, qdot, "run"))
    probe.wait(lambda g: any(m.tick == 1 for m in g))
    probe.send(ArmCommand("c", 3, 0, 0, qdot, "run"))  # duplicate of tick 0
    probe.send(ArmCommand("c", 4, 1, 0, qdot, "run"))
    probe.wait(lambda g: any(m.tick == 2 for m in g))
    probe.send(ArmCommand("c", 5, 0, 0, qdot, "shutdown"))
    th.join(timeout=3)
    assert not th.is_alive()
    assert arm.q[0] == 0.2  # two ticks of 1 rad/s × 0.1 s, exactly
    assert agent.stats.rejected == 1 and agent.stats.stale == 2 and agent.stats.ticks == 2


def test_forged_replayed_and_foreign_messages_never_move_the_robot():
    """Unsigned, wrongly signed, replayed and other-session commands are dropped before
    decoding and counted; only the claiming coordinator's fresh commands are applied."""
    net = MemoryNetwork()
    probe = Coordinator(net, "arm", ArmState, nq=7)
    agent, arm = arm_agent(net)
    th = start(agent)
    assert probe.claim()["ok"]
    probe.wait(lambda g: any(m.tick == 0 for m in g))
    key = K.command("arm")
    raw = MemoryBus(net).publisher(key, "command")
    evil = encode(ArmCommand("coordinator", 2**62 - 1, 0, 0, (1e6,) * 7, "run"))
    raw(evil)  # not an envelope
    raw(Envelope(None).seal(key, probe.bus.epoch, 10**9, evil))  # unsigned
    raw(Envelope(new_secret()).seal(key, probe.bus.epoch, 10**9, evil))  # another key
    raw(Envelope(SECRET).seal(key, probe.bus.epoch + 1, 10**9, evil))  # another session
    good = probe.bus.seal(key, encode(ArmCommand("c", 1, 0, 0, (0.5,) + (0.0,) * 6, "run")))
    raw(good)
    probe.wait(lambda g: any(m.tick == 1 for m in g))
    raw(good)  # the same envelope again: a replay
    time.sleep(0.1)
    probe.send(ArmCommand("c", 9, 0, 0, (0.0,) * 7, "shutdown"))
    th.join(timeout=3)
    assert arm.q[0] == pytest.approx(0.05) and np.all(np.abs(arm.q) < 1.0)
    assert agent.bus.rejected == {
        "not an envelope": 1, "unsigned": 1, "bad signature": 1, "wrong epoch": 1, "replayed": 1,
    }  # fmt: skip


def test_a_second_coordinator_is_refused_while_the_first_lives():
    net = MemoryNetwork()
    first = Coordinator(net, "arm", ArmState, nq=7)
    agent, arm = arm_agent(net)
    th = start(agent)
    assert first.claim()["ok"]
    second = Coordinator(net, "arm", ArmState, nq=7)
    answer = second.claim()
    assert not answer["ok"] and "another coordinator" in answer["reason"]
    second.send(ArmCommand("c", 1, 0, 0, (1.0,) * 7, "run"))  # not its session: dropped
    time.sleep(0.1)
    assert np.all(arm.q == 0.0) and agent.stats.refused_claims == 1
    first.bus.close()  # the first coordinator dies: the agent holds zero until claimed
    time.sleep(0.05)
    third = Coordinator(net, "arm", ArmState, nq=7)
    assert third.claim()["ok"]
    third.wait(lambda g: any(m.tick == 0 for m in g))
    third.send(ArmCommand("c", 1, 0, 0, (1.0,) + (0.0,) * 6, "run"))
    third.wait(lambda g: any(m.tick == 1 for m in g))
    third.send(ArmCommand("c", 2, 0, 0, (0.0,) * 7, "shutdown"))
    th.join(timeout=3)
    assert arm.q[0] == pytest.approx(0.1) and agent.stats.sessions == 2


def test_a_mismatching_scenario_fails_both_ends_naming_the_key():
    net = MemoryNetwork()
    probe = Coordinator(net, "arm", ArmState, nq=7, run={"sim.dt": 0.02, "task.z_f": 0.5})
    agent, arm = arm_agent(net, description={"task.z_f": 0.5, "sim.dt": 0.01})
    th = start(agent)
    answer = probe.claim()
    th.join(timeout=3)
    assert (
        not answer["ok"]
        and "sim.dt = 0.02 at the coordinator, 0.01 at the agent" in answer["reason"]
    )
    assert not th.is_alive() and agent.exit_code == 2 and np.all(arm.q == 0.0)


def test_the_driver_clamps_and_refuses_whatever_it_is_told():
    net = MemoryNetwork()
    probe = Coordinator(net, "arm", ArmState, nq=7)
    limits = ArmLimits(np.full(7, 1.5), None, refuse_factor=10.0)
    agent, arm = arm_agent(net, plant=SimulatedArm(np.zeros(7), safety=limits))
    th = start(agent)
    assert probe.claim()["ok"]
    probe.wait(lambda g: any(m.tick == 0 for m in g))
    probe.send(ArmCommand("c", 1, 0, 0, (1e6,) + (0.0,) * 6, "run"))  # refused whole
    probe.wait(lambda g: any(m.tick == 1 for m in g))
    probe.send(ArmCommand("c", 2, 1, 0, (3.0,) + (0.0,) * 6, "run"))  # clamped to 1.5
    probe.wait(lambda g: any(m.tick == 2 for m in g))
    probe.send(ArmCommand("c", 3, 0, 0, (0.0,) * 7, "shutdown"))
    th.join(timeout=3)
    assert arm.q[0] == pytest.approx(0.15)
    assert limits.counts.refused == 1 and limits.counts.clamped == 1
    base = BaseLimits(v_max=1.0, omega_max=1.0, accel_max=2.0, refuse_factor=10.0)
    assert base.check(1e6, 0.0, 0.0, 0.01) == (0.0, 0.0)
    assert base.check(0.5, 3.0, 0.48, 0.01) == (0.5, 1.0)
    assert base.check(0.9, 0.0, 0.5, 0.01) == pytest.approx((0.52, 0.0))  # 2 m/s² × 10 ms


def _until(pred, timeout: float = 30.0) -> None:
    """Wait for ``pred()`` (a condition, not a time: the machine may be busy)."""
    end = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < end, "the condition did not come"
        time.sleep(0.002)


def test_watchdog_zeroes_velocity_in_wall_clock():
    net = MemoryNetwork()
    probe = Coordinator(net, "base", BaseState)
    base = SimulatedBase((0.0, 0.0, 0.0))
    opts = AgentOptions("base", "t", "wall", dt=0.01, watchdog=0.1)
    bus = SecureBus(MemoryBus(net), SECRET)
    agent = Agent(BaseAdapter(base, base.model), bus, opts, lambda: DirectPolicy("base"))
    th = start(agent)
    assert probe.claim()["ok"]
    probe.wait(lambda g: any(m.tick == 0 for m in g))  # its session's ticks have begun
    probe.send(BaseCommand("c", 1, 0, now_ns(), (1.0, 0.0), "run"))  # stamped now
    _until(lambda: base.u[0] == 1.0)  # applied at its next tick
    # no more commands: the watchdog trips (0.1 s after this one) and zeroes the base
    _until(lambda: agent.stats.watchdog_trips == 1 and base.u[0] == 0.0)
    x_after_trip = base.pose[0]
    time.sleep(0.1)
    assert base.pose[0] == x_after_trip  # the robot no longer moves
    assert 0.0 < x_after_trip < 0.5  # it drove at 1 m/s for about the watchdog's 0.1 s
    probe.send(BaseCommand("c", 2, 0, 0, (0.0, 0.0), "shutdown"))
    th.join(timeout=3)
    assert not th.is_alive()


def test_agent_exits_when_its_coordinator_leaves():
    net = MemoryNetwork()
    probe = Coordinator(net, "arm", ArmState, nq=7)
    agent, _ = arm_agent(net, exit_with_coordinator=True)
    th = start(agent)
    assert probe.claim()["ok"]
    time.sleep(0.1)
    probe.bus.close()  # its liveliness token disappears
    th.join(timeout=3)
    assert not th.is_alive() and agent.exit_reason == "the coordinator left"


def test_under_the_wall_clock_states_piling_up_before_the_first_tick_keep_the_newest():
    """A robot whose peer is slow to start sends states long before the coordinator's
    first tick: the bounded store drops the oldest, so the newest always counts and the
    robot is not taken for silent (a base building its cameras for 6 s had the arm's
    states refused after 0.64 s, and the run failed at tick 0)."""
    from common.assembly.setup import setup
    from common.config.scenario import load_scenario
    from coordinator.run.central import Coordinator as Central
    from coordinator.run.driver import RunOptions

    st = setup(load_scenario("thesis-online"), "online", variant="improved")
    net = MemoryNetwork()
    bus = SecureBus(MemoryBus(net), SECRET, new_epoch())
    coord = Central(st, bus, RunOptions(clock="wall", pair="t", log=lambda m: None))
    try:
        put = SecureBus(MemoryBus(net), SECRET, bus.epoch).publisher(K.state("arm"), "state")
        n = 3 * Central.WINDOW * 8
        q = tuple(st.arm.q0.tolist())
        for k in range(n):
            put(encode(ArmState("arm", k + 1, k, k, q, (0.0,) * 7)))
        arm = coord.robots["arm"]
        assert arm.latest.tick == n - 1 and len(arm.states) == Central.WINDOW * 8
        assert min(arm.states) == n - Central.WINDOW * 8  # the newest kept
        assert coord.counts["out_of_window"] == n - Central.WINDOW * 8
    finally:
        coord.close()


def test_in_lockstep_a_direct_policy_steps_in_the_callback_and_a_waiting_one_in_the_loop():
    """The awaited tick's command is applied where it is delivered when the policy computes
    from the command alone (no hand-off to the control thread); a policy that waits for
    its peer (``inline = False``) runs on the control thread. Either way each tick once."""
    where = {}

    def policy(inline):
        class Spy(DirectPolicy):
            def lockstep(self, k, cmd, dt):
                where.setdefault(inline, set()).add(threading.current_thread().name)
                return super().lockstep(k, cmd, dt)

        Spy.inline = inline
        return Spy("arm")

    for inline in (True, False):
        net = MemoryNetwork()
        probe = Coordinator(net, "arm", ArmState, nq=7)
        opts = AgentOptions("arm", "t", "sim", dt=0.1, retransmit=0.05, watchdog=5.0)
        arm = SimulatedArm(np.zeros(7))
        agent = Agent(ArmAdapter(arm), SecureBus(MemoryBus(net), SECRET), opts,
                      lambda inline=inline: policy(inline))  # fmt: skip
        th = start(agent)
        assert probe.claim()["ok"]
        for k in range(3):
            probe.wait(lambda g, k=k: any(m.tick == k for m in g))
            probe.send(ArmCommand("c", k + 1, k, 0, (1.0,) + (0.0,) * 6, "run"))
        probe.wait(lambda g: any(m.tick == 3 for m in g))
        probe.send(ArmCommand("c", 9, 3, 0, (0.0,) * 7, "shutdown"))
        th.join(timeout=30)
        assert arm.q[0] == pytest.approx(0.3) and agent.stats.ticks == 3, inline
        assert (th.name in where[inline]) is not inline, (inline, where, th.name)


def test_in_lockstep_a_policy_waiting_for_its_peer_longer_than_the_watchdog_still_acts():
    """A decentralized policy's lockstep waits for the peer's message of the tick (the
    run's barrier; at the first tick a loaded machine may take a second): the command
    it then applies came just before, so the watchdog does not zero it (it did: a camera
    run over agents had the base's first command replaced by zero, one tick behind the
    in-process run)."""

    class Slow(DirectPolicy):
        inline = False  # it waits (as the decentralized policies do): the control thread's

        def lockstep(self, k, cmd, dt):
            time.sleep(0.3)  # > the watchdog: the peer's message is late
            return super().lockstep(k, cmd, dt)

    net = MemoryNetwork()
    probe = Coordinator(net, "arm", ArmState, nq=7)
    opts = AgentOptions("arm", "t", "sim", dt=0.1, retransmit=0.02, watchdog=0.1)
    arm = SimulatedArm(np.zeros(7))
    agent = Agent(ArmAdapter(arm), SecureBus(MemoryBus(net), SECRET), opts, lambda: Slow("arm"))
    th = start(agent)
    assert probe.claim()["ok"]
    probe.wait(lambda g: any(m.tick == 0 for m in g))
    probe.send(ArmCommand("c", 1, 0, 0, (1.0,) + (0.0,) * 6, "run"))
    probe.wait(lambda g: any(m.tick == 1 for m in g), timeout=30)
    probe.send(ArmCommand("c", 2, 0, 0, (0.0,) * 7, "shutdown"))
    th.join(timeout=30)
    assert arm.q[0] == 0.1 and agent.stats.watchdog_trips == 0
