"""The base's route around the scenario's obstacles, built once per set-up
(:mod:`common.planning.route`): none when the base's own law from its start keeps clear
of every obstacle (the thesis's runs unchanged), else a path from OMPL and the follower
that drives it and hands over to the law."""

from __future__ import annotations

import math

from common.arm.task import wrap_angle
from common.base import base_model
from common.planning.route import RouteFollower, RoutePlanner, rollout

__all__ = ["online_router", "route_follower", "routes_off_the_tick"]


def routes_off_the_tick(controller, clock: str) -> None:
    """Under a wall clock, the online router's searches on a worker thread: a tick must
    not wait for BIT* (the coordinator's controller, the decentralized base agent's)."""
    router = getattr(controller, "router", None)  # (an offline controller has none)
    if clock == "wall" and router is not None:
        router.in_background()


def _clear(sc, arm):
    """``(obstacles, clear)``: ``clear(pose)`` the base's body's smallest clearance to any
    obstacle and to the arm's pedestal (its URDF's collision objects before the first
    active joint, which never move; ``success.clearance`` is asked of obstacles, not of
    the other robot, and the margins of the path and of the hand-over are half a
    ``route.margin`` smaller for it)."""
    from common.sim.judge import clearance_of

    obstacles, c = clearance_of(sc, arm)

    # asked of obstacles; the pedestal keeps route.margin / 2 in a path (the online meeting
    # point is near the arm) and is not touched in the law's predicted motion
    own = _margins(sc)[1]
    return obstacles, _BodyClear(c, own)


class _BodyClear:
    """``clear(pose)``: the base's body's smallest clearance to any obstacle and to the
    arm's pedestal (plus ``own``); ``at_least(pose, m)``: whether it is ``>= m``, with
    :meth:`~common.world.clearance.Clearance.base_at_least`'s shortcut."""

    def __init__(self, c, own: float):
        self.c, self.own = c, own

    def __call__(self, pose) -> float:
        return min(float(min(self.c.base(pose))), self.c.pedestal(pose) + self.own)

    def at_least(self, pose, m: float) -> bool:
        return self.c.base_at_least(pose, m, self.own)


def _margins(sc) -> tuple[float, float]:
    """``(path, keep)``: the clearance a planned path keeps (``success.clearance +
    route.margin``) and the one a law's predicted motion or a straight way must keep
    (``success.clearance + route.margin / 2``)."""
    base, margin = float(sc.success.clearance), float(sc.route.margin)
    return base + margin, base + 0.5 * margin


def _planner(sc, model, radius: float, clear, obstacles) -> RoutePlanner:
    return RoutePlanner(model, radius, clear, _margins(sc)[0], list(sc.route.bounds), obstacles,
                        sc.params("route"))  # fmt: skip


def route_follower(sc, arm, model_name: str, gains, goal, ticks) -> RouteFollower | None:
    """The offline base controller that follows a route, or None where none is needed.

    Args:
        sc: the scenario (``obstacles``, ``[route]``, ``success.clearance``, ``[safety]``,
            ``base.start``); arm: its arm (its pedestal is in the way too).
        model_name: the base model; gains: the offline gains (its own in ``gains.base``).
        goal: the meeting pose ``(x, y, θ)``; ticks: the run's
            :class:`~common.control.controllers.Timing`.

    Raises:
        InfeasibleError: no collision-free route (one line: why).
    """
    if not sc.get("obstacles") or not sc.route.plan:
        return None
    model = base_model(model_name)
    if not model.routes:
        return None  # it drives its law through them; the run is judged
    from common.sim.plant import BaseLimits

    obstacles, clear = _clear(sc, arm)
    params, own = sc.params("route"), gains.base
    limits = BaseLimits.from_scenario(sc)

    def limit(u, prev, dt):
        return model.limit(u, prev, limits, dt)

    keep, ok = _margins(sc)[1], sc.success

    def check(controller, pose, t: float = 0.0) -> bool:
        """The law's motion from ``pose`` at ``t``: clear of every obstacle, and at its goal
        (``success.meet_xy``, ``meet_heading``) by the run's end."""
        steps = ticks.n_steps - round(t / ticks.dt)
        clear_all, _, end = rollout(model, controller, pose, limit, ticks.dt, steps, clear,
                                       keep, goal)  # fmt: skip
        arrives = (math.hypot(end[0] - goal[0], end[1] - goal[1]) <= ok.meet_xy
                   and abs(wrap_angle(end[2] - goal[2])) <= ok.meet_heading)  # fmt: skip
        return clear_all and arrives

    start = tuple(float(v) for v in sc.base.start)
    if rollout(model, model.offline_controller(own, gains, goal), start, limit, ticks.dt,
               ticks.n_steps, clear, keep, goal)[0]:  # fmt: skip
        return None  # its own law keeps clear: no route, the run as without obstacles
    planner = _planner(sc, model, model.turning_radius(own, gains, params), clear, obstacles)
    route = planner.plan(start, tuple(float(g) for g in goal))
    return RouteFollower(model, own, gains, route, planner, check, params)


def online_router(sc, arm, ticks):
    """The online scheme's :class:`~common.planning.route.OnlineRoute` (its base a
    unicycle, its law the input-output linearisation), or None without obstacles or
    with ``route.plan`` false."""
    if not sc.get("obstacles") or not sc.route.plan:
        return None
    from common.assembly.factory import online_gains
    from common.base.control import io_linearisation
    from common.planning.online_route import OnlineRoute

    model = base_model(sc.base.model)
    obstacles, clear = _clear(sc, arm)
    params = sc.params("route")
    g = online_gains(sc)
    planner = _planner(sc, model, float(params.turning_radius), clear, obstacles)

    def law(pose, xy):  # the thesis's tracking towards a still point, within its limits
        v, w = io_linearisation(pose, xy, (0.0, 0.0), g.b, g.k_y)
        return min(max(v, -g.v_max), g.v_max), min(max(w, -g.omega_max), g.omega_max)

    return OnlineRoute(planner, clear, _margins(sc)[1], params, ticks.dt, g.b, law,
                       float(g.omega_max))  # fmt: skip
