"""What the figures say, checked where it is decided: the conditions in every title and
legend, when the scene shows a meeting point, the floor under the whole path."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from common.config.scenario import load_scenario
from common.io.output import conditions
from common.sim.simulate import simulate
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
