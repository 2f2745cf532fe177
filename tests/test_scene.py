"""The MuJoCo scene: the same kinematics as Pinocchio, both robots drawn."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.assembly.factory import arm_from_scenario
from common.config.scenario import load_scenario
from common.sim.scene import Scene, gl_available

MOUNTS = ["thesis-incline", "flat", "{rpy = [0.3, -0.2, 1.1], xyz = [0.4, -0.1, 0.2]}"]


@pytest.fixture(scope="module", params=MOUNTS)
def scene_and_arm(request):
    sc = load_scenario("thesis-online", overrides=[f"arm.mount={request.param}"])
    return Scene(sc), arm_from_scenario(sc)


@settings(max_examples=60, deadline=None)
@given(u=st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
def test_the_end_effector_pose_equals_pinocchio(scene_and_arm, u):
    """Over random configurations within the joint limits and every kind of mount."""
    scene, arm = scene_and_arm
    q = arm.lower_full + np.asarray(u) * (arm.upper_full - arm.lower_full)
    scene.set_state(q, (1.0, -2.0, 0.4))
    p, R = scene.ee_pose()
    p_pin, R_pin, _ = arm.kinematics(q)
    np.testing.assert_allclose(p, p_pin, atol=1e-9)
    np.testing.assert_allclose(R, R_pin, atol=1e-9)


def test_the_base_stands_where_its_pose_says():
    sc = load_scenario("thesis-offline")
    scene = Scene(sc)
    scene.set_state(sc.arm.q0, (2.3, -2.3, 0.6))
    m, d = scene.model, scene.data
    left, right = (d.xpos[m.body(f"wheel_{s}").id] for s in ("left", "right"))
    np.testing.assert_allclose((left + right)[:2] / 2, (2.3, -2.3), atol=1e-12)
    axle = left - right
    assert np.isclose(np.linalg.norm(axle), sc.base.track)
    assert np.isclose(np.arctan2(axle[1], axle[0]) - np.pi / 2, 0.6)  # heading ⟂ the axle
    assert np.isclose(left[2], sc.base.wheel_radius)  # the wheels touch the floor


@pytest.mark.skipif(not gl_available()[0], reason=f"no offscreen OpenGL: {gl_available()[1]}")
def test_the_snapshots_show_both_robots(tmp_path):
    from PIL import Image

    from common.assembly.run import simulate
    from coordinator.figures.scene_images import write_scene_images

    sc = load_scenario("thesis-online")
    r = simulate(sc, "online", variant="improved")
    files = write_scene_images(tmp_path, sc, r.trajectory, r.summary)
    assert [f.rsplit("/", 1)[1] for f in files] == ["scene_start.png", "scene_end.png", "scene.gif"]
    for name in ("scene_start.png", "scene_end.png"):
        img = np.asarray(Image.open(tmp_path / name).convert("RGB")).astype(int)
        assert img.shape == (480, 640, 3)
        r_, g, b = img[..., 0], img[..., 1], img[..., 2]
        orange = (r_ > 180) & (g > 60) & (g < 150) & (b < 60)  # the arm's links
        blue = (b > 110) & (r_ < 80) & (g < 120)  # the base's chassis
        assert orange.sum() > 300 and blue.sum() > 300, (orange.sum(), blue.sum())
    gif = Image.open(tmp_path / "scene.gif")
    assert gif.n_frames == 48
