"""Every scenario key: its type, default, meaning, choices and bounds (the schema that
:mod:`common.config.scenario` validates TOML files and ``--set`` overrides against)."""

from __future__ import annotations

import copy
import functools
import math
from dataclasses import replace

from common.base import names as base_models
from common.control.laws import names as arm_law_names
from common.core.fields import (
    INT_LIMIT,
    LIMIT,
    MAX_STEPS,
    NONNEG,
    POS,
    PROB,
    SEED_LIMIT,
    F,
    Field,
)
from common.core.registry import (
    GRADIENTS,
    JOINT_LIMITS,
    NETWORK_MODES,
    TERMINATIONS,
)
from common.net.faults import fault_parameters
from common.perception.sensing import names as sensing_modes

__all__ = [
    "INT_LIMIT",
    "LIMIT",
    "MAX_STEPS",
    "SEED_LIMIT",
    "Field",
    "schema",
    "schema_keys",
]


_FAULT_BOUNDS = {"seconds": NONNEG, "probability": PROB, "burst": {"minimum": 1.0}}


@functools.cache
def schema() -> dict:
    """Every scenario key (``{section: {key: Field}}``), made the first time it is asked
    for: the choices and sections of the behaviours come from their tables then (their
    plug-ins included), not when this module is imported."""
    return _build()


def __getattr__(name: str):
    if name == "SCHEMA":
        return schema()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _tables() -> tuple:
    """The tables whose entries declare parameters of their own, each with the key that
    chooses an entry (its section acts when it is chosen)."""
    from common.arm.objectives import OBJECTIVES
    from common.base import TABLE as BASES
    from common.control.estimators import TABLE as ESTIMATORS
    from common.control.laws import TABLE as LAWS
    from common.perception.sensing import TABLE as SENSING
    from common.planning.methods import TABLE as PLANNERS
    from common.sim.plants import TABLE as PLANTS

    return (
        (LAWS, "arm_control.law"),
        (OBJECTIVES, "objective.kind"),
        (PLANNERS, "planner.method"),
        (ESTIMATORS, "network.estimator"),
        (SENSING, "network.sensing"),
        (PLANTS, "sim.plant"),
        (BASES, "base.model"),
    )


def _build() -> dict:
    """The schema: :data:`_KEYS` with the choices and keys the tables declare."""
    from common.arm.objectives import OBJECTIVES  # numpy and scipy: when first asked
    from common.control.estimators import TABLE as ESTIMATORS
    from common.control.qp import QP_PARAMS
    from common.planning.methods import TABLE as PLANNERS
    from common.planning.route import ROUTE_PARAMS
    from common.sim.plants import TABLE as PLANTS

    keys = copy.deepcopy(_KEYS)
    for (section, key), choices in (
        (("arm_control", "law"), arm_law_names()),
        (("base", "model"), base_models()),
        (("network", "sensing"), sensing_modes()),
        (("objective", "kind"), OBJECTIVES.names()),
        (("planner", "method"), PLANNERS.names()),
        (("network", "estimator"), ESTIMATORS.names()),
        (("sim", "plant"), PLANTS.names()),
    ):
        keys[section][key] = replace(keys[section][key], choices=choices)
    for table, chooser in _tables():
        for dotted, params in table.sections().items():
            users = " | ".join(n for n, e in table.items() if table.section_of(n) == dotted)
            params = {
                k: replace(f, doc=f"{f.doc} [{chooser} = {users}]") for k, f in params.items()
            }
            node = keys
            *parents, last = dotted.split(".")
            for part in parents:
                node = node[part]
            if last in node:
                raise ValueError(f"the section {dotted} of a {table.kind} is a key already")
            node[last] = params
    faults = {
        name: F("float", default, doc, **_FAULT_BOUNDS[kind])
        for name, default, doc, kind, _ in fault_parameters()
    }
    keys["faults"] = {**faults, **keys["faults"]}
    keys["route"] = dict(ROUTE_PARAMS)
    keys["arm_control"]["qp"] = dict(QP_PARAMS)
    return keys


_KEYS: dict = {
    "name": F("str", "custom", "scenario name"),
    "description": F("str", "", "one line on what the scenario reproduces"),
    "obstacles": F(
        "obstacles",
        [],
        "[[obstacles]] on the floor: name, shape = box | cylinder, pose = [x m, y m, yaw rad], "
        "size = box [sx, sy, sz] / cylinder [radius, height] (m), z = its bottom (m); the "
        "summary's clearance judges every run against them",
    ),
    "arm": {
        "urdf": F("str", "", "URDF file of the arm; empty: the packaged iiwa 14"),
        "ee_frame": F("str", "iiwa_link_ee_kuka", "end-effector frame name in the URDF"),
        "active_joints": F("ints", [2, 3, 4, 6], "1-based indices of the moving joints"),
        "q0": F(
            "floats",
            [math.pi / 6, -math.pi / 8, 0.0, -math.pi / 3, 0.0, math.pi / 8, math.pi / 3],
            "initial configuration, one value per joint (rad)",
            maximum=10.0,
        ),
        "mount": F(
            "mount",
            "thesis-incline",
            "arm base placement: thesis-incline | flat | {rpy = [..], xyz = [..]}",
            maximum=100.0,
        ),
    },
    "task": {
        "z_f": F("float", 0.5, "end-effector height at the meeting point (m)", maximum=10.0),
        "phi_d": F(
            "float",
            math.pi / 4,
            "angle of the approach axis from straight down (rad)",
            maximum=10.0,
        ),
        "heading_window": F(
            "floats",
            [],
            "the meeting pose's heading allowed, [θ_min, θ_max] (rad, the approach axis's "
            "azimuth: the base's final heading); empty: free. The objective gets a barrier "
            "on it (heading_k, heading_eps); a plan outside it is refused in one line",
        ),
        "heading_k": F(
            "float", 1e-3, "barrier gain k of the heading window (units of μ · rad)", **NONNEG
        ),
        "heading_eps": F(
            "float", 0.2, "the heading window's barrier acts this close to an edge (rad)", **POS
        ),
    },
    "objective": {
        "kind": F(
            "str",
            "manipulability",
            "objective H to maximise",
            choices=(),  # the objectives' table
        ),
        "gradient": F("str", "exact", "gradient of H", choices=GRADIENTS),
        "fd_step": F("float", 0.002, "finite-difference step (rad), thesis 0.002", **POS),
    },
    "planner": {
        "method": F(
            "str",
            "redundancy",
            "meeting-point planner",
            choices=(),  # the planners' table
        ),
        "termination": F("str", "fixed", "fixed step count or adaptive", choices=TERMINATIONS),
        "tolerance": F("float", 1e-6, "constraint error counted as met (m, rad)", **POS),
        "gradient_tolerance": F(
            "float", 1e-4, "adaptive: stop when the projected gradient is below", **POS
        ),
        "max_steps": F("int", 20000, "adaptive: iteration cap", minimum=1),
    },
    "approach": {
        "lift": F("float", 0.1, "height above max(z_in, z_f) of the approach arc (m)", **NONNEG),
        "T": F("float", 15.0, "duration of the lift-and-descend profile zd(t) (s)", **POS),
    },
    "arm_control": {
        "law": F(
            "str",
            "z-nullspace",
            "arm control law",
            choices=(),  # the arm laws' table, when the schema is made
        ),
        "joint_limits": F(
            "str",
            "none",
            "joint-limit handling: none (the thesis), clamp in the plant, barrier "
            "(manipulability becomes the joint-limit barrier objective; the plant clamps too), "
            "or qp (every q̇ of the law through a velocity QP: position, velocity and "
            "acceleration limits, dampers on the links' distances to obstacles — "
            "[arm_control.qp]; the plant clamps too)",
            choices=JOINT_LIMITS,
        ),
    },
    "base": {
        "model": F("str", "unicycle", "vehicle model", choices=()),  # the models' table
        "start": F(
            "floats",
            [2.3, -2.3, 0.6],
            "initial pose [x, y, θ] (m, m, rad)",
            length=3,
            maximum=1000.0,
        ),
        # physical bounds: a wheel of less than 5 mm or a robot narrower than 1 cm is a typo
        # (1e-320 ran, wheel speeds overflowing), not a mobile robot
        "wheel_radius": F("float", 0.05, "diff-drive wheel radius (m)", minimum=0.005, maximum=2.0),
        "track": F(
            "float",
            0.3,
            "diff-drive distance between the wheels (m)",
            minimum=0.01,
            maximum=10.0,
        ),
        "wheelbase": F(
            "float",
            0.3,
            "car-like distance between the axles l (m)",
            minimum=0.01,
            maximum=10.0,
        ),
    },
    "base_control": {
        "v_max": F("float", 1.0, "linear speed limit (m/s)", **POS),
        "omega_max": F("float", 0.7, "angular speed limit (rad/s)", **POS),
    },
    "safety": {
        "qdot_scale": F(
            "float",
            1.0,
            "the drivers' joint velocity limits: the URDF's × this (commands beyond are clamped)",
            **POS,
        ),
        "joint_positions": F(
            "bool", True, "the drivers keep the joints within the URDF's position limits"
        ),
        "v_max": F("float", 2.0, "the base driver's |v| limit (m/s)", **POS),
        "omega_max": F("float", 2.0, "the base driver's |ω| limit (rad/s)", **POS),
        "accel_max": F("float", 0.0, "the base driver's |dv/dt| limit (m/s²); 0: none", **NONNEG),
        "refuse_factor": F(
            "float",
            10.0,
            "a command beyond this many times a limit is refused whole (zero velocity)",
            minimum=1.0,
        ),
    },
    "online": {
        "b": F("float", 0.005, "offset of the tracked point ahead of the axle (m)", **POS),
        "k_y": F("float", 1.5, "input–output linearisation gain (1/s)", **POS),
        "k_theta": F("float", 2.0, "rotate-in-place heading gain (1/s)", **POS),
        "k_z": F("float", 7.0, "arm law gain on the z error (1/s)", **NONNEG),
        "k_o": F("float", 2.0, "arm law gain on the φ error (1/s)", **NONNEG),
        "k_H": F("float", 6.0, "arm law gain on the gradient of H", **NONNEG),
        "switch_qdot": F("float", 0.02, "phase switch when ‖q̇‖ is below (rad/s)", **POS),
        "switch_distance": F("float", 0.001, "and ‖yd − y‖ is below (m)", **POS),
        "r_min": F("float", 0.01, "θd left uncommanded when r is below", **NONNEG),
    },
    "sim": {
        "dt": F("float", 0.01, "integration step (s)", **POS, maximum=1.0),
        "duration": F(
            "float", 18.0, f"simulated time (s); at most {MAX_STEPS:,} steps of dt", **POS
        ),
        "compiled": F(
            "bool",
            True,
            "true: every driver (in process, coordinator, agents) runs the compiled ticks "
            "where they apply (the online laws with manipulability and its exact gradient, "
            "offline laws 1 and 2, the kinematic plants of a unicycle or differential-drive "
            "base), and simulate runs the whole run as one compiled loop over them where it "
            "can (no network in the loop): a distributed run still equals simulate bit for "
            "bit; false: the numpy path everywhere, the readable reference (equal to the "
            "compiled one to rounding)",
        ),
        "plant": F(
            "str",
            "kinematic",
            "the robots' plants: kinematic (the thesis's integration), mujoco (physics: "
            "masses, velocity servos within torque limits, wheels on a floor) or ros2 (ROS 2 "
            "robots the agents drive over their topics, [ros2]; 'rendezvous run', wall clock)",
            choices=(),  # the plants' table
        ),
    },
    "network": {
        "sensing": F(
            "str",
            "network",
            "decentralized online: how the base learns of the end effector — network (the "
            "arm's messages) or camera (its own cameras and the marker cube; nothing from "
            "the arm)",
            choices=(),  # the sensing modes' table
        ),
        "mode": F(
            "str",
            "centralized",
            "centralized: the coordinator closes both loops; decentralized: each robot runs "
            "its own law from what it hears of the other",
            choices=NETWORK_MODES,
        ),
        "estimator": F(
            "str",
            "none",
            "what a receiver does with delayed states: none (hold the last "
            "message) or kf (Kalman prediction to now)",
            choices=(),  # the estimators' table
        ),
        "seed": F("int", 0, "seed of every link's fault stream", minimum=0, maximum=SEED_LIMIT),
        "watchdog": F(
            "float",
            0.5,
            "agents: seconds without a fresh command before zero velocity "
            "(simulated seconds under the sim clock)",
            **POS,
        ),
        "query_retry": F(
            "float", 0.5, "decentralized offline: re-ask for the meeting point after (s)", **POS
        ),
    },
    "faults": {
        # every fault parameter as FaultSpec declares it (common.net.faults), first
        "links": F(
            "strs",
            [],
            "per-link overrides 'LINK:key=value' (links: arm_state, base_state, arm_cmd, "
            "base_cmd, ee_state, base_phase)",
        ),
    },
    "success": {
        "arm_tolerance": F("float", 1e-3, "arm z and φ errors allowed (m, rad)", **POS),
        "meet_xy": F(
            "float",
            0.01,
            "the verdict 'met' (and the time to rendezvous): the base's xy error allowed "
            "beyond the expected offset — online b from the end effector, offline 0 from its "
            "goal (m)",
            **POS,
        ),
        "meet_heading": F(
            "float",
            0.02,
            "the verdict 'met' (and the time to rendezvous): heading error (rad)",
            **POS,
        ),
        "clearance": F(
            "float",
            0.0,
            "the verdict 'met': the smallest distance the robots keep to every obstacle "
            "throughout (m); 0: they must not touch one",
            **NONNEG,
        ),
        "limits": F(
            "bool",
            True,
            "the verdict 'met': every active joint within the URDF's position range and "
            "velocity limit (as the driver applied it) and within qddot_max throughout; the "
            "summary's limits reports the fractions either way (the thesis's scenarios: "
            "false — its laws leave the URDF's limits)",
        ),
        "robots": F(
            "bool",
            True,
            "the verdict 'met': the arm's links never overlap the base's body nor each other "
            "(the URDF's collision geometry; the summary's robots reports the closest "
            "approaches either way; the thesis's scenarios: "
            "false — its kinematic runs did not judge it)",
        ),
        "qddot_max": F(
            "float",
            0.0,
            "the joints' acceleration limit of the verdict (rad/s²); 0: the peak is reported, "
            "not judged (the packaged URDF gives none)",
            **NONNEG,
        ),
    },
}


def schema_keys(section: dict | None = None, prefix: str = ""):
    """Every key of the schema (default: all of :func:`schema`) as ``(dotted.key, Field)``,
    in the schema's order."""
    for key, spec in (schema() if section is None else section).items():
        if isinstance(spec, dict):
            yield from schema_keys(spec, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", spec
