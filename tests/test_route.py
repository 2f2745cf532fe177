"""The base's route around obstacles (common.planning.route): planned with OMPL for the
base's own kinematics, followed by pure pursuit, handed over to the thesis's law where that
law's motion is clear — judged by the clearance the run kept, on both plants and over
agents."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.config.scenario import load_scenario

pytest.importorskip("ompl", reason="the routes are planned with OMPL (the ompl wheels)")


class _Run:
    """A run in this process with its set-up (``setup.controller``: the route)."""

    def __init__(self, name, *overrides, scheme="offline", variant="thesis"):
        from common.assembly.setup import setup
        from common.sim.simulate import simulate_setup

        self.setup = setup(load_scenario(name, overrides=list(overrides)), scheme, variant=variant)
        res = simulate_setup(self.setup)
        self.summary, self.trajectory = res.summary, res.trajectory


_simulate = _Run


def _clear_of_all(summary, margin: float) -> None:
    for name, c in summary.clearance.items():
        assert c["base_m"] >= margin and c["arm_m"] >= margin, (name, c)


def test_the_shelf_is_driven_round_and_the_run_is_met():
    """shelf-in-the-way: the thesis's law alone runs into the shelf; with the route the
    base keeps clear of it and of the bin throughout and meets — handing over to the
    thesis's law only where that law's predicted motion is clear and settles by the run's
    end. Every sample of the planned path keeps route.margin, measured again with coal."""
    res = _simulate("shelf-in-the-way")
    s = res.summary
    assert s.rendezvous.success and s.metrics.met, s.rendezvous.why_not
    _clear_of_all(s, 0.0)
    assert s.route["space"] == "dubins" and 3.0 < s.route["length_m"] < 6.0
    blind = _simulate("shelf-in-the-way", "route.plan=false").summary
    assert blind.clearance["shelf"]["base_m"] < 0.0  # without it: through the shelf
    from common.sim.judge import clearance_of

    _, c = clearance_of(load_scenario("shelf-in-the-way"))
    route = res.setup.controller.route
    assert min(float(min(c.base(p))) for p in route.poses) >= 0.1 - 1e-9
    # over the scenario's 25 s the thesis's law, predicted from any pose near the goal, does
    # not settle on the goal's heading: the base stays on the route and parks on its end
    follower = res.setup.controller.base_ctl
    assert follower.t_handover is None and follower._parked
    # over the thesis's 18 s it does from 13.7 s on: handed over, the law drives the rest
    short = _simulate("shelf-in-the-way", "sim.duration=18")
    follower = short.setup.controller.base_ctl
    assert short.summary.rendezvous.success, short.summary.rendezvous.why_not
    assert follower.t_handover is not None and 13.0 < follower.t_handover < 14.5
    assert type(follower.inner).__name__ == "PoseRegulator"


@pytest.mark.parametrize(
    ("base", "extra"),
    [("unicycle", ()), ("diff-drive", ()), ("car", ("sim.duration=40",))],
)
def test_every_base_goes_through_the_doorway(base, extra):
    """The doorway scenario (a wall across the room, a 0.9 m doorway): the unicycle and the
    differential drive (Dubins curves) and the car (Reeds–Shepp, its own turning circle)
    reach the meeting point through the doorway without touching either wall."""
    s = _simulate("doorway", f'base.model="{base}"', *extra).summary
    assert s.rendezvous.success, s.rendezvous.why_not
    _clear_of_all(s, 0.05)
    assert s.route["space"] == ("reeds-shepp" if base == "car" else "dubins")
    path = np.asarray(s.route["path"])
    crossing = path[np.argmin(np.abs(path[:, 1] + 1.0))]  # where it crosses the wall's line
    assert 1.3 < crossing[0] < 2.2


def test_on_the_physics_plant_the_doorway_is_passed_without_a_contact():
    """MuJoCo, the walls as geoms: the base follows the route through the doorway, meets,
    and MuJoCo saw no contact between the base and either wall."""
    s = _simulate("doorway", 'sim.plant="mujoco"').summary
    assert s.rendezvous.success, s.rendezvous.why_not
    assert s.physics["base_obstacle_contact_steps"] == {"wall-left": 0, "wall-right": 0}
    _clear_of_all(s, 0.05)


def test_under_faults_and_decentralized_the_route_stays_clear():
    """200 ms delay and 30 % loss on every link, the decentralized scheme (the base runs
    its own half: it plans the same route itself): met and collision-free."""
    s = _simulate("doorway", 'network.mode="decentralized"', "faults.delay=0.2",
                  "faults.drop=0.3").summary  # fmt: skip
    assert s.rendezvous.success, s.rendezvous.why_not
    _clear_of_all(s, 0.05)


def test_a_route_is_the_same_in_every_process_and_search():
    """OMPL's random numbers are seeded before every search: two plans in one process
    (with another search between them), and the route a fresh process plans, are the same
    path bit for bit; another seed finds a path of its own that is clear as well."""
    from common.assembly.setup import setup

    def route(name):  # the route is planned by the set-up; the run is not needed for it
        return setup(load_scenario(name), "offline").controller.route

    first = route("doorway")
    route("shelf-in-the-way")
    again = route("doorway")
    np.testing.assert_array_equal(first.poses, again.poses)
    code = ("import json; from common.assembly.setup import setup; "
            "from common.config.scenario import load_scenario; "
            "r = setup(load_scenario('doorway'), 'offline').controller.route; "
            "print(json.dumps(r.poses.tolist()))")  # fmt: skip
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    np.testing.assert_array_equal(np.array(json.loads(p.stdout)), first.poses)
    other = _simulate("doorway", "route.seed=7")
    assert other.summary.rendezvous.success


def test_over_agents_the_route_gives_the_same_trajectory_bit_for_bit(tmp_path):
    """rendezvous run (the coordinator closes the loop over Zenoh, the agents are the
    plants) equals rendezvous simulate on the shelf scenario with its route: every array."""
    outs = {}
    for cmd in ("simulate", "run"):
        out = tmp_path / cmd
        p = subprocess.run([sys.executable, "-m", "coordinator.cli", cmd, "offline",
                            "--scenario", "shelf-in-the-way", "--no-plots", "--json", "--out",
                            str(out)], capture_output=True, text=True, timeout=300)  # fmt: skip
        assert p.returncode == 0, p.stderr
        outs[cmd] = json.loads(p.stdout)
    assert outs["run"]["route"] == outs["simulate"]["route"]
    assert outs["run"]["clearance"] == outs["simulate"]["clearance"]
    a, b = (np.load(tmp_path / d / "trajectory.npz") for d in ("simulate", "run"))
    for name in a.files:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def _door(tmp_path, width: float):
    """The doorway scenario with a doorway ``width`` wide (m), as a file."""
    from common.config.scenario import scenario_dir

    text = (scenario_dir() / "doorway.toml").read_text()
    right_start = 1.3 + width
    text = text.replace("pose = [3.1, -1.0, 0.0]", f"pose = [{(right_start + 4.0) / 2}, -1.0, 0.0]")
    text = text.replace("size = [1.8, 0.1, 1.0]", f"size = [{4.0 - right_start}, 0.1, 1.0]")
    path = tmp_path / f"door-{width}.toml"
    path.write_text(text)
    return path


def test_a_doorway_narrower_than_the_base_is_one_line_and_nothing_written(tmp_path):
    """A 0.3 m doorway (the base is 0.36 m wide): no route exists; plan-and-run ends in
    one line naming the route, the walls and the margin, exit 1, no run folder."""
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "coordinator.cli", "simulate", "offline",
                        "--config", str(_door(tmp_path, 0.3)), "--set", "route.time_limit=2",
                        "--no-plots", "--out", str(out)], capture_output=True, text=True,
                       timeout=300)  # fmt: skip
    assert p.returncode == 1, p.stderr
    assert p.stderr.count("\n") == 1, p.stderr
    assert "no collision-free route for the base" in p.stderr
    assert "'wall-left', 'wall-right'" in p.stderr and "keeping 100 mm" in p.stderr
    assert not out.exists()


def test_a_start_inside_an_obstacle_is_refused_naming_it():
    from common.core.errors import InfeasibleError

    block = 'obstacles=[{name="crate", shape="box", pose=[2.3, -2.3, 0.0], size=[0.8, 0.8, 0.5]}]'
    with pytest.raises(InfeasibleError, match=r"its start \(2.30, -2.30\) is -\d+ mm from"):
        _simulate("thesis-offline", block)


def test_the_rollout_judges_the_predicted_motion():
    """rollout: a controller that drives straight at 1 m/s along x from x = 0 for 2 s,
    a wall at x = 1.5: not clear, stopped at the first pose within the margin; a wall at
    x = 3: clear, ending where the 2 s took it."""
    from common.base import base_model
    from common.planning.route import rollout

    class Straight:
        def step(self, pose, dt):
            return (1.0, 0.0), 1

    uni = base_model("unicycle")

    def run(wall):
        return rollout(uni, Straight(), (0.0, 0.0, 0.0), lambda u, prev, dt: u, 0.01, 200,
                       lambda p: wall - p[0], 0.1)  # fmt: skip

    ok, where, end = run(1.5)
    assert not ok and where is not None and math.isclose(where[0], 1.4, abs_tol=0.011)
    assert end == where
    ok, where, end = run(3.0)
    assert ok and where is None and math.isclose(end[0], 2.0, abs_tol=1e-9)


def test_a_reeds_shepp_path_knows_where_it_reverses():
    """_directions: +1 into a sample reached along its heading, −1 against it."""
    from common.planning.route import _directions

    poses = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.1, 0, 0], [0.0, 0, 0]])
    assert _directions(poses).tolist() == [1.0, 1.0, 1.0, -1.0, -1.0]


def test_the_car_follows_a_curve_within_its_steering():
    """Car.follow: the steering angle realises the curvature (ψ = atan(l κ)) up to its
    limit, ω = v tan ψ / l; the unicycle slows where the curve asks more than ω_max."""
    from common.base import base_model
    from common.core.fields import Params

    gains = Params({"wheelbase": 0.3, "v_max": 1.0, "omega_max": 0.7})
    car = base_model("car")
    v, w, psi = car.follow(0.5, 1.0, Params({"steer_max": 0.7}), gains)
    assert math.isclose(psi, math.atan(0.3)) and math.isclose(w, 0.5 * 1.0)
    v, w, psi = car.follow(-0.5, 100.0, Params({"steer_max": 0.7}), gains)
    assert psi == 0.7 and math.isclose(w, -0.5 * math.tan(0.7) / 0.3)
    v, w = base_model("unicycle").follow(0.5, 2.0, Params(), gains)
    assert math.isclose(w, 0.7) and math.isclose(v, 0.35)


ONLINE_SHELF = 'obstacles=[{name="shelf", shape="box", pose=[1.3, 0.2, 0.3], size=[0.3, 1.0, 1.0]}]'


@pytest.mark.parametrize("plant", ["kinematic", "mujoco"])
def test_online_the_base_tracks_round_a_shelf_and_meets(plant):
    """The online scheme (improved) with a shelf between the base's start and the arm: its
    thesis tracking drives into the shelf; with routes (planned to the end effector's
    projection, re-planned as it moves) it keeps clear, meets, and on MuJoCo touches
    nothing."""
    blind = _simulate("thesis-online", ONLINE_SHELF, "route.plan=false", scheme="online",
                      variant="improved").summary  # fmt: skip
    assert blind.clearance["shelf"]["base_m"] < 0.0
    s = _simulate("thesis-online", ONLINE_SHELF, f'sim.plant="{plant}"', scheme="online",
                  variant="improved").summary  # fmt: skip
    assert s.rendezvous.success, s.rendezvous.why_not
    _clear_of_all(s, 0.05)
    assert s.route["plans"] >= 2  # re-planned as the end effector moved
    if plant == "mujoco":
        assert s.physics["base_obstacle_contact_steps"] == {"shelf": 0}


def test_online_routes_over_agents_equal_simulate_and_hold_under_faults(tmp_path):
    """run online over agent processes with the shelf, central and decentralized (the base
    agent plans the routes itself): every array equal to simulate's, the summary's route
    (the base agent's, decentralized) too; the decentralized scheme under 200 ms delay and
    30 % loss still meets, clear of it."""
    for mode in ("centralized", "decentralized"):
        outs = {}
        for cmd in ("simulate", "run"):
            p = subprocess.run([sys.executable, "-m", "coordinator.cli", cmd, "online", "--variant",
                                "improved", "--mode", mode, "--set", ONLINE_SHELF, "--no-plots",
                                "--json", "--out", str(tmp_path / mode / cmd)], capture_output=True,
                               text=True, timeout=300)  # fmt: skip
            assert p.returncode == 0, p.stderr
            outs[cmd] = json.loads(p.stdout)
        a, b = (np.load(tmp_path / mode / d / "trajectory.npz") for d in ("simulate", "run"))
        for name in a.files:
            np.testing.assert_array_equal(a[name], b[name], err_msg=f"{mode}: {name}")
        assert outs["run"]["route"] == outs["simulate"]["route"] and outs["run"]["route"]["plans"]
    s = _simulate("thesis-online", ONLINE_SHELF, 'network.mode="decentralized"',
                  "faults.delay=0.2", "faults.drop=0.3", scheme="online",
                  variant="improved").summary  # fmt: skip
    assert s.rendezvous.success, s.rendezvous.why_not
    _clear_of_all(s, 0.05)


def test_the_browser_replay_has_the_obstacles_and_the_route(tmp_path):
    """rendezvous replay of the shelf run: the scene it serves holds both obstacles as
    geometry (a box and a cylinder, the scene's geoms) and the planned route as a line on
    the floor, every point of it the summary's."""
    from common.assembly.saved import load_run
    from coordinator.cli import main
    from coordinator.views.replay import ReplayFrames

    out = tmp_path / "run"
    assert main(["simulate", "offline", "--scenario", "shelf-in-the-way", "--no-plots", "--out",
                 str(out)]) == 0  # fmt: skip
    saved = load_run(out)
    frames = ReplayFrames(saved)
    kinds = [kind for _, kind, _, _ in frames.geoms]
    model = frames.scene.model
    names = [model.geom(g).name for g, *_ in frames.geoms]
    assert "obstacle/shelf" in names and "obstacle/bin" in names
    assert kinds[names.index("obstacle/shelf")] == "box"
    assert kinds[names.index("obstacle/bin")] == "cylinder"
    np.testing.assert_array_equal(frames.route[:, :2], np.asarray(saved.summary.route["path"]))


def test_a_new_meeting_point_replans_the_route_from_where_the_base_stands():
    """set_goal with another meeting pose (the decentralized base's answer, a takeover's
    re-plan): the next tick plans a route from the base's pose to it; the same goal plans
    nothing."""
    from common.assembly.setup import setup

    follower = setup(load_scenario("shelf-in-the-way"), "offline").controller.base_ctl
    first = follower.route
    follower.set_goal(first.goal)
    follower.step((2.3, -2.3, 0.6), 0.01)
    assert follower.route is first
    follower.set_goal((0.9, 0.5, -0.5))
    follower.step((2.0, -1.5, 1.0), 0.01)
    assert follower.route is not first
    np.testing.assert_allclose(follower.route.poses[0], (2.0, -1.5, 1.0), atol=1e-9)
    np.testing.assert_allclose(follower.route.poses[-1], (0.9, 0.5, -0.5), atol=1e-9)


def test_under_a_wall_clock_the_online_route_is_searched_off_the_control_thread():
    """in_background (a wall-clock run): the tick that asks for a route returns at once —
    the base holds its tracked point (zero velocity) while the worker searches — and the
    route it then takes up is the one a tick's own search finds (same seed, counted rounds),
    bit for bit. Waits for the condition, never for a time."""
    import threading

    from common.assembly.setup import setup

    sc = load_scenario("thesis-online", overrides=[ONLINE_SHELF])
    inline = setup(sc, "online", variant="improved").controller.router
    worker = setup(sc, "online", variant="improved").controller.router.in_background()
    pose, xy = tuple(sc.base.start), (0.5, 0.6)
    assert inline.target(pose, xy) is not None and inline.plans == 1
    ticks = 0
    searched = []
    real = worker.planner.plan

    def plan(*a):  # the search, recorded with the thread it ran on
        searched.append(threading.current_thread().name)
        return real(*a)

    worker.planner.plan = plan
    held = worker.target(pose, xy)
    b = float(sc.online.b)
    th = pose[2]
    np.testing.assert_allclose(held[0], (pose[0] + b * np.cos(th), pose[1] + b * np.sin(th)))
    assert held[1] == (0.0, 0.0) and worker.plans == 0
    while worker.plans == 0:  # the route arrives on some later tick
        worker._pending.result(timeout=60)
        worker.target(pose, xy)
        ticks += 1
    assert searched and searched[0].startswith("route") and ticks >= 1
    np.testing.assert_array_equal(worker.route.poses, inline.route.poses)
    worker.close()


@pytest.fixture(scope="module")
def body_clear():
    from common.assembly.factory import arm_from_scenario
    from common.assembly.routing import _clear

    two = ('obstacles=[{name="bin", shape="cylinder", pose=[1.0, -1.0, 0.0], size=[0.3, 0.8]}, '
           '{name="shelf", shape="box", pose=[1.3, 0.2, 0.7], size=[0.3, 1.0, 1.0]}]')  # fmt: skip
    sc = load_scenario("thesis-online", overrides=[two])
    return _clear(sc, arm_from_scenario(sc))[1]


@settings(max_examples=300, deadline=None, derandomize=True)
@given(x=st.floats(-1.0, 3.5), y=st.floats(-3.0, 2.0), th=st.floats(-math.pi, math.pi),
       m=st.floats(0.0, 1.5), at_the_value=st.booleans())  # fmt: skip
def test_the_cheap_clearance_question_gives_the_exact_answer(body_clear, x, y, th, m, at_the_value):
    """``at_least(pose, m)`` — what the path search and the law's predicted motion ask,
    skipping coal where bounding spheres already keep apart — answers ``clear(pose) >= m``
    for every pose, also with ``m`` the clearance itself and the next float above it."""
    pose = (x, y, th)
    d = body_clear(pose)
    for margin in (d, np.nextafter(d, np.inf)) if at_the_value else (m,):
        assert body_clear.at_least(pose, margin) == (d >= margin), (pose, margin, d)
