"""``rendezvous export RUN_DIR --rosbag2 OUT``: a run folder as a rosbag2 folder (MCAP
storage, ``metadata.yaml`` with each topic's type hash and offered QoS), ready for
``ros2 bag play``, rviz2 and Foxglove. Written with ``rosbags`` (pure Python: no ROS
install; it carries the standard definitions, ``tf2_msgs`` included).

One message per tick on each state topic, stamped (header and bag time) at the run's
clock, ``t`` seconds → ``start_ns + t·10⁹`` ns; topics resolved in ``ros2.namespace``:

======================================== ================================ =====================
topic                                    type                             what
======================================== ================================ =====================
``joint_states``                         sensor_msgs/msg/JointState       q and the applied q̇
``/tf``                                  tf2_msgs/msg/TFMessage           world → arm_mount →
                                                                          every link; world →
                                                                          base_link
``odom``                                 nav_msgs/msg/Odometry            the base's pose, the
                                                                          applied (v, ω)
``forward_velocity_controller/commands`` std_msgs/msg/Float64MultiArray   q̇ commanded
``cmd_vel``                              geometry_msgs/msg/Twist          (v, ω) commanded
``robot_description``                    std_msgs/msg/String              the URDF, once
                                                                          (transient local)
======================================== ================================ =====================

The folder is written beside ``OUT`` under a temporary name and renamed into place when
complete: an interrupted export leaves no half bag.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np

from common.core.errors import RendezvousError
from common.ros2 import messages as m
from common.ros2 import require_rosbags
from common.ros2.bridge import arm_transforms

__all__ = ["export_rosbag2", "ros2_topics"]


def _qos(latched: bool):
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    never = QosTime(sec=2147483647, nsec=4294967295)  # rmw's "infinite" duration
    return Qos(
        QosHistory.KEEP_LAST,
        1 if latched else 10,
        QosReliability.RELIABLE,
        QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
        never,
        never,
        QosLiveliness.AUTOMATIC,
        never,
        False,
    )


def ros2_topics(sc) -> dict:
    """The exported topics of scenario ``sc``: key → (resolved name, type)."""
    from common.ros2.settings import Ros2Settings, resolve

    s = Ros2Settings.from_scenario(sc)
    return {
        "joint_states": (s.joint_states, "sensor_msgs/msg/JointState"),
        "tf": ("/tf", "tf2_msgs/msg/TFMessage"),
        "odom": (s.odom, "nav_msgs/msg/Odometry"),
        "arm_command": (s.arm_command, "std_msgs/msg/Float64MultiArray"),
        "cmd_vel": (s.cmd_vel, m.twist_type(False)),
        "robot_description": (resolve(s.namespace, "robot_description"), "std_msgs/msg/String"),
    }


def export_rosbag2(saved, arm, out: Path, start_ns: int = 0, progress=None) -> dict:
    """Write a run read back from its folder as rosbag2 folder ``out``.

    Args:
        saved: the run (:func:`common.assembly.saved.load_run`).
        arm: its arm (:class:`~common.arm.model.ArmModel`).
        out: the rosbag2 folder to create (must not exist).
        start_ns: the stamp of the run's ``t = 0`` (ns since the epoch).
        progress: ``progress(done, total)`` now and then.

    Returns:
        What was written: ``path``, ``ticks``, ``topics`` (name → type, count).

    Raises:
        RendezvousError: an unreadable run, an existing ``out``, a write that failed.
    """
    require_rosbags()
    from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

    from common.io.recording import ArmFrames
    from common.ros2.settings import Ros2Settings

    out = Path(out)
    if out.exists():
        raise RendezvousError(f"{out} exists: the rosbag2 folder is made new (remove it first)")
    if not out.parent.is_dir():
        raise RendezvousError(f"{out.parent}: no such folder")
    T, sc = saved.trajectory, saved.scenario
    frames = ArmFrames(arm)
    s = Ros2Settings.from_scenario(sc)
    types = m.rosbags_types()
    store = types.store
    topics = ros2_topics(sc)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    bag = tmp / out.name  # the storage file is named after the folder
    counts = dict.fromkeys(topics, 0)
    try:
        with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            conns = {}
            for key, (name, kind) in topics.items():
                qos = [_qos(latched=key == "robot_description")]
                conns[key] = writer.add_connection(name, kind, typestore=store,
                                                   offered_qos_profiles=qos)  # fmt: skip

            def write(key: str, ns: int, msg) -> None:
                data = store.serialize_cdr(msg, topics[key][1])
                writer.write(conns[key], ns, bytes(data))
                counts[key] += 1

            write("robot_description", start_ns, m.string(types, frames.urdf))
            n = len(T.t)
            arm_tf = frames.all_transforms(T.q)  # the whole run's at once
            for i in range(n):
                tf = [(a, b, xyz[i], quat[i]) for a, b, xyz, quat in arm_tf]
                _tick(write, types, frames, s, T, i, start_ns + round(float(T.t[i]) * 1e9), tf)
                if progress is not None and (i % 200 == 0 or i == n - 1):
                    progress(i + 1, n)
        shutil.move(str(bag), str(out))
    except (OSError, WriterError) as exc:
        raise RendezvousError(f"cannot write {out}: {exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {
        "path": str(out),
        "ticks": len(T.t),
        "topics": {topics[k][0]: {"type": topics[k][1], "count": c} for k, c in counts.items()},
    }


def _tick(write, types, frames, s, T, i: int, ns: int, arm_tf) -> None:
    """Every topic's message of tick ``i`` (``arm_tf``: the arm's transforms of the tick)."""
    q = np.asarray(T.q[i], float)
    write("joint_states", ns, m.joint_state(types, ns, frames.joint_names, q, T.qdot_applied[i]))
    tf = arm_transforms(types, frames, ns, q, T.base[i], s.world_frame, s.base_frame, arm_tf)
    write("tf", ns, m.tf_message(types, tf))
    write("odom", ns, m.odometry(types, ns, s.world_frame, s.base_frame, T.base[i],
                                 float(T.v_applied[i]), float(T.omega_applied[i]),
                                 float(T.vy_applied[i])))  # fmt: skip
    write("arm_command", ns, m.float64_array(types, T.qdot[i]))
    write("cmd_vel", ns, m.twist(types, float(T.v[i]), float(T.omega[i]), float(T.vy[i])))
