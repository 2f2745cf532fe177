"""The schemes' policies over the network, written once as pure step functions.

A policy gets what its robot measured and what it heard from the others, and returns
its command and what it sends out; it owns the faulted links and estimators of what it
hears. Two drivers run the same code: the in-process simulation
(:mod:`common.sim.simulate`) and the agents and coordinator of a distributed run — so the same
seeds give the same trajectory in one process and over Zenoh by construction.

- :class:`CentralUnit` — the centralized coordinator: both robots' states through
  their links and estimators (:class:`StateView`), both commands out;
- :class:`CommandInbox` — an agent's command stream through its link, newest fresh
  command applied, the :class:`Watchdog` in the run's clock;
- :class:`ArmHalf`, :class:`BaseHalf` — the decentralized mode: each robot runs its
  half of the scheme, ``step(k, now, own_state, heard) -> (command, outbox)``.

``heard`` is a list of ``(Stamped(tick, payload), t_sent)``: the messages that reached
the robot since its last step, before the link's faults act on them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.base import base_model
from common.control.controllers import Command, EndEffectorInfo, OfflineController, OnlineController
from common.control.estimators import estimator
from common.core.watchdog import Watchdog
from common.net.faults import FaultyLink
from common.net.netconfig import NetworkConfig, make_link

__all__ = [
    "ArmHalf",
    "BaseHalf",
    "CentralUnit",
    "CommandInbox",
    "EndEffectorView",
    "Stamped",
    "StateView",
]


@dataclass(frozen=True)
class Stamped:
    """A message's tick and its payload in the receiver's terms."""

    tick: int
    data: object


class CommandInbox:
    """An agent's view of its command stream through a faulted link.

    ``offer(msg, t_sent)`` for every message that arrives; ``current(now)`` returns the
    newest command (by send time) delivered by ``now`` whose age is within the
    watchdog, else None (zero velocity). Older and duplicate deliveries are ignored and
    counted.
    """

    def __init__(self, link: FaultyLink, watchdog: float):
        self.link = link
        self.watchdog = Watchdog(watchdog)
        self.latest = None
        self.ignored = 0

    @property
    def trips(self) -> int:
        return self.watchdog.trips

    def offer(self, msg, t_sent: float) -> None:
        self.link.offer((t_sent, msg), t_sent)

    def current(self, now: float):
        for t_sent, m in self.link.ready(now):
            if self.watchdog.last is None or t_sent > self.watchdog.last:
                self.latest = m
                self.watchdog.feed(t_sent)
            else:
                self.ignored += 1  # older than what we have, or a duplicate
        return self.latest if self.watchdog.fresh(now) else None

    def stats(self) -> dict:
        return {**self.link.stats.to_dict(), "ignored": self.ignored, "watchdog_trips": self.trips}


class StateView:
    """A consumer's view of a robot's state stream: faulted link, then an estimator."""

    def __init__(self, link: FaultyLink, estimator):
        self.link, self.est = link, estimator

    def control(self, t: float, u) -> None:
        self.est.control(t, u)

    def offer(self, msg, t_sent: float) -> None:
        """A state message sent at ``t_sent`` arrives."""
        self.link.offer((t_sent, msg), t_sent)

    def estimate(self, now: float, measure=lambda m: m.data):
        """Fold in what was delivered by ``now`` (``measure(msg)`` → the measured
        vector) and return the estimate at ``now`` (None before the first message)."""
        for t_sent, m in self.link.ready(now):
            self.est.update(measure(m), t_sent)
        return self.est.estimate(now)

    def stats(self) -> dict:
        return {**self.link.stats.to_dict(), **self.est.stats()}


class EndEffectorView:
    """The base's view of the end effector in the decentralized mode: the estimated
    position, heading and rates, with the discrete fields (``‖q̇‖``, whether θd is
    defined) of the newest message delivered."""

    def __init__(self, cfg: NetworkConfig, dt: float):
        est = estimator(cfg.estimator).end_effector(cfg.estimator_params, dt)
        self.view = StateView(make_link(cfg, "ee_state"), est)
        self.latest = None

    def offer(self, msg, t_sent: float) -> None:
        self.view.offer(msg, t_sent)

    def _measure(self, m):
        if self.latest is None or m.tick > self.latest.tick:
            self.latest = m
        i = m.data
        return np.array((i.px, i.py, i.theta, i.vx, i.vy, i.theta_dot))

    def estimate(self, now: float) -> EndEffectorInfo | None:
        x = self.view.estimate(now, self._measure)
        if x is None:
            return None
        last = self.latest.data
        return EndEffectorInfo(
            float(x[0]), float(x[1]), float(math.remainder(x[2], 2 * math.pi)), float(x[3]),
            float(x[4]), float(x[5]), last.qdot_norm, last.commanded,
        )  # fmt: skip

    def stats(self) -> dict:
        return self.view.stats()


class CentralUnit:
    """The centralized coordinator over a faulted network: it hears both robots through
    their state views and commands both from what they estimate now."""

    def __init__(self, ctl, cfg: NetworkConfig, nq: int, model=None):
        """``model``: the base model (:class:`~common.base.model.BaseModel`; the
        unicycle when None), whose body twist the base's filter predicts with."""
        dt = ctl.dt
        est, own = estimator(cfg.estimator), cfg.estimator_params
        self.ctl = ctl
        self.model = model if model is not None else base_model("unicycle")
        # a model that moves sideways: its filter predicts with (vx, vy, ω), not (v, ω)
        lateral = {"lateral": True} if self.model.lateral else {}
        fast = getattr(ctl, "kernel", None) is not None  # the compiled ticks: predictions too
        self.arm = StateView(
            make_link(cfg, "arm_state"),
            est.arm(own, nq, dt, compiled=fast),
        )
        self.base = StateView(
            make_link(cfg, "base_state"),
            est.base(own, dt, compiled=fast, **lateral),
        )
        self.zero_q = np.zeros(nq)
        self.blind = 0

    def hear(self, role: str, tick: int, state, t_sent: float) -> None:
        """A state of ``role`` (the arm's q or the base's pose) sent at ``t_sent``."""
        (self.arm if role == "arm" else self.base).offer(Stamped(tick, state), t_sent)

    def step(self, i: int, t: float) -> Command:
        """The commands at tick ``i`` from what the views estimate at ``t``, recorded as
        the controls of the views' process models; nothing heard yet from a robot
        (blind) commands nothing."""
        q_est = self.arm.estimate(t)
        pose_est = self.base.estimate(t)
        blind = q_est is None or pose_est is None
        self.blind += blind
        if blind:
            cmd = Command(self.zero_q, self.model.zero())
        else:
            cmd = self.ctl.step(i, q_est, tuple(pose_est))
        self.arm.control(t, cmd.qdot)
        vx, vy, w = self.model.twist(cmd.u)
        self.base.control(t, (vx, vy, w) if self.model.lateral else (vx, w))
        return cmd

    def stats(self) -> dict:
        return {"arm_state": self.arm.stats(), "base_state": self.base.stats()}


class ArmHalf:
    """The arm's half of the decentralized scheme. Online it hears the base's phase
    (and, once switched, the agreed point to hold) and tells its end effector; offline
    it only runs its law."""

    def __init__(self, ctl, cfg: NetworkConfig):
        self.ctl = ctl
        self.online = isinstance(ctl, OnlineController)
        self.phase_link = make_link(cfg, "base_phase")
        self.hold = None

    def step(self, k: int, now: float, q: np.ndarray, heard: list, ts=None):
        """``(full q̇, EndEffectorInfo or None)`` at tick ``k`` (``ts``: the task state
        at ``q``, needed online and by every offline law but joint tracking)."""
        if not self.online:
            return self.ctl.arm_step(k, q, ts)[0], None
        for m, t_sent in heard:
            self.phase_link.offer(m, t_sent)
        for m in self.phase_link.ready(now):
            if self.hold is None and m.data is not None:
                self.hold = np.asarray(m.data)  # the agreed meeting point
        qdot, _, info = self.ctl.arm_step(k, q, ts, self.hold)
        return qdot, info


class BaseHalf:
    """The base's half of the decentralized scheme. Online it tracks its estimate of
    the end effector and tells its phase (with the agreed point once switched);
    offline it asks for the meeting point — ``ask()`` returns the base goal or None —
    over the faulted request and reply links, asks again every ``query_retry``, then
    drives to it."""

    def __init__(self, ctl, cfg: NetworkConfig, ask=None, camera_view=None):
        self.ctl, self.ask = ctl, ask
        self.online = isinstance(ctl, OnlineController)
        self.query_retry = cfg.query_retry
        # sensing = camera: common.perception.camera_view.CameraEEView
        self.camera_view = camera_view
        if self.online:
            self.ee_view = EndEffectorView(cfg, ctl.dt)
        else:
            assert isinstance(ctl, OfflineController)
            self.req_link, self.rep_link = make_link(cfg, "base_phase"), make_link(cfg, "ee_state")
            self.goal = None
            self.goal_known = False
            self.zero_u = base_model(ctl.base_model).zero()
            self.next_query = 0.0
            self.queries = 0

    def step(self, k: int, now: float, pose, heard: list):
        """``((u, phase), hold or None)`` at tick ``k`` (``u``: the command in the base
        model's own components); online, ``hold`` is what the base tells the arm (the
        agreed point once switched)."""
        if self.online and self.camera_view is not None:  # what the cameras saw, nothing heard
            ee, _ = self.camera_view.estimate(now)
            if ee is None:  # never seen yet: search (camera.search)
                (v, w), phase = self.camera_view.search(now, pose), 1
            else:
                v, w, phase = self.ctl.base_step(k, pose, ee)
            return ((v, w), phase), (self.ctl.hold_xy if self.ctl.switched else None)
        if self.online:
            for m, t_sent in heard:
                self.ee_view.offer(m, t_sent)
            ee = self.ee_view.estimate(now)
            v, w, phase = (0.0, 0.0, 1) if ee is None else self.ctl.base_step(k, pose, ee)
            return ((v, w), phase), (self.ctl.hold_xy if self.ctl.switched else None)
        for _ in self.req_link.ready(now):  # a request reached the arm: its answer
            answer = self.ask()
            if answer is not None:
                self.rep_link.offer(Stamped(k, answer), now)
        for m in self.rep_link.ready(now):
            self.goal = m.data if self.goal is None else self.goal
        if self.goal is None and now >= self.next_query - 1e-9:
            self.req_link.offer(Stamped(k, None), now)
            self.queries += 1
            self.next_query = now + self.query_retry
        if self.goal is not None and not self.goal_known:
            self.ctl.set_goal(self.goal)
            self.goal_known = True
        if not self.goal_known:
            return (self.zero_u, 1), None
        return self.ctl.base_step(pose), None
