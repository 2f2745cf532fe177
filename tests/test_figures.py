"""What the figures say, checked where it is decided: the conditions in every title and
legend, when the scene shows a meeting point, the floor under the whole path."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from common.assembly.run import simulate
from common.config.scenario import load_scenario
from common.io.output import conditions
from coordinator.figures.scene_images import floor_size, meeting_of


@pytest.fixture(scope="module")
def online():
    sc = load_scenario("thesis-online", overrides=["faults.delay=0.2", "faults.drop=0.3",
                                                   'network.estimator="kf"'])  # fmt: skip
    return sc, simulate(sc, "online", variant="improved")


def test_titles_and_legends_name_what_the_run_ran_under(online):
    sc, r = online
    text = conditions(r.summary, sc)
    assert text.startswith("online improved")
    assert "200 ms delay" in text and "30% drop" in text and "KF estimator" in text
    phys = SimpleNamespace(**{**r.summary.__dict__, "physics": {"x": 1},
                              "network": {"mode": "decentralized", "sensing": "camera"}})  # fmt: skip
    text = conditions(phys)  # from the summary alone, as compare reads a folder
    assert "mujoco plant" in text and "decentralized" in text and "camera sensing" in text


def test_the_online_scene_shows_no_meeting_point_before_the_switch(online):
    _, r = online
    xy, t_from = meeting_of(r.summary, r.trajectory)
    ts = r.summary.rendezvous.t_switch
    assert t_from == ts and ts > 0
    i = round(ts / 0.01)
    np.testing.assert_array_equal(xy, r.trajectory.p_e[i, :2])
    never = SimpleNamespace(plan=None, rendezvous=SimpleNamespace(t_switch=None))
    assert meeting_of(never, r.trajectory) == (None, None)


def test_the_floor_holds_the_whole_path():
    far = SimpleNamespace(base=np.array([[0.0, 0.0, 0.0], [6.5, -6.4, 0.0]]), p_e=np.zeros((2, 3)))
    assert floor_size(far) >= 7.5
    near = SimpleNamespace(base=np.zeros((2, 3)), p_e=np.zeros((2, 3)))
    assert floor_size(near) == 6.0


def test_the_met_rate_is_on_zero_to_one_whatever_the_sweep_found():
    from coordinator.sweep.grid import metric_norm

    all_met = [np.ones((2, 2)), np.ones((2, 2))]
    n = metric_norm("met (1 cm, 0.02 rad) rate", all_met, False)
    assert (n.vmin, n.vmax) == (0.0, 1.0)
    e = metric_norm("final xy error (mm)", [np.array([[0.1, 10.0]])], True)
    assert (e.vmin, e.vmax) == (0.1, 10.0)


def test_base_errors_puts_the_switch_in_its_legend_and_draws_the_heading_continuous(online):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from common.assembly.factory import arm_from_scenario
    from coordinator.figures.plots import _base_errors, _Run

    sc, r = online
    figs = []
    run = _Run(r.trajectory, r.summary, r.summary.rendezvous.t_switch, arm_from_scenario(sc),
               None, sc.online.b, None, sc)  # fmt: skip
    _base_errors(plt, lambda fig, name: figs.append(fig), run)
    labels = [t.get_text() for t in figs[0].axes[0].get_legend().get_texts()]
    assert any(lb.startswith("switch t =") for lb in labels), labels
    off = load_scenario("thesis-offline")
    ro = simulate(off, "offline")
    run = _Run(ro.trajectory, ro.summary, None, arm_from_scenario(off),
               np.asarray(ro.summary.base.goal), None, None, off)  # fmt: skip
    _base_errors(plt, lambda fig, name: figs.append(fig), run)
    y = figs[1].axes[1].lines[0].get_ydata()
    # one continuous curve: the base turns through ±π on its way (the wrapped error jumped
    # by 2π there, and the gaps left looked like two jumps); it ends in (−π, π]
    assert np.all(np.isfinite(y)) and np.abs(np.diff(y)).max() < 0.1
    assert abs(y[-1]) <= np.pi and np.nanmax(np.abs(y)) > np.pi  # it did turn through ±π
    plt.close("all")


def test_a_car_is_drawn_with_four_wheels_over_its_wheelbase():
    from common.sim.scene import Scene, gl_available  # noqa: F401

    sc = load_scenario("thesis-offline")
    car = Scene(sc, body="car").model
    drive = Scene(sc).model
    wheels = lambda m: sum(  # noqa: E731
        1 for g in range(m.ngeom)
        if m.geom_type[g] == 5 and m.geom_bodyid[g] == m.body("base").id  # cylinders on the body
    )  # fmt: skip
    assert wheels(car) == 4 and wheels(drive) == 0  # the drive's wheels are bodies of their own


def test_ctrl_c_while_the_figures_are_drawn_keeps_the_data_and_leaves_no_temporary(tmp_path):
    """SIGINT while the animation is encoded (its temporary file is there): exit 130, the
    run's data whole, and no ``.scene.gif.*.tmp`` or other temporary behind (the images'
    thread was a daemon the interpreter's exit ended mid-file)."""
    import signal
    import subprocess
    import sys

    from tests.test_distributed import wait_until

    pytest.importorskip("mujoco", reason="the scene's images need MuJoCo")
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "coordinator.cli", "simulate", "offline",
                          "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)  # fmt: skip
    try:

        def encoding() -> bool:  # the animation's temporary file is being written
            return p.poll() is not None or any(out.glob(".scene.gif.*.tmp"))

        assert wait_until(encoding, 120, step=0.005) and p.poll() is None, "no GIF was written"
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=120)
    finally:
        p.kill()
    assert p.returncode == 130 and "Traceback" not in err, err
    names = {x.name for x in out.iterdir()}
    assert not [n for n in names if n.endswith(".tmp")], names
    assert {"trajectory.npz", "summary.json", "run.mcap"} <= names
