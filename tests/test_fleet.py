"""The fleet: its file, the frames of its pairs, the allocation (issue 35)."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.core.errors import ConfigError
from common.fleet.allocate import Allocator, plan_schedule
from common.fleet.pairs import PairCost, pair_cost, pair_scenario, to_floor, to_local
from common.fleet.spec import load_fleet

_poses = st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-math.pi, math.pi))


def _write(tmp_path, text: str, name: str = "f.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


ONE = """
scenario = "thesis-offline"
[[arms]]
name = "a"
at = {at}
[[bases]]
name = "b"
start = {start}
[[tasks]]
name = "t"
arm = "a"
"""


@settings(max_examples=200, deadline=None)
@given(_poses, _poses)
def test_a_pose_moved_into_a_frame_and_back_is_itself(at, pose):
    back = to_floor(at, to_local(at, pose))
    assert math.hypot(back[0] - pose[0], back[1] - pose[1]) < 1e-9
    assert abs(math.remainder(back[2] - pose[2], 2 * math.pi)) < 1e-12
    # distances are kept: the frame is rigid
    a, b = to_local(at, pose), to_local(at, (0.0, 0.0, 0.0))
    assert math.isclose(math.dist(a[:2], b[:2]), math.dist(pose[:2], (0.0, 0.0)), abs_tol=1e-9)


def test_an_arm_at_the_origin_is_the_single_pair_scenario(tmp_path):
    """A fleet of one arm at the floor's origin and one base: its pair is the scenario
    itself (the base's start on it), and the planned meeting is the offline planner's."""
    from common.assembly.setup import setup
    from common.config.scenario import load_scenario

    fleet = load_fleet(_write(tmp_path, ONE.format(at="[0.0, 0.0, 0.0]",
                                                   start="[2.3, -2.3, 0.6]")))  # fmt: skip
    sc = pair_scenario(fleet, fleet.arms[0], fleet.bases[0], fleet.tasks[0], (2.3, -2.3, 0.6))
    ref = load_scenario("thesis-offline")
    mine, theirs = sc.to_dict(), ref.to_dict()
    for k in ("name", "description"):
        mine.pop(k), theirs.pop(k)
    assert mine == theirs
    c = pair_cost(fleet, fleet.arms[0], fleet.bases[0], fleet.tasks[0], (2.3, -2.3, 0.6))
    goal = setup(ref, "offline").controller.plan.base_goal
    np.testing.assert_array_equal(c.goal, goal)
    assert c.feasible and c.time_s == max(15.0, c.path_m / 1.0) and not c.routed


def test_the_same_layout_moved_on_the_floor_meets_where_it_moved():
    """Independent evidence for the frames: the whole fleet turned and shifted as one
    (arm, base, obstacle) plans the same meeting, turned and shifted — and the same way."""
    import dataclasses

    fleet = load_fleet("two-stations")
    arm, base, task = fleet.arms[1], fleet.bases[2], fleet.tasks[1]  # east, b3, parcel-in
    c0 = pair_cost(fleet, arm, base, task, base.start)
    move = (1.3, -0.7, 0.9)  # a rigid motion of the floor

    def moved(pose):
        return to_floor(move, pose)

    arms = tuple(dataclasses.replace(a, at=moved(a.at)) for a in fleet.arms)
    obstacles = tuple({**o, "pose": list(moved(o["pose"]))} for o in fleet.obstacles)
    shifted = dataclasses.replace(fleet, arms=arms, obstacles=obstacles)
    c1 = pair_cost(shifted, arms[1], base, task, moved(base.start))
    assert c1.feasible and c0.feasible and c1.routed == c0.routed
    np.testing.assert_allclose(c1.goal[:2], moved(c0.goal)[:2], atol=1e-9)
    assert abs(math.remainder(c1.goal[2] - moved(c0.goal)[2], 2 * math.pi)) < 1e-9
    np.testing.assert_allclose(c1.path_m, c0.path_m, rtol=1e-9)


# ---------------------------------------------------------------- the allocation


def _fleet(n_arms: int, n_bases: int, tasks: list, carries=None):
    """A fleet of stations and bases for the allocation alone (its costs are given)."""
    import dataclasses

    from common.fleet.spec import Fleet, FleetArm, FleetBase, FleetTask

    carries = carries or {}
    arms = tuple(FleetArm(f"a{i}", (0.0, 0.0, 0.0), 0.3, {}) for i in range(n_arms))
    bases = tuple(FleetBase(f"b{i}", (float(i), 0.0, 0.0), carries.get(f"b{i}"), {})
                  for i in range(n_bases))  # fmt: skip
    ts = tuple(FleetTask(n, a, k, o, {}) for n, a, k, o in tasks)
    return dataclasses.replace(
        Fleet("test", "", None, arms, bases, ts, (), 1.0, "test"), handover_s=1.0
    )


def _table(times: dict):
    """A cost function of a table ``(base, task) -> seconds`` (None: cannot meet); the
    meeting pose is the base's start moved by one metre per second."""

    def cost(fleet, arm, base, task, pose):
        t = times[(base.name, task.name)]
        if t is None:
            return PairCost(task.name, base.name, arm.name, False, why="out of reach")
        return PairCost(task.name, base.name, arm.name, True, t, t, t, t, False,
                        (pose[0] + 1.0, pose[1], pose[2]), (0.0, 0.0, 0.5))  # fmt: skip

    return cost


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 4), st.integers(1, 4), st.data())
def test_the_first_solve_is_the_best_assignment_of_all(n_arms, n_bases, data):
    """With one ready task per arm, the allocation's total time is the least over every
    way of giving the tasks to distinct bases (brute force)."""
    tasks = [(f"t{i}", f"a{i}", "pickup", f"o{i}") for i in range(n_arms)]
    fleet = _fleet(n_arms, n_bases, tasks)
    times = {(f"b{b}", f"t{t}"): data.draw(st.floats(1.0, 100.0))
             for b in range(n_bases) for t in range(n_arms)}  # fmt: skip
    alloc = Allocator(fleet, _table(times))
    given_ = alloc.assign(0.0)
    assert len(given_) == min(n_arms, n_bases)
    assert len({a.base for a in given_}) == len(given_)
    total = sum(times[(a.base, a.task)] for a in given_)
    k = min(n_arms, n_bases)
    best = min(
        sum(times[(f"b{b}", f"t{t}")] for b, t in zip(bs, ts, strict=True))
        for bs in itertools.permutations(range(n_bases), k)
        for ts in itertools.combinations(range(n_arms), k)
    )
    assert total == pytest.approx(best, abs=1e-4)


def test_pickups_and_deliveries_keep_their_order_and_their_objects():
    """An arm's tasks in its order; a pickup goes to an empty base, the delivery of the
    object to the base that holds it; a base that finishes takes the next task."""
    tasks = [("up", "a0", "pickup", "box"), ("in", "a1", "deliver", "box"),
             ("up2", "a0", "pickup", "box2")]  # fmt: skip
    fleet = _fleet(2, 2, tasks)
    times = {(b, t): 5.0 if b == "b0" else 7.0 for b in ("b0", "b1") for t in ("up", "in", "up2")}
    s = plan_schedule(fleet, _table(times))
    rows = [(a.task, a.base, a.start_s, a.meet_s) for a in s.assignments]
    # up: b0 (the quicker); in: only b0 holds the box, after up ends (5 + 1 s hand-over)
    assert rows[0] == ("up", "b0", 0.0, 5.0)
    assert ("up2", "b1", 6.0, 13.0) in rows and ("in", "b0", 6.0, 11.0) in rows
    assert s.unserved == {} and s.makespan_s == 14.0


def test_a_base_dropped_midway_gives_its_task_back_and_loses_its_load():
    tasks = [("up", "a0", "pickup", "box"), ("in", "a1", "deliver", "box"),
             ("p", "a1", "deliver", "parcel")]  # fmt: skip
    fleet = _fleet(2, 3, tasks, carries={"b2": "parcel"})
    times = {(f"b{i}", t): 4.0 + i for i in range(3) for t in ("up", "in", "p")}
    s = plan_schedule(fleet, _table(times), drops=[(2.0, "b0")])
    # b0 took the pickup at 0, dropped at 2: it is solved again at 2, b1 takes it
    assert s.drops == [(2.0, "b0", "up")]
    redo = [a for a in s.assignments if a.task == "up"]
    assert [(a.base, a.start_s) for a in redo] == [("b0", 0.0), ("b1", 2.0)]
    assert s.unserved == {} and s.solves >= 2
    # the parcel's base drops out holding it: its delivery is lost, said so
    s = plan_schedule(fleet, _table(times), drops=[(0.0, "b2")])
    assert "p" in s.unserved and "b2, which dropped out" in s.unserved["p"]


def test_a_pair_that_cannot_meet_is_never_chosen_and_says_why():
    fleet = _fleet(1, 2, [("up", "a0", "pickup", "box")])
    s = plan_schedule(fleet, _table({("b0", "up"): None, ("b1", "up"): 9.0}))
    assert [(a.task, a.base) for a in s.assignments] == [("up", "b1")]
    s = plan_schedule(fleet, _table({("b0", "up"): None, ("b1", "up"): None}))
    assert s.assignments == [] and "out of reach" in s.unserved["up"]


# ------------------------------------------------------------------- the file


BAD = [
    ('scenario = "thesis-offline"\n[[arms]]\nname="a"\n', "at least one [[bases]]"),
    (ONE.format(at="[0, 0, 0]", start="[1, 1]"), "bases[0].start: expected [x m"),
    (ONE.format(at="[0, 0, 0]", start="[1, 1, 0]").replace('arm = "a"', 'arm = "z"'),
     "tasks[0].arm: must name one of the arms (a)"),
    (ONE.format(at="[0, 0, 0]", start="[1, 1, 0]") + 'kind = "deliver"\n',
     "nothing brings object 't'"),
    (ONE.format(at="[0, 0, 0]", start="[1, 1, 0]") + "set.base.model = 'unicycle'\n",
     "tasks[0] t.set.base: not one of this entry's sections"),
    (ONE.format(at="[0, 0, 0]", start="[1, 1, 0]").replace(
        'name = "b"', 'name = "b"\nset.base.start = [0, 0, 0]'),
     "a base's start is its own key"),
    (ONE.format(at="[0, 0, 0]", start="[1, 1, 0]").replace(
        'name = "a"', 'name = "a"\nset.arm.q9 = 1'), "arms[0] a.set: unknown key 'arm.q9'"),
    (ONE.format(at="[0, 0, 1e9]", start="[1, 1, 0]"), "arms[0].at[2]"),
    (ONE.format(at="[0, 0, 0]", start="[1, 1, 0]") + "colour = 1\n",
     "unknown key 'colour'"),
]  # fmt: skip


@pytest.mark.parametrize("text,message", BAD)
def test_a_bad_fleet_file_is_refused_in_one_line(tmp_path, text, message):
    with pytest.raises(ConfigError) as e:
        load_fleet(_write(tmp_path, text))
    assert message in str(e.value) and "\n" not in str(e.value)


def test_fleet_plan_allocates_the_shipped_queue_and_replans_on_a_drop(capsys):
    """The shipped 2 × 3 fleet with its shelf: every task allocated, the deliveries to
    the base that picked the object up, those across the shelf on a route round it; a
    base dropped during its pickup hands the task to another, solved again then."""
    from coordinator.cli import main

    assert main(["fleet", "plan", "two-stations", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    rows = {a["task"]: a for a in d["assignments"]}
    assert set(rows) == {t.name for t in load_fleet("two-stations").tasks}
    assert d["unserved"] == {}
    assert rows["box1-in"]["base"] == rows["box1-up"]["base"]
    assert rows["box2-in"]["base"] == rows["box2-up"]["base"]
    assert rows["box1-in"]["routed"] and rows["box2-in"]["routed"]  # round the shelf
    assert rows["parcel-in"]["base"] == "b3"  # the one that carries it
    for a in d["assignments"]:  # one hand-over at a time per arm
        others = [b for b in d["assignments"] if b["arm"] == a["arm"] and b is not a]
        assert all(b["end_s"] <= a["start_s"] or b["start_s"] >= a["end_s"] for b in others)
    first = rows["box1-up"]["base"]
    assert main(["fleet", "plan", "two-stations", "--json", "--drop", f"{first}@5"]) == 0
    d = json.loads(capsys.readouterr().out)
    again = [a for a in d["assignments"] if a["task"] == "box1-up"]
    assert [a["start_s"] for a in again] == [0.0, 5.0] and again[1]["base"] != first
    assert d["unserved"] == {} and d["drops"] == [{"t": 5.0, "base": first, "task": "box1-up"}]
    assert main(["fleet", "plan", "two-stations", "--drop", "b9@1"]) == 2
    assert "--drop expects BASE@SECONDS" in capsys.readouterr().err


# ------------------------------------------------------------------- the run


@pytest.fixture(scope="module")
def fleet_run():
    from common.fleet.run import run_fleet

    fleet = load_fleet("two-stations")
    return fleet, run_fleet(fleet)


def _floor_tracks(fleet, result, dt=0.01):
    """Every base's floor position at every tick of the run, rebuilt from the legs alone
    (independently of the run's own bookkeeping)."""
    end = max(g.end_s for g in result.legs)
    times = np.arange(0.0, end + dt, dt)
    out = {}
    for b in fleet.bases:
        xy = np.tile(np.asarray(b.start[:2], float), (len(times), 1))
        for g in sorted((g for g in result.legs if g.base == b.name), key=lambda g: g.start_s):
            for k, t in enumerate(times):
                if t >= g.start_s - 1e-9:
                    i = min(round((t - g.start_s) / g.dt), g.end_i)
                    xy[k] = g.poses[i][:2]
        out[b.name] = xy
    return out


def test_the_fleet_does_every_task_and_no_two_bases_come_closer_than_their_room(fleet_run):
    """The shipped 2 × 3 fleet with its shelf, run in one process: every hand-over met,
    each base clear of the shelf and of the other station by the scenario's margin, and at
    no tick two bases' footprints closer than fleet.separation (checked from the legs'
    trajectories, tick by tick)."""
    fleet, r = fleet_run
    assert r.unserved == {} and r.deadlock is None and len(r.done) == len(fleet.tasks)
    clearance = float(fleet.scenario.success.clearance)
    for leg in r.done:
        assert leg.summary.rendezvous.success, (leg.task, leg.summary.rendezvous.why_not)
        for name, c in leg.summary.clearance.items():
            assert c["base_m"] >= clearance and c["arm_m"] >= clearance, (leg.task, name, c)
    tracks = _floor_tracks(fleet, r)
    names = list(tracks)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            gap = np.hypot(*(tracks[a] - tracks[b]).T) - 2 * 0.37589892258425006
            assert gap.min() >= fleet.separation - 1e-9, (a, b, gap.min())
    assert r.closest["gap_m"] >= fleet.separation
    # each delivery by the base that picked its object up, after the pickup ended
    by_task = {g.task: g for g in r.done}
    for up, down in (("box1-up", "box1-in"), ("box2-up", "box2-in")):
        assert by_task[up].base == by_task[down].base
        assert by_task[down].start_s >= by_task[up].end_s
    assert by_task["parcel-in"].base == "b3"
    for arm in fleet.arms:  # one hand-over at a time at each station
        mine = sorted((g for g in r.done if g.arm == arm.name), key=lambda g: g.start_s)
        assert all(a.end_s <= b.start_s for a, b in itertools.pairwise(mine))


def test_each_hand_over_of_the_fleet_is_its_pair_s_own_run_bit_for_bit(fleet_run):
    """A hand-over started where its base and arm stood is the single-pair run of that
    scenario: the same arrays as simulating it alone."""
    from common.assembly.setup import setup
    from common.fleet.pairs import pair_scenario
    from common.sim.simulate import simulate_setup

    fleet, r = fleet_run
    for leg in r.done[:3]:
        sc = leg.setup.sc
        alone = simulate_setup(setup(sc, "online", variant="improved")).trajectory
        for name, v in alone.to_dict().items():
            np.testing.assert_array_equal(getattr(leg.trajectory, name), v, err_msg=name)
        arm = fleet.arm(leg.arm)
        base = next(b for b in fleet.bases if b.name == leg.base)
        task = next(t for t in fleet.tasks if t.name == leg.task)
        again = pair_scenario(fleet, arm, base, task, tuple(leg.poses[0]), sc.arm.q0).to_dict()
        mine = sc.to_dict()  # where it stood is where its run began (the floor's round trip:
        np.testing.assert_allclose(
            again["base"].pop("start"), mine["base"].pop("start"), rtol=0, atol=1e-12
        )  # to the last bits)
        assert again == mine


def test_a_base_killed_midway_gives_its_task_to_another_and_one_in_the_way_is_said():
    """b1 killed 2 s into its pickup: solved again then, b2 takes the pickup, every task
    is done. Killed at 4 s it stands in the west station's way: nothing can reach the
    station, and the run says so in one line instead of waiting forever."""
    from common.fleet.run import run_fleet

    fleet = load_fleet("two-stations")
    r = run_fleet(fleet, drops=[(2.0, "b1")])
    assert r.drops == [(2.0, "b1", "box1-up")]
    redo = [g for g in r.legs if g.task == "box1-up"]
    assert [(g.base, g.start_s, g.stopped) for g in redo] == [
        ("b1", 0.0, "its base dropped out"), ("b2", 2.0, None)]  # fmt: skip
    assert r.unserved == {} and len(r.done) == len(fleet.tasks)
    assert all(g.base != "b1" or g.start_s < 2.0 for g in r.legs)
    r = run_fleet(fleet, drops=[(4.0, "b1")])
    assert r.deadlock is not None and r.deadlock.startswith("deadlock at ")
    assert "b1 at (" in r.deadlock and "\n" not in r.deadlock
    assert "box1-up" in r.unserved


def test_fleet_run_prints_every_hand_over_and_writes_them(tmp_path, capsys):
    from coordinator.cli import main

    out = tmp_path / "f"
    assert main(["fleet", "run", "two-stations", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "every task done in" in text and "closest two bases came" in text
    d = json.loads((out / "fleet.json").read_text())
    assert d["tasks_done"] == 6 and d["unserved"] == {}
    legs = sorted((out / "legs").glob("*.npz"))
    assert len(legs) == 6
    assert (out / "fleet.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    first = np.load(legs[0])
    assert first["base_floor"].shape == (len(first["t"]), 3)
    assert main(["fleet", "run", "two-stations", "--drop", "b1@x"]) == 2
    assert "is not a number of seconds" in capsys.readouterr().err


_floats = st.floats(-50, 50, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(st.tuples(_floats, _floats, st.floats(-3.1, 3.1)),
       st.lists(st.floats(-3.0, 3.0), min_size=7, max_size=7), _floats)  # fmt: skip
def test_a_scenario_told_as_set_texts_is_the_same_table_bit_for_bit(start, q0, x):
    """What a fleet tells an agent process (its scenario's name and --set texts) loads
    to the very table: every float to its last bit, the obstacles' inline tables too."""
    from common.config.overrides import override_texts
    from common.config.scenario import load_scenario

    base = load_scenario("thesis-online")
    data = base.to_dict()
    data["base"]["start"], data["arm"]["q0"] = list(start), list(q0)
    data["name"], data["description"] = "fleet/t\\1", 'a "quoted" one'
    data["obstacles"] = [{"name": "shelf", "shape": "box", "pose": [x, -x, 0.3],
                          "size": [0.3, 1.2, 1.5], "z": 0.0}]  # fmt: skip
    texts = override_texts(data, base.to_dict())
    again = load_scenario("thesis-online", overrides=texts).to_dict()
    assert again == data
    assert override_texts(base.to_dict(), base.to_dict()) == []


def test_over_agent_processes_every_hand_over_is_the_in_process_one_bit_for_bit(capsys):
    """fleet run --agents, with b1 killed 2 s into its pickup: each hand-over (the cut one
    over the ticks it ran) again as a lockstep run of a coordinator and two agent
    processes with keys of its own — the same arrays, bit for bit."""
    from coordinator.cli import main

    code = main(["fleet", "run", "two-stations", "--drop", "b1@2", "--agents", "--json"])
    d = json.loads(capsys.readouterr().out)
    runs = d["over_agents"]
    assert code == 0 and len(runs) == 7 and len({r["pair"] for r in runs}) == 7
    assert all(r["equal"] and r["failure"] is None for r in runs), runs
    assert [r["base"] for r in runs if r["task"] == "box1-up"] == ["b1", "b2"]
