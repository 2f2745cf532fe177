"""The base's camera view without a camera: its outlier gate and its search, from
fixes and poses given by hand (no rendering)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.assembly.factory import camera_setup
from common.config.scenario import load_scenario
from common.perception.camera import Detection
from common.perception.camera_view import CameraEEView

CAMERA = ['network.mode="decentralized"', 'network.sensing="camera"']


def _view(*extra):
    sc = load_scenario("thesis-online", overrides=[*CAMERA, *extra])
    return CameraEEView(camera_setup(sc), sc.sim.dt), sc


def _fix(p, heading, tilt=math.pi / 4):
    a = np.array((math.sin(tilt) * math.cos(heading), math.sin(tilt) * math.sin(heading),
                  -math.cos(tilt)))  # fmt: skip
    return Detection("up", [1], np.asarray(p, float), a, np.asarray(p, float))


def _feed(view, fixes, t0=0.0, period=0.03, rng=0.6):
    """Offer ``fixes`` one frame apart from ``t0``; the time after the last is folded."""
    t = t0
    for det in fixes:
        view.offer(t, det, rng)
        t += period
        view.estimate(t + view.latency)
    return t


def test_a_flipped_fix_is_gated_out_and_the_track_holds():
    view, _ = _view()
    t = _feed(view, [_fix((0.3, 0.6, 0.5), 1.0)] * 20)
    before = view.estimate(t + view.latency)[0]
    t = _feed(view, [_fix((0.3, 0.6, 0.5), 1.0 + 0.84)], t)  # an IPPE flip, ≈ 48°
    after = view.estimate(t + view.latency)[0]
    assert view.counts["gated_out"] == 1 and view.counts["reinitialised"] == 0
    assert after.theta == pytest.approx(before.theta, abs=1e-3)
    # without the gate the same fix drags the heading
    ungated, _ = _view("camera.gate=0")
    t = _feed(ungated, [_fix((0.3, 0.6, 0.5), 1.0)] * 20)
    t = _feed(ungated, [_fix((0.3, 0.6, 0.5), 1.0 + 0.84)], t)
    assert abs(ungated.estimate(t + ungated.latency)[0].theta - before.theta) > 0.1


def test_the_gate_cannot_lock_onto_a_wrong_track():
    """The end effector really is elsewhere (the filter was wrong): after
    ``camera.gate_reinit`` rejections in a row the filter starts over on the fixes."""
    view, sc = _view()
    t = _feed(view, [_fix((0.3, 0.6, 0.5), 1.0)] * 20)
    moved = (0.36, 0.52, 0.5)  # 10 cm away, heading 0.3 rad off: far outside the gate
    t = _feed(view, [_fix(moved, 1.3)] * (sc.camera.gate_reinit + 5), t)
    est = view.estimate(t + view.latency)[0]
    assert view.counts["gated_out"] == sc.camera.gate_reinit
    assert view.counts["reinitialised"] == 1
    assert (est.px, est.py) == pytest.approx(moved[:2], abs=2e-3)
    assert est.theta == pytest.approx(1.3, abs=2e-3)


@pytest.mark.parametrize("heading", [-3.0, -1.0, 0.0, 2.0])
def test_the_search_turns_to_the_mount_and_closes_in(heading):
    view, _ = _view()
    mount = view.mount_xy
    pose = (mount[0] + 2.3, mount[1] - 2.3, heading)
    bearing = math.atan2(mount[1] - pose[1], mount[0] - pose[0])
    v, w = view.search(0.0, pose)  # sin(0) = 0: the scan's centre, the mount itself
    err = math.remainder(bearing - heading, 2 * math.pi)
    assert math.copysign(1.0, w) == math.copysign(1.0, err) and abs(w) <= view.search_rate
    assert v >= 0.0 and (v > 0.0) == (math.cos(err) > 0.0)
    facing = (pose[0], pose[1], bearing)
    assert view.search(0.0, facing) == pytest.approx((view.search_speed, 0.0))
    near = (mount[0] + 1.0, mount[1], math.pi)  # within the standoff: turns, stays
    assert view.search(0.0, near)[0] == 0.0
    # the scan: a quarter period on, the aim is search_sweep to the side
    assert view.search(1.0, facing)[1] == pytest.approx(
        min(view.search_rate, 2.0 * view.sweep), rel=1e-6
    )


def test_round_1s_search_stays_selectable():
    view, sc = _view('camera.search="rotate"')
    assert view.search(3.0, (2.0, -2.0, 0.5)) == (0.0, sc.camera.search_rate)


def test_a_camera_worker_that_cannot_start_says_why_in_one_line():
    """The worker process's set-up failing (here: a sensing mode it does not know) is
    the agent's one-line error, not a traceback or a hang."""
    from common.core.errors import RendezvousError
    from common.perception.camera_worker import CameraWorker

    view, sc = _view()
    with pytest.raises(RendezvousError, match=r"cameras could not start: .*no-such-mode"):
        CameraWorker(camera_setup(sc), "no-such-mode", sc.sim.dt, 100, view)
