"""Obstacles of a scenario ([[obstacles]]) and the clearance every run is judged by."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from common.arm.model import ArmModel
from common.config.scenario import load_scenario
from common.core.errors import ConfigError
from common.world.clearance import Clearance
from common.world.obstacles import obstacles_from, parse_obstacles

CHASSIS, AT = (0.25, 0.18, 0.06), (-0.08, 0.0, 0.13)


def _set(value: str) -> list[str]:
    return [f"obstacles={value}"]


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ('{name="a"}', "expected a list of tables"),
        ('[{shape="cone", pose=[0, 0, 0], size=[1, 1]}]', "obstacles[0].shape: must be one of box"),
        ('[{shape="box", pose=[0, 0, 0], size=[1, 1]}]', "obstacles[0].size: expected 3 numbers"),
        ('[{shape="box", pose=[0, 0, 0], size=[1, 0, 1]}]', r"obstacles\[0\].size\[1\]: must be > 0"),
        ('[{shape="cylinder", pose=[0, 0], size=[1, 1]}]', "obstacles[0].pose: expected 3 numbers"),
        ('[{shape="box", size=[1, 1, 1]}]', "obstacles[0]: pose is missing"),
        ('[{shape="box", pose=[0, 0, 0], size=[1, 1, 1], colour="red"}]', "unknown key 'colour'"),
        ('[{shape="box", pose=[0, 0, 1e9], size=[1, 1, 1]}]', "must be within"),
        ('[{name="a", shape="box", pose=[0, 0, 0], size=[1, 1, 1]}, '
         '{name="a", shape="cylinder", pose=[1, 1, 0], size=[1, 1]}]', "names another obstacle"),
    ],
)  # fmt: skip
def test_a_bad_obstacle_is_one_line_naming_it(value, message):
    with pytest.raises(
        ConfigError, match=message.replace("[", r"\[") if "\\" not in message else message
    ):
        load_scenario("thesis-offline", overrides=_set(value))


def test_an_obstacle_table_is_read_with_its_defaults():
    sc = load_scenario(
        "thesis-offline", overrides=_set('[{shape="cylinder", pose=[1, 2, 0], size=[0.2, 1]}]')
    )
    assert sc.obstacles == [{"name": "obstacle0", "shape": "cylinder", "pose": [1.0, 2.0, 0.0],
                             "size": [0.2, 1.0], "z": 0.0}]  # fmt: skip
    assert load_scenario("thesis-offline").obstacles == []


def test_the_clearance_is_the_signed_distance_of_the_shapes():
    """Against the geometry by hand: the chassis (half sizes 0.25, 0.18, its centre 8 cm
    behind the axle) and a capsule arm, to a box, a box turned 90°, a cylinder and a box
    raised off the floor; negative where they overlap."""
    obs = obstacles_from(parse_obstacles([
        {"name": "box", "shape": "box", "pose": [2.0, 0.0, 0.0], "size": [1.0, 1.0, 1.0]},
        {"name": "turned", "shape": "box", "pose": [0.0, -3.0, math.pi / 2], "size": [2.0, 0.4, 1.0]},
        {"name": "drum", "shape": "cylinder", "pose": [-3.0, 0.0, 0.0], "size": [0.5, 1.0]},
        {"name": "high", "shape": "box", "pose": [0.0, 3.0, 0.0], "size": [1.0, 1.0, 0.2], "z": 2.0},
    ]))  # fmt: skip
    c = Clearance(obs, CHASSIS, AT)
    d = c.base((0.0, 0.0, 0.0))
    # box: its face at x = 1.5, the chassis's front at 0.17; turned: its y extent ±1.0 about -3
    # (2 m long along its own x, now along y) -> face at -2.0, the chassis's side at -0.18;
    # drum: at x = -2.5, the chassis's back at -0.33; high: above it (0.19 up to 2.0) and aside
    np.testing.assert_allclose(d[:3], [1.33, 1.82, 2.17], atol=1e-6)
    assert d[3] == pytest.approx(math.hypot(3.0 - 0.5 - 0.18, 2.0 - 0.19), abs=1e-6)
    # the arm (flat mount at the origin) stretched out along +x: joint 2 at +90° lays the
    # links from joint 2's origin (0.36 m up) towards the box's face at x = 1.5; its flange
    # sphere (7 cm) at the tip, 0.946 m out: 1.5 - 0.946 - 0.07 to the box
    arm = ArmModel(active_joints=(2,))
    c.attach(arm)
    q = np.zeros(7)
    q[1] = math.pi / 2
    tip = arm.position(q)
    np.testing.assert_allclose(tip, [0.946, 0.0, 0.36], atol=1e-9)
    assert c.arm(q)[0] == pytest.approx(1.5 - 0.946 - 0.07, abs=1e-6)
    # the chassis (its top 0.19 m up) under the links (their underside 0.36 - 0.07 m up)
    assert c.robots((0.6, 0.0, 0.0), q) == pytest.approx(0.36 - 0.07 - 0.19, abs=1e-6)
    # inside the box: negative, the shortest way out (down, 0.07–0.19 m above the floor)
    assert c.base((2.0, 0.0, 0.0))[0] == pytest.approx(-0.19, abs=1e-6)
    # turned about: its front (0.17 ahead of the axle) now faces the drum
    assert c.base((0.0, 0.0, math.pi))[2] == pytest.approx(3.0 - 0.5 - 0.17, abs=1e-6)


def _rv(*argv):
    p = subprocess.run([sys.executable, "-m", "coordinator.cli", *argv], capture_output=True,
                       text=True, timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


def test_a_run_through_an_obstacle_is_not_met_and_says_where(tmp_path):
    """The shipped shelf-in-the-way scenario with its route switched off (route.plan =
    false): the base runs its law into the shelf; the run ends at the goal but is not met,
    one phrase naming the shelf, the robot and when; the bin it passes is reported with
    its clearance. Over agent processes the same trajectory and the same verdict."""
    blind = ("--scenario", "shelf-in-the-way", "--set", "route.plan=false", "--no-plots",
             "--json")  # fmt: skip
    one = _rv("simulate", "offline", *blind, "--out", str(tmp_path / "one"))
    r, c = one["rendezvous"], one["clearance"]
    assert r["xy_distance"] < 0.01 and not r["success"] and not one["metrics"]["met"]
    assert (
        len(r["why_not"]) == 1 and "the base ran into obstacle 'shelf' at t = " in r["why_not"][0]
    )
    assert c["shelf"]["base_m"] < 0.0 and 2.0 < c["shelf"]["base_t"] < 3.0
    assert c["bin"]["base_m"] > 0.5 and c["bin"]["arm_m"] > 0.5 and c["shelf"]["arm_m"] > 0.5
    from tests.test_recording import _read

    _, _, msgs, _, _ = _read(tmp_path / "one" / "run.mcap")  # the obstacles in its /scene
    shown = {e.id: e for _, m in msgs["/scene"] for e in m.entities}
    shelf, bin_ = shown["obstacle/shelf"], shown["obstacle/bin"]
    assert shelf.frame_id == "world" and shelf.cubes[0].size.z == 1.2
    assert bin_.cylinders[0].size.x == 0.5 and bin_.cylinders[0].pose.position.z == 0.3
    dist = _rv("run", "offline", *blind, "--out", str(tmp_path / "dist"))
    assert dist["clearance"] == c and dist["rendezvous"]["why_not"] == r["why_not"]
    a, b = (np.load(tmp_path / d / "trajectory.npz") for d in ("one", "dist"))
    for name in a.files:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_an_obstacle_out_of_the_way_changes_nothing_but_the_report():
    """A far obstacle: the trajectory is the one without it, bit for bit, and met; a
    margin larger than its clearance (success.clearance) makes the base plan a route that
    keeps it (met), and without the route (route.plan = false) the same run not met."""
    from common.assembly.run import simulate

    far = _set('[{name="crate", shape="box", pose=[4.0, 3.0, 0.0], size=[0.5, 0.5, 0.5]}]')
    free, judged = (simulate(load_scenario("thesis-offline", overrides=o), "offline")
                    for o in ([], far))  # fmt: skip
    for name, arr in free.trajectory.to_dict().items():
        np.testing.assert_array_equal(arr, getattr(judged.trajectory, name), err_msg=name)
    assert free.summary.clearance is None and "clearance" not in free.summary.to_dict()
    s = judged.summary
    assert s.rendezvous.success and s.clearance["crate"]["base_m"] > 2.0
    margin = s.clearance["crate"]["base_m"] + 0.1
    strict = [*far, f"success.clearance={margin}", "sim.duration=25"]  # the way round: longer
    routed = simulate(load_scenario("thesis-offline", overrides=strict), "offline").summary
    assert routed.rendezvous.success and routed.route is not None
    assert routed.clearance["crate"]["base_m"] >= margin
    strict = simulate(load_scenario("thesis-offline", overrides=[*strict, "route.plan=false"]),
                      "offline").summary  # fmt: skip
    assert not strict.rendezvous.success and not strict.metrics.met
    assert "the base came within" in strict.rendezvous.why_not[0]
    assert "of obstacle 'crate'" in strict.rendezvous.why_not[0]


def test_on_the_physics_plant_the_shelf_stops_the_base_and_the_contacts_are_counted():
    """MuJoCo has the obstacles as geoms: the base that drives into the shelf (its route
    switched off) is held there (it never reaches its goal), the physics report counts the
    steps it touched the shelf (none for the bin), and the verdict names the shelf."""
    from common.assembly.run import simulate

    sc = load_scenario("shelf-in-the-way", overrides=['sim.plant="mujoco"', "route.plan=false"])
    s = simulate(sc, "offline").summary
    steps = s.physics["base_obstacle_contact_steps"]
    assert steps["shelf"] > 0 and steps["bin"] == 0
    assert not s.rendezvous.success and s.base.goal_error["xy"] > 0.5
    assert any("obstacle 'shelf'" in w for w in s.rendezvous.why_not)
    assert abs(s.clearance["shelf"]["base_m"]) < 0.05  # at the shelf, not through it


@pytest.mark.parametrize(
    ("obstacle", "robot"),
    [
        ('{name="table", shape="box", pose=[0.85, 0.29, 0.0], size=[0.6, 0.6, 0.4]}', "base"),
        # raised where the end effector hands over, clear of the base below it
        ('{name="lamp", shape="cylinder", pose=[0.85, 0.29, 0.0], size=[0.05, 0.1], z=0.45}',
         "arm"),
    ],
)  # fmt: skip
def test_an_obstacle_on_the_meeting_point_is_refused_in_one_line(tmp_path, obstacle, robot):
    """The planned handover puts the base's body (a table on the meeting point) or the
    arm's posture (something hanging where it hands over) into an obstacle: plan and
    simulate end in one line naming it, exit 1, and nothing is written."""
    out = tmp_path / "run"
    for argv in (["plan"], ["simulate", "offline", "--no-plots", "--out", str(out)]):
        p = subprocess.run([sys.executable, "-m", "coordinator.cli", *argv, "--set",
                            f"obstacles=[{obstacle}]"], capture_output=True, text=True,
                           timeout=300)  # fmt: skip
        assert p.returncode == 1, p.stderr
        assert p.stderr.count("\n") == 1, p.stderr
        assert f"puts the {robot} into obstacle" in p.stderr
        assert "no collision-free handover there" in p.stderr
    assert not out.exists()


def test_the_clearance_objective_plans_a_handover_clear_of_a_crate(tmp_path):
    """A crate beside the thesis's meeting point: the manipulability optimum puts the base
    into it (refused in one line); objective.kind = clearance-barrier finds another point —
    its base body and the arm at q_f clear of the crate (measured again with coal), H
    little below the thesis optimum's — and the run meets there, the arm never in the base."""
    from common.assembly.run import simulate
    from common.core.errors import InfeasibleError
    from common.sim.judge import clearance_of

    crate = _set('[{name="crate", shape="box", pose=[1.25, 0.1, 0.0], size=[0.3, 0.3, 0.4]}]')
    with pytest.raises(InfeasibleError, match="puts the base into obstacle 'crate'"):
        simulate(load_scenario("thesis-offline", overrides=crate), "offline")
    sc = load_scenario("thesis-offline", overrides=[*crate, 'objective.kind="clearance-barrier"',
                                                     "success.robots=true"])  # fmt: skip
    res = simulate(sc, "offline")
    s, plan = res.summary, res.plan
    assert s.rendezvous.success, s.rendezvous.why_not
    _, c = clearance_of(sc, res.arm)
    assert c.base(plan.base_goal)[0] > 0.05
    assert c.arm(plan.q_f)[0] > 0.05
    assert 0.45 < plan.H < 0.484184 and s.robots["min_m"] > 0.0


def test_the_clearance_objective_s_gradient_is_its_derivative():
    """The clearance barrier's exact gradient (manipulability's less b'(s) ∇s through each
    clearance's closest pair) against central differences of its value, at random
    postures round the table scenario's, where every barrier term acts in turn."""
    from common.arm.task import task_state
    from common.assembly.factory import arm_from_scenario, objective_from_scenario

    sc = load_scenario("table-at-handover")
    arm, obj = arm_from_scenario(sc), objective_from_scenario(sc)
    rng, acting = np.random.default_rng(0), set()
    for _ in range(12):
        q = arm.q0.copy()
        q[arm.idx] += rng.normal(0.0, 0.5, arm.n)
        ts = task_state(arm, q)
        acting |= set(np.flatnonzero(obj.clearances(arm, ts) < obj.barrier.eps).tolist())
        H, g = obj.exact(arm, ts)
        assert obj.value(arm, ts) == H
        fd = np.empty(arm.n)
        for k, j in enumerate(arm.idx):
            up, down = q.copy(), q.copy()
            up[j] += 1e-5
            down[j] -= 1e-5
            fd[k] = obj.value(arm, task_state(arm, up)) - obj.value(arm, task_state(arm, down))
        np.testing.assert_allclose(g, fd / 2e-5, atol=5e-4)  # coal's GJK: exact to ~1e-6 m
    assert acting == {0, 1, 2}  # the base to the table, the arm to it, the arm to the base


def test_the_heading_window_holds_the_base_s_final_heading():
    """task.heading_window = [-0.5, 0]: the planner's optimum (heading -0.870 rad) moves into
    the window at a lower H, and the run ends there, met, the base heading within it."""
    from common.assembly.run import simulate

    res = simulate(load_scenario("thesis-offline", overrides=["task.heading_window=[-0.5, 0.0]"]),
                   "offline")  # fmt: skip
    s = res.summary
    assert -0.5 <= res.plan.base_goal[2] <= 0.0 and res.plan.H < 0.484184
    assert s.rendezvous.success, s.rendezvous.why_not
    assert -0.5 - 0.02 <= s.base.pose_final[2] <= 0.02
    assert s.objective["heading_window"] == [-0.5, 0.0]


def test_the_heading_window_barrier_has_the_gradient_of_its_value():
    """HeadingWindow.evaluate's gradient (exact, through ∂θ/∂q) against central differences
    of its value, near an edge of the window where the barrier acts."""
    from common.arm.clearance_objective import HeadingWindow
    from common.arm.objectives import Manipulability
    from common.arm.task import task_state
    from common.assembly.factory import arm_from_scenario

    arm = arm_from_scenario(load_scenario("thesis-offline"))
    q = arm.q0.copy()
    th = task_state(arm, q).theta
    obj = HeadingWindow(Manipulability(), (th - 0.05, th + 1.0), k=1e-2, eps=0.2)
    _, g = obj.evaluate(arm, task_state(arm, q))
    h = 1e-6
    for k, j in enumerate(arm.idx):
        up, dn = q.copy(), q.copy()
        up[j] += h
        dn[j] -= h
        fd = (obj.value(arm, task_state(arm, up)) - obj.value(arm, task_state(arm, dn))) / (2 * h)
        assert abs(g[k] - fd) < 1e-6 * max(1.0, abs(fd)), (k, g[k], fd)


def test_an_unreachable_heading_window_is_one_line_naming_it(tmp_path):
    out = tmp_path / "run"
    for argv in (["plan"], ["simulate", "offline", "--no-plots", "--out", str(out)]):
        p = subprocess.run([sys.executable, "-m", "coordinator.cli", *argv, "--set",
                            "task.heading_window=[1.5, 1.55]"], capture_output=True, text=True,
                           timeout=300)  # fmt: skip
        assert p.returncode == 1, p.stderr
        assert p.stderr.count("\n") == 1 and "task.heading_window [1.5" in p.stderr, p.stderr
    assert not out.exists()


def test_the_table_at_the_handover_moves_the_meeting_point_clear_of_it(tmp_path):
    """The shipped table-at-handover scenario: with the thesis's objective and planner its
    optimum puts the base into the table (refused in one line, nothing written); with the
    scenario's clearance-barrier over the joints' range (the global planner) the meeting
    point moves clear of it at nearly the thesis's H, and the run — the arm through the
    velocity QP, judged for its limits and the other robot — meets, clear of the table and
    of each other."""
    from common.assembly.run import simulate
    from common.core.errors import InfeasibleError

    thesis = ['objective.kind="manipulability"', 'planner.method="redundancy"']
    with pytest.raises(InfeasibleError, match="puts the base into obstacle 'table'"):
        simulate(load_scenario("table-at-handover", overrides=thesis), "offline")
    res = simulate(load_scenario("table-at-handover"), "offline")
    s, arm = res.summary, res.arm
    assert s.rendezvous.success, s.rendezvous.why_not
    assert min(s.clearance["table"]["base_m"], s.clearance["table"]["arm_m"]) > 0.1
    assert s.robots["min_m"] > 0.0 and s.robots["self_m"] > 0.0  # judged: success.robots
    assert s.limits["velocity"]["fraction"] <= 1.0 + 1e-9
    assert s.limits["position"]["fraction"] < 1.0
    q_f = np.asarray(res.plan.q_f)[arm.idx]
    assert np.all(q_f >= arm.lower) and np.all(q_f <= arm.upper)
    assert 0.48 < res.plan.H < 0.484184
