"""The whole schemes in one process against the thesis's chapter 6 results."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from common.assembly.run import simulate
from common.config.scenario import load_scenario
from coordinator.cli import main


@pytest.fixture(scope="module")
def offline():
    return load_scenario("thesis-offline")


@pytest.fixture(scope="module")
def online():
    return load_scenario("thesis-online")


@pytest.mark.parametrize("law", ["task-space", "z-nullspace", "redundancy", "joint-tracking"])
def test_offline_every_arm_law_meets_the_task(offline, law):
    """Thesis 6.2: every law ends with |z error|, |φ error| < 1e-3; laws 2–4 reach qf;
    the unicycle ends within a few mm and 0.01 rad of its goal by t = 18 s."""
    s = simulate(offline, "offline", arm_law=law).summary.to_dict()
    assert s["t_final"] == pytest.approx(18.0)
    assert abs(s["arm"]["z_error"]) < 1e-3 and abs(s["arm"]["phi_error"]) < 1e-3
    if law != "task-space":
        assert s["arm"]["q_error"] < 1e-3
    ge = s["base"]["goal_error"]
    assert ge["xy"] < 5e-3 and abs(ge["heading"]) < 0.01
    assert s["rendezvous"]["success"] and s["rendezvous"]["t_switch"] is None


def test_offline_trajectory_contents(offline):
    r = simulate(offline, "offline")
    T = r.trajectory
    n = 1801
    assert T.q.shape == (n, 7) and T.base.shape == (n, 3) and T.wheels.shape == (n, 2)
    np.testing.assert_allclose(T.q[1:], T.q[:-1] + 0.01 * T.qdot[:-1], atol=1e-14)
    # the approach profile: the arm first rises above both z_in and z_f
    assert T.p_e[:, 2].max() > max(T.p_e[0, 2], 0.5) + 0.05
    # the thesis code saturates ω at 0.7
    assert np.abs(T.omega).max() <= 0.7 + 1e-12
    # determinism: the same run twice is bit-for-bit the same
    again = simulate(offline, "offline").trajectory
    for key, want in T.to_dict().items():
        np.testing.assert_array_equal(want, getattr(again, key))


def test_online_thesis_switches_at_about_15s_and_drifts(online):
    """Thesis fig. 6.14: the switch at about t = 15 s. After it the base stops translating
    while the arm keeps optimising H: the end effector drifts away from the base."""
    r = simulate(online, "online", variant="thesis")
    s = r.summary.to_dict()
    assert s["rendezvous"]["t_switch"] == pytest.approx(15.0, abs=1.0)
    T = r.trajectory
    i = round(s["rendezvous"]["t_switch"] / 0.01)
    assert np.all(T.phase[i:] == 2) and np.all(T.phase[: i - 1] == 1)
    assert np.abs(T.v[i:]).max() == 0.0
    xy = np.hypot(T.p_e[:, 0] - T.base[:, 0], T.p_e[:, 1] - T.base[:, 1])
    assert xy[i] < 0.007
    assert s["rendezvous"]["xy_distance"] > 0.015  # drifted: measured ≈ 24 mm
    assert abs(s["rendezvous"]["heading_error"]) < 0.01
    assert not s["rendezvous"]["success"]
    assert np.abs(T.v).max() <= 1.0 and np.abs(T.omega).max() <= 0.7


def test_online_improved_meets_within_b_plus_1mm(online):
    s = simulate(online, "online", variant="improved").summary.to_dict()
    b = online.online.b
    assert s["rendezvous"]["xy_distance"] <= b + 1e-3
    assert abs(s["rendezvous"]["heading_error"]) <= 0.01
    assert abs(s["arm"]["z_error"]) < 1e-3 and abs(s["arm"]["phi_error"]) < 1e-3
    assert s["rendezvous"]["success"]


def test_improved_from_other_starts(online):
    for start in ("[0.5, 2.0, -2.0]", "[-1.5, -1.0, 3.0]"):
        sc = load_scenario("thesis-online", overrides=[f"base.start={start}", "sim.duration=40"])
        s = simulate(sc, "online", variant="improved").summary.to_dict()
        assert s["rendezvous"]["success"], (start, s["rendezvous"])


def test_car_parking_in_the_offline_scheme(offline):
    sc = load_scenario("thesis-offline", overrides=["sim.duration=40"])
    s = simulate(sc, "offline", base_model="car").summary.to_dict()
    ge = s["base"]["goal_error"]
    assert ge["xy"] < 0.01 and abs(ge["heading"]) < 0.02


def test_diff_drive_reports_wheel_speeds(offline):
    r = simulate(offline, "offline", base_model="diff-drive")
    T = r.trajectory
    rad, track = offline.base.wheel_radius, offline.base.track
    v = rad * (T.wheels[:, 0] + T.wheels[:, 1]) / 2
    w = rad * (T.wheels[:, 0] - T.wheels[:, 1]) / track
    np.testing.assert_allclose(v, T.v, atol=1e-12)
    np.testing.assert_allclose(w, T.omega, atol=1e-12)


def test_simulate_cli_writes_outputs(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "online", "--variant", "improved", "--out", str(out), "--json"])
    assert code == 0
    s = json.loads(capsys.readouterr().out)
    for key in ("scheme", "variant", "arm_law", "base_model", "t_final", "elapsed_s"):
        assert key in s
    for key in ("q_final", "p_final", "a_final", "z_error", "phi_error", "q_error", "H_final"):
        assert key in s["arm"]
    for key in ("xy_distance", "heading_error", "t_switch", "success"):
        assert key in s["rendezvous"]
    assert s["arm"]["q_error"] is None and -math.pi < s["rendezvous"]["heading_error"] <= math.pi
    data = np.load(out / "trajectory.npz")
    assert data["q"].shape == (3001, 7)
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "t" and "base_2" in header and "phase" in header
    assert json.loads((out / "summary.json").read_text())["scheme"] == "online"


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "online", "--base", "car"],
        ["simulate", "offline", "--set", "sim.dt=0"],
    ],
)
def test_simulate_bad_requests(capsys, argv):
    assert main(argv) == 2
    assert capsys.readouterr().err.startswith("rendezvous: error:")


def test_simulate_writes_the_figures(tmp_path, capsys):
    out = tmp_path / "fig"
    assert main(["simulate", "offline", "--out", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    names = {p.split("/")[-1] for p in s["plots"]}
    figures = {"arm_errors.png", "arm_cartesian.png", "base_errors.png", "top_view.png", "plan.png"}
    from common.sim.scene import gl_available

    scene = {"scene_start.png", "scene_end.png", "scene.gif"} if gl_available()[0] else set()
    assert names == figures | scene
    for p in s["plots"]:
        data = Path(p).read_bytes()
        magic = b"GIF89a" if p.endswith(".gif") else b"\x89PNG\r\n\x1a\n"
        assert data[: len(magic)] == magic and len(data) > 10_000


def test_demo_compares_the_schemes(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--no-plots"]) == 0
    out = capsys.readouterr().out
    assert "online-improved" in out and "online-thesis" in out and "offline" in out
    d = tmp_path / "online-improved" / "summary.json"
    assert json.loads(d.read_text())["rendezvous"]["success"] is True
    assert not list(tmp_path.glob("*/*.png"))


def test_bench_simulate_reports_real_time_factor(capsys):
    assert main(["bench", "simulate", "--repeat", "1", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    on = d["runs"]["thesis-online, numpy path"]
    assert on["steps"] == 3000 and on["real_time_factor"] == pytest.approx(30.0 / on["wall_s"])
    assert on["step_cost_ratio_to_baseline"] > 1.0  # a numpy step costs more than one FK
    fast = d["runs"]["thesis-online improved, compiled"]
    assert fast["steps"] == 3000 and fast["numpy_wall_s"] > 0 and fast["speedup_vs_numpy"] > 0


NEAR_LIMITS = "arm.q0=[0, 2.0, 0.7, -2.0, 0, 2.0, 1.0]"


@pytest.mark.parametrize("mode", ["clamp", "barrier"])
def test_joint_limit_handling_keeps_joints_within_limits(mode):
    """From a start near the limits the thesis law drives joints 2.1 rad past them;
    clamp and barrier keep every joint within its limits and still meet."""
    from common.assembly.factory import arm_from_scenario

    none = load_scenario("thesis-online", overrides=[NEAR_LIMITS])
    arm = arm_from_scenario(none)
    q = simulate(none, "online", variant="improved").trajectory.q
    assert (q - arm.upper_full).max() > 1.0  # the faithful law violates them
    sc = load_scenario(
        "thesis-online", overrides=[NEAR_LIMITS, f'arm_control.joint_limits="{mode}"']
    )
    r = simulate(sc, "online", variant="improved")
    q = r.trajectory.q
    assert np.all(q <= arm.upper_full + 1e-12) and np.all(q >= arm.lower_full - 1e-12)
    assert np.all(np.isfinite(r.trajectory.H))
    assert (
        r.summary.to_dict()["rendezvous"]["success"] and r.summary.to_dict()["joint_limits"] == mode
    )


def test_barrier_keeps_a_margin_where_the_task_allows():
    ov = ["arm.q0=[0, -2.0, 0.7, -2.05, 0, -2.0, 1.0]"]
    from common.assembly.factory import arm_from_scenario

    res = {}
    for mode in ("clamp", "barrier"):
        sc = load_scenario("thesis-online", overrides=[*ov, f'arm_control.joint_limits="{mode}"'])
        arm = arm_from_scenario(sc)
        q = simulate(sc, "online", variant="improved").trajectory.q
        res[mode] = np.minimum(arm.upper_full - q, q - arm.lower_full)[:, 5].min()
    assert res["clamp"] < 1e-9 < 0.03 < res["barrier"]  # joint 6: pinned vs kept away


def test_the_trajectory_records_what_the_drivers_applied_beside_the_command():
    """With the arm's limit at a quarter of what the thesis's law commands, the command
    goes beyond it and the driver clamps: ``qdot`` is what the controller said,
    ``qdot_applied`` what the joints got (within the limit); unclamped they agree."""
    from common.assembly.run import simulate
    from common.config.scenario import load_scenario
    from common.sim.plant import ArmLimits

    free = simulate(load_scenario("thesis-online"), "online").trajectory
    np.testing.assert_array_equal(free.qdot_applied[:-1], free.qdot[:-1])
    np.testing.assert_array_equal(free.v_applied[:-1], free.v[:-1])
    sc = load_scenario("thesis-online", overrides=["safety.qdot_scale=0.25"])
    T = simulate(sc, "online").trajectory
    from common.assembly.factory import arm_from_scenario

    limit = ArmLimits.from_scenario(sc, arm_from_scenario(sc)).qdot_max
    assert np.any(np.abs(T.qdot) > limit * 1.01)  # commanded beyond the limit
    assert np.all(np.abs(T.qdot_applied) <= limit + 1e-12)  # applied within it


def test_a_run_folder_written_before_the_applied_velocities_still_loads(tmp_path):
    from common.assembly.saved import load_run
    from common.io.output import write_run

    sc = load_scenario("thesis-online", overrides=["sim.duration=1"])
    r = simulate(sc, "online")
    write_run(tmp_path, r.trajectory, r.summary, sc, mcap=False)
    with np.load(tmp_path / "trajectory.npz") as z:
        old = {k: z[k] for k in z.files if not k.endswith("_applied")}
    np.savez_compressed(tmp_path / "trajectory.npz", **old)
    saved = load_run(tmp_path)
    np.testing.assert_array_equal(saved.trajectory.q, r.trajectory.q)
    assert not saved.trajectory.qdot_applied.any()
    assert saved.trajectory.qdot_applied.shape == r.trajectory.qdot.shape


def test_a_drivers_refusal_stops_every_component_of_the_models_command():
    """The driver's limits on a model's own command (``BaseModel.limit``): the car's
    ``(v, ω, ψ)`` is clamped on v and ω with its steering kept, and refused whole — the
    steering zeroed too — beyond ``refuse_factor``."""
    from common.base import base_model
    from common.sim.plant import BaseLimits

    car, lim = base_model("car"), BaseLimits(1.0, 0.7, 0.0, 3.0)
    assert car.limit((1.5, 0.2, 0.4), car.zero(), lim, 0.01) == (1.0, 0.2, 0.4)
    assert car.limit((5.0, 0.2, 0.4), car.zero(), lim, 0.01) == (0.0, 0.0, 0.0)
    assert (lim.counts.clamped, lim.counts.refused) == (1, 1)
    uni = base_model("unicycle")
    assert uni.limit((0.5, 0.1), uni.zero(), lim, 0.01) == (0.5, 0.1) and lim.counts.ok == 1
