"""The ROS 2 pieces that need no ROS graph: topic names, the joint mapping, the messages'
numbers, the image's lock without the ros2 extra, and the one-line refusals (a plant that
needs the wall clock, a missing rclpy or rosbags)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.config.scenario import load_scenario
from common.core.errors import ConfigError
from common.ros2 import messages as m
from common.ros2.settings import Ros2Settings, check_name, resolve

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
URDF = [f"iiwa_joint_{i}" for i in range(1, 8)]


def rv(*args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([PY, "-m", "coordinator.cli", *args], capture_output=True, text=True,
                          timeout=120, **kw)  # fmt: skip


def test_topic_names_resolve_in_the_namespace_as_ros2_resolves_them():
    assert resolve("", "joint_states") == "/joint_states"
    assert resolve("lbr", "joint_states") == "/lbr/joint_states"
    assert resolve("/lbr/", "forward_velocity_controller/commands") == (
        "/lbr/forward_velocity_controller/commands"
    )
    assert resolve("lbr", "/odom") == "/odom"  # absolute names stay
    for bad in ("1abc", "a b", "/", "a//b", "joint-states"):
        with pytest.raises(ConfigError, match="not a ROS 2 name"):
            check_name("ros2.odom", bad)


def test_settings_resolve_every_topic_and_refuse_a_joint_list_that_does_not_fit():
    sc = load_scenario("thesis-online", overrides=['ros2.namespace="lbr"', 'ros2.odom="/odom"'])
    s = Ros2Settings.from_scenario(sc, URDF)
    assert s.joints == tuple(URDF)  # empty: the URDF's names
    assert (s.arm_command, s.joint_states, s.cmd_vel, s.odom) == (
        "/lbr/forward_velocity_controller/commands", "/lbr/joint_states", "/lbr/cmd_vel", "/odom",
    )  # fmt: skip
    lbr = [f"lbr_A{i}" for i in range(1, 8)]
    sc = load_scenario("thesis-online", overrides=[f"ros2.joints={lbr}"])
    assert Ros2Settings.from_scenario(sc, URDF).joints == tuple(lbr)
    with pytest.raises(ConfigError, match="names 6 joints; the URDF has 7"):
        Ros2Settings.from_scenario(
            load_scenario("thesis-online", overrides=[f"ros2.joints={lbr[:6]}"]), URDF
        )
    with pytest.raises(ConfigError, match="repeats a name"):
        Ros2Settings.from_scenario(
            load_scenario("thesis-online", overrides=[f"ros2.joints={[*lbr[:6], 'lbr_A1']}"]), URDF
        )
    with pytest.raises(ConfigError, match="must be one of reliable, best_effort"):
        load_scenario("thesis-online", overrides=['ros2.state_reliability="sometimes"'])


def _js(names, position):
    return SimpleNamespace(name=list(names), position=list(position))


def test_joint_states_are_matched_by_name_whatever_their_order():
    index = {name: i for i, name in enumerate(URDF)}
    q, seen = m.joint_positions(_js(reversed(URDF), range(7)), index)
    np.testing.assert_array_equal(q, [6, 5, 4, 3, 2, 1, 0])
    assert seen.all()
    q, seen = m.joint_positions(_js(["gripper", "iiwa_joint_3"], [9.0, 0.3]), index)
    assert seen.tolist() == [False, False, True, False, False, False, False] and q[2] == 0.3
    assert m.joint_positions(_js(["wheel_left", "wheel_right"], [1, 2]), index) is None
    assert m.joint_positions(_js(URDF, [0.0] * 6), index) is None  # a malformed message


@settings(deadline=None)  # the first example builds rosbags' type store (≈ 0.3 s loaded)
@given(
    x=st.floats(-100, 100), y=st.floats(-100, 100), theta=st.floats(-20, 20),
    v=st.floats(-2, 2), w=st.floats(-3, 3),
)  # fmt: skip
def test_odometry_carries_the_planar_pose_and_twist_both_ways(x, y, theta, v, w):
    T = m.rosbags_types()
    od = m.odometry(T, 123, "world", "base_link", (x, y, theta), v, w)
    qx, qy, qz, qw = m.yaw_quaternion(theta)
    assert math.isclose(qx * qx + qy * qy + qz * qz + qw * qw, 1.0, rel_tol=1e-12)
    px, py, pth = m.planar_pose(od)
    assert (px, py) == (x, y)
    assert abs(math.remainder(pth - theta, math.tau)) < 1e-9
    assert (od.twist.twist.linear.x, od.twist.twist.angular.z) == (v, w)
    assert od.header.stamp.sec == 0 and od.header.stamp.nanosec == 123


@given(
    origin=st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-7, 7)),
    pose=st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-7, 7)),
)
def test_the_odometry_frame_and_the_world_map_both_ways(origin, pose):
    world = m.compose(origin, pose)
    back = m.relative(origin, world)
    assert np.allclose(back, pose, atol=1e-9)
    # the origin's own pose is the odometry's zero
    assert np.allclose(m.relative(origin, origin), (0.0, 0.0, 0.0), atol=1e-9)
    assert np.allclose(m.compose(origin, (0.0, 0.0, 0.0)), origin, atol=1e-12)


def test_the_images_lock_leaves_out_only_what_the_ros2_extra_alone_needs():
    sys.path.insert(0, str(ROOT / "deploy"))
    try:
        import compose_demo
    finally:
        sys.path.remove(str(ROOT / "deploy"))
    lock = (ROOT / "requirements.lock").read_text()
    image = compose_demo.image_lock(lock, compose_demo._extra("ros2"))
    kept = set(image.split("\n\n"))
    names = {b.split("==")[0] for b in image.splitlines() if "==" in b and not b.startswith(" ")}
    assert not any(n.startswith("ros-") or n in ("rosbags", "empy", "lark-parser") for n in names)
    for shared in ("numpy", "pyyaml", "eclipse-zenoh", "pin"):
        assert shared in names, shared  # needed by the core too: kept
    for block in image.split("\n"):  # every kept line as the lock has it
        assert block in lock
    assert kept


def test_the_ros2_plant_refuses_what_it_cannot_do_in_one_line():
    p = rv("simulate", "online", "--plant", "ros2")
    assert p.returncode == 2 and "rendezvous run --plant ros2" in p.stderr
    p = rv("run", "online", "--plant", "ros2", "--clock", "sim")
    assert p.returncode == 2 and "wall clock only" in p.stderr
    p = rv("run", "online", "--plant", "ros2", "--mode", "decentralized")
    assert p.returncode == 2 and "centralized schemes" in p.stderr
    p = rv("run", "online", "--plant", "ros2", "--set", 'ros2.cmd_vel="cmd vel"')
    assert p.returncode == 2 and "not a ROS 2 name" in p.stderr
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("missing", ["rclpy", "rosbags"])
def test_without_the_ros2_extra_every_command_says_what_to_install(tmp_path, missing):
    shadow = tmp_path / "shadow" / missing
    shadow.mkdir(parents=True)
    (shadow / "__init__.py").write_text(f"raise ImportError('No module named {missing}')\n")
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "shadow")}
    commands = [["ros2", "robot", "arm"], ["ros2", "bridge", "--connect", "tcp/127.0.0.1:1"],
                ["run", "online", "--plant", "ros2"], ["run", "online", "--ros2"]]  # fmt: skip
    if missing == "rosbags":
        commands = [["export", str(tmp_path), "--rosbag2", str(tmp_path / "bag")]]
    for argv in commands:
        p = rv(*argv, env=env)
        assert p.returncode == 1, (argv, p.stderr)
        assert "pip install 'rendezvous[ros2]'" in p.stderr, (argv, p.stderr)
        assert "Traceback" not in p.stderr, (argv, p.stderr)


def test_a_bad_namespace_or_domain_is_one_line():
    pytest.importorskip("rclpy", reason="rclpy is not installed: pip install 'rendezvous[ros2]'")
    p = rv("ros2", "robot", "arm", "--namespace", "1bad", "--for", "1")
    assert p.returncode == 2 and "not a ROS 2 name" in p.stderr and "Traceback" not in p.stderr
    p = rv("ros2", "robot", "arm", "--for", "1", env={**os.environ, "ROS_DOMAIN_ID": "abc"})
    assert p.returncode == 1 and "ROS 2 did not start" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
