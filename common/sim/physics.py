"""The physics plant (``sim.plant = "mujoco"``): each robot in its own MuJoCo model of
the scene (:mod:`common.sim.scene`), behind the same plant interface as the kinematic one,
so the controllers are unchanged — they see q and the base pose, now from physics.

- :class:`MujocoArm`: the iiwa 14 with its links' masses, joint damping and armature,
  gravity compensated (as the robot's own controller does), each joint driven by a
  velocity servo ``τ = kv (q̇_cmd − q̇)`` within the URDF's torque limits, stepped at
  1 kHz inside each control period. A velocity servo, not PD + gravity compensation on
  positions: the schemes command joint velocities, and the iiwa's FRI accepts them. The
  joints a scheme leaves frozen (not active) are held where they start by a position
  servo ``τ = kp (q0 − q) − kv q̇``, as a robot holds a locked joint: under a velocity
  servo the motion of the others let them drift (joint 5 by 1.1 mrad), and nothing
  brought them back.
- :class:`MujocoBase`: the differential drive, wheel speeds ``(ωR, ωL)`` from ``(v, ω)``
  (3.8) through velocity actuators on the wheels within their torque limit; the pose is
  read from the simulation (wheel slip and all), its heading unwrapped.
"""

from __future__ import annotations

import math

import numpy as np

from common.base.kinematics import diff_drive_wheels
from common.sim.plant import ArmLimits, BaseLimits

__all__ = ["MujocoArm", "MujocoBase"]

TIMESTEP = 0.001  # s: the physics step, 10 per control period of 10 ms
ARM_KV = 150.0  # N·m·s/rad: velocity servo gain
ARM_KP = 3000.0  # N·m/rad: the frozen joints' position servo (kv as above)
ARM_DAMPING = 0.5  # N·m·s/rad
ARM_ARMATURE = 0.1  # kg·m²: reflected rotor inertia
WHEEL_KV = 8.0  # N·m·s/rad
WHEEL_TORQUE = 10.0  # N·m


def _options(spec) -> None:
    import mujoco

    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def _velocity_servo(spec, joint: str, kv: float, limit: float, kp: float = 0.0) -> None:
    """A velocity servo on ``joint`` within ``±limit`` (N·m); with ``kp > 0`` a position
    servo of that stiffness and damping ``kv`` instead (its control: the position)."""
    import mujoco

    act = spec.add_actuator(name=joint, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    if kp > 0.0:
        act.set_to_position(kp=kp, kv=kv)
    else:
        act.set_to_velocity(kv=kv)
    act.forcelimited = True
    act.forcerange = [-limit, limit]


class MujocoArm:
    """The arm's physics plant (``ArmPlant``)."""

    def __init__(self, sc, arm, safety: ArmLimits | None = None):
        import mujoco

        from common.arm.model import mount_of
        from common.sim.mjmath import quat_of
        from common.sim.scene import arm_spec

        self.mj = mujoco
        spec = mujoco.MjSpec()
        _options(spec)
        mount = mount_of(sc.get("arm.mount"))
        frame = spec.worldbody.add_frame(pos=mount.translation, quat=quat_of(mount.rotation))
        frame.attach_body(arm_spec(sc).worldbody.first_body(), "arm/", "")
        chain = arm.model  # joint names and torque limits, from the URDF
        names = [f"arm/{chain.names[j]}" for j in range(1, chain.njoints)]
        for body in spec.bodies:
            body.gravcomp = 1.0
        effort = chain.effortLimit
        self.frozen = np.ones(len(names), bool)  # held in position at q0, not in velocity
        self.frozen[arm.idx] = False
        for j, name in enumerate(names):
            joint = spec.joint(name)
            joint.damping = [ARM_DAMPING, 0.0, 0.0]
            joint.armature = ARM_ARMATURE
            kp = ARM_KP if self.frozen[j] else 0.0
            _velocity_servo(spec, name, ARM_KV, float(effort[j]), kp)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.adr = np.array([self.model.joint(n).qposadr[0] for n in names])
        self.data.qpos[self.adr] = sc.arm.q0
        self.hold = np.asarray(sc.arm.q0, float)[self.frozen]
        self.data.ctrl[self.frozen] = self.hold
        mujoco.mj_forward(self.model, self.data)
        self.nq = len(names)
        self.qdot = np.zeros(self.nq)
        self.safety = safety
        self.torque_peak = np.zeros(self.nq)
        self.torque_limit = np.asarray(effort, dtype=float).copy()

    def command(self, qdot) -> None:
        qdot = np.asarray(qdot, dtype=float)
        self.qdot = qdot if self.safety is None else self.safety.check(qdot)
        self.data.ctrl[:] = self.qdot
        self.data.ctrl[self.frozen] = self.hold  # a frozen joint's servo: its position

    def advance(self, dt: float) -> None:
        for _ in range(max(1, round(dt / TIMESTEP))):
            self.mj.mj_step(self.model, self.data)
            np.maximum(self.torque_peak, np.abs(self.data.actuator_force), out=self.torque_peak)

    def read(self) -> np.ndarray:
        return self.data.qpos[self.adr].copy()

    def physics(self) -> dict:
        """What the servos measured: each joint's peak torque and its limit."""
        return {
            "torque_peak": self.torque_peak.tolist(),
            "torque_limit": self.torque_limit.tolist(),
        }


class MujocoBase:
    """The differential drive's physics plant (``BasePlant``)."""

    def __init__(self, sc, safety: BaseLimits | None = None, dt: float = 0.01):
        import mujoco

        from common.sim.scene import add_diff_drive, add_floor_and_light, add_obstacles

        self.mj = mujoco
        spec = mujoco.MjSpec()
        _options(spec)
        add_floor_and_light(spec)
        add_diff_drive(spec, sc.base.wheel_radius, sc.base.track)
        add_obstacles(spec, sc.get("obstacles"))
        for side in ("left", "right"):
            _velocity_servo(spec, f"wheel_{side}", WHEEL_KV, WHEEL_TORQUE)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.radius, self.track = sc.base.wheel_radius, sc.base.track
        self.free = self.model.joint("base_free").qposadr[0]
        self.free_dof = self.model.joint("base_free").dofadr[0]
        self.wheel_dofs = [self.model.joint(f"wheel_{s}").dofadr[0] for s in ("left", "right")]
        x, y, th = (float(v) for v in sc.base.start)
        start = [x, y, 0.0, math.cos(th / 2), 0.0, 0.0, math.sin(th / 2)]
        self.data.qpos[self.free : self.free + 7] = start
        mujoco.mj_forward(self.model, self.data)
        for _ in range(200):  # settle onto the floor
            mujoco.mj_step(self.model, self.data)
        self.theta = th
        self.u = (0.0, 0.0)
        self.safety, self.dt = safety, dt
        self.slip_peak = 0.0
        self.torque_peak = 0.0
        # the obstacles' geoms, and in how many physics steps the base touched each
        m = self.model
        names = [m.geom(g).name for g in range(m.ngeom)]
        self.obstacle_geoms = {g: n.split("/", 1)[1] for g, n in enumerate(names)
                               if n.startswith("obstacle/")}  # fmt: skip
        self.contacts = dict.fromkeys(self.obstacle_geoms.values(), 0)

    def command(self, u) -> None:
        """Drive the wheels for ``u = (v, ω, …)`` (a model the plant carries: a
        unicycle's command, or the car's with its ω; the plant refuses the others)."""
        v, w = float(u[0]), float(u[1])
        if self.safety is not None:
            v, w = self.safety.check(v, w, self.u[0], self.dt)
        self.u = (v, w, *(float(x) for x in u[2:]))
        wr, wl = diff_drive_wheels(v, w, self.radius, self.track)
        self.data.ctrl[0], self.data.ctrl[1] = wl, wr  # actuators: left, right

    def advance(self, dt: float) -> None:
        for _ in range(max(1, round(dt / TIMESTEP))):
            self.mj.mj_step(self.model, self.data)
            self.torque_peak = max(self.torque_peak, float(np.abs(self.data.actuator_force).max()))
            if self.obstacle_geoms:
                self._count_contacts()
        # slip: the wheels' rolling speed against the chassis's forward speed
        th = self.read()[2]
        qv, f = self.data.qvel, self.free_dof
        fwd = qv[f] * math.cos(th) + qv[f + 1] * math.sin(th)
        rolling = self.radius * (qv[self.wheel_dofs[0]] + qv[self.wheel_dofs[1]]) / 2
        self.slip_peak = max(self.slip_peak, abs(rolling - fwd))

    def _count_contacts(self) -> None:
        """One more step for each obstacle the base touches now (the floor is not one)."""
        d, touching = self.data, set()
        for c in d.contact[: d.ncon]:
            for g in (int(c.geom1), int(c.geom2)):
                if g in self.obstacle_geoms:
                    touching.add(self.obstacle_geoms[g])
        for name in touching:
            self.contacts[name] += 1

    def physics(self) -> dict:
        """What the wheels measured: peak actuator torque and slip; with obstacles, the
        physics steps in which the base touched each."""
        out = {"torque_peak": self.torque_peak, "slip_peak": self.slip_peak}
        if self.obstacle_geoms:
            out["obstacle_contact_steps"] = dict(self.contacts)
        return out

    def read(self) -> tuple[float, float, float]:
        q = self.data.qpos[self.free : self.free + 7]
        yaw = math.atan2(2 * (q[3] * q[6] + q[4] * q[5]), 1 - 2 * (q[5] ** 2 + q[6] ** 2))
        self.theta += math.remainder(yaw - self.theta, 2 * math.pi)  # continuous heading
        return float(q[0]), float(q[1]), self.theta
