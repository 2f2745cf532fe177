"""ROS 2 with real rclpy nodes over Fast DDS (PyPI's ROS 2 wheels, the ros2 extra): the
agents driving simulated ROS 2 robots (``rendezvous ros2 robot``) with ``--plant ros2``,
a plain rclpy node of the test watching a run bridged with ``--ros2``, a robot whose state
stops, and the rosbag2 export read back with rosbags.

Each test runs in a ROS_DOMAIN_ID of its own, discovery on this host only; the tests of
this module share one worker with the compose deployment (see pytestmark)."""

from __future__ import annotations

import itertools
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip(
    "rclpy", reason="rclpy is not installed: pip install 'rendezvous[ros2]' (the ros2 extra)"
)

from common.config.scenario import load_scenario  # noqa: E402
from tests.test_distributed import StderrLines, pids_with, wait_until  # noqa: E402

# one worker for these and the compose deployment: runs that keep real time, one at a time,
# never beside the image build (whose I/O once held a robot's states back for 200 ms)
pytestmark = [pytest.mark.timeout(300), pytest.mark.xdist_group("compose")]
PY = sys.executable
# one ROS_DOMAIN_ID per test (1..100), starting where this process's id says: apart from
# another suite's on the same machine
_domains = (1 + (os.getpid() + i) % 100 for i in itertools.count())


@pytest.fixture
def domain() -> int:
    return next(_domains)


def ros_env(domain: int) -> dict:
    return {
        **os.environ,
        "ROS_DOMAIN_ID": str(domain),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }


def rv(*args) -> list[str]:
    return [PY, "-m", "coordinator.cli", *args]


class Robots:
    """Two ``rendezvous ros2 robot`` processes (arm, base), stopped at the end."""

    def __init__(self, env, plant="kinematic", arm_args=(), base_args=()):
        self.procs = {
            role: subprocess.Popen(
                rv("ros2", "robot", role, "--plant", plant, *extra),
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
            )
            for role, extra in (("arm", arm_args), ("base", base_args))
        }

    def stop(self) -> dict:
        out = {}
        for role, p in self.procs.items():
            if p.poll() is None:
                p.send_signal(signal.SIGCONT)
                p.terminate()
            try:
                out[role] = p.communicate(timeout=30)[1]
            except subprocess.TimeoutExpired:
                p.kill()
                out[role] = p.communicate()[1]
        return out


class Watcher:
    """A plain rclpy node of the test (its own context, the test's domain): it finds
    topics by type and keeps what it hears."""

    def __init__(self, domain: int):
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.ctx = Context()
        rclpy.init(
            context=self.ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO
        )
        self.node = rclpy.create_node("test_watcher", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.heard: dict[str, list] = {}
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while not self.stop.is_set():
            self.ex.spin_once(timeout_sec=0.05)

    def topic_of_type(self, kind: str, under: str = "/") -> str | None:
        for name, types in self.node.get_topic_names_and_types():
            if kind in types and name.startswith(under):
                return name
        return None

    def listen(self, topic: str, cls, qos=None):
        from rclpy.qos import QoSProfile

        self.heard[topic] = []

        def on(msg):
            with self.lock:
                self.heard[topic].append((time.monotonic(), msg))

        self.node.create_subscription(cls, topic, on, qos or QoSProfile(depth=1000))

    def got(self, topic: str) -> list:
        with self.lock:
            return list(self.heard.get(topic, []))

    def close(self):
        self.stop.set()
        self.thread.join(timeout=5)
        self.ex.shutdown()
        self.node.destroy_node()
        self.ctx.shutdown()


def _run(env, out: Path, *extra) -> subprocess.CompletedProcess:
    """The improved online scheme on the ROS 2 robots. A loaded 2-core machine (the
    suite's other worker, an image build) holds a robot's states back for tens, once
    200 ms: beyond the default staleness bound (2.5 ticks of 10 ms). The meeting tests
    allow a second; that bound is the stale test's subject."""
    return subprocess.run(
        rv("run", "online", "--variant", "improved", "--plant", "ros2", "--out", str(out),
           "--no-plots", "--json", "--pair", f"ros{os.getpid()}",
           "--set", "ros2.stale_periods=100", *extra),
        env=env, capture_output=True, text=True, timeout=240,
    )  # fmt: skip


def _assert_met(summary: dict) -> None:
    m = summary["metrics"]
    assert m["met"], summary["rendezvous"]
    assert abs(m["final_xy_error"]) < 0.01 and abs(m["final_heading_error"]) < 0.02, m


# an iiwa as lbr_fri_ros2_stack brings it up: joints lbr_A1..A7 under /lbr, commanded
# through its forward_position_controller (the stack has no velocity command interface)
LBR = (
    "--set", 'ros2.arm_command_mode="position"',
    "--set", 'ros2.arm_command="/lbr/forward_position_controller/commands"',
    "--set", 'ros2.joint_states="/lbr/joint_states"',
    "--set", f"ros2.joints={[f'lbr_A{i}' for i in range(1, 8)]}",
)  # fmt: skip


def test_agents_drive_ros2_robots_from_where_they_stand_and_a_plain_node_sees_the_run(
    tmp_path, domain
):
    """An lbr-style arm (positions, its own joint names, its namespace) and a base, both
    started away from the scenario's start; the run bridged live under /rv."""
    sc = load_scenario("thesis-online")
    q0 = np.array(sc.arm.q0, float)
    q0[[1, 2, 3, 5]] += [0.05, -0.04, 0.03, 0.02]  # the robots stand away from the start
    start = np.array(sc.base.start, float) + np.array([0.1, -0.05, 0.1])
    env = ros_env(domain)
    robots = Robots(env, arm_args=(*LBR, "--set", f"arm.q0={q0.tolist()}"),
                    base_args=("--set", f"base.start={start.tolist()}"))  # fmt: skip
    watcher = Watcher(domain)
    found = {}
    result = {}

    def watch():
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        from common.ros2.settings import Ros2Settings

        # the bridge's joint states, found by their type under its namespace
        if wait_until(lambda: watcher.topic_of_type("sensor_msgs/msg/JointState", "/rv/")):
            found["joint_states"] = watcher.topic_of_type("sensor_msgs/msg/JointState", "/rv/")
            watcher.listen(found["joint_states"], JointState)
            latched = Ros2Settings.from_scenario(sc).qos("reliable", latched=True)
            watcher.listen("/rv/robot_description", String, latched)
            # every topic of the run, once discovery has seen them all (it takes its time)
            wanted = ("/rv/odom", "/rv/cmd_vel", "/lbr/forward_position_controller/commands",
                      "/lbr/joint_states", "/cmd_vel", "/odom")  # fmt: skip

            def topics():
                found["all"] = dict(watcher.node.get_topic_names_and_types())
                return all(w in found["all"] for w in wanted)

            wait_until(topics, 60)

    t = threading.Thread(target=watch, daemon=True)
    t.start()
    try:
        p = _run(env, tmp_path, "--ros2", "rv", *LBR)
        result["p"] = p
        t.join(timeout=60)
    finally:
        watcher.close()
        logs = robots.stop()
    assert p.returncode == 0, p.stderr + json.dumps(logs)
    summary = json.loads(p.stdout)
    _assert_met(summary)
    T = np.load(tmp_path / "trajectory.npz")
    # each agent started from the state its robot reported, not the scenario's start
    np.testing.assert_array_equal(T["q"][0], q0)
    np.testing.assert_array_equal(T["base"][0], start)
    assert "taken over" in summary["scenario"]
    # the plain node found the live topics by type and heard the run's trajectory
    kinds = found["all"]
    assert kinds["/rv/odom"] == ["nav_msgs/msg/Odometry"]
    assert kinds["/rv/robot_description"] == ["std_msgs/msg/String"]
    assert kinds["/rv/arm/commands"] == ["std_msgs/msg/Float64MultiArray"]
    assert kinds["/rv/cmd_vel"] == ["geometry_msgs/msg/Twist"]
    assert kinds["/lbr/forward_position_controller/commands"] == ["std_msgs/msg/Float64MultiArray"]
    assert kinds["/lbr/joint_states"] == ["sensor_msgs/msg/JointState"]
    assert kinds["/cmd_vel"] == ["geometry_msgs/msg/Twist"] and kinds["/odom"] == [
        "nav_msgs/msg/Odometry"
    ]
    heard = [msg for _, msg in watcher.got(found["joint_states"])]
    assert len(heard) > 100
    k = -1
    for msg in heard:  # every message is a tick of the run, in order
        assert list(msg.name) == [f"iiwa_joint_{i}" for i in range(1, 8)]
        rows = np.flatnonzero(np.all(T["q"] == np.asarray(msg.position), axis=1))
        later = rows[rows > k]
        assert later.size, f"joint state {list(msg.position)} is no later tick of the run"
        k = int(later[0])
    description = watcher.got("/rv/robot_description")
    assert description and "<robot" in description[0][1].data  # transient local: late, heard


def test_agents_drive_mujoco_ros2_robots_to_the_meeting(tmp_path, domain):
    """The default interfaces (velocities, Twist) on the physics plants; the base's
    odometry starts at zero where it stands, as a diff_drive_controller's does, and
    ros2.odom_origin places that frame in the arm's world."""
    from nav_msgs.msg import Odometry

    env = ros_env(domain)
    origin = ("--set", f"ros2.odom_origin={list(load_scenario('thesis-online').base.start)}")
    robots = Robots(env, plant="mujoco", base_args=origin)
    watcher = Watcher(domain)
    watcher.listen("/odom", Odometry)
    try:
        assert wait_until(lambda: watcher.got("/odom")), "the base robot was never heard"
        first = watcher.got("/odom")[0][1].pose.pose.position  # before anything moved it
        p = _run(env, tmp_path, *origin)
    finally:
        watcher.close()
        logs = robots.stop()
    assert p.returncode == 0, p.stderr + json.dumps(logs)
    _assert_met(json.loads(p.stdout))
    assert abs(first.x) < 1e-3 and abs(first.y) < 1e-3  # the odometry's own frame
    T = np.load(tmp_path / "trajectory.npz")  # the run's: the world's
    np.testing.assert_allclose(
        T["base"][0][:2], load_scenario("thesis-online").base.start[:2], atol=1e-3
    )


def test_a_robot_whose_state_stops_is_commanded_zero_and_the_run_fails_cleanly(tmp_path, domain):
    from std_msgs.msg import Float64MultiArray

    env = ros_env(domain)
    # ticks of 100 ms and a bound of 5 of them (0.5 s): above how long a loaded machine
    # holds states back, and the agent's reaction is measured in ticks with room
    dt = ("--set", "sim.dt=0.1")
    robots = Robots(env, arm_args=dt, base_args=dt)
    dt = (*dt, "--set", "ros2.stale_periods=5")
    watcher = Watcher(domain)
    watcher.listen("/forward_velocity_controller/commands", Float64MultiArray)
    run = subprocess.Popen(
        rv("run", "online", "--variant", "improved", "--plant", "ros2", "--out", str(tmp_path),
           "--no-plots", "--json", "--pair", f"stale{os.getpid()}", *dt),
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    lines = StderrLines(run)  # read as it comes: a full pipe would hold the processes
    topic = "/forward_velocity_controller/commands"
    try:
        moving = wait_until(
            lambda: (
                run.poll() is not None
                or any(np.any(np.asarray(msg.data) != 0) for _, msg in watcher.got(topic))
            ),
            180,
        )
        assert moving and run.poll() is None, f"the arm was never commanded: {lines.text()}"
        robots.procs["arm"].send_signal(signal.SIGSTOP)  # its joint states stop
        stopped_at = time.monotonic()
        run.stdout.read()
        run.wait(timeout=120)
        lines.thread.join(10)
        err = lines.text()
    finally:
        if run.poll() is None:
            run.kill()
        watcher.close()
        robots.stop()
    assert run.returncode == 1, err
    assert "stale" in err and "run failed" in err
    # the agent measured how long the state had been gone when it published zero
    line = next(ln for ln in err.splitlines() if "zero velocity published" in ln)
    ticks = float(line.split(" ticks)")[0].rsplit("(", 1)[1])
    # never before the bound; how soon after it depends on the machine's load (a loaded
    # machine wakes the guard late; measured quiet with a bound of 2.5: 2.50–2.51), so
    # only "within a second of it"
    assert 5.0 <= ticks <= 15.0, line
    after = [np.asarray(msg.data) for at, msg in watcher.got(topic) if at > stopped_at]
    assert after and not np.any(after[-1]), "the last command after the stop was not zero"
    first_zero = next(i for i, d in enumerate(after) if not np.any(d))
    assert not any(np.any(d) for d in after[first_zero:]), "it moved again after zero"
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["metrics"] is not None and "stale" in json.dumps(summary)


def test_the_stale_guard_counts_from_the_first_command_not_from_the_start(domain, monkeypatch):
    """Before its first command a robot is driven by nothing: an agent held back at its
    start-up (imports, the Zenoh session, a kernel's load: 65–70 ms here) is no stale
    robot. From the first command on, a state that stops coming is: zero, and read fails
    naming the robot and the gap."""
    from nav_msgs.msg import Odometry

    from common.ros2.plants import RobotStateError, RosBase
    from common.ros2.settings import Ros2Settings

    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    settings = Ros2Settings.from_scenario(load_scenario("thesis-online"))
    base = RosBase(settings, 0.01, None)
    try:
        base._on_state(Odometry())  # the robot's first state, then nothing
        base.wait_first()
        t0 = time.monotonic()
        wait_until(lambda: time.monotonic() - t0 > 3 * base.stale_after)  # an idle start-up
        assert base.read() == (0.0, 0.0, 0.0) and not base.stale  # not driven: not stale
        base.command((0.1, 0.0))  # driven from now on, on a state that no longer comes
        assert wait_until(lambda: base.stale, 30)
        assert base.counts["zeroed_after_s"] >= base.stale_after
        with pytest.raises(RobotStateError, match=r"base's state on /odom is stale: none for"):
            base.read()
        base.command((0.1, 0.0))
        assert base.u == (0.0, 0.0)  # every command after is zero
    finally:
        base.close()


@pytest.mark.parametrize("how", [signal.SIGTERM, signal.SIGKILL])
def test_a_coordinator_terminated_or_killed_leaves_the_ros2_robots_commanded_zero(
    tmp_path, domain, how
):
    from geometry_msgs.msg import Twist
    from std_msgs.msg import Float64MultiArray

    env = ros_env(domain)
    robots = Robots(env)
    watcher = Watcher(domain)
    arm, base = "/forward_velocity_controller/commands", "/cmd_vel"
    watcher.listen(arm, Float64MultiArray)
    watcher.listen(base, Twist)
    pair = f"kill{os.getpid()}{int(how)}"
    run = subprocess.Popen(
        rv("run", "online", "--plant", "ros2", "--out", str(tmp_path), "--no-plots",
           "--pair", pair, "--set", "ros2.stale_periods=100"),
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        moving = wait_until(
            lambda: (
                any(np.any(np.asarray(m.data) != 0) for _, m in watcher.got(arm))
                and any(m.linear.x != 0 or m.angular.z != 0 for _, m in watcher.got(base))
            )
        )
        assert moving, "the robots were never commanded"
        run.send_signal(how)
        run.wait(timeout=60)
        assert wait_until(lambda: not pids_with(f"--pair {pair}"), 60), "an agent outlived it"
        last_arm = np.asarray(watcher.got(arm)[-1][1].data)
        last_base = watcher.got(base)[-1][1]
    finally:
        if run.poll() is None:
            run.kill()
        for pid in pids_with(f"--pair {pair}"):
            os.kill(pid, signal.SIGKILL)
        watcher.close()
        robots.stop()
    assert not np.any(last_arm), last_arm  # the agents' last word: zero velocity
    assert last_base.linear.x == 0 and last_base.angular.z == 0


def test_the_bridge_joins_a_secured_pair_read_only_and_publishes_its_run(tmp_path, domain):
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from common.net.transport import free_port
    from common.ros2.settings import Ros2Settings

    keys = tmp_path / "keys"
    assert (
        subprocess.run(rv("keys", str(keys), "--pair", "b1"), capture_output=True).returncode == 0
    )
    hub = free_port()
    env = ros_env(domain)
    bridge = subprocess.Popen(
        rv("ros2", "bridge", "--pair", "b1", "--keys", str(keys), "--connect",
           f"tls/127.0.0.1:{hub}", "--hub", "coordinator", "--namespace", "br", "--for", "120"),
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    watcher = Watcher(domain)
    latched = Ros2Settings.from_scenario(load_scenario("thesis-online")).qos("reliable", True)
    try:
        assert wait_until(lambda: watcher.topic_of_type("std_msgs/msg/String", "/br/"))
        watcher.listen("/br/robot_description", String, latched)
        watcher.listen("/br/joint_states", JointState)
        watcher.listen("/br/meeting_point", PointStamped, latched)
        assert wait_until(lambda: watcher.got("/br/robot_description")), "the bridge is not up"
        out = tmp_path / "run"
        run = subprocess.run(
            rv("run", "online", "--variant", "improved", "--keys", str(keys), "--pair", "b1",
               "--listen", f"tls/127.0.0.1:{hub}", "--no-plots", "--out", str(out)),
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert run.returncode == 0, run.stderr
        T = np.load(out / "trajectory.npz")
        assert wait_until(lambda: watcher.got("/br/meeting_point"), 30)
    finally:
        bridge.terminate()
        err = bridge.communicate(timeout=30)[1]
        watcher.close()
    assert "messages checked with the pair's key" in err, err
    heard = [msg for _, msg in watcher.got("/br/joint_states")]
    assert len(heard) >= 50, len(heard)
    k = -1
    for msg in heard:  # ticks of the run, in order
        rows = np.flatnonzero(np.all(T["q"] == np.asarray(msg.position), axis=1))
        assert rows[rows > k].size, list(msg.position)
        k = int(rows[rows > k][0])
    point = watcher.got("/br/meeting_point")[0][1].point
    # a state carries what its robot applied during the tick before (q̇, and now the phase
    # the base's command said): heard from the network, the switch shows one tick later
    switch = int(np.flatnonzero(T["phase"] == 2)[0])
    np.testing.assert_array_equal([point.x, point.y, point.z], T["p_e"][switch + 1])


# ------------------------------------------------------------------ rosbag2 export
@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """A simulated online run and its rosbag2 folder."""
    base = tmp_path_factory.mktemp("bag")
    run_dir, bag = base / "run", base / "rosbag"
    p = subprocess.run(rv("simulate", "online", "--out", str(run_dir), "--no-plots", "--json"),
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert p.returncode == 0, p.stderr
    p = subprocess.run(rv("export", str(run_dir), "--rosbag2", str(bag), "--json"),
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert p.returncode == 0, p.stderr
    return run_dir, bag, json.loads(p.stdout)


def _read_bag(bag: Path) -> dict:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.LATEST)
    out: dict = {}
    with Reader(bag) as reader:
        for conn, stamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append(
                (stamp, store.deserialize_cdr(raw, conn.msgtype), raw)
            )
    return out


def _matrix(tf) -> np.ndarray:
    q, t = tf.rotation, tf.translation
    x, y, z, w = q.x, q.y, q.z, q.w
    R = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, (t.x, t.y, t.z)
    return M


def test_the_rosbag2_folder_holds_the_run_tick_by_tick(exported):
    run_dir, bag, _ = exported
    T = np.load(run_dir / "trajectory.npz")
    n = len(T["t"])
    msgs = _read_bag(bag)
    for topic in (
        "/joint_states",
        "/tf",
        "/odom",
        "/forward_velocity_controller/commands",
        "/cmd_vel",
    ):
        assert len(msgs[topic]) == n, topic  # one message per tick
        assert [s for s, _, _ in msgs[topic]] == [round(t * 1e9) for t in T["t"]], topic
    assert (
        len(msgs["/robot_description"]) == 1 and "<robot" in msgs["/robot_description"][0][1].data
    )
    for i, (_, js, _) in enumerate(msgs["/joint_states"]):
        np.testing.assert_array_equal(js.position, T["q"][i])
        np.testing.assert_array_equal(js.velocity, T["qdot_applied"][i])
    for i, (_, od, _) in enumerate(msgs["/odom"]):
        p, o = od.pose.pose.position, od.pose.pose.orientation
        assert (p.x, p.y) == (T["base"][i][0], T["base"][i][1])
        yaw = 2 * math.atan2(o.z, o.w)
        assert abs(math.remainder(yaw - T["base"][i][2], math.tau)) < 1e-12
        assert od.twist.twist.linear.x == T["v_applied"][i]
        assert od.twist.twist.angular.z == T["omega_applied"][i]
    for i, (_, cmd, _) in enumerate(msgs["/forward_velocity_controller/commands"]):
        np.testing.assert_array_equal(cmd.data, T["qdot"][i])
    for i, (_, tw, _) in enumerate(msgs["/cmd_vel"]):
        assert (tw.linear.x, tw.angular.z) == (T["v"][i], T["omega"][i])
    # the transforms compose, world → arm_mount → … → the end effector, to p_e
    for i, (_, tf, _) in enumerate(msgs["/tf"]):
        edges = {t.child_frame_id: (t.header.frame_id, _matrix(t.transform)) for t in tf.transforms}
        frame, M = "iiwa_link_ee_kuka", np.eye(4)  # arm.ee_frame
        while frame != "world":
            parent, A = edges[frame]
            M, frame = A @ M, parent
        assert np.max(np.abs(M[:3, 3] - T["p_e"][i])) < 1e-9, i
        x, y, th = T["base"][i]
        B = edges["base_link"][1]
        assert edges["base_link"][0] == "world"
        assert np.allclose(B[:3, 3], (x, y, 0.0), atol=1e-12)
        assert abs(math.remainder(math.atan2(B[1, 0], B[0, 0]) - th, math.tau)) < 1e-9


def _joint_state_padding(raw: bytes) -> tuple[set, int]:
    """The positions of a JointState's CDR (XCDR1, after its 4-byte encapsulation) that are
    alignment padding, found by walking its fields — ``(padding, end of the message)``."""
    pos, pad = 4, set()

    def align(n: int) -> None:
        nonlocal pos
        while (pos - 4) % n:
            pad.add(pos)
            pos += 1

    def u32() -> int:
        nonlocal pos
        align(4)
        pos += 4
        return int.from_bytes(raw[pos - 4 : pos], "little")

    def string() -> None:
        nonlocal pos
        n = u32()  # its length counts the NUL
        pos += n

    u32(), u32()  # the stamp: sec, nanosec
    string()  # frame_id
    for _ in range(u32()):
        string()  # the joints' names
    for _ in range(3):  # position, velocity, effort: float64 sequences
        n = u32()
        if n:
            align(8)
            pos += 8 * n
    return pad, pos


def test_the_bag_speaks_rclpy_cdr_and_type_hashes(exported):
    """The bytes rclpy writes of the same JointState equal the bag's wherever the CDR has
    a field; the alignment padding (found by walking the fields, whatever rclpy leaves in
    its own) is zero in the bag, and Fast CDR's tail is under 8 bytes. The metadata's type
    hashes are the ones rclpy's publishers announce."""
    import yaml

    _, bag, _ = exported
    msgs = _read_bag(bag)
    _, js, raw = msgs["/joint_states"][len(msgs["/joint_states"]) // 2]
    values = {"ns": js.header.stamp.sec * 10**9 + js.header.stamp.nanosec, "names": list(js.name),
              "q": js.position.tolist(), "qdot": js.velocity.tolist()}  # fmt: skip
    script = (
        "import json, sys\n"
        "from rclpy.serialization import serialize_message\n"
        "from common.ros2 import messages as m\n"
        "v = json.loads(sys.argv[1])\n"
        "msg = m.joint_state(m.RCLPY, v['ns'], v['names'], v['q'], v['qdot'])\n"
        "print(serialize_message(msg).hex())\n"
    )
    p = subprocess.run([PY, "-c", script, json.dumps(values)], capture_output=True, text=True,
                       timeout=60)  # fmt: skip
    assert p.returncode == 0, p.stderr
    a = bytes.fromhex(p.stdout.strip())
    pad, end = _joint_state_padding(bytes(raw))
    assert end == len(raw) and len(raw) <= len(a) < len(raw) + 8
    differ = [(i, a[i], raw[i]) for i in range(len(raw)) if i not in pad and a[i] != raw[i]]
    assert differ == [], "(position, rclpy's byte, the bag's) where a field differs"
    assert all(raw[i] == 0 for i in pad)  # the bag's padding is zero
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    back = deserialize_message(bytes(raw), JointState)  # and rclpy reads the bag's bytes
    assert list(back.position) == js.position.tolist() and list(back.name) == list(js.name)

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    hashes = {t["topic_metadata"]["type"]: t["topic_metadata"]["type_description_hash"]
              for t in meta["topics_with_message_count"]}  # fmt: skip
    assert meta["storage_identifier"] == "mcap"
    from rclpy.context import Context

    from common.ros2 import messages as m

    ctx = Context()
    rclpy.init(context=ctx, domain_id=next(_domains))
    try:
        node = rclpy.create_node("hashes", context=ctx)
        for kind in ("sensor_msgs/msg/JointState", "nav_msgs/msg/Odometry",
                     "std_msgs/msg/Float64MultiArray", "geometry_msgs/msg/Twist",
                     "std_msgs/msg/String"):  # fmt: skip
            node.create_publisher(m.RCLPY[kind], "/h/" + kind.replace("/", "_"), 1)
            info = node.get_publishers_info_by_topic("/h/" + kind.replace("/", "_"))
            assert str(info[0].topic_type_hash) == hashes[kind], kind
        node.destroy_node()
    finally:
        ctx.shutdown()


def test_export_refuses_what_it_cannot_do_in_one_line(exported, tmp_path):
    run_dir, bag, _ = exported
    p = subprocess.run(rv("export", str(run_dir), "--rosbag2", str(bag)), capture_output=True,
                       text=True, timeout=60)  # fmt: skip
    assert p.returncode == 1 and "exists" in p.stderr and "Traceback" not in p.stderr
    p = subprocess.run(rv("export", str(tmp_path), "--rosbag2", str(tmp_path / "b")),
                       capture_output=True, text=True, timeout=60)  # fmt: skip
    assert p.returncode == 1 and "no trajectory.npz" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "b").exists() and not list(tmp_path.glob(".b.*"))


def test_the_bridge_draws_the_obstacles_for_rviz2_and_foxglove(domain, monkeypatch):
    """A run's bridge with obstacles: /NS/obstacles, latched, a MarkerArray of one cube or
    cylinder per obstacle in the world frame — its centre, yaw and full sizes those of the
    scenario — heard by a plain rclpy node that subscribed after it was published."""
    from visualization_msgs.msg import Marker, MarkerArray

    from common.arm.model import ArmModel
    from common.ros2.bridge import Ros2Bridge
    from common.ros2.settings import Ros2Settings

    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    sc = load_scenario("shelf-in-the-way")
    bridge = Ros2Bridge(sc, ArmModel(), "ob")
    watcher = Watcher(domain)
    try:
        watcher.listen(
            "/ob/obstacles", MarkerArray, Ros2Settings.from_scenario(sc).qos("reliable", True)
        )
        assert wait_until(lambda: watcher.got("/ob/obstacles"), 30)
        shelf, bin_ = watcher.got("/ob/obstacles")[0][1].markers
    finally:
        watcher.close()
        bridge.close()
    assert shelf.type == Marker.CUBE and shelf.text == "shelf" and shelf.header.frame_id == "world"
    assert (shelf.pose.position.x, shelf.pose.position.y, shelf.pose.position.z) == (2.2, 0.0, 0.6)
    assert math.isclose(2 * math.atan2(shelf.pose.orientation.z, shelf.pose.orientation.w), 0.5)
    assert (shelf.scale.x, shelf.scale.y, shelf.scale.z) == (0.3, 0.8, 1.2)
    assert bin_.type == Marker.CYLINDER and (bin_.scale.x, bin_.scale.z) == (0.5, 0.6)
