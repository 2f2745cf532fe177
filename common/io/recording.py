"""A run in Foxglove's well-known schemas: the channels of ``run.mcap`` and of the live
WebSocket view, written through ``foxglove-sdk`` — one API for both sinks (a Foxglove
``Context`` bound to an MCAP writer or to a WebSocket server), with the schemas Foxglove's
3D panel and plots read natively.

Channels (timestamps: the run's clock, ``t`` seconds → ``t·10⁹`` ns):

============================ =================== =============================================
topic                        schema              what
============================ =================== =============================================
``/robot_description``       JSON ``{data}``     the arm's URDF (root link renamed ``arm_mount``)
``/tf``                      FrameTransforms     world → arm_mount → each link; world → base_link
``/arm/joint_states``        JointStates         every URDF joint's position and velocity
``/arm/end_effector``        JSON                position and approach axis in the world
``/arm/command``             JSON                q̇ (every joint; frozen ones 0) and H
``/arm/task_error``          JSON                z and φ errors
``/base/pose``               PoseInFrame         the base's pose in the world
``/base/command``            JSON                the body twist (v, vy, ω), the model's own
                                                 command by name, wheel speeds
``/phase``                   JSON                the scheme's phase and the switch
``/scene``                   SceneUpdate         base body, meeting point, paths
``/network``                 JSON                per link counts of a faulted run (at the end)
============================ =================== =============================================
"""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import NamedTuple

import numpy as np

__all__ = [
    "ARM_ROOT",
    "ArmFrames",
    "Row",
    "RunLog",
    "meeting_point",
    "robot_description",
    "row",
    "write_mcap",
]

ARM_ROOT = "arm_mount"  # the URDF's root link as published: world → arm_mount is the mount
WORLD, BASE = "world", "base_link"


class Row(NamedTuple):
    """One tick of a run as published: the trajectory's row (see
    :class:`~common.sim.recorder.Trajectory` for the fields)."""

    t: float
    q: np.ndarray
    qdot: np.ndarray
    p_e: np.ndarray
    a_e: np.ndarray
    H: float
    base: np.ndarray
    v: float
    vy: float
    omega: float
    u: np.ndarray
    wheels: np.ndarray
    z_error: float
    phi_error: float
    phase: int


def row(T, i: int) -> Row:
    """Row ``i`` of trajectory ``T``."""
    return Row(*(getattr(T, f)[i] for f in Row._fields))


def _json_schema(props: dict) -> dict:
    return {"type": "object", "properties": props}


_NUM = {"type": "number"}
_VEC = {"type": "array", "items": _NUM}
# the body twist, the wheels, and the model's own command by name (BaseModel.command)
_BASE_COMMAND = dict.fromkeys(("v", "vy", "omega", "wheel_left", "wheel_right"), _NUM)
_BASE_COMMAND["command"] = {"type": "object"}
SCHEMAS = {  # topic: (schema name, JSON schema)
    "/robot_description": ("std_msgs/String", _json_schema({"data": {"type": "string"}})),
    "/arm/end_effector": (
        "rendezvous.EndEffector",
        _json_schema({"position": _VEC, "approach": _VEC}),
    ),
    "/arm/command": ("rendezvous.ArmCommand", _json_schema({"qdot": _VEC, "H": _NUM})),
    "/arm/task_error": ("rendezvous.TaskError", _json_schema({"z": _NUM, "phi": _NUM})),
    "/base/command": ("rendezvous.BaseCommand", _json_schema(_BASE_COMMAND)),
    "/phase": (
        "rendezvous.Phase",
        _json_schema({"phase": {"type": "integer"}, "switched": {"type": "boolean"}}),
    ),
    "/network": ("rendezvous.NetworkLinks", _json_schema({"links": {"type": "object"}})),
}


def robot_description(urdf_path: Path) -> tuple[str, list[tuple[str, str, str]]]:
    """The URDF as published (its root link renamed :data:`ARM_ROOT`, so the frame tree
    has one ``world``) and its joints as (name, parent link, child link)."""
    text = Path(urdf_path).read_text()
    root = ET.fromstring(text)
    links = {e.get("name") for e in root.iter("link")}
    children = {e.find("child").get("link") for e in root.iter("joint")}
    roots = sorted(links - children)
    if len(roots) != 1:
        raise ValueError(f"{urdf_path}: a URDF tree has one root link, found {roots}")
    old = roots[0]
    text = re.sub(rf'(link\s*=\s*|name\s*=\s*)"{re.escape(old)}"', rf'\1"{ARM_ROOT}"', text)
    joints = []
    for e in root.iter("joint"):
        parent, child = e.find("parent").get("link"), e.find("child").get("link")
        joints.append((e.get("name"), ARM_ROOT if parent == old else parent, child))
    return text, joints


def quat_xyzw(R: np.ndarray) -> tuple[float, float, float, float]:
    """A rotation matrix's unit quaternion (x, y, z, w)."""
    import pinocchio as pin

    q = pin.Quaternion(np.asarray(R, float))
    q.normalize()
    return float(q.x), float(q.y), float(q.z), float(q.w)


class ArmFrames:
    """Every URDF link's transform from its parent link, from the arm model's
    kinematics (the model the controllers use: the mount is applied in it)."""

    def __init__(self, arm):
        import pinocchio as pin

        self.pin, self.arm = pin, arm
        self.urdf, joints = robot_description(arm.urdf_path)
        model = arm.model
        self.joint_names = arm.joint_names

        def fid(link):
            return model.getFrameId(link if link != ARM_ROOT else _root_frame(model))

        self.edges = [(parent, child, fid(parent), fid(child)) for _, parent, child in joints]
        self.root_id = fid(ARM_ROOT)

    def transforms(self, q) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
        """(parent, child, translation, rotation) of world → arm_mount and of every
        URDF joint at full configuration ``q``."""
        pin, model, data = self.pin, self.arm.model, self.arm.data
        pin.framesForwardKinematics(model, data, np.asarray(q, float))
        M0 = data.oMf[self.root_id]
        out = [(WORLD, ARM_ROOT, M0.translation.copy(), M0.rotation.copy())]
        for parent, child, pid, cid in self.edges:
            rel = data.oMf[pid].actInv(data.oMf[cid])
            out.append((parent, child, rel.translation.copy(), rel.rotation.copy()))
        return out

    def all_transforms(self, Q) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
        """:meth:`transforms` of every row of ``Q`` (full configurations) at once:
        (parent, child, translations ``(N, 3)``, unit quaternions ``(N, 4)`` as x, y, z, w).
        A link on a revolute joint about x, y or z is ``A · R(axis, q) · B`` with constant
        ``A`` and ``B``, so the whole run is a few array operations; another joint type
        falls back to :meth:`transforms` row by row."""
        pin, model = self.pin, self.arm.model
        Q = np.asarray(Q, float)
        n = len(Q)
        axes = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}
        frames = model.frames
        supported = all(
            frames[cid].parentJoint == frames[pid].parentJoint
            or (model.joints[frames[cid].parentJoint].shortname() in axes
                and model.parents[frames[cid].parentJoint] == frames[pid].parentJoint)
            for _, _, pid, cid in self.edges
        )  # fmt: skip
        if not supported or n == 0:
            rows = [self.transforms(q) for q in Q]
            return [
                (a, b, np.array([r[k][2] for r in rows]).reshape(n, 3),
                 np.array([quat_xyzw(r[k][3]) for r in rows]).reshape(n, 4))
                for k, (a, b, _, _) in enumerate(self.transforms(self.arm.q0))
            ]  # fmt: skip
        pin.framesForwardKinematics(model, self.arm.data, self.arm.q0)
        M0 = self.arm.data.oMf[self.root_id]
        out = [(WORLD, ARM_ROOT, np.tile(M0.translation, (n, 1)),
                np.tile(quat_xyzw(M0.rotation), (n, 1)))]  # fmt: skip
        for parent, child, pid, cid in self.edges:
            fp, fc = frames[pid], frames[cid]
            if fc.parentJoint == fp.parentJoint:  # a fixed joint: one constant transform
                rel = fp.placement.actInv(fc.placement)
                out.append((parent, child, np.tile(rel.translation, (n, 1)),
                            np.tile(quat_xyzw(rel.rotation), (n, 1))))  # fmt: skip
                continue
            j = fc.parentJoint
            A = fp.placement.actInv(model.jointPlacements[j])
            B = fc.placement
            axis = np.zeros(3)
            axis[axes[model.joints[j].shortname()]] = 1.0
            half = Q[:, model.idx_qs[j]] / 2.0
            qr = np.zeros((n, 4))
            qr[:, :3], qr[:, 3] = axis * np.sin(half)[:, None], np.cos(half)
            qa = np.tile(quat_xyzw(A.rotation), (n, 1))
            qb = np.tile(quat_xyzw(B.rotation), (n, 1))
            quat = _quat_mul(_quat_mul(qa, qr), qb)
            # translation: A.t + A.R · R(axis, q) · B.t (Rodrigues for the rotation by q)
            bt = B.translation
            c, s2 = np.cos(2 * half)[:, None], np.sin(2 * half)[:, None]
            rb = bt * c + np.cross(axis, bt) * s2 + axis * (axis @ bt) * (1 - c)
            out.append((parent, child, A.translation + rb @ A.rotation.T, quat))
        return out


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise Hamilton products of quaternions stored x, y, z, w."""
    ax, ay, az, aw = a.T
    bx, by, bz, bw = b.T
    return np.stack([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ], axis=1)  # fmt: skip


def _root_frame(model) -> str:
    """The name of the URDF's root link's frame in a Pinocchio model (its first BODY
    frame on the universe joint)."""
    for f in model.frames:
        if f.parentJoint == 0 and str(f.type).endswith("BODY"):
            return f.name
    raise ValueError("the arm model has no root link frame")


class RunLog:
    """The channels of one run in one Foxglove context (an MCAP file's or a live
    server's); :meth:`static` once, :meth:`tick` per recorded row, :meth:`network` at
    the end."""

    def __init__(self, context, arm, sc, model: str | None = None):
        """``model``: the base model's name (None: the scenario's ``base.model``), whose
        command's components ``/base/command`` names."""
        import foxglove
        from foxglove import channels as ch
        from foxglove import messages

        from common.sim.scene import CHASSIS

        self.m = messages
        self.frames = ArmFrames(arm)
        self.arm, self.sc = arm, sc
        self.chassis = CHASSIS
        kw = {"context": context}
        self.tf = ch.FrameTransformsChannel("/tf", **kw)
        self.joints = ch.JointStatesChannel("/arm/joint_states", **kw)
        self.pose = ch.PoseInFrameChannel("/base/pose", **kw)
        self.scene = ch.SceneUpdateChannel("/scene", **kw)
        self.json = {
            topic: foxglove.Channel(
                topic,
                schema=foxglove.Schema(
                    name=name, encoding="jsonschema", data=json.dumps(schema).encode()
                ),
                message_encoding="json",
                **kw,
            )
            for topic, (name, schema) in SCHEMAS.items()
        }
        self.radius, self.track = float(sc.base.wheel_radius), float(sc.base.track)
        from common.base import base_model

        self.command_names = base_model(model or sc.base.model).command

    # ----------------------------------------------------------------- helpers
    def _stamp(self, t: float):
        sec = math.floor(t)
        return self.m.Timestamp(sec=int(sec), nsec=round((t - sec) * 1e9))

    def _vec(self, p):
        return self.m.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2]))

    def _pose(self, p, xyzw=(0.0, 0.0, 0.0, 1.0)):
        x, y, z, w = xyzw
        return self.m.Pose(position=self._vec(p), orientation=self.m.Quaternion(x=x, y=y, z=z, w=w))

    def _color(self, r, g, b, a=1.0):
        return self.m.Color(r=r, g=g, b=b, a=a)

    # ------------------------------------------------------------------ static
    def static(self, t: float = 0.0) -> None:
        """The robot description, the base's body (an entity locked to its frame) and
        the scenario's obstacles."""
        ns = _ns(t)
        self.json["/robot_description"].log({"data": self.frames.urdf}, log_time=ns)
        m = self.m
        hx, hy, hz = self.chassis
        r = self.radius
        wheel_rot = quat_xyzw(np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float))
        body = m.SceneEntity(
            timestamp=self._stamp(t),
            frame_id=BASE,
            id="base_body",
            frame_locked=True,
            cubes=[
                m.CubePrimitive(
                    pose=self._pose((-0.08, 0.0, r + 0.02 + hz)),
                    size=self._vec((2 * hx, 2 * hy, 2 * hz)),
                    color=self._color(0.15, 0.35, 0.75),
                )
            ],
            cylinders=[
                m.CylinderPrimitive(
                    pose=self._pose((0.0, side * self.track / 2, r), wheel_rot),
                    size=self._vec((2 * r, 2 * r, 0.03)),
                    bottom_scale=1.0,
                    top_scale=1.0,
                    color=self._color(0.1, 0.1, 0.1),
                )
                for side in (1, -1)
            ],
        )
        from common.io.obstacle_entities import obstacle_entities

        obstacles = obstacle_entities(m, self.sc.get("obstacles"), self._stamp(t))
        self.scene.log(m.SceneUpdate(entities=[body, *obstacles]), log_time=ns)

    def paths(self, t: float, p_e: np.ndarray, base: np.ndarray, meeting=None) -> None:
        """The end effector's and the base's paths so far (thinned to ≤ 600 points)
        and, once known, the meeting point."""
        m = self.m
        step = max(1, len(p_e) // 600)
        pt = m.Point3
        ee = [pt(x=float(x), y=float(y), z=float(z)) for x, y, z in p_e[::step]]
        bp = [pt(x=float(x), y=float(y), z=0.004) for x, y, _ in base[::step]]
        strip = m.LinePrimitiveLineType.LineStrip
        lines = [
            m.LinePrimitive(
                type=strip,
                pose=self._pose((0, 0, 0)),
                thickness=0.008,
                scale_invariant=False,
                points=pts,
                color=self._color(*rgb),
            )
            for pts, rgb in ((ee, (1.0, 0.45, 0.05)), (bp, (0.15, 0.35, 0.75)))
            if len(pts) > 1
        ]
        entities = [
            m.SceneEntity(timestamp=self._stamp(t), frame_id=WORLD, id="paths", lines=lines)
        ]
        if meeting is not None:
            spheres = [
                m.SpherePrimitive(
                    pose=self._pose((meeting[0], meeting[1], 0.0)),
                    size=self._vec((0.12, 0.12, 0.004)),
                    color=self._color(0.85, 0.1, 0.1, 0.8),
                )
            ]
            entities.append(
                m.SceneEntity(
                    timestamp=self._stamp(t), frame_id=WORLD, id="meeting_point", spheres=spheres
                )
            )
        self.scene.log(m.SceneUpdate(entities=entities), log_time=_ns(t))

    # -------------------------------------------------------------------- ticks
    def tick(self, r: Row, switched: bool = False, transforms=None) -> None:
        """One row on every per-tick channel (``transforms``: the arm's, as (parent, child,
        translation, quaternion x y z w), when computed for the whole run beforehand)."""
        m, t = self.m, float(r.t)
        ns, stamp = _ns(t), self._stamp(t)
        q = np.asarray(r.q, float)
        if transforms is None:
            transforms = [(a, b, p, quat_xyzw(R)) for a, b, p, R in self.frames.transforms(q)]
        tfs = [
            m.FrameTransform(
                timestamp=stamp,
                parent_frame_id=a,
                child_frame_id=b,
                translation=self._vec(p),
                rotation=m.Quaternion(x=float(x), y=float(y), z=float(z), w=float(w)),
            )
            for a, b, p, (x, y, z, w) in transforms
        ]
        x, y, th = (float(v) for v in r.base)
        base_rot = m.Quaternion(x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2))
        tfs.append(
            m.FrameTransform(
                timestamp=stamp,
                parent_frame_id=WORLD,
                child_frame_id=BASE,
                translation=self._vec((x, y, 0.0)),
                rotation=base_rot,
            )
        )
        self.tf.log(m.FrameTransforms(transforms=tfs), log_time=ns)
        qd = np.asarray(r.qdot, float)
        self.joints.log(
            m.JointStates(
                timestamp=stamp,
                joints=[
                    m.JointState(name=n, position=float(a), velocity=float(b))
                    for n, a, b in zip(self.frames.joint_names, q, qd, strict=True)
                ],
            ),
            log_time=ns,
        )
        self.pose.log(
            m.PoseInFrame(
                timestamp=stamp,
                frame_id=WORLD,
                pose=m.Pose(position=self._vec((x, y, 0.0)), orientation=base_rot),
            ),
            log_time=ns,
        )
        J = self.json
        J["/arm/end_effector"].log(
            {"position": np.asarray(r.p_e).tolist(), "approach": np.asarray(r.a_e).tolist()},
            log_time=ns,
        )
        J["/arm/command"].log({"qdot": qd.tolist(), "H": float(r.H)}, log_time=ns)
        J["/arm/task_error"].log({"z": float(r.z_error), "phi": float(r.phi_error)}, log_time=ns)
        J["/base/command"].log(
            {
                "v": float(r.v),
                "vy": float(r.vy),
                "omega": float(r.omega),
                "command": dict(zip(self.command_names, map(float, r.u), strict=False)),
                "wheel_left": float(r.wheels[0]),
                "wheel_right": float(r.wheels[1]),
            },
            log_time=ns,
        )
        J["/phase"].log({"phase": int(r.phase), "switched": bool(switched)}, log_time=ns)

    def network(self, t: float, links: dict) -> None:
        """The per-link counts of a faulted run (the summary's ``network.links``)."""
        self.json["/network"].log({"links": links}, log_time=_ns(t))


def _ns(t: float) -> int:
    return round(float(t) * 1e9)


def meeting_point(summary, traj) -> np.ndarray | None:
    """Where the robots meet on the floor: the planned point (offline), the agreed
    point or the end effector at the switch (online), else None."""
    if summary.plan is not None:
        return np.asarray(summary.plan["p_f"][:2], float)
    ts = summary.rendezvous.t_switch
    if ts is None:
        return None
    i = min(int(np.searchsorted(traj.t, ts - 1e-9)), len(traj) - 1)
    return traj.p_e[i, :2]


def write_mcap(path: Path, traj, summary, sc, arm) -> None:
    """``run.mcap``: every row of ``traj`` on every channel, the static scene at the
    start, the paths and the meeting point at the switch (or the start, offline), the
    network counts at the end; the URDF as an attachment and the scenario as metadata."""
    import foxglove

    ctx = foxglove.Context()
    writer = foxglove.open_mcap(path, allow_overwrite=True, context=ctx)
    try:
        log = RunLog(ctx, arm, sc, summary.base_model)
        t0, t_end = float(traj.t[0]), float(traj.t[-1])
        log.static(t0)
        meet = meeting_point(summary, traj)
        ts = summary.rendezvous.t_switch
        k_switch = None if ts is None else int(np.searchsorted(traj.t, ts - 1e-9))
        log.paths(t0, traj.p_e, traj.base, meet if summary.plan is not None else None)
        arm_tf = log.frames.all_transforms(traj.q)  # the whole run's at once
        for i in range(len(traj)):
            tf = [(a, b, xyz[i], quat[i]) for a, b, xyz, quat in arm_tf]
            log.tick(row(traj, i), switched=k_switch is not None and i >= k_switch, transforms=tf)
            if i == k_switch and summary.plan is None:
                log.paths(float(traj.t[i]), traj.p_e, traj.base, meet)
        if summary.network is not None and summary.network.get("links"):
            log.network(t_end, summary.network["links"])
        if getattr(summary, "camera_shots", None):  # what the base's cameras delivered
            from common.io.camera_record import log_shots

            log_shots(log, ctx, summary.camera_shots, sc, t0, BASE)
        writer.attach(
            log_time=0,
            create_time=0,
            name="iiwa14.urdf",
            media_type="application/xml",
            data=log.frames.urdf.encode(),
        )
        writer.write_metadata("scenario", {"source": sc.source, "data": json.dumps(sc.to_dict())})
        writer.write_metadata("summary", {"json": json.dumps(summary.to_dict())})
    finally:
        writer.close()
