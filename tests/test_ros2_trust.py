"""Trust round 3, item 2: the ROS 2 domain is shared — a rogue rclpy node publishing on a
plant's command or state topic is found (``get_publishers_info_by_topic``), the robots are
commanded zero and the run stops with one line naming the node. Real rclpy nodes over
Fast DDS, each test in a ROS_DOMAIN_ID of its own."""

from __future__ import annotations

import glob
import json
import os
import subprocess
import threading

import numpy as np
import pytest

rclpy = pytest.importorskip(
    "rclpy", reason="rclpy is not installed: pip install 'rendezvous[ros2]' (the ros2 extra)"
)

from common.config.scenario import load_scenario  # noqa: E402
from tests.test_distributed import wait_until  # noqa: E402
from tests.test_ros2 import Robots, Watcher, _domains, ros_env, rv  # noqa: E402

pytestmark = [pytest.mark.timeout(300), pytest.mark.xdist_group("compose")]


@pytest.fixture
def domain() -> int:
    return next(_domains)  # the ROS_DOMAIN_IDs of test_ros2, shared: never the same


class Rogue(Watcher):
    """A plain rclpy node of the test, named ``name``, that publishes ``msg`` on
    ``topic`` every 10 ms from a thread until closed."""

    def __init__(self, domain: int, name: str, topic: str, msg):
        super().__init__(domain)
        self.rogue = rclpy.create_node(name, context=self.ctx)
        self.ex.add_node(self.rogue)
        self.pub = self.rogue.create_publisher(type(msg), topic, 10)
        self.sent = 0
        self._go = threading.Event()
        self.th = threading.Thread(target=self._send, args=(msg,), daemon=True)
        self.th.start()

    def _send(self, msg):
        while not self.stop.wait(0.01):
            self.pub.publish(msg)
            self.sent += 1

    def close(self):
        self.stop.set()
        self.th.join(timeout=5)
        self.rogue.destroy_node()
        super().close()


def _plant(domain, monkeypatch, role="base", overrides=()):
    from common.ros2.plants import RosArm, RosBase
    from common.ros2.settings import Ros2Settings

    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    sc = load_scenario("thesis-online", overrides=list(overrides))
    if role == "base":
        return RosBase(Ros2Settings.from_scenario(sc), 0.01, None)
    from common.assembly.factory import arm_from_scenario

    arm = arm_from_scenario(sc)
    return RosArm(Ros2Settings.from_scenario(sc, arm.joint_names), 0.01, None)


def _twist(v):
    from geometry_msgs.msg import Twist

    t = Twist()
    t.linear.x = float(v)
    return t


@pytest.mark.parametrize("topic", ["/cmd_vel", "/odom"])
def test_a_rogue_publisher_on_the_bases_topics_stops_it_naming_the_node(domain, monkeypatch, topic):
    """A rogue on ``/cmd_vel`` (1 m/s) or a fake ``/odom`` appears while the plant drives:
    every command after is zero and read fails naming the rogue node (before: nothing
    said another publisher was there, the base applied the rogue's commands)."""
    from nav_msgs.msg import Odometry

    from common.ros2.plants import IntruderError

    base = _plant(domain, monkeypatch)
    rogue = None
    try:
        base._on_state(Odometry())  # the robot's first state (no publisher of its own here)
        base.wait_first()
        base.command((0.1, 0.0))
        assert base.read() == (0.0, 0.0, 0.0) and not base.halted
        msg = _twist(1.0) if topic == "/cmd_vel" else Odometry()
        rogue = Rogue(domain, "rogue_node", topic, msg)
        assert wait_until(lambda: base.intrusion is not None, 30), "the rogue was never seen"
        with pytest.raises(IntruderError, match=rf"another ROS 2 node, /rogue_node, publishes on "
                           rf"{topic}"):  # fmt: skip
            base.read()
        base.command((0.3, 0.2))
        assert base.u == (0.0, 0.0)  # zero from then on
        assert base.counts["intruders"] == 1
    finally:
        base.close()
        if rogue is not None:
            rogue.close()


def test_a_rogue_on_the_arms_joint_velocities_stops_it(domain, monkeypatch):
    from std_msgs.msg import Float64MultiArray

    from common.ros2.plants import IntruderError

    arm = _plant(domain, monkeypatch, "arm")
    rogue = None
    try:
        from sensor_msgs.msg import JointState

        js = JointState(name=list(arm.index), position=[0.0] * arm.nq)
        arm._on_state(js)
        arm.wait_first()
        rogue = Rogue(domain, "rogue_joints", "/forward_velocity_controller/commands",
                      Float64MultiArray(data=[1.0] * arm.nq))  # fmt: skip
        assert wait_until(lambda: arm.intrusion is not None, 30)
        with pytest.raises(IntruderError, match="/rogue_joints, publishes on "
                           "/forward_velocity_controller/commands"):  # fmt: skip
            arm.read()
        arm.command(np.ones(arm.nq))
        assert not np.any(arm.qdot)
    finally:
        arm.close()
        if rogue is not None:
            rogue.close()


def test_two_state_publishers_at_the_start_are_refused_unless_allowed(domain, monkeypatch):
    """A fake ``/odom`` already there beside the robot's when the agent starts: which one
    is the robot? Refused, both named — unless ``ros2.allow_publishers`` names one."""
    from nav_msgs.msg import Odometry

    from common.ros2.plants import IntruderError

    robot = Rogue(domain, "the_robot", "/odom", Odometry())
    fake = Rogue(domain, "a_fake", "/odom", Odometry())
    try:
        base = _plant(domain, monkeypatch)
        known = lambda: [i.node_name for i in base.node.node.get_publishers_info_by_topic("/odom")  # noqa: E731
                         if i.node_name != "_NODE_NAME_UNKNOWN_"]  # fmt: skip
        assert wait_until(lambda: len(known()) == 2, 30), known()
        with pytest.raises(IntruderError, match=r"2 nodes publish on /odom \((/the_robot, /a_fake|"
                           r"/a_fake, /the_robot)\)"):  # fmt: skip
            base.wait_first()
        base.close()
        base = _plant(domain, monkeypatch, overrides=['ros2.allow_publishers=["/a_fake"]'])
        assert wait_until(lambda: base.heard_at > -np.inf, 30)
        assert wait_until(lambda: len(known()) == 2, 30), known()  # the new node's graph
        base.wait_first()  # the robot is the other one
        assert base.watch.robot and not base.halted
        base.close()
    finally:
        robot.close()
        fake.close()


def test_a_run_with_a_rogue_cmd_vel_stops_and_says_so(tmp_path, domain):
    """The whole pair on ROS 2 robots, a rogue node publishing 1 m/s on ``/cmd_vel`` once
    the robots move: the run fails (exit 1), its failure and stderr name the rogue node;
    the base's last command is zero (before: exit 0, 444 mm off, nothing said)."""
    from geometry_msgs.msg import Twist

    env = ros_env(domain)
    robots = Robots(env)
    watcher = Watcher(domain)
    watcher.listen("/cmd_vel", Twist)
    rogue = None
    out = tmp_path / "run"
    run = subprocess.Popen(
        rv("run", "online", "--variant", "improved", "--plant", "ros2", "--out", str(out),
           "--no-plots", "--json", "--pair", f"rogue{os.getpid()}",
           "--set", "ros2.stale_periods=100"),
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        ours = lambda: [m for _, m in watcher.got("/cmd_vel") if m.linear.x not in (0.0, 1.0)]  # noqa: E731
        assert wait_until(lambda: ours() or run.poll() is not None, 120), "never commanded"
        rogue = Rogue(domain, "rogue_cmd_vel", "/cmd_vel", _twist(1.0))
        stdout, stderr = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
        if rogue is not None:
            rogue.close()
        robots.stop()
    assert run.returncode == 1, stderr
    assert "another ROS 2 node, /rogue_cmd_vel, publishes on /cmd_vel" in stderr, stderr
    summary = json.loads(stdout)
    assert "/rogue_cmd_vel" in summary["failure"]["reason"], summary["failure"]
    ours_last = [m for _, m in watcher.got("/cmd_vel") if m.linear.x != 1.0][-1]
    watcher.close()
    assert ours_last.linear.x == 0.0 and ours_last.angular.z == 0.0


def test_the_projects_processes_leave_no_fast_dds_segment(tmp_path, domain, monkeypatch):
    """Fast DDS's shared-memory transport leaves world-readable ``/dev/shm/fastdds_*``
    segments (the samples it carried: states and commands) after a process exits: a
    plant's node is made without it, so nothing of ours is left there."""
    before = set(glob.glob("/dev/shm/fastdds_*")) | set(glob.glob("/dev/shm/sem.fastdds_*"))
    base = _plant(domain, monkeypatch)
    base.close()
    code = "from common.ros2.node import OwnNode; OwnNode('probe').close()"
    p = subprocess.run([os.sys.executable, "-c", code], env=ros_env(domain),
                       capture_output=True, text=True, timeout=60)  # fmt: skip
    assert p.returncode == 0, p.stderr
    after = set(glob.glob("/dev/shm/fastdds_*")) | set(glob.glob("/dev/shm/sem.fastdds_*"))
    assert not (after - before), sorted(after - before)
