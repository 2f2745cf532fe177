"""The online scheme's base around obstacles (:class:`OnlineRoute`): routes to the end
effector's floor projection, planned by :class:`~common.planning.route.RoutePlanner` when
the straight way is blocked, re-planned as it moves, searched on a worker thread under a
wall clock."""

from __future__ import annotations

import math

import numpy as np

from common.core.errors import InfeasibleError
from common.planning.route import Route, RoutePlanner

__all__ = ["OnlineRoute"]


class OnlineRoute:
    """The online scheme's base around obstacles: the meeting point is not known in
    advance, the base tracks the end effector's floor projection (5.4–5.8). Where the
    straight way to it is blocked (the base's body swept along the segment comes within
    the margin), a route is planned to it and the base's law tracks a point running along
    the route instead (``route.speed``, ``route.lookahead`` ahead) — re-planned from where
    the base stands when the end effector has moved ``route.replan_distance`` from the
    route's end, at most every ``route.replan_every`` s of the run's clock (the same ticks
    in every process: deterministic) — until the straight way is clear within
    ``route.handover`` of the route's end; then the thesis's tracking again.

    Under a wall clock (:meth:`in_background`) a search (BIT*, ≈ 0.4 s) runs on a worker
    thread instead of the control thread's tick: the base follows the route it has (or,
    before the first, holds where it stands) until the new one is there.

    Args:
        planner: the :class:`RoutePlanner`; clear: ``clear(pose) -> m``.
        keep: the clearance the straight way must keep (m).
        params: the scenario's ``[route]``; dt: the tick (s).
        b: the tracked point's offset ahead of the axle (m; the law's ``online.b``): where
            the base holds, waiting for a route.
        law: ``law(pose, xy) -> (v, ω)``, the base's law towards a still point within
            its limits, for the predicted motion (None: the straight segment only).
        omega_max: the base's turn rate limit (rad/s): the point it tracks slows where the
            route curves, so that the base can turn with it (``v ≤ ω_max / κ``).
    """

    def __init__(self, planner: RoutePlanner, clear, keep: float, params, dt: float,
                 b: float = 0.0, law=None, omega_max: float = math.inf):  # fmt: skip
        self.planner, self.clear, self.keep = planner, clear, float(keep)
        self.params, self.dt, self.b, self.law = params, float(dt), float(b), law
        self.omega_max = float(omega_max)
        self._speeds = None  # the tracked point's speed along the route (v ≤ ω_max / κ)
        self.route: Route | None = None
        self.t, self._next_plan, self._next_check = 0.0, 0.0, 0.0
        self.plans = 0  # how many routes it planned
        self.failed, self.why = 0, None  # searches that found none, the last one's reason
        self.first: Route | None = None  # the first route, for the summary and the figures
        self._pool = self._pending = None  # the worker and its search (in_background)

    def in_background(self) -> OnlineRoute:
        """Search on a worker thread from now on (a wall-clock run: a tick must not wait
        for BIT*). The routes are those a tick's search would find (the same seed and
        counted rounds), from the pose at the tick it was asked; only when the base
        takes them up depends on the machine."""
        from concurrent.futures import ThreadPoolExecutor

        if self._pool is None:
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="route")
        return self

    def close(self) -> None:
        """Stop the worker (a search under way is left to finish on its own)."""
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def _straight_clear(self, pose, xy) -> bool:
        """Whether the way to ``xy`` is clear: the base's body swept along the straight
        segment, and along the motion the law itself would drive towards ``xy`` held
        still (:attr:`law`, predicted over ``route.horizon`` s) — a base that starts
        turned away swings wide of the segment."""
        dx, dy = xy[0] - pose[0], xy[1] - pose[1]
        n = max(1, math.ceil(math.hypot(dx, dy) / 0.05))
        th = math.atan2(dy, dx)
        if not all(self.clear((pose[0] + k / n * dx, pose[1] + k / n * dy, th)) >= self.keep
                   for k in range(n + 1)):  # fmt: skip
            return False
        return self.law is None or self._predicted_clear(pose, xy)

    def _predicted_clear(self, pose, xy, dt: float = 0.05) -> bool:
        x, y, th = (float(v) for v in pose)
        for _ in range(max(1, round(float(self.params.horizon) / dt))):
            v, w = self.law((x, y, th), xy)
            x, y = x + v * math.cos(th) * dt, y + v * math.sin(th) * dt
            th += w * dt
            if self.clear((x, y, th)) < self.keep:
                return False
            if abs(v) < 1e-3 and abs(w) < 1e-3:
                break  # arrived (or stuck): the rest is where it stands
        return True

    def _plan(self, pose, xy) -> None:
        th = math.atan2(xy[1] - pose[1], xy[0] - pose[0])
        start, goal = tuple(float(v) for v in pose), (float(xy[0]), float(xy[1]), th)
        self._next_plan = self.t + float(self.params.replan_every)
        if self._pool is None:
            self._adopt(self._search(start, goal))  # (in the tick: a counted search)
        elif self._pending is None:  # one search at a time; the next after it
            self._pending = self._pool.submit(self._search, start, goal)

    def _search(self, start, goal):
        """The route, or the error of a search that found none: the end effector's
        projection moves on, so a goal that cannot be reached now (too near an obstacle
        or the arm's pedestal) is not the end of the run — the base keeps what it
        follows and the next re-plan tries again."""
        try:
            return self.planner.plan(start, goal, int(self.params.online_rounds))
        except InfeasibleError as exc:
            return exc

    def _adopt(self, route) -> None:
        if isinstance(route, InfeasibleError):
            self.failed, self.why = self.failed + 1, str(route)
            return
        self.route = route
        P, arc = route.poses, route.arc
        turn = np.abs(np.diff(np.unwrap(P[:, 2])))  # heading change per step
        kappa = np.append(turn / np.maximum(np.diff(arc), 1e-9), 0.0)
        speed = float(self.params.speed)
        self._speeds = np.minimum(speed, 0.9 * self.omega_max / np.maximum(kappa, 1e-9))
        self.first = self.first or self.route
        self.plans += 1
        self._i = 0

    def _collect(self) -> None:
        """Take up the worker's route once it is there (a search that found none counts
        as a tick's own would)."""
        if self._pending is not None and self._pending.done():
            future, self._pending = self._pending, None
            self._adopt(future.result())

    def target(self, pose, xy):
        """``(yd, ẏd)`` for the base's law this tick — a point on the route — or None to
        track the end effector's projection ``xy`` as the thesis does."""
        p, t = self.params, self.t
        self.t += self.dt
        self._collect()
        if t >= self._next_check - 1e-12:
            self._next_check = t + float(p.check_every)
            if self.route is None:
                far = math.hypot(xy[0] - pose[0], xy[1] - pose[1]) > p.handover
                if far and t >= self._next_plan - 1e-12 and not self._straight_clear(pose, xy):
                    self._plan(pose, xy)  # (within route.handover: the thesis's tracking)
            else:
                end = self.route.poses[-1]
                moved = math.hypot(xy[0] - end[0], xy[1] - end[1])
                if self.route.remaining(self._i) <= p.handover and self._straight_clear(pose, xy):
                    self.route = None  # the straight way is clear: the thesis's tracking
                elif moved > p.replan_distance and t >= self._next_plan - 1e-12:
                    self._plan(pose, xy)
        if self.route is None:
            if self._pending is not None and self.plans == 0:  # the first route not yet
                x, y, th = (float(v) for v in pose)  # there: hold the tracked point
                return (x + self.b * math.cos(th), y + self.b * math.sin(th)), (0.0, 0.0)
            return None
        return self._carrot(pose)

    def _carrot(self, pose):
        P, arc = self.route.poses, self.route.arc
        window = slice(self._i, min(len(P), self._i + 50))
        d = np.hypot(P[window, 0] - pose[0], P[window, 1] - pose[1])
        self._i += int(np.argmin(d))
        # the look-ahead shrinks with the speed the curve allows (a slow point, close ahead)
        speed = float(self._speeds[self._i : self._i + 25].min())
        ahead = float(self.params.lookahead) * speed / float(self.params.speed)
        j = min(int(np.searchsorted(arc, arc[self._i] + ahead)), len(P) - 1)
        if j >= len(P) - 1:
            return (float(P[-1, 0]), float(P[-1, 1])), (0.0, 0.0)
        th = float(P[j, 2])
        return (float(P[j, 0]), float(P[j, 1])), (speed * math.cos(th), speed * math.sin(th))
