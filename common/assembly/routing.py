"""The base's route around the scenario's obstacles, built once per set-up
(:mod:`common.planning.route`): none when the base's own law from its start keeps clear
of every obstacle (the thesis's runs unchanged), else a path from OMPL and the follower
that drives it and hands over to the law."""

from __future__ import annotations

from common.base import base_model
from common.planning.route import RouteFollower, RoutePlanner, rollout

__all__ = ["online_router", "route_follower"]


def route_follower(sc, model_name: str, gains, goal, ticks) -> RouteFollower | None:
    """The offline base controller that follows a route, or None where none is needed.

    Args:
        sc: the scenario (``obstacles``, ``[route]``, ``success.clearance``, ``[safety]``,
            ``base.start``).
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
    from common.sim.judge import clearance_of
    from common.sim.plant import BaseLimits

    obstacles, c = clearance_of(sc)
    params, own = sc.params("route"), gains.base
    limits = BaseLimits.from_scenario(sc)

    def clear(pose) -> float:
        return float(min(c.base(pose)))

    def limit(u, prev, dt):
        return model.limit(u, prev, limits, dt)

    keep = float(sc.success.clearance) + 0.5 * float(params.margin)

    def check(controller, pose) -> bool:
        return rollout(model, controller, pose, limit, ticks.dt, ticks.n_steps, clear, keep,
                       goal)[0]  # fmt: skip

    start = tuple(float(v) for v in sc.base.start)
    if check(model.offline_controller(own, gains, goal), start):
        return None  # its own law keeps clear: no route, the run as without obstacles
    planner = RoutePlanner(model, model.turning_radius(own, gains, params), clear,
                           float(sc.success.clearance) + float(params.margin),
                           list(params.bounds), obstacles, params)  # fmt: skip
    route = planner.plan(start, tuple(float(g) for g in goal))
    return RouteFollower(model, own, gains, route, planner, check, params)


def online_router(sc, ticks):
    """The online scheme's :class:`~common.planning.route.OnlineRoute` (its base a
    unicycle, its law the input-output linearisation), or None without obstacles or
    with ``route.plan`` false."""
    if not sc.get("obstacles") or not sc.route.plan:
        return None
    from common.planning.route import OnlineRoute
    from common.sim.judge import clearance_of

    model = base_model(sc.base.model)
    obstacles, c = clearance_of(sc)
    params = sc.params("route")

    def clear(pose) -> float:
        return float(min(c.base(pose)))

    margin = float(sc.success.clearance) + float(params.margin)
    planner = RoutePlanner(model, float(params.turning_radius), clear, margin,
                           list(params.bounds), obstacles, params)  # fmt: skip
    keep = float(sc.success.clearance) + 0.5 * float(params.margin)
    return OnlineRoute(planner, clear, keep, params, ticks.dt)
