"""One arm and one base of a fleet as the pair every other command runs: the scenario in
the arm's frame (the base's pose, the floor's obstacles and the other stations moved into
it), and the pair's planned cost — the time to their rendezvous from the planners.

A pair's scenario is the fleet's ``scenario`` with the arm's, the base's and the task's
own keys laid over it; the arm stands at the origin of its frame as in every single-pair
run, so its plan, its laws and its judge are unchanged. The other stations stand in it as
cylinders (their ``footprint``) named ``station-NAME``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from common.core.errors import InfeasibleError

__all__ = ["PairCost", "pair_cost", "pair_scenario", "to_floor", "to_local"]


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def to_local(at, pose) -> tuple:
    """A floor pose ``(x, y, θ)`` in the frame ``at = (x, y, yaw)`` on the floor."""
    X, Y, yaw = at
    dx, dy = pose[0] - X, pose[1] - Y
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * dx + s * dy, -s * dx + c * dy, _wrap(pose[2] - yaw))


def to_floor(at, pose) -> tuple:
    """A pose in the frame ``at`` on the floor (the inverse of :func:`to_local`)."""
    X, Y, yaw = at
    c, s = math.cos(yaw), math.sin(yaw)
    x, y = pose[0], pose[1]
    return (X + c * x - s * y, Y + s * x + c * y, _wrap(pose[2] + yaw))


def _bounds(at, bounds) -> list:
    """The floor's box ``[x_min, x_max, y_min, y_max]`` as the arm's frame's axis-aligned
    box around it (the same box where the arm's frame is not turned)."""
    if not bounds:
        return []
    corners = [to_local(at, (x, y, 0.0)) for x in bounds[:2] for y in bounds[2:]]
    xs, ys = [c[0] for c in corners], [c[1] for c in corners]
    return [min(xs), max(xs), min(ys), max(ys)]


def pair_scenario(fleet, arm, base, task, pose, q=None):
    """The scenario of ``arm`` meeting ``base`` for ``task``, the base standing at floor
    pose ``pose`` and the arm at ``q`` (None: its ``arm.q0``): in the arm's frame, each
    hand-over ``fleet.duration_s`` long (None: the scenario's), validated as any
    scenario is."""
    from common.config.scenario import scenario_from_dict
    from common.fleet.spec import merge

    data = merge(fleet.scenario.to_dict(), arm.keys, base.keys, task.keys)
    data["name"] = f"{fleet.name}/{task.name}/{base.name}"
    data["description"] = f"fleet {fleet.name}: {base.name} meets {arm.name} for {task.name}"
    data["base"]["start"] = list(to_local(arm.at, pose))
    if q is not None:
        data["arm"]["q0"] = [float(v) for v in q]
    if fleet.duration_s is not None:
        data["sim"]["duration"] = fleet.duration_s
    obstacles = []
    for ob in fleet.obstacles:
        obstacles.append({**ob, "pose": list(to_local(arm.at, ob["pose"]))})
    for other in fleet.arms:
        if other.name != arm.name:
            x, y, _ = to_local(arm.at, (*other.at[:2], 0.0))
            obstacles.append(
                {
                    "name": f"station-{other.name}",
                    "shape": "cylinder",
                    "pose": [x, y, 0.0],
                    "size": [other.footprint, 1.3],
                    "z": 0.0,
                }
            )
    data["obstacles"] = obstacles
    data["route"]["bounds"] = _bounds(arm.at, data["route"]["bounds"])
    return scenario_from_dict(data, f"{fleet.source} ({task.name}: {base.name})")


@dataclass(frozen=True)
class PairCost:
    """What a base's hand-over at an arm would take, planned: ``time_s`` to the
    rendezvous (the later of the arm's approach, ``approach.T``, and the base's way at
    its speed: a planned route's length at ``route.speed`` where its own law would touch
    an obstacle, else the straight distance at ``base_control.v_max``), the meeting
    (the base's goal on the floor, the end effector's point), or ``why`` it cannot be."""

    task: str
    base: str
    arm: str
    feasible: bool
    time_s: float = math.inf
    arm_s: float = 0.0
    base_s: float = 0.0
    path_m: float = 0.0
    routed: bool = False
    goal: tuple = ()  # the base's meeting pose on the floor (x, y, θ)
    point: tuple = ()  # the end effector's meeting point on the floor (x, y, z)
    why: str = ""

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["goal"], d["point"] = list(self.goal), list(self.point)
        if not self.feasible:
            d["time_s"] = None
        return d


def pair_cost(fleet, arm, base, task, pose, q=None) -> PairCost:
    """The planned cost of ``base`` (at floor ``pose``) meeting ``arm`` (at ``q``; None:
    its ``arm.q0``) for ``task``."""
    from common.assembly.setup import setup
    from common.core.errors import ConfigError

    sc = pair_scenario(fleet, arm, base, task, pose, q)
    try:
        st = setup(sc, "offline")
    except (InfeasibleError, ConfigError) as exc:
        return PairCost(task.name, base.name, arm.name, False, why=" ".join(str(exc).split()))
    ctl = st.controller
    goal = tuple(float(g) for g in ctl.plan.base_goal)
    route = ctl.route
    if route is not None:
        path, speed = float(route.length), float(sc.route.speed)
    else:
        path, speed = (
            math.hypot(goal[0] - sc.base.start[0], goal[1] - sc.base.start[1]),
            float(sc.base_control.v_max),
        )
    arm_s, base_s = float(sc.approach.T), path / speed
    p = ctl.plan.p_f
    px, py, _ = to_floor(arm.at, (float(p[0]), float(p[1]), 0.0))
    return PairCost(
        task.name,
        base.name,
        arm.name,
        True,
        max(arm_s, base_s),
        arm_s,
        base_s,
        path,
        route is not None,
        to_floor(arm.at, goal),
        (px, py, float(p[2])),
    )
