"""A base that drives around obstacles (thesis 7.2's "obstacles in the robots' workspace"):
a collision-free path to the meeting pose from OMPL for the base's own kinematics, a
pure-pursuit tracker of it, and the hand-over to the model's own offline law (the
thesis's) once that law's motion from where the base stands is collision-free.

No route is planned when the thesis's law from the start is already collision-free (its
motion predicted under the driver's limits): every scenario without an obstacle in the
way runs exactly as before.

Paths come from OMPL (``ompl``, the 2.0 wheels): Dubins curves for a base that drives
forwards and turns (the unicycle, the differential drive), Reeds–Shepp curves for a car
(forwards and backwards, its smallest turning circle ``l / tan ψ_max``). OMPL's random
numbers are seeded from ``route.seed`` before each search, so a route is the same in
every process that plans it (the coordinator, each agent, ``simulate``).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass

import numpy as np

from common.arm.task import wrap_angle
from common.core.errors import InfeasibleError
from common.core.fields import NONNEG, POS, SEED_LIMIT, F

__all__ = [
    "ROUTE_PARAMS",
    "Route",
    "RouteFollower",
    "RoutePlanner",
    "rollout",
    "route_report",
]

ROUTE_PARAMS = {
    "plan": F(
        "bool",
        True,
        "with obstacles: plan a collision-free path for the base when the base law's own "
        "motion from the start would come closer than route.margin to one (false: the law "
        "drives straight through, the run is judged)",
    ),
    "margin": F(
        "float",
        0.1,
        "the clearance the planned path keeps from every obstacle, on top of "
        "success.clearance (m): room for the tracker's error",
        **NONNEG,
    ),
    "turning_radius": F(
        "float",
        0.3,
        "the smallest turning circle of the planned path for a unicycle or differential "
        "drive (m); a car's is its own, l / tan(steer_max)",
        **POS,
    ),
    "speed": F("float", 0.5, "the tracker's cruising speed along the path (m/s)", **POS),
    "lookahead": F("float", 0.25, "the pure-pursuit look-ahead distance (m)", **POS),
    "handover": F(
        "float",
        1.5,
        "within this path length of the meeting pose (m), hand over to the base's own law "
        "as soon as its predicted motion from there is collision-free",
        **POS,
    ),
    "replan_every": F(
        "float",
        1.0,
        "online: re-plan the route at most this often (s of the run's clock)",
        **POS,
    ),
    "replan_distance": F(
        "float",
        0.1,
        "online: re-plan when the end effector's projection has moved this far from the "
        "route's end (m)",
        **POS,
    ),
    "online_rounds": F(
        "int",
        3,
        "online: a re-plan gives up after this many rounds of route.iterations (the base "
        "keeps what it follows; a count, so every process gives up on the same tick)",
        minimum=1,
        maximum=10**4,
    ),
    "horizon": F(
        "float",
        3.0,
        "online: how far ahead (s) the base's law towards the end effector's projection is "
        "predicted to decide whether its way is clear",
        **POS,
    ),
    "check_every": F(
        "float", 0.1, "how often the hand-over is tried (s of the run's clock)", **POS
    ),
    "bounds": F(
        "floats",
        [],
        "the floor the path may use [x_min, x_max, y_min, y_max] (m); empty: the box of "
        "the start, the goal and every obstacle, 1 m wider each side",
    ),
    "iterations": F(
        "int",
        1000,
        "the path search's rounds: BIT* iterations, repeated until a round ends with a path "
        "(more: shorter paths, longer searches)",
        minimum=10,
        maximum=10**7,
    ),
    "time_limit": F(
        "float",
        10.0,
        "the path search gives up after this much CPU time (s): infeasible",
        **POS,
    ),
    "seed": F(
        "int", 1, "the path search's seed (OMPL's random numbers)", minimum=1, maximum=SEED_LIMIT
    ),
}
"""The scenario's ``[route]`` keys."""

_SPACING = 0.02  # m between the path's samples


def rollout(model, controller, pose, limit, dt: float, steps: int, clear, margin: float, goal=None):
    """The base's motion under ``controller`` from ``pose``, predicted as the kinematic
    plant would make it (the driver's ``limit``, the model's :meth:`step`), judged.

    Args:
        model: the :class:`~common.base.model.BaseModel`.
        controller: a fresh offline controller (``step(pose, dt) -> (u, phase)``).
        pose: where it starts ``(x, y, θ)``.
        limit: ``limit(u, prev, dt)`` — the command as the driver applies it.
        dt, steps: the prediction's ticks.
        clear: ``clear(pose) -> m``, the body's smallest clearance to any obstacle; its
            ``at_least(pose, m)`` is asked instead where it has one (the same answer,
            cheaper).
        margin: the clearance to keep (m).
        goal: the controller's goal pose: the prediction ends within 1 mm and 1 mrad of
            it (there is nothing left to hit), or None.

    Returns:
        ``(ok, where, end)``: ``ok`` when the motion keeps ``margin`` throughout;
        ``where`` the first pose that does not (or None); ``end`` where the prediction
        stopped.
    """
    keeps = _keeps(clear)
    pose, prev = tuple(float(v) for v in pose), model.zero()
    if not keeps(pose, margin):
        return False, pose, pose
    for _ in range(steps):
        u, _ = controller.step(pose, dt)
        prev = limit(u, prev, dt)
        nxt = model.step(pose, prev, dt)
        moved = abs(nxt[0] - pose[0]) + abs(nxt[1] - pose[1]) + abs(nxt[2] - pose[2])
        pose = tuple(float(v) for v in nxt)
        if not keeps(pose, margin):
            return False, pose, pose
        if moved < 1e-7 * dt or (goal is not None and _at(pose, goal)):
            break  # at rest, or arrived
    return True, None, pose


def _keeps(clear):
    """``keeps(pose, m)``: whether ``clear(pose) >= m`` — ``clear``'s own ``at_least``
    where it has one (the same answer, cheaper)."""
    return getattr(clear, "at_least", None) or (lambda pose, m: clear(pose) >= m)


def _at(pose, goal) -> bool:
    near = abs(pose[0] - goal[0]) < 1e-3 and abs(pose[1] - goal[1]) < 1e-3
    return near and abs(wrap_angle(pose[2] - goal[2])) < 1e-3


@dataclass(frozen=True)
class Route:
    """A planned path: ``poses`` (N×3, m and rad) every ~2 cm from the start to the goal,
    ``direction`` (N, +1 forwards, −1 backwards) of the motion that reaches each sample,
    its ``length`` (m) and how it was found (``space``: dubins | reeds-shepp)."""

    poses: np.ndarray
    direction: np.ndarray
    length: float
    space: str

    @property
    def goal(self) -> tuple:
        return tuple(float(v) for v in self.poses[-1])

    def remaining(self, i: int) -> float:
        """The path length from sample ``i`` to its end (m)."""
        return float(self.arc[-1] - self.arc[i])

    @functools.cached_property
    def arc(self) -> np.ndarray:
        """The path length from the start to each sample (m), made once."""
        d = np.hypot(*np.diff(self.poses[:, :2], axis=0).T)
        return np.concatenate(([0.0], np.cumsum(d)))


class RoutePlanner:
    """Plans a base's route with OMPL, once per meeting pose.

    Args:
        model: the base's :class:`~common.base.model.BaseModel`.
        radius: its path's smallest turning circle (m).
        clear: ``clear(pose) -> m``, the body's smallest clearance to any obstacle; with
            a method ``at_least(pose, m) -> bool`` (``clear(pose) >= m``, cheaper) the
            search asks that instead.
        margin: the clearance the path keeps (m).
        bounds: ``(x_min, x_max, y_min, y_max)`` of the floor it may use, or None.
        obstacles: the obstacles (for the bounds and the messages).
        params: the scenario's ``[route]``.
    """

    def __init__(self, model, radius, clear, margin, bounds, obstacles, params):
        self.model, self.radius, self.clear = model, float(radius), clear
        self.margin, self.bounds, self.obstacles = float(margin), bounds, tuple(obstacles)
        self.params = params
        self.space_name = "reeds-shepp" if model.reverses else "dubins"

    def _box(self, start, goal) -> tuple:
        if self.bounds:
            return tuple(float(b) for b in self.bounds)
        xs, ys = [start[0], goal[0]], [start[1], goal[1]]
        for ob in self.obstacles:
            reach = math.hypot(*ob.size[:2]) if ob.shape == "box" else ob.size[0]
            xs += [ob.pose[0] - reach, ob.pose[0] + reach]
            ys += [ob.pose[1] - reach, ob.pose[1] + reach]
        return min(xs) - 1.0, max(xs) + 1.0, min(ys) - 1.0, max(ys) + 1.0

    def _refuse_end(self, what: str, pose) -> None:
        d = self.clear(pose)
        if d < self.margin:
            raise InfeasibleError(
                f"no collision-free route for the base: its {what} ({pose[0]:.2f}, "
                f"{pose[1]:.2f}) is {d * 1e3:.0f} mm from an obstacle, closer than the "
                f"route's margin {self.margin * 1e3:.0f} mm (success.clearance + route.margin)"
            )

    def _search(self, setup, ob, rounds: int = 0) -> None:
        """BIT* (shortest paths, asymptotically optimal) in rounds of ``route.iterations``
        iterations until a round ends with a path: a count, not a clock, decides what
        it finds (the same on a busy machine); ``route.time_limit`` only gives up, and
        so does a count of ``rounds`` (0: none) — deterministically."""
        count, every = [0], int(self.params.iterations)

        def done() -> bool:
            count[0] += 1
            return count[0] % every == 0

        t0, n = time.process_time(), 0
        while time.process_time() - t0 < float(self.params.time_limit):
            setup.solve(ob.PlannerTerminationCondition(done))
            n += 1
            if setup.haveExactSolutionPath() or (rounds and n >= rounds):
                return

    def plan(self, start, goal, rounds: int = 0) -> Route:
        """The route from pose ``start`` to pose ``goal``, searched for at most ``rounds``
        rounds (0: until ``route.time_limit``).

        Raises:
            InfeasibleError: an end within the margin of an obstacle, or no path found
                within ``route.time_limit`` (one line naming the obstacles and margin).
        """
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou

        self._refuse_end("start", start)
        self._refuse_end("goal", goal)
        ou.setLogLevel(ou.LOG_NONE)
        ou.RNG.setSeed(int(self.params.seed))  # every search from the same seed
        space = (ob.ReedsSheppStateSpace if self.model.reverses else ob.DubinsStateSpace)(
            self.radius
        )
        box = self._box(start, goal)
        bounds = ob.RealVectorBounds(2)
        for k in range(2):
            bounds.setLow(k, box[2 * k])
            bounds.setHigh(k, box[2 * k + 1])
        space.setBounds(bounds)
        setup = og.SimpleSetup(space)
        margin, clear = self.margin, self.clear
        ok = _keeps(clear)
        setup.setStateValidityChecker(
            lambda s: space.satisfiesBounds(s) and ok((s.getX(), s.getY(), s.getYaw()), margin)
        )
        si = setup.getSpaceInformation()
        si.setStateValidityCheckingResolution(min(0.01, _SPACING / space.getMaximumExtent()))
        ends = []
        for pose in (start, goal):
            s = space.allocState()
            s.setX(float(pose[0]))
            s.setY(float(pose[1]))
            s.setYaw(float(pose[2]))
            ends.append(s)
        setup.setStartAndGoalStates(ends[0], ends[1])
        setup.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
        setup.setPlanner(og.BITstar(si))
        self._search(setup, ob, rounds)
        if not setup.haveExactSolutionPath():
            names = ", ".join(repr(o.name) for o in self.obstacles)
            budget = (f"{rounds} rounds, route.online_rounds" if rounds
                      else f"{self.params.time_limit:g} s, route.time_limit")  # fmt: skip
            raise InfeasibleError(
                f"no collision-free route for the base from ({start[0]:.2f}, {start[1]:.2f}) "
                f"to the meeting point ({goal[0]:.2f}, {goal[1]:.2f}) around obstacles {names} "
                f"keeping {self.margin * 1e3:.0f} mm (searched {budget}; a passage narrower "
                "than the base, or route.bounds too tight)"
            )
        path = setup.getSolutionPath()
        og.PathSimplifier(si).simplifyMax(path)
        path.interpolate(max(2, math.ceil(path.length() / _SPACING) + 1))
        poses = np.array([(s.getX(), s.getY(), s.getYaw()) for s in path.getStates()])
        return Route(poses, _directions(poses), float(path.length()), self.space_name)


def _directions(poses: np.ndarray) -> np.ndarray:
    """+1 where the path moves forwards (along its heading) into a sample, −1 backwards."""
    d = np.diff(poses[:, :2], axis=0)
    along = d[:, 0] * np.cos(poses[1:, 2]) + d[:, 1] * np.sin(poses[1:, 2])
    signs = np.where(along < 0.0, -1.0, 1.0)
    return np.concatenate((signs[:1], signs))


class RouteFollower:
    """The offline base controller with a route: pure pursuit along the planned path, then
    the model's own law (:meth:`~common.base.model.BaseModel.offline_controller`, the
    thesis's) from where its predicted motion is collision-free — tried every
    ``route.check_every`` s within ``route.handover`` m of the goal. A base that reaches
    the path's end without handing over stays on it: it drives onto the goal and turns in
    place onto its heading (the polar law is singular at the goal: handed over there it
    spins instead).

    Args:
        model, own, gains: the base model, its own parameters and the offline gains.
        route: the :class:`Route`; planner: the :class:`RoutePlanner` (a new goal: a new
            route from where the base stands).
        check: ``check(controller, pose, t) -> ok``, the hand-over's rollout from ``pose``
            at the run's time ``t`` (clear, and at the goal by the run's end).
        params: the scenario's ``[route]``.
    """

    def __init__(self, model, own, gains, route: Route, planner: RoutePlanner, check, params):
        self.model, self.own, self.gains = model, own, gains
        self.planner, self.check, self.params = planner, check, params
        self.inner = None  # the model's own law, once handed over
        self.t = 0.0
        self.t_handover: float | None = None
        self._next_check = 0.0
        self._use(route)

    def _use(self, route: Route) -> None:
        self.route, self.goal, self.i = route, route.goal, 0
        self._replan = False  # a new goal came: plan from where it stands next tick
        self._parked = False  # on the path's end, within 1 mm of the goal's point
        cusps = np.flatnonzero(np.diff(route.direction) != 0.0).tolist()
        self._ends = [*cusps, len(route.poses) - 1]

    def set_goal(self, goal) -> None:
        goal = tuple(float(g) for g in goal)
        if max(abs(a - b) for a, b in zip(goal, self.goal, strict=True)) > 1e-12:
            self.goal, self._replan = goal, True
        if self.inner is not None:
            self.inner.set_goal(goal)

    def _fresh(self):
        return self.model.offline_controller(self.own, self.gains, self.goal)

    def step(self, pose, dt: float):
        if self._replan and self.inner is None:
            self._use(self.planner.plan(tuple(pose), self.goal))
        if self.inner is None and self.t >= self._next_check - 1e-12:
            self._next_check = self.t + float(self.params.check_every)
            at_end = self.i >= len(self.route.poses) - 1
            near = self.route.remaining(self.i) <= float(self.params.handover)
            if near and not at_end and self.check(self._fresh(), pose, self.t):
                self.inner, self.t_handover = self._fresh(), self.t
        self.t += dt
        if self.inner is not None:
            return self.inner.step(pose, dt)
        return self._pursue(pose), 1

    def _pursue(self, pose):
        """Pure pursuit of the look-ahead point on the current stretch of one direction."""
        P = self.route.poses
        end = next(e for e in self._ends if e >= self.i)
        window = slice(self.i, min(end, self.i + 50) + 1)
        d = np.hypot(P[window, 0] - pose[0], P[window, 1] - pose[1])
        self.i += int(np.argmin(d))
        if self.i >= end and end < len(P) - 1 and float(np.min(d)) < 0.03:
            self.i = end + 1  # a cusp reached: the next stretch, the other way
            end = next(e for e in self._ends if e >= self.i)
        target = np.searchsorted(
            self.route.arc, self.route.arc[self.i] + float(self.params.lookahead)
        )
        target = min(int(target), end)
        direction = float(self.route.direction[min(self.i + 1, end)])
        dx, dy = P[target, 0] - pose[0], P[target, 1] - pose[1]
        c, s = math.cos(pose[2]), math.sin(pose[2])
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        dist = math.hypot(lx, ly)
        to_end = float(self.route.arc[end] - self.route.arc[self.i]) + dist
        speed = min(float(self.params.speed), 1.0 * to_end + 0.05)
        if end == len(P) - 1 and target == end and not self.model.reverses:
            return self._arrive(pose, P[-1], speed)
        kappa = 2.0 * ly / (dist * dist) if dist > 1e-9 else 0.0
        if lx * direction < 0.0 and not self.model.reverses:
            # the point is behind a base that drives forwards: turn towards it first
            return self.model.follow(0.0, 0.0, self.own, self.gains,
                                     turn=math.atan2(ly, lx))  # fmt: skip
        return self.model.follow(direction * speed, kappa, self.own, self.gains)

    def _arrive(self, pose, goal, speed):
        """The path's last stretch, for a base that turns in place: onto the goal's point
        (facing it, then along), and once within 1 mm (latched) onto its heading."""
        dx, dy = goal[0] - pose[0], goal[1] - pose[1]
        dist = math.hypot(dx, dy)
        self._parked = self._parked or dist < 1e-3
        if self._parked:
            return self.model.follow(0.0, 0.0, self.own, self.gains,
                                     turn=wrap_angle(goal[2] - pose[2]))  # fmt: skip
        err = wrap_angle(math.atan2(dy, dx) - pose[2])
        if abs(err) > 0.3:
            return self.model.follow(0.0, 0.0, self.own, self.gains, turn=err)
        v = min(speed, dist)
        return self.model.follow(v, 2.0 * math.sin(err) / max(dist, 1e-9), self.own, self.gains)


def route_report(controller) -> dict | None:
    """The summary's ``route``: the planned path (every ~10 cm, mm), its length and curve
    family, or None when the base follows none."""
    route = getattr(controller, "route", None)
    router = getattr(controller, "router", None)
    if route is None and router is not None:
        route = router.first  # online: the first route it planned (None: it needed none)
    if route is None:
        return None
    step = max(1, round(0.1 / _SPACING))
    pts = [*route.poses[::step, :2].tolist(), route.poses[-1, :2].tolist()]
    out = {
        "space": route.space,
        "length_m": round(route.length, 4),
        "path": [[round(x, 3), round(y, 3)] for x, y in pts],
    }
    if router is not None:
        out["plans"] = router.plans  # online: the first of these routes is the path above
        if router.failed:  # searches that found none (the base kept what it followed)
            out["failed_plans"], out["last_failure"] = router.failed, router.why
    return out
