"""The robots' network in the loop: faulted links, what each receiver does with what
arrives, and the networked in-process simulation (centralized or decentralized).

The receiver-side pieces are pure and shared with the agents and the coordinator of a
distributed run, so the same seeds give the same run in one process and over Zenoh:

- :class:`CommandInbox` (an agent): the newest command delivered by now is applied;
  older or duplicate ones are ignored; with none fresh enough (``watchdog``) the
  robot gets zero velocity;
- :class:`StateView` (a consumer of a robot's state): delivered states feed an
  estimator (``none``: hold the last one; ``kf``: Kalman prediction to now).

With no fault, ``estimator = none`` and the centralized mode, :func:`simulate` keeps its
plain path: the trajectories of earlier versions are unchanged bit for bit.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from common.errors import ConfigError
from common.estimation import ConstantVelocityKF, HoldLast, IntegratorKF, UnicycleEKF
from common.faults import LINKS, FaultSpec, FaultyLink, link_seed
from common.sim import (
    Command,
    EndEffectorInfo,
    OfflineController,
    OnlineController,
    Recorder,
    Setup,
    SimResult,
    arm_plant_step,
    base_plant_step,
    summarize,
)

__all__ = [
    "CommandInbox",
    "NetworkConfig",
    "StateView",
    "network_config",
    "simulate_networked",
]

_FIELDS = ("delay", "jitter", "drop", "burst", "duplicate", "reorder", "reorder_delay")


@dataclass(frozen=True)
class NetworkConfig:
    mode: str
    estimator: str
    seed: int
    watchdog: float
    query_retry: float
    links: dict  # link name -> FaultSpec
    kf_q_arm: float
    kf_q_base: float
    kf_q_ee: float

    @property
    def plain(self) -> bool:
        """Nothing between the robots but a perfect wire, and a central unit."""
        return (
            self.mode == "centralized"
            and self.estimator == "none"
            and not any(s.active for s in self.links.values())
        )

    def to_dict(self) -> dict:
        return {
            "mode": self.mode,
            "estimator": self.estimator,
            "seed": self.seed,
            "watchdog": self.watchdog,
            "links": {k: v.to_dict() for k, v in self.links.items() if v.active},
        }


def network_config(sc) -> NetworkConfig:
    """The network of a scenario: ``[network]`` and ``[faults]`` with per-link overrides
    ``LINK:key=value``."""
    f = sc.faults
    base = FaultSpec(**{k: getattr(f, k) for k in _FIELDS})
    links = dict.fromkeys(LINKS, base)
    for item in f.links:
        try:
            name, rest = item.split(":", 1)
            key, value = rest.split("=", 1)
            name, key = name.strip(), key.strip()
            x = float(value)
        except ValueError:
            raise ConfigError(f"faults.links: expected 'LINK:key=value', got {item!r}") from None
        if name not in LINKS:
            raise ConfigError(f"faults.links: unknown link {name!r} (links: {', '.join(LINKS)})")
        if key not in _FIELDS:
            raise ConfigError(f"faults.links: unknown key {key!r} (keys: {', '.join(_FIELDS)})")
        links[name] = replace(links[name], **{key: x})
    n = sc.network
    return NetworkConfig(
        n.mode, n.estimator, n.seed, n.watchdog, n.query_retry, links,
        n.kf_q_arm, n.kf_q_base, n.kf_q_ee,
    )  # fmt: skip


def make_link(cfg: NetworkConfig, name: str, pair: str = "") -> FaultyLink:
    return FaultyLink(cfg.links[name], link_seed(cfg.seed, name, pair))


class CommandInbox:
    """An agent's view of its command stream through a faulted link.

    ``offer(msg, t_sent)`` for every message that arrives; ``current(now)`` returns the
    newest command (by send time) delivered by ``now`` whose age is within ``watchdog``,
    else None (zero velocity). Older and duplicate deliveries are ignored and counted.
    """

    def __init__(self, link: FaultyLink, dt: float, watchdog: float):
        self.link, self.dt, self.watchdog = link, dt, watchdog
        self.latest = None
        self.t_latest = -math.inf
        self.ignored = 0
        self.trips = 0
        self._tripped = False

    def offer(self, msg, t_sent: float) -> None:
        self.link.offer((t_sent, msg), t_sent)

    def current(self, now: float):
        for t_sent, m in self.link.ready(now):
            if t_sent > self.t_latest:
                self.latest, self.t_latest = m, t_sent
            else:
                self.ignored += 1  # older than what we have, or a duplicate
        if self.latest is None or now - self.t_latest > self.watchdog + 1e-9:
            if self.latest is not None and not self._tripped:
                self.trips += 1
            self._tripped = self.latest is not None
            return None
        self._tripped = False
        return self.latest

    def stats(self) -> dict:
        return {**self.link.stats.to_dict(), "ignored": self.ignored, "watchdog_trips": self.trips}


class StateView:
    """A consumer's view of a robot's state stream: faulted link, then an estimator."""

    def __init__(self, link: FaultyLink, estimator, dt: float):
        self.link, self.est, self.dt = link, estimator, dt

    def control(self, t: float, u) -> None:
        self.est.control(t, u)

    def offer(self, msg, t_sent: float) -> None:
        """A state message sent at ``t_sent`` arrives."""
        self.link.offer((t_sent, msg), t_sent)

    def estimate(self, now: float, measure):
        """Fold in what was delivered by ``now`` (``measure(msg)`` → the measured
        vector) and return the estimate at ``now`` (None before the first message)."""
        for t_sent, m in self.link.ready(now):
            self.est.update(measure(m), t_sent)
        return self.est.estimate(now)

    def stats(self) -> dict:
        return {**self.link.stats.to_dict(), **self.est.stats()}


@dataclass(frozen=True)
class _Msg:
    tick: int
    data: object


def _views(cfg: NetworkConfig, st: Setup, dt: float):
    kf = cfg.estimator == "kf"
    arm = StateView(
        make_link(cfg, "arm_state"),
        IntegratorKF(st.arm.nq, dt, cfg.kf_q_arm) if kf else HoldLast(dt),
        dt,
    )
    base = StateView(
        make_link(cfg, "base_state"), UnicycleEKF(dt, cfg.kf_q_base) if kf else HoldLast(dt), dt
    )
    return arm, base


class EndEffectorView:
    """The base's view of the end effector in the decentralized mode: the estimated
    position, heading and rates, with the discrete fields (``‖q̇‖``, whether θd is
    defined) of the newest message delivered."""

    def __init__(self, link: FaultyLink, estimator, dt: float):
        self.view = StateView(link, estimator, dt)
        self.latest = None

    def offer(self, msg, t_sent: float) -> None:
        self.view.offer(msg, t_sent)

    def _measure(self, m):
        if self.latest is None or m.tick > self.latest.tick:
            self.latest = m
        return _ee_vector(m.data)

    def estimate(self, now: float) -> EndEffectorInfo | None:
        x = self.view.estimate(now, self._measure)
        return None if x is None else _ee_from(x, self.latest.data)

    def stats(self) -> dict:
        return self.view.stats()


def _ee_view(cfg: NetworkConfig, dt: float) -> EndEffectorView:
    est = ConstantVelocityKF(dt, cfg.kf_q_ee) if cfg.estimator == "kf" else HoldLast(dt)
    return EndEffectorView(make_link(cfg, "ee_state"), est, dt)


def _ee_vector(info: EndEffectorInfo) -> np.ndarray:
    return np.array((info.px, info.py, info.theta, info.vx, info.vy, info.theta_dot))


def _ee_from(x, last: EndEffectorInfo) -> EndEffectorInfo:
    return EndEffectorInfo(
        float(x[0]), float(x[1]), float(math.remainder(x[2], 2 * math.pi)), float(x[3]),
        float(x[4]), float(x[5]), last.qdot_norm, last.commanded,
    )  # fmt: skip


def _data(m):
    return m.data


def central_command(ctl, i: int, views, t: float, zero_q: np.ndarray) -> tuple[Command, bool]:
    """The central unit's commands at tick ``i`` from what its two views estimate at
    ``t``, the commands then recorded as controls of the views' process models.
    Returns ``(command, blind)``; blind (nothing heard yet from a robot) commands
    nothing."""
    arm_view, base_view = views
    q_est = arm_view.estimate(t, _data)
    pose_est = base_view.estimate(t, _data)
    blind = q_est is None or pose_est is None
    cmd = Command(zero_q, 0.0, 0.0) if blind else ctl.step(i, q_est, tuple(pose_est))
    arm_view.control(t, cmd.qdot)
    base_view.control(t, (cmd.v, cmd.w))
    return cmd, blind


def simulate_networked(st: Setup, cfg: NetworkConfig) -> SimResult:
    """The scheme of ``st`` with the network of ``cfg`` between the robots, in one
    process, in simulated time. The trajectory records the robots' true states and the
    velocities they really applied."""
    t0 = time.perf_counter()
    if cfg.mode == "centralized":
        rec, extra = _centralized(st, cfg)
    else:
        rec, extra = _decentralized(st, cfg)
    T = rec.trajectory()
    summary = summarize(st, T, time.perf_counter() - t0)
    summary["network"] = {**cfg.to_dict(), **extra}
    trips = extra.get("watchdog_trips", 0)
    summary.setdefault("metrics", {})["stalled"] = trips > 0
    return SimResult(st.scheme, T, summary, st.plan)


def _centralized(st: Setup, cfg: NetworkConfig):
    ctl, rec = st.controller, Recorder(st)
    dt, n = ctl.dt, rec.n
    arm_view, base_view = _views(cfg, st, dt)
    arm_in = CommandInbox(make_link(cfg, "arm_cmd"), dt, cfg.watchdog)
    base_in = CommandInbox(make_link(cfg, "base_cmd"), dt, cfg.watchdog)
    q = st.arm.q0.copy()
    pose = tuple(float(x) for x in st.sc.base.start)
    zero_q = np.zeros_like(q)
    blind = 0
    for i in range(n + 1):
        t = i * dt
        ts = rec.state(i, q, pose)
        if i == n:
            break
        # the robots publish their state; the coordinator hears what the network delivers
        arm_view.offer(_Msg(i, q.copy()), t)
        base_view.offer(_Msg(i, pose), t)
        cmd, was_blind = central_command(ctl, i, (arm_view, base_view), t, zero_q)
        blind += was_blind
        # the commands travel to the agents, which apply the newest fresh one
        arm_in.offer(_Msg(i, cmd.qdot), t)
        base_in.offer(_Msg(i, (cmd.v, cmd.w, cmd.steer)), t)
        a, b = arm_in.current(t), base_in.current(t)
        qdot = a.data if a is not None else zero_q
        v, w, steer = b.data if b is not None else (0.0, 0.0, 0.0)
        applied = Command(qdot, v, w, cmd.phase, steer, None)
        rec.command(i, applied, ts)
        q = arm_plant_step(q, qdot, dt, st.limits)
        pose = base_plant_step(pose, v, w, dt)
    extra = {
        "blind_ticks": blind,
        "links": {
            "arm_state": arm_view.stats(),
            "base_state": base_view.stats(),
            "arm_cmd": arm_in.stats(),
            "base_cmd": base_in.stats(),
        },
        "watchdog_trips": arm_in.trips + base_in.trips,
    }
    return rec, extra


def _decentralized(st: Setup, cfg: NetworkConfig):
    """No central unit: each robot runs its half from what it hears of the other."""
    ctl, rec = st.controller, Recorder(st)
    dt, n = ctl.dt, rec.n
    q = st.arm.q0.copy()
    pose = tuple(float(x) for x in st.sc.base.start)
    online = isinstance(ctl, OnlineController)
    ee_view = _ee_view(cfg, dt)
    phase_link = make_link(cfg, "base_phase")  # base → arm: switched, and where to hold
    arm_hold = None  # what the arm knows of the agreement
    goal_known = not isinstance(ctl, OfflineController)
    # offline: the base asks the arm for the meeting point (request on base_phase, reply
    # on ee_state) and asks again after query_retry without an answer
    req_link, rep_link = make_link(cfg, "base_phase"), make_link(cfg, "ee_state")
    queries = 0
    next_query = 0.0
    goal = None
    for i in range(n + 1):
        t = i * dt
        ts = rec.state(i, q, pose)
        if i == n:
            break
        if online:
            for m in phase_link.ready(t):
                if arm_hold is None and m.data is not None:
                    arm_hold = np.asarray(m.data)  # the agreed meeting point
            qdot, _, info = ctl.arm_step(i, q, ts, arm_hold)
            H = None  # recorded as the objective at q, as a distributed coordinator does
            ee_view.offer(_Msg(i, info), t)
            ee = ee_view.estimate(t)
            if ee is None:  # nothing heard of the arm yet
                v, w, phase = 0.0, 0.0, 1
            else:
                v, w, phase = ctl.base_step(i, pose, ee)
            # the base tells its phase every tick (and, once switched, where to hold)
            phase_link.offer(_Msg(i, ctl.hold_xy if ctl.switched else None), t)
        else:
            qdot, _ = ctl.arm_step(i, q, ts)
            H = None
            for _ in req_link.ready(t):  # the arm answers every request it hears
                rep_link.offer(_Msg(i, st.plan.base_goal), t)
            for m in rep_link.ready(t):
                goal = m.data if goal is None else goal
            if goal is None and t >= next_query - 1e-9:
                req_link.offer(_Msg(i, None), t)
                queries += 1
                next_query = t + cfg.query_retry
            if goal is not None and not goal_known:
                ctl.set_goal(goal)
                goal_known = True
            if goal_known:
                v, w, phase, steer = ctl.base_step(pose)
            else:
                v, w, phase, steer = 0.0, 0.0, 1, 0.0
        if online:
            steer = 0.0
        rec.command(i, Command(qdot, v, w, phase, steer, H), ts)
        q = arm_plant_step(q, qdot, dt, st.limits)
        pose = base_plant_step(pose, v, w, dt)
    extra = {"links": {"ee_state": ee_view.stats(), "base_phase": phase_link.stats.to_dict()}}
    if not online:
        extra = {
            "meeting_point_queries": queries,
            "goal_received": goal is not None,
            "links": {"query": req_link.stats.to_dict(), "reply": rep_link.stats.to_dict()},
        }
    return rec, extra
