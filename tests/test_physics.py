"""The physics plant (MuJoCo): the wheels roll as the unicycle says, the servos follow
the commanded joint velocities, the schemes still meet, and a distributed physics run
equals the in-process one."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="mujoco simulates the physics plant")

from common.assembly.factory import arm_from_scenario
from common.assembly.run import simulate
from common.base.kinematics import unicycle_step
from common.config.scenario import load_scenario
from common.sim.physics import MujocoArm, MujocoBase

ONLINE = load_scenario("thesis-online", overrides=['sim.plant="mujoco"'])


@pytest.mark.parametrize(("v", "w"), [(0.1, 0.0), (0.1, 0.2), (0.0, 0.3), (0.15, -0.25)])
def test_the_wheels_roll_as_the_unicycle_at_low_speed(v, w):
    base = MujocoBase(ONLINE)
    for _ in range(100):  # 1 s to reach the commanded wheel speeds
        base.command((v, w))
        base.advance(0.01)
    pose = start = base.read()
    for _ in range(200):
        base.command((v, w))
        base.advance(0.01)
        pose = unicycle_step(pose, v, w, 0.01)
    got = base.read()
    travelled = np.hypot(pose[0] - start[0], pose[1] - start[1])
    # within 1 mm plus 1 % of the path: the tyres' contact is not a knife edge
    assert np.hypot(got[0] - pose[0], got[1] - pose[1]) < 1e-3 + 0.01 * travelled, (got, pose)
    assert abs(got[2] - pose[2]) < 5e-3


def test_the_velocity_servos_follow_the_command_within_the_torque_limits():
    arm = MujocoArm(ONLINE, arm_from_scenario(ONLINE))
    q0 = arm.read()
    qdot = np.zeros(7)
    qdot[[1, 2, 3, 5]] = (0.1, -0.1, 0.2, 0.1)
    for _ in range(100):
        arm.command(qdot)
        arm.advance(0.01)
    np.testing.assert_allclose(arm.read(), q0 + qdot * 1.0, atol=3e-3)
    assert np.all(arm.torque_peak <= arm.torque_limit + 1e-9)
    # the frozen joints hold (gravity compensated, servoed to their start position)
    assert np.abs(arm.read()[[0, 4, 6]] - q0[[0, 4, 6]]).max() < 1e-3


def test_a_frozen_joint_comes_back_to_where_it_started():
    """The active joints swing fast and stop: the frozen ones, pushed off by the motion,
    are back at q0 within 1 µrad half a second later (a velocity servo left joint 5
    1.1 mrad off on the table scenario, and nothing brought it back)."""
    arm = MujocoArm(ONLINE, arm_from_scenario(ONLINE))
    q0 = arm.read()
    qdot = np.zeros(7)
    qdot[[1, 2, 3, 5]] = (1.2, -1.2, 1.5, 1.5)
    pushed = 0.0
    for k in range(100):
        arm.command(qdot if k < 50 else np.zeros(7))
        arm.advance(0.01)
        pushed = max(pushed, np.abs(arm.read()[[0, 4, 6]] - q0[[0, 4, 6]]).max())
    assert pushed > 1e-6  # the motion did push them
    assert np.abs(arm.read()[[0, 4, 6]] - q0[[0, 4, 6]]).max() < 1e-6


def test_the_kinematics_of_the_physics_arm_are_the_urdfs():
    model = arm_from_scenario(ONLINE)
    arm = MujocoArm(ONLINE, model)
    np.testing.assert_allclose(arm.read(), model.q0, atol=1e-12)


@pytest.mark.parametrize(("scheme", "kw"), [("online", {"variant": "improved"}), ("offline", {})])
def test_the_schemes_still_meet_on_the_physics_plant(scheme, kw):
    sc = load_scenario(f"thesis-{scheme}", overrides=['sim.plant="mujoco"'])
    s = simulate(sc, scheme, **kw).summary
    assert s.metrics.met, s.metrics  # within 1 cm and 0.02 rad
    assert abs(s.arm.z_error) < 1e-3 and abs(s.arm.phi_error) < 1e-3
    assert s.physics["arm_torque_ratio_max"] <= 1.0 + 1e-9


def test_a_physics_run_over_agent_processes_equals_the_in_process_one(tmp_path):
    sim = simulate(ONLINE, "online", variant="improved")
    p = subprocess.run(
        [sys.executable, "-m", "coordinator.cli", "run", "online", "--variant", "improved",
         "--plant", "mujoco", "--out", str(tmp_path), "--no-plots", "--json", "--pair",
         "physics1"],
        capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    got = np.load(tmp_path / "trajectory.npz")
    for key, want in sim.trajectory.to_dict().items():
        np.testing.assert_array_equal(got[key], want, err_msg=key)
    s = json.loads(p.stdout)
    assert s["physics"]["arm_torque_peak"] == sim.summary.physics["arm_torque_peak"]


def test_laws_3_and_4_meet_on_physics_with_the_offered_fixes():
    """On the physics plant law 3 drives joint 4 into the iiwa's position limit and the
    base's polar law spins away at its goal (its angles flip under the slightest slip);
    the joint-limit barrier and the latched arrival fix both."""
    plain = load_scenario("thesis-offline", overrides=['sim.plant="mujoco"'])
    r = simulate(plain, "offline", arm_law="redundancy")
    s, T = r.summary, r.trajectory
    assert not s.rendezvous.success
    # (1) joint 4 held at the iiwa's limit: the task is missed by a centimetre
    lower = arm_from_scenario(plain).lower_full[3]
    assert abs(T.q[-1][3] - lower) < 1e-3 and abs(s.arm.z_error) > 5e-3
    # (2) the polar law at its singular goal: the base comes within a millimetre of the
    # goal, then its angles flip under the slip and it is driven off again
    d = np.hypot(*(T.base[:, :2] - np.asarray(s.base.goal)[:2]).T)
    closest = int(np.argmin(d))
    assert d[closest] < 1e-3 and d[closest:].max() > 2e-3
    fixed = load_scenario("thesis-offline", overrides=[
        'sim.plant="mujoco"', "base_control.unicycle.arrive_xy=0.002", 'arm_control.joint_limits="barrier"',
    ])  # fmt: skip
    s = simulate(fixed, "offline", arm_law="redundancy").summary
    assert s.metrics.met and abs(s.arm.z_error) < 1e-4 and abs(s.arm.phi_error) < 1e-4
