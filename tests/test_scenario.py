"""Scenario files, overrides and validation."""

import math

import pytest

from common.config.scenario import list_scenarios, load_scenario, parse_override
from common.config.schema import SCHEMA
from common.core.errors import ConfigError


def test_shipped_scenarios():
    assert {"thesis-offline", "thesis-lagrange", "thesis-online"} <= set(list_scenarios())
    off = load_scenario("thesis-offline")
    assert off.task.z_f == 0.5 and off.task.phi_d == pytest.approx(math.pi / 4)
    assert off.arm.q0[0] == pytest.approx(math.pi / 6) and off.arm.active_joints == [2, 3, 4, 6]
    assert off.planner.redundancy.steps == 1800 and off.planner.redundancy.K == [2.0, 2.0]
    lag = load_scenario("thesis-lagrange")
    assert lag.task.z_f == 0.4 and lag.planner.lagrange.alpha == 0.03
    assert lag.planner.lagrange.iterations == 3000 and lag.arm.q0[3] == pytest.approx(-math.pi / 2)
    on = load_scenario("thesis-online")
    assert on.online.k_H == 6.0 and on.approach.T == 8.0 and on.sim.duration == 30.0
    assert on.arm.q0[2] == pytest.approx(math.pi / 4)


def test_every_spec_key_holds_the_thesis_value():
    """The keys of SPEC.md with the values of the thesis's Appendix A.2 / A.3 code."""
    sc = load_scenario("thesis-offline")
    pi = math.pi
    for key, want in (
        ("arm.active_joints", [2, 3, 4, 6]),
        ("arm.q0", [pi / 6, -pi / 8, 0.0, -pi / 3, 0.0, pi / 8, pi / 3]),
        ("arm.mount", "thesis-incline"), ("task.z_f", 0.5), ("task.phi_d", pi / 4),
        ("base.start", [2.3, -2.3, 0.6]), ("sim.dt", 0.01), ("sim.duration", 18.0),
        ("planner.redundancy.k_H", 2.0), ("planner.lagrange.lambda0", [0.1, -0.1]),
        ("arm_control.task-space.K", [2.0, 2.0, 15.0, 2.0]), ("arm_control.z-nullspace.k_q", 5.0),
        ("arm_control.joint-tracking.K_q", 20.0), ("base_control.unicycle.k", [0.8, 2.5, 3.0]),
        ("base_control.omega_max", 0.7), ("online.b", 0.005), ("online.k_y", 1.5),
    ):  # fmt: skip
        assert (
            sc.get(key) == pytest.approx(want) if not isinstance(want, str) else sc.get(key) == want
        ), key


def test_overrides_are_toml_literals():
    sc = load_scenario(
        "thesis-offline",
        overrides=[
            "task.z_f=0.45",
            "arm.active_joints=[1, 2, 6, 7]",
            "arm.mount=flat",
            "task.phi_d=pi/3",
            'objective.kind="joint-limit-barrier"',
            "planner.global.joint_limits=false",
            "arm.mount={rpy = [0, 0, 1], xyz = [1, 0, 0]}",
        ],
    )
    assert sc.task.z_f == 0.45 and sc.arm.active_joints == [1, 2, 6, 7]
    assert sc.task.phi_d == pytest.approx(math.pi / 3)
    assert sc.objective.kind == "joint-limit-barrier"
    assert sc.planner["global"].joint_limits is False
    assert sc.get("arm.mount") == {"rpy": [0.0, 0.0, 1.0], "xyz": [1.0, 0.0, 0.0]}


def test_config_file(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('name = "mine"\n[task]\nz_f = 0.6\n[arm]\nmount = "flat"\n')
    sc = load_scenario(path=f, overrides=["task.phi_d=0.5"])
    assert sc.name == "mine" and sc.task.z_f == 0.6 and sc.task.phi_d == 0.5
    assert sc.planner.redundancy.steps == SCHEMA["planner"]["redundancy"]["steps"].default


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["task.zf=1"], "unknown key 'task.zf'"),
        (["nope.x=1"], "unknown key 'nope'"),
        (["task.z_f=[1]"], "expected a number"),
        (["task.z_f=true"], "expected a number"),
        (["task.z_f=nan"], "finite"),
        (["arm.q0=[1, 2]"], "expected 7 values"),
        (["arm.active_joints=[2, 9]"], "out of range"),
        (["arm.active_joints=[0]"], "out of range"),
        (["arm.active_joints=[]"], "at least one"),
        (["arm.active_joints=[2, 2]"], "repeats"),
        (["arm.active_joints=[1.5]"], "integers"),
        (["planner.redundancy.K=[1, 2, 3]"], "expected 2 values"),
        (["planner.redundancy.steps=0"], ">= 1"),
        (["planner.redundancy.steps=1.5"], "integer"),
        (["planner.redundancy.alpha=0"], "> 0"),
        (["planner.method=newton"], "must be one of"),
        (["arm.mount=sideways"], "thesis-incline, flat"),
        (["arm.mount={rpy = [0, 0]}"], "3 values"),
        (["arm.mount={roll = 1}"], "unknown key"),
        (["planner.redundancy=3"], "expected a table"),
        (["task.z_f"], "dotted.key=value"),
        (["=3"], "dotted.key=value"),
        (["task.z_f=[1"], "not a TOML value"),
        (["planner.global.joint_limits=1"], "true or false"),
        (["objective.obstacle-barrier.obstacles=[[1, 2]]"], "[x, y, z]"),
    ],
)
def test_invalid_input_is_one_clear_error(overrides, message):
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_scenario("thesis-offline", overrides=overrides)


def test_bad_files(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_scenario(path=tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[task\nz_f = 1")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_scenario(path=bad)
    with pytest.raises(ConfigError, match="unknown scenario"):
        load_scenario("thesis-nope")
    with pytest.raises(ConfigError, match="either"):
        load_scenario("thesis-offline", path=bad)


def test_parse_override_splits_keys():
    assert parse_override("a.b.c = 1") == (["a", "b", "c"], 1)
    assert parse_override("arm.mount=flat") == (["arm", "mount"], "flat")


def test_keys_moved_into_their_behaviours_section_still_read(tmp_path, capsys):
    """A scenario file of before (law-labelled gains in [arm_control], one flat
    [objective]) still runs: each old key lands in its behaviour's own section, with one
    line on stderr per key; a saved run's scenario.json reads back silently."""
    from common.config import scenario as scenario_module
    from common.config.scenario import MOVED, scenario_from_dict

    scenario_module._TOLD.clear()
    old = tmp_path / "old.toml"
    old.write_text(
        "[arm_control]\nlaw = 'task-space'\ntask_K = [1.0, 1.0, 9.0, 1.0]\nk_q = 4.0\n"
        "K_q = 12.0\n[objective]\nbarrier_k = 0.002\nobstacles = [[1.0, 0.0, 0.5]]\n"
        "[base_control]\ncar_k = [3.0, 2.0, 1.0]\n[network]\nkf_q_ee = 0.5\n"
    )
    sc = load_scenario(path=old, overrides=["arm_control.k_q=4.5"])
    assert sc.get("arm_control.task-space.K") == [1.0, 1.0, 9.0, 1.0]
    assert sc.get("arm_control.z-nullspace.k_q") == 4.5
    assert sc.get("arm_control.joint-tracking.K_q") == 12.0
    assert sc.get("objective.joint-limit-barrier.k") == sc.get("objective.obstacle-barrier.k")
    assert sc.get("objective.obstacle-barrier.k") == 0.002
    assert sc.get("objective.obstacle-barrier.obstacles") == [[1.0, 0.0, 0.5]]
    assert sc.get("base_control.car.k") == [3.0, 2.0, 1.0]
    assert sc.get("network.kf.q_ee") == 0.5
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 7 and all("is deprecated: write" in line for line in err)  # once each
    assert any("arm_control.k_q is deprecated: write arm_control.z-nullspace.k_q" in e
               for e in err)  # fmt: skip
    saved = {"arm_control": {"k_z": 6.0}, "objective": {"k_J": 0.01}}
    again = scenario_from_dict(saved, "run")
    assert again.get("arm_control.z-nullspace.k_z") == 6.0
    assert again.get("objective.joint-limit-penalty.k_J") == 0.01
    assert capsys.readouterr().err == ""
    for new in MOVED.values():  # every new key is a key of the schema
        for dotted in new:
            sc.get(dotted)
    with pytest.raises(ConfigError, match="k_q: must be >= 0"):
        load_scenario(overrides=["arm_control.k_q=-1"])  # validated where it lands


def test_a_scenario_and_a_behaviours_parameters_pickle():
    """A camera worker's process is handed the run's camera set-up: the scenario and
    its Params cross a pickle whole."""
    import pickle

    from common.core.fields import Params

    sc = load_scenario("thesis-online", overrides=["camera.fps=20"])
    again = pickle.loads(pickle.dumps(sc))
    assert again.to_dict() == sc.to_dict() and again.source == sc.source
    p = sc.params("camera")
    q = pickle.loads(pickle.dumps(p))
    assert q == p and q.fps == 20.0 and isinstance(q, Params)
    with pytest.raises(AttributeError):
        q.fps = 1.0  # read-only after a pickle too
