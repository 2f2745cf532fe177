"""Recordings (run.mcap read back with the mcap reader), saved runs read back (plot,
compare), and the sweep's per-run folders."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from collections import Counter

import numpy as np
import pytest

from coordinator.cli import main

mcap_reader = pytest.importorskip("mcap.reader", reason="the mcap reader (dev extra) reads back")
pytest.importorskip("mcap_protobuf.decoder", reason="mcap-protobuf-support decodes the schemas")

PER_TICK = ("/tf", "/arm/joint_states", "/base/pose", "/arm/end_effector", "/arm/command",
            "/arm/task_error", "/base/command", "/phase")  # fmt: skip


def _read(path):
    from mcap_protobuf.decoder import DecoderFactory

    factory, decoders = DecoderFactory(), {}
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f)
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        schemas = {c.topic: summary.schemas[c.schema_id] for c in channels.values()}
        counts = {
            c.topic: summary.statistics.channel_message_counts[c.id] for c in channels.values()
        }
        msgs = {t: [] for t in channels}
        for schema, channel, message in reader.iter_messages():
            if channel.message_encoding == "json":
                decoded = json.loads(message.data)
            else:
                if schema.id not in decoders:
                    decoders[schema.id] = factory.decoder_for(channel.message_encoding, schema)
                decoded = decoders[schema.id](message.data)
            msgs[channel.topic].append((message.log_time, decoded))
        attachments = [a.name for a in reader.iter_attachments()]
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    return schemas, counts, msgs, attachments, metadata


@pytest.fixture(scope="module")
def faulted_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("online")
    argv = ["simulate", "online", "--variant", "improved", "--mode", "decentralized",
            "--delay-ms", "50", "--drop", "0.2", "--no-plots", "--out", str(out), "--json"]  # fmt: skip
    assert main(argv) == 0
    return out


@pytest.fixture(scope="module")
def offline_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("offline")
    assert main(["simulate", "offline", "--no-plots", "--out", str(out), "--json"]) == 0
    return out


def _quat_rot(q) -> np.ndarray:
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def test_the_recording_has_every_channel_schema_and_tick(faulted_run):
    T = np.load(faulted_run / "trajectory.npz")
    schemas, counts, msgs, attachments, metadata = _read(faulted_run / "run.mcap")
    n = len(T["t"])
    for topic in PER_TICK:
        assert counts[topic] == n, topic
    assert schemas["/tf"].name == "foxglove.FrameTransforms"
    assert schemas["/arm/joint_states"].name == "foxglove.JointStates"
    assert schemas["/base/pose"].name == "foxglove.PoseInFrame"
    assert schemas["/scene"].name == "foxglove.SceneUpdate"
    assert schemas["/arm/command"].encoding == "jsonschema"
    assert counts["/robot_description"] == 1 and counts["/network"] == 1
    # timestamps: the run's clock
    assert [t for t, _ in msgs["/phase"]] == [round(t * 1e9) for t in T["t"]]
    assert "iiwa14.urdf" in attachments
    assert set(metadata) == {"scenario", "summary"}
    saved = json.loads((faulted_run / "summary.json").read_text())
    assert json.loads(metadata["summary"]["json"])["rendezvous"] == saved["rendezvous"]
    links = msgs["/network"][0][1]["links"]
    assert links == saved["network"]["links"]


def test_the_recorded_values_equal_the_trajectory(faulted_run):
    T = np.load(faulted_run / "trajectory.npz")
    _, _, msgs, _, _ = _read(faulted_run / "run.mcap")
    q = np.array([[j.position for j in m.joints] for _, m in msgs["/arm/joint_states"]])
    qd = np.array([[j.velocity for j in m.joints] for _, m in msgs["/arm/joint_states"]])
    assert np.array_equal(q, T["q"]) and np.array_equal(qd, T["qdot"])
    pose = msgs["/base/pose"]
    xy = np.array([[m.pose.position.x, m.pose.position.y] for _, m in pose])
    th = np.array([2 * math.atan2(m.pose.orientation.z, m.pose.orientation.w) for _, m in pose])
    assert np.array_equal(xy, T["base"][:, :2])
    assert np.allclose(np.angle(np.exp(1j * (th - T["base"][:, 2]))), 0, atol=1e-12)
    cmd = msgs["/arm/command"]
    assert np.array_equal([m["qdot"] for _, m in cmd], T["qdot"])
    assert np.array_equal([m["H"] for _, m in cmd], T["H"])
    base = msgs["/base/command"]
    assert np.array_equal([m["v"] for _, m in base], T["v"])
    assert np.array_equal([[m["wheel_left"], m["wheel_right"]] for _, m in base], T["wheels"])
    assert np.array_equal([m["phase"] for _, m in msgs["/phase"]], T["phase"])
    err = msgs["/arm/task_error"]
    assert np.array_equal([m["z"] for _, m in err], T["z_error"])
    switched = [m["switched"] for _, m in msgs["/phase"]]
    assert switched == list(T["phase"] == 2)


def test_the_frame_tree_composes_to_the_end_effector(faulted_run):
    """world → arm_mount → link … → end effector, composed from the recorded transforms
    alone, lands where the trajectory says the end effector is."""
    T = np.load(faulted_run / "trajectory.npz")
    _, _, msgs, _, _ = _read(faulted_run / "run.mcap")
    desc = msgs["/robot_description"][0][1]["data"]
    root = ET.fromstring(desc)
    links = {e.get("name") for e in root.iter("link")}
    assert "arm_mount" in links and "world" not in links
    for k in (0, len(T["t"]) // 2, len(T["t"]) - 1):
        tf = {tr.child_frame_id: tr for tr in msgs["/tf"][k][1].transforms}
        assert set(tf) >= links - {"arm_mount"} | {"arm_mount", "base_link"}
        frame, M = "iiwa_link_ee_kuka", np.eye(4)
        while frame != "world":
            tr = tf[frame]
            A = np.eye(4)
            A[:3, :3] = _quat_rot(tr.rotation)
            A[:3, 3] = [tr.translation.x, tr.translation.y, tr.translation.z]
            M = A @ M
            frame = tr.parent_frame_id
        assert np.allclose(M[:3, 3], T["p_e"][k], atol=1e-12)
        assert np.allclose(M[:3, 2], T["a_e"][k], atol=1e-12)


def test_the_scene_shows_the_base_and_the_meeting_point(offline_run):
    _, _, msgs, _, _ = _read(offline_run / "run.mcap")
    summary = json.loads((offline_run / "summary.json").read_text())
    entities = {e.id: e for _, m in msgs["/scene"] for e in m.entities}
    assert entities["base_body"].frame_id == "base_link" and entities["base_body"].cubes
    p = entities["meeting_point"].spheres[0].pose.position
    assert [p.x, p.y] == summary["plan"]["p_f"][:2]
    ee_path = entities["paths"].lines[0].points
    assert len(ee_path) > 100


def test_a_saved_run_reads_back_and_replots(offline_run, tmp_path, capsys):
    from common.assembly.saved import load_run
    from common.sim.summary import RunSummary

    saved = load_run(offline_run)
    d = json.loads((offline_run / "summary.json").read_text())
    assert RunSummary.from_dict(d).to_dict() == d
    assert saved.plan_history is not None and saved.plan_history.H.size > 100
    assert saved.scenario.to_dict()["task"]["z_f"] == saved.scenario.task.z_f
    assert main(["plot", str(offline_run), "--out", str(tmp_path)]) == 0
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    expected = [
        "arm_cartesian.png",
        "arm_errors.png",
        "base_errors.png",
        "plan.png",
        "top_view.png",
    ]
    assert set(expected) <= set(names)


def test_compare_overlays_runs_with_a_legend(offline_run, faulted_run, tmp_path, capsys):
    from common.assembly.saved import load_run

    assert main(["compare", str(offline_run), str(faulted_run), "--out", str(tmp_path)]) == 0
    assert (tmp_path / "compare.png").stat().st_size > 20_000
    out = capsys.readouterr().out
    # the legend says what each ran under: mode, the faults with their values
    assert load_run(faulted_run).label in out and "decentralized, 50 ms delay, 20% drop" in out
    assert "offline z-nullspace" in load_run(offline_run).label


def test_a_folder_that_is_not_a_run_is_one_line(tmp_path, capsys):
    (tmp_path / "summary.json").write_text("{")
    for argv in (["plot", str(tmp_path / "nope")], ["compare", str(tmp_path)],
                 ["replay", str(tmp_path)]):  # fmt: skip
        assert main(argv) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("rendezvous: error:"), err


def test_a_sweep_records_each_run_on_request(tmp_path, capsys):
    from common.assembly.saved import load_run

    argv = ["sweep", "--schemes", "online", "--modes", "decentralized", "--delays-ms", "0,100",
            "--drops", "0", "--estimators", "none", "--seeds", "0", "--record", "--no-plots",
            "--workers", "1", "--out", str(tmp_path), "--json"]  # fmt: skip
    assert main(argv) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert len(rows) == 2
    for row in rows:
        run = load_run(row["run_dir"])
        assert run.summary.metrics.final_xy_error == row["final_xy_error"]
        _, counts, _, _, _ = _read(f"{row['run_dir']}/run.mcap")
        assert counts["/arm/joint_states"] == run.summary.steps + 1


def test_message_counts_are_per_tick_not_per_sink(faulted_run):
    """One message per tick per channel (no channel doubled by a second sink)."""
    _, _, msgs, _, _ = _read(faulted_run / "run.mcap")
    per_time = Counter(t for t, _ in msgs["/tf"])
    assert max(per_time.values()) == 1


def test_the_whole_runs_transforms_at_once_equal_pinocchio_row_by_row():
    """ArmFrames.all_transforms (A · R(axis, q) · B per link, vectorized) against the
    per-row forward kinematics, on random configurations and on the thesis's mount."""
    import pinocchio as pin

    from common.assembly.factory import arm_from_scenario
    from common.config.scenario import load_scenario
    from common.io.recording import ArmFrames

    for mount in ("thesis-incline", "flat"):
        arm = arm_from_scenario(load_scenario("thesis-online", overrides=[f'arm.mount="{mount}"']))
        frames = ArmFrames(arm)
        Q = np.random.default_rng(7).uniform(arm.lower_full, arm.upper_full, (40, arm.nq))
        at_once = frames.all_transforms(Q)
        for i, q in enumerate(Q):
            for (a, b, xyz, R), (a2, b2, XYZ, QUAT) in zip(
                frames.transforms(q), at_once, strict=True
            ):
                assert (a, b) == (a2, b2)
                np.testing.assert_allclose(XYZ[i], xyz, atol=1e-12)
                x, y, z, w = QUAT[i]
                np.testing.assert_allclose(
                    pin.Quaternion(w, x, y, z).toRotationMatrix(), R, atol=1e-12
                )
