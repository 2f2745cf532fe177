"""The base sees the arm: the detector on rendered images at known poses, the camera
run in one process and over real agent processes, and the network run unchanged."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from common.sim.scene import gl_available

pytest.importorskip("cv2", reason="the detector needs opencv-python-headless")
if not gl_available()[0]:
    pytest.skip(f"no offscreen OpenGL: {gl_available()[1]}", allow_module_level=True)

from common.assembly.factory import camera_setup
from common.config.scenario import load_scenario

CAMERA = ['network.mode="decentralized"', 'network.sensing="camera"']
START = "base.start=[2.6, 1.2, 3.0]"  # a start from which the cube is in view at once


@pytest.fixture(scope="module")
def rig():
    from common.assembly.run import simulate
    from common.perception.camera import CameraRig, camera_bodies
    from common.sim.scene import Scene

    sc = load_scenario("thesis-online")
    traj = simulate(sc, "online", variant="improved").trajectory
    scene = Scene(sc, cameras=camera_bodies(sc.camera))
    return scene, CameraRig(scene, sc.camera, sc.network.seed), traj


def _truth(rig, q):
    from common.arm.task import task_state
    from common.assembly.factory import arm_from_scenario

    ts = task_state(arm_from_scenario(load_scenario("thesis-online")), q)
    return ts.p, ts.ae


@pytest.mark.parametrize("tick", [900, 1500, 2999])
def test_near_the_detector_gives_the_end_effector_within_3_mm_and_1_degree(rig, tick):
    """At the meeting (the base under the end effector, 0.3–0.5 m from the cube) both
    cameras that see the cube give its pose within the stated tolerances."""
    scene, cams, T = rig
    p, a = _truth(rig, T.q[tick])
    scene.set_state(T.q[tick], T.base[tick])
    seen = 0
    for name in ("front", "up"):
        frame = cams.frame(name, tick, tick * 0.01, float(T.base[tick][2]))  # through the lens
        det = cams.detect(frame, name, T.base[tick])
        if det is None:
            continue
        seen += 1
        assert np.linalg.norm(det.p - p) <= 3e-3, (name, det.faces)
        assert math.degrees(math.acos(min(1.0, float(det.a @ a)))) <= 1.0, (name, det.faces)
    assert seen >= 1


@pytest.mark.parametrize("distance", [1.5, 2.5])
def test_from_far_the_faces_centre_is_within_the_cube(rig, distance):
    """The base facing the end effector from 1.5 and 2.5 m: the faces' centre (what the
    view takes from far) is within the cube's size of the end effector."""
    scene, cams, T = rig
    q = T.q[2999]
    p, _ = _truth(rig, q)
    for bearing in (0.0, 1.2, 2.4, 3.6, 4.8):
        x, y = p[0] + distance * math.cos(bearing), p[1] + distance * math.sin(bearing)
        pose = (x, y, math.atan2(p[1] - y, p[0] - x))
        scene.set_state(q, pose)
        det = cams.detect(cams.frame("front", 0, 0.0, float(pose[2])), "front", pose)
        if det is not None:
            assert np.linalg.norm(det.centres - p) <= 0.14, bearing
            return
    pytest.fail("the cube was seen from no bearing")


def test_a_camera_facing_away_sees_nothing(rig):
    scene, cams, T = rig
    q = T.q[2999]
    p, _ = _truth(rig, q)
    pose = (p[0] + 2.0, p[1], 0.0)  # the arm behind the base
    scene.set_state(q, pose)
    assert cams.detect(cams.frame("front", 0, 0.0, float(pose[2])), "front", pose) is None


# the tests of one run share one worker (xdist_group), or each worker would simulate it:
# the thesis online start, the kinematic plant (the physics plant's run is its own test)
@pytest.fixture(scope="module")
def camera_run():
    from common.assembly.run import simulate

    return simulate(load_scenario("thesis-online", overrides=CAMERA), "online", variant="improved")


@pytest.mark.xdist_group("camera_run")  # one worker computes the run once
def test_the_base_meets_from_the_camera_alone(camera_run):
    """Nothing from the arm over the network: within 1 cm and 0.02 rad (the goal)."""
    s = camera_run.summary
    m, cam = s.metrics, s.network["camera"]
    assert m.met and abs(m.final_xy_error) <= 0.01 and abs(m.final_heading_error) <= 0.02
    assert "ee_state" not in s.network["links"]  # nothing heard of the arm
    assert cam["frames"] == 1000 and 0.2 < cam["detection_rate"] <= 1.0
    assert cam["frames_without_detection"] == cam["frames"] - cam["detected"]
    assert cam["position_error_m"]["p50"] < 0.005
    assert len(s.camera_frames) == cam["frames"]


def test_camera_sensing_is_for_the_decentralized_online_scheme(capsys):
    from coordinator.cli import main

    assert main(["simulate", "online", "--sensing", "camera", "--no-plots"]) == 2
    assert "decentralized" in capsys.readouterr().err


@pytest.mark.xdist_group("camera_run")  # one worker computes the run once
def test_the_camera_run_writes_its_frames_and_figure(camera_run, tmp_path):
    from common.assembly.saved import load_run
    from coordinator.cli._common import write_outputs

    sc = load_scenario("thesis-online", overrides=CAMERA)
    write_outputs(tmp_path, sc, camera_run, plots=False)
    saved = load_run(tmp_path)
    assert saved.summary.camera_frames == camera_run.summary.camera_frames
    from coordinator.figures.compare import camera_figure

    assert camera_figure(saved.summary.camera_frames, tmp_path).stat().st_size > 20_000
    _assert_camera_channels(tmp_path / "run.mcap", sc)


@pytest.mark.xdist_group("camera_run")  # one worker computes the run once
def test_the_replay_draws_the_cameras_and_their_fix_beside_the_truth(camera_run, tmp_path):
    """``rendezvous replay`` of a camera run: each camera's frustum where the base carries
    it (the camera's pose from the base's pose and the mount, OpenCV's convention), and
    the view's fix of the end effector shown for 0.3 s after its frame beside the cube
    (the truth) — near, within millimetres of it."""
    from common.assembly.saved import load_run
    from common.perception.camera import CameraRig, camera_bodies
    from common.sim.scene import Scene
    from coordinator.cli._common import write_outputs
    from coordinator.views.replay import FIX_HOLD, ReplayFrames

    sc = load_scenario("thesis-online", overrides=CAMERA)
    write_outputs(tmp_path, sc, camera_run, plots=False)
    saved = load_run(tmp_path)
    frames = ReplayFrames(saved)
    assert set(frames.cameras) == {"front", "up"}
    rig = CameraRig(Scene(sc, cameras=camera_bodies(sc.camera)), sc.camera, sc.network.seed)
    T = saved.trajectory
    k = len(frames.rows) // 2
    for c, name in enumerate(frames.cameras):
        R, p = rig.camera_pose(name, T.base[frames.rows[k]])
        np.testing.assert_allclose(frames.cam_pos[k, c], p, atol=1e-9)
        w, x, y, z = frames.cam_wxyz[k, c]
        ahead = np.array((2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)))
        np.testing.assert_allclose(ahead, -R[:, 2], atol=1e-9)  # OpenCV's z: where it looks
    shown = np.isfinite(frames.fix).all(axis=1)
    assert 0.2 < shown.mean() < 1.0  # not before the first fix, nor in the gaps
    seen = [f for f in saved.summary.camera_frames if f[2]]
    assert all(f[7] is not None for f in seen)
    last = np.flatnonzero(shown)[-1]  # the end: near fixes, at the cube
    assert np.linalg.norm(frames.fix[last] - T.p_e[frames.rows[last]]) < 0.01
    t_first = min(f[0] for f in seen)
    assert not shown[frames.t < t_first].any() and shown[frames.t <= t_first + FIX_HOLD].any()


def _camera_messages(path) -> tuple[dict, list]:
    """run.mcap's camera channels: ``({topic: [decoded messages]}, [(camera, JPEG bytes)
    of every image in log-time order])``."""
    pytest.importorskip("mcap_protobuf.decoder", reason="mcap-protobuf-support decodes them")
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    factory, decoders, got, images = DecoderFactory(), {}, {}, []
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            if not channel.topic.startswith("/camera/"):
                continue
            if schema.id not in decoders:
                decoders[schema.id] = factory.decoder_for(channel.message_encoding, schema)
            msg = decoders[schema.id](message.data)
            got.setdefault(channel.topic, []).append(msg)
            if channel.topic.endswith("/image"):
                images.append((channel.topic.split("/")[2], bytes(msg.data)))
    return got, images


def _assert_camera_channels(path, sc):
    """run.mcap holds what the cameras delivered at camera.record_fps: JPEG frames of the
    camera's size, the calibration the detector used, and the markers it found."""
    import cv2

    from common.perception.camera import intrinsics

    got, _ = _camera_messages(path)
    images = got["/camera/up/image"] + got["/camera/front/image"]
    # 5 frames a second of 30 s, the cameras together
    assert abs(len(images) - sc.camera.record_fps * 30) <= 10, len(images)
    up = got["/camera/up/image"][-1]
    frame = cv2.imdecode(np.frombuffer(up.data, np.uint8), cv2.IMREAD_COLOR)
    assert frame.shape == (sc.camera.height, sc.camera.width, 3)
    assert up.format == "jpeg" and up.frame_id == "cam_up"
    cal = got["/camera/up/calibration"][-1]
    np.testing.assert_allclose(np.reshape(cal.K, (3, 3)), intrinsics(sc.camera, "up"))
    assert cal.distortion_model == "plumb_bob" and list(cal.D) == list(sc.camera.distortion)
    notes = got["/camera/up/annotations"]
    assert len(notes) == len(got["/camera/up/image"])
    marked = [n for n in notes if n.points]
    assert marked and all(len(p.points) == 4 for n in marked for p in n.points)
    assert all(t.text.startswith("id ") for n in marked for t in n.texts)
    tf = got["/camera/tf"][0].transforms
    assert {t.child_frame_id for t in tf} == {"cam_up", "cam_front"}


def test_over_agent_processes_the_base_agent_sees_as_in_one_process(tmp_path):
    """The camera lives in the base agent (rendering where the arm agent says its joints
    are); in lockstep the run equals the in-process one."""
    from common.assembly.run import simulate

    short = [*CAMERA, START, "sim.duration=4"]
    argv = [
        sys.executable,
        "-m",
        "coordinator.cli",
        "run",
        "online",
        "--variant",
        "improved",
        "--pair",
        f"cam{os.getpid()}",
        "--out",
        str(tmp_path),
        "--no-plots",
        "--json",
    ]
    for o in short:
        argv += ["--set", o]
    p = subprocess.run(argv, capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    ref = simulate(load_scenario("thesis-online", overrides=short), "online", variant="improved")
    got = np.load(tmp_path / "trajectory.npz")
    for key in ("q", "base", "v", "omega"):
        np.testing.assert_array_equal(got[key], getattr(ref.trajectory, key), err_msg=key)
    cam = summary["transport"]["agents"]["base"]["network"]["camera"]
    assert cam["frames"] == ref.summary.network["camera"]["frames"]
    assert cam["detected"] == ref.summary.network["camera"]["detected"]
    # the run folder holds what the simulate folder holds: the camera's report where
    # simulate puts it, and its frames beside the summary
    measured = {"frame_cost_ms"}  # this machine's time, not the run's
    assert {k: v for k, v in summary["network"]["camera"].items() if k not in measured} == {
        k: v for k, v in ref.summary.network["camera"].items() if k not in measured
    }
    assert "base:camera" not in summary["network"]["links"]
    assert (tmp_path / "camera_frames.csv").is_file() and "camera_frames" in summary["files"]
    # the coordinator's run.mcap has the base agent's camera frames, paged over the bus:
    # in lockstep the very JPEGs of the in-process run
    _, images = _camera_messages(tmp_path / "run.mcap")
    ref_shots = [(s["camera"], s["jpeg"]) for s in ref.summary.camera_shots]
    assert len(ref_shots) >= 15 and images == ref_shots


def _camera_worker(sc):
    from common.perception.camera_view import CameraEEView
    from common.perception.camera_worker import CameraWorker

    setup = camera_setup(sc)
    view = CameraEEView(setup, sc.sim.dt)
    return CameraWorker(setup, "camera", sc.sim.dt, 3000, view), view


def _settled(worker, timeout=120.0):
    end = time.monotonic() + timeout  # the stop guarantee only
    while not worker.idle():
        assert time.monotonic() < end, "the camera worker did not finish its frames"
        time.sleep(0.01)


def test_the_camera_worker_sees_what_the_tick_sees_and_keeps_only_the_newest_frame(rig):
    """The wall clock's camera process: a frame gives the fix and the frame record the
    in-tick sensor gives for the same state; frames submitted while it works are
    replaced by the newest (each submitted one is either processed or counted as
    dropped, and the last one is always processed)."""
    from common.perception.camera_view import CameraEEView, CameraSensor

    _, _, T = rig
    sc = load_scenario("thesis-online", overrides=CAMERA)
    worker, view = _camera_worker(sc)
    try:
        assert worker.due(0) and worker.due(3) and not worker.due(1)  # asked of the sensor
        tick = 2997
        q, pose = T.q[tick], T.base[tick]
        p, a = _truth(rig, q)
        worker.submit(tick, 29.97, q, pose, p, a)
        _settled(worker)
        ref_view = CameraEEView(camera_setup(sc), sc.sim.dt)
        ref = CameraSensor(camera_setup(sc), sc.sim.dt)
        ref.capture(tick, 29.97, q, pose, p, a, ref_view)
        assert worker.frames == ref.frames and worker.frames[0][2]  # the cube seen
        assert len(view.pending) == len(ref_view.pending) == 1
        np.testing.assert_array_equal(view.pending[0][1], ref_view.pending[0][1])
        for k in range(4):  # while the first is being processed, three more come
            worker.submit(k * 3, k * 0.03, q, pose, p, a)
        _settled(worker)
        assert len(worker.delays) + worker.frames_dropped == 5
        assert worker.frames[-1][0] == 0.09  # the newest was processed
        report = worker.report(view)
        assert report["frames"] == len(worker.frames) and report["fixes"] == 0
        assert report["frames_dropped"] == worker.frames_dropped
        assert report["fix_delay_ms"]["n"] == len(worker.delays)
    finally:
        worker.close()
    assert not worker._proc.is_alive()
    assert worker.report(view)["frames"] == len(worker.frames)  # kept after the end


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="no SCHED_FIFO on this OS")
def test_the_camera_worker_leaves_a_real_time_agent_at_normal_priority():
    """Started from a SCHED_FIFO control thread (``--realtime``), the camera process
    runs at SCHED_OTHER: a frame longer than a tick must not starve the machine."""
    sc = load_scenario("thesis-online", overrides=CAMERA)
    out = {}

    def control_thread():
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        except OSError as exc:
            out["refused"] = exc
            return
        out["parent"] = os.sched_getscheduler(0)
        out["worker"] = _camera_worker(sc)[0]

    t = threading.Thread(target=control_thread)
    t.start()
    t.join(180)
    if "refused" in out:
        pytest.skip(f"SCHED_FIFO refused here: {out['refused']}")
    worker = out["worker"]
    try:
        assert out["parent"] == os.SCHED_FIFO
        assert os.sched_getscheduler(worker._proc.pid) == os.SCHED_OTHER
    finally:
        worker.close()


# the compose worker: runs that keep real time, one at a time, never beside the image
# build (beside it the base lost 18 ticks, the arm 3: a loaded machine's, not the camera's)
@pytest.mark.xdist_group("compose")
@pytest.mark.timeout(700)
@pytest.mark.skipif(
    not hasattr(os, "geteuid") or os.geteuid() != 0,
    reason="the wall clock's control threads need SCHED_FIFO (root or CAP_SYS_NICE) here",
)
def test_under_the_wall_clock_the_frames_leave_the_control_thread_its_deadlines(tmp_path):
    """A 30 s wall-clock camera run over agent processes (``--realtime``): the frames
    (30–50 ms each here, more than a 10 ms tick) are rendered and detected in the base
    agent's camera process, so the camera costs the base's control loop no deadline. How many ticks each agent missed depends on
    the machine's load, so that is measured by ``rendezvous bench camera --wall`` (the arm
    agent, which films nothing, as the baseline); here what holds whatever the load: the run
    completes and meets on the latest estimates, no tick is lost from the recording, frames are dropped (never ticks), and
    every frame taken has its fix delay. Times in the camera's report count from the
    session's first tick."""
    argv = [sys.executable, "-m", "coordinator.cli", "run", "online", "--variant", "improved",
            "--mode", "decentralized", "--sensing", "camera", "--clock", "wall", "--realtime",
            "--pair", f"camwall{os.getpid()}", "--out", str(tmp_path), "--no-plots", "--json"]  # fmt: skip
    p = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert "failure" not in s and s["rendezvous"]["success"] is True, s.get("failure")
    r = s["rendezvous"]
    assert abs(r["xy_distance"]) <= 0.01 and abs(r["heading_error"]) <= 0.02, r
    for role, a in s["transport"]["agents"].items():
        assert a["ticks"] + a["dropped_late_ticks"] >= s["steps"] - 1, (role, a)
    T = np.load(tmp_path / "trajectory.npz")
    assert len(T["t"]) == s["steps"] + 1
    cam = s["network"]["camera"]
    due = 1000  # every 3rd tick of 3000
    assert cam["frames"] >= 1 and cam["frames"] + cam["frames_dropped"] <= due
    assert cam["fix_delay_ms"]["n"] == cam["frames"] and cam["fixes"] >= 1
    assert cam["first_fix_s"] is not None and 0.0 < cam["first_fix_s"] <= 30.0
    # the worker's frames recorded (≈ 5 a second of those taken; fewer on a loaded machine)
    _, images = _camera_messages(tmp_path / "run.mcap")
    assert len(images) >= 1 and {c for c, _ in images} <= {"front", "up"}


def _assert_the_search_finds_the_cube_early_and_they_meet(s):
    cam = s.network["camera"]
    assert cam["first_fix_s"] is not None and cam["first_fix_s"] <= 8.0, cam["first_fix_s"]
    assert s.metrics.met and abs(s.metrics.final_xy_error) <= 0.01
    assert abs(s.metrics.final_heading_error) <= 0.02
    assert s.rendezvous.t_switch is not None and s.rendezvous.t_switch <= 22.0
    assert cam["search_ticks"] < 800  # the search ended with the first fix


@pytest.mark.xdist_group("camera_run")  # one worker computes the run once
def test_from_the_thesis_start_the_search_finds_the_cube_early_and_they_meet(camera_run):
    """From the thesis's start the arm hides the cube while it lifts: the mount search
    (face where the arm stands, scan about it, close in) has the first fix by 8 s (round
    1's rotation in place: 19.5 s), and the robots meet."""
    _assert_the_search_finds_the_cube_early_and_they_meet(camera_run.summary)


def test_on_the_physics_plant_the_search_finds_the_cube_early_and_they_meet():
    """As above on the physics plant, where the late switch of round 1 left the turn
    unfinished at 30 s."""
    from common.assembly.run import simulate

    sc = load_scenario("thesis-online", overrides=[*CAMERA, 'sim.plant="mujoco"'])
    s = simulate(sc, "online", variant="improved").summary
    _assert_the_search_finds_the_cube_early_and_they_meet(s)


def test_the_camera_model_is_seeded_and_ideal_is_the_render_itself(rig):
    """The flaws: the same tick and seed give the same frame, another tick other noise;
    ``camera.ideal`` hands the render through untouched; a turning camera smears."""
    from common.perception.camera_model import CameraModel

    scene, cam_rig, traj = rig
    scene.set_state(traj.q[2999], traj.base[2999])
    img = cam_rig.render("up")
    sc = load_scenario("thesis-online")
    real = CameraModel(sc.camera, cam_rig.K, sc.network.seed)
    a, b = real.apply(img, "up", 7, 0.07, 0.0), real.apply(img, "up", 7, 0.07, 0.0)
    assert np.array_equal(a, b) and not np.array_equal(a, real.apply(img, "up", 8, 0.08, 0.0))
    noise = (
        a.astype(int)
        - CameraModel(sc.camera, cam_rig.K, sc.network.seed).apply(img, "up", 7, 0.07, 0.0)
    ).std()
    assert noise == 0.0  # a second model with the same seed: the same frame
    ideal = CameraModel(
        load_scenario("thesis-online", overrides=["camera.ideal=true"]).camera, cam_rig.K
    )
    assert ideal.apply(img, "up", 7, 0.07, 0.0) is img and not np.any(ideal.distortion())
    # 0.5 rad/s of yaw over the 8 ms exposure: f · ω · T px
    turning = CameraModel(sc.camera, cam_rig.K, sc.network.seed)
    turning.blur_px("front", 0.0, 0.0)
    f = cam_rig.K["front"][0, 0]
    assert turning.blur_px("front", 0.06, 0.03) == pytest.approx(f * 0.5 * 0.008)


@pytest.mark.parametrize("tick", [900, 2999])
def test_through_the_lens_the_detector_undistorts_with_its_calibration(rig, tick):
    """The distorted, noisy frame near the marker: the end effector within 3 mm and 1°
    of the truth with the calibration, and worse without it (the distortion is real)."""
    scene, cam_rig, traj = rig
    q, pose = traj.q[tick], traj.base[tick]
    scene.set_state(q, pose)
    frame = cam_rig.frame("up", tick, tick * 0.01, float(pose[2]))
    p, a = _truth(rig, q)
    det = cam_rig.detect(frame, "up", pose)
    assert det is not None
    assert np.linalg.norm(det.p - p) < 3e-3
    assert math.degrees(math.acos(min(1.0, float(det.a @ a)))) < 1.0
    calibrated = cam_rig.dist
    try:
        cam_rig.dist = np.zeros(5)  # the same frame, the calibration withheld
        blind = cam_rig.detect(frame, "up", pose)
    finally:
        cam_rig.dist = calibrated
    assert blind is None or np.linalg.norm(blind.p - p) > np.linalg.norm(det.p - p)
