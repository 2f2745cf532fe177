"""Agent logic over the in-memory bus: no Zenoh, no processes."""

import threading
import time

import numpy as np

from agents.policies import DirectPolicy
from agents.runtime import Agent, AgentOptions, ArmAdapter, BaseAdapter
from common.keys import Keys
from common.messages import ArmCommand, ArmState, BaseCommand, BaseState, decode, encode
from common.plant import SimulatedArm, SimulatedBase
from common.transport import MemoryBus, MemoryNetwork

K = Keys("t")


class Probe:
    """The coordinator's side of the memory network, recording what agents publish."""

    def __init__(self, net, role, cls, nq=None):
        self.bus = MemoryBus(net)
        self.got = []
        self.cond = threading.Condition()
        self.cls, self.nq = cls, nq
        self.bus.subscribe(K.state(role), self._cb)
        self.send = self.bus.publisher(K.command(role), "command")

    def _cb(self, key, payload):
        with self.cond:
            self.got.append(decode(payload, self.cls, nq=self.nq))
            self.cond.notify_all()

    def wait(self, pred, timeout=3.0):
        with self.cond:
            assert self.cond.wait_for(lambda: pred(self.got), timeout=timeout), self.got[-3:]


def start(agent):
    th = threading.Thread(target=agent.run, daemon=True)
    th.start()
    return th


def test_lockstep_arm_applies_each_tick_once_and_ignores_garbage():
    net = MemoryNetwork()
    probe = Probe(net, "arm", ArmState, nq=7)
    arm = SimulatedArm(np.zeros(7))
    agent = Agent(
        ArmAdapter(arm),
        MemoryBus(net),
        AgentOptions("arm", "t", "sim", dt=0.1, retransmit=0.02),
        DirectPolicy("arm"),
    )
    th = start(agent)
    probe.wait(lambda g: any(m.tick == 0 for m in g))
    qdot = (1.0,) + (0.0,) * 6
    probe.send(b"garbage")  # rejected, never applied
    probe.send(encode(ArmCommand("c", 1, 5, 0, qdot, "run")))  # a future tick: not acted on
    probe.send(encode(ArmCommand("c", 2, 0, 0, qdot, "run")))
    probe.wait(lambda g: any(m.tick == 1 for m in g))
    probe.send(encode(ArmCommand("c", 3, 0, 0, qdot, "run")))  # duplicate of tick 0
    probe.send(encode(ArmCommand("c", 4, 1, 0, qdot, "run")))
    probe.wait(lambda g: any(m.tick == 2 for m in g))
    probe.send(encode(ArmCommand("c", 5, 0, 0, qdot, "shutdown")))
    th.join(timeout=3)
    assert not th.is_alive()
    assert arm.q[0] == 0.2  # two ticks of 1 rad/s × 0.1 s, exactly
    assert agent.stats.rejected == 1 and agent.stats.stale == 2 and agent.stats.ticks == 2


def test_watchdog_zeroes_velocity_in_wall_clock():
    net = MemoryNetwork()
    probe = Probe(net, "base", BaseState)
    base = SimulatedBase((0.0, 0.0, 0.0))
    opts = AgentOptions("base", "t", "wall", dt=0.01, watchdog=0.1)
    agent = Agent(BaseAdapter(base), MemoryBus(net), opts, DirectPolicy("base"))
    th = start(agent)
    probe.send(encode(BaseCommand("c", 1, 0, 0, 1.0, 0.0, 0.0, "run")))
    time.sleep(0.05)
    assert base.v == 1.0
    time.sleep(0.3)  # no more commands: the watchdog trips
    x_after_trip = base.pose[0]
    assert base.v == 0.0 and agent.stats.watchdog_trips == 1
    time.sleep(0.1)
    assert base.pose[0] == x_after_trip  # the robot no longer moves
    assert 0.04 < x_after_trip < 0.2
    probe.send(encode(BaseCommand("c", 2, 0, 0, 0.0, 0.0, 0.0, "shutdown")))
    th.join(timeout=3)
    assert not th.is_alive()


def test_agent_exits_when_the_coordinator_leaves():
    net = MemoryNetwork()
    coord = MemoryBus(net)
    coord.token(K.alive("coordinator"))
    opts = AgentOptions("arm", "t", "sim", dt=0.01, exit_with_coordinator=True)
    agent = Agent(ArmAdapter(SimulatedArm(np.zeros(7))), MemoryBus(net), opts, DirectPolicy("arm"))
    th = start(agent)
    time.sleep(0.1)
    coord.close()  # its liveliness token disappears
    th.join(timeout=3)
    assert not th.is_alive() and agent.exit_reason == "the coordinator left"
