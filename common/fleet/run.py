"""A fleet's queue run in one process: every hand-over is its pair's own run (the
single-pair scheme in its arm's frame, :func:`~common.sim.simulate.simulate_setup`),
started when its base's way is clear of every other base — in space *and* time.

Each hand-over given by the :class:`~common.fleet.allocate.Allocator` is simulated first
(its trajectory from where its base and arm stand); it starts at the first moment, in
steps of ``START_STEP``, at which its base's motion keeps ``fleet.separation`` between
the footprints (each base's chassis's bounding circle) of it and every other base at
every tick: those under way along their own runs, those standing (idle, dropped out,
handing over, waiting to start). Bases under way never wait or swerve, so every
hand-over's trajectory is its pair's own, bit for bit; the way is reserved instead of
negotiated. A hand-over that finds no clear start within ``fleet.max_wait_s`` is given
back and its pair not tried again until a hand-over ends; when nothing is under way and
nothing can start, the run ends with one line saying who stands in whose way (the
deadlock detector) instead of waiting forever.

A base that drops out (``drops``: killed, out of service) stops where it is at that tick;
its task goes back to its arm's queue and the allocation is solved again; a base under
way whose run would come too close to where it stopped is stopped at the last clear
tick and its task given back too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from common.fleet.allocate import Allocator
from common.fleet.pairs import pair_cost, pair_scenario, to_floor

__all__ = ["FleetResult", "Leg", "run_fleet"]

START_STEP = 0.5  # s: the starts a hand-over tries, from the solve on


@dataclass
class Leg:
    """One hand-over as run: its assignment, when it started, its pair's run (set-up,
    trajectory, summary), the base's poses on the floor tick by tick, when they met
    (None: not within the run) and the tick it ended at (the hand-over's end, or where it
    was stopped)."""

    task: str
    base: str
    arm: str
    start_s: float
    dt: float
    setup: object
    trajectory: object
    summary: object
    poses: np.ndarray  # (n, 3) floor poses of the base
    meet_i: int | None
    end_i: int
    stopped: str | None = None  # why it was stopped before its end

    @property
    def end_s(self) -> float:
        return self.start_s + self.end_i * self.dt

    def pose_at(self, t: float) -> np.ndarray:
        """Its base's floor pose at fleet time ``t`` (its start before, its end after)."""
        i = min(max(round((t - self.start_s) / self.dt), 0), self.end_i)
        return self.poses[i]

    def to_dict(self) -> dict:
        s = self.summary.to_dict() if self.summary is not None else {}
        return {
            "task": self.task, "base": self.base, "arm": self.arm, "start_s": self.start_s,
            "met": self.meet_i is not None and self.stopped is None,
            "meet_s": None if self.meet_i is None else self.start_s + self.meet_i * self.dt,
            "end_s": self.end_s, "stopped": self.stopped,
            "rendezvous": s.get("rendezvous"), "clearance": s.get("clearance"),
            "goal_floor": list(self.poses[min(self.meet_i or self.end_i, self.end_i)]),
        }  # fmt: skip


@dataclass
class FleetResult:
    """A fleet run: its hand-overs in the order they started, the tasks left undone and
    why, the closest two bases came (footprint to footprint, m, and when), the base
    drop-outs and a deadlock line (None)."""

    legs: list
    unserved: dict
    closest: dict
    drops: list = field(default_factory=list)
    deadlock: str | None = None
    solves: int = 0

    @property
    def done(self) -> list:
        """The hand-overs that met and ran to their end."""
        return [g for g in self.legs if g.setup is not None and g.meet_i is not None
                and g.stopped is None]  # fmt: skip

    def to_dict(self) -> dict:
        return {
            "legs": [leg.to_dict() for leg in self.legs if leg.setup is not None],
            "ways_back": [
                {"base": g.base, "start_s": g.start_s, "end_s": g.end_s, "stopped": g.stopped}
                for g in self.legs
                if g.setup is None
            ],
            "tasks_done": len(self.done),
            "unserved": dict(self.unserved),
            "closest_bases": self.closest,
            "drops": [{"t": t, "base": b, "task": k} for t, b, k in self.drops],
            "deadlock": self.deadlock,
            "solves": self.solves,
            "makespan_s": max((leg.end_s for leg in self.done), default=0.0),
        }


class _Fleet:
    """The floor as the run goes: each base's legs (committed), where it stands when
    idle, its footprint, the arms' joints."""

    def __init__(self, fleet):
        from common.assembly.factory import arm_from_scenario

        self.fleet = fleet
        self.start = {b.name: np.asarray(b.start, float) for b in fleet.bases}
        # the first station's arm, in whose frame a base's footprint and way back are
        # found (its own keys alone make it: the same for every base)
        self.arm0 = arm_from_scenario(self.scenario(fleet.bases[0], fleet.bases[0].start))
        self.radius = {b.name: self._footprint(b) for b in fleet.bases}
        self.q = {a.name: None for a in fleet.arms}  # None: the arm's own q0
        self.legs: list = []

    def scenario(self, base, pose):
        """``base`` standing at floor ``pose`` in the first station's frame (for what is
        the base's alone: its footprint, its way back)."""
        return pair_scenario(self.fleet, self.fleet.arms[0], base, self.fleet.tasks[0],
                             tuple(float(v) for v in pose))  # fmt: skip

    def _footprint(self, base) -> float:
        """The base's footprint: its chassis's bounding circle (m), from its model's scene."""
        from common.sim.judge import clearance_of

        return float(clearance_of(self.scenario(base, base.start), self.arm0)[1].turning_radius)

    def base_at(self, base: str, t: float) -> np.ndarray:
        """Where ``base`` is at fleet time ``t`` by what is committed."""
        return self.track(base, t, 1, 1.0)[0]

    def track(self, base: str, t0: float, n: int, dt: float) -> np.ndarray:
        """``base``'s floor poses at ``t0 + i dt``, ``i < n``: where it started, then each
        of its legs from its start on (it stands at a leg's end until the next)."""
        out = np.tile(self.start[base], (n, 1))
        times = t0 + dt * np.arange(n)
        for leg in sorted((g for g in self.legs if g.base == base), key=lambda g: g.start_s):
            at = times >= leg.start_s - 1e-9
            if at.any():
                j = np.clip(np.rint((times[at] - leg.start_s) / leg.dt).astype(int), 0, leg.end_i)
                out[at] = leg.poses[j]
        return out

    def clear_of_others(self, base: str, poses: np.ndarray, dt: float, now: float):
        """The first start ``now + k START_STEP`` (up to ``fleet.max_wait_s``) at which
        ``base`` — standing until then, along ``poses`` (tick by tick) after, then at its
        last pose until every committed leg has ended — keeps the separation from every
        other base; ``(start, "")`` or ``(None, who stood in its way)``."""
        fleet, m = self.fleet, len(poses)
        step = max(round(START_STEP / dt), 1)
        starts = int(fleet.max_wait_s / (step * dt)) + 1
        upto = max(self.horizon() - now, 0.0)
        n = (starts - 1) * step + m + round(upto / dt) + 1
        others = {o.name: self.track(o.name, now, n, dt)[:, :2] for o in fleet.bases
                  if o.name != base}  # fmt: skip
        why = ""
        for k in range(starts):
            o = k * step
            mine = np.empty((n, 2))
            mine[:o], mine[o : o + m], mine[o + m :] = poses[0, :2], poses[:, :2], poses[-1, :2]
            for name, there in others.items():
                need = self.radius[base] + self.radius[name] + fleet.separation
                close = np.hypot(*(mine - there).T) < need
                if close.any():
                    i = int(np.argmax(close))
                    why = (f"{name} at ({there[i][0]:.2f}, {there[i][1]:.2f}) in its way at "
                           f"{now + i * dt:.1f} s")  # fmt: skip
                    break
            else:
                return now + o * dt, ""
        return None, why

    def horizon(self) -> float:
        return max((leg.end_s for leg in self.legs), default=0.0)

    def free_at(self, base: str) -> float:
        """When ``base``'s committed legs (a way back to its place) end."""
        return max((g.end_s for g in self.legs if g.base == base), default=0.0)


def _simulate(fleet, floor: _Fleet, a, now: float) -> Leg:
    """The pair's run of assignment ``a`` from where its base and arm stand, as a leg
    starting ``now``."""
    from common.assembly.setup import setup
    from common.sim.simulate import simulate_setup

    arm = fleet.arm(a.arm)
    pose = tuple(float(v) for v in floor.base_at(a.base, now))
    sc = pair_scenario(fleet, arm, fleet.base(a.base), fleet.task(a.task), pose, floor.q[a.arm])
    st = setup(sc, fleet.scheme, variant=fleet.variant if fleet.scheme == "online" else "thesis")
    res = simulate_setup(st)
    T = res.trajectory
    poses = np.array([to_floor(arm.at, p) for p in T.base])
    ttr = res.summary.metrics.time_to_rendezvous if res.summary.rendezvous.success else None
    dt = float(sc.sim.dt)
    meet_i = None if ttr is None else round(ttr / dt)
    end_i = len(poses) - 1 if meet_i is None else min(meet_i + round(fleet.handover_s / dt),
                                                      len(poses) - 1)  # fmt: skip
    return Leg(a.task, a.base, a.arm, now, dt, st, T, res.summary, poses[: end_i + 1], meet_i,
               end_i)  # fmt: skip


def _way_home(fleet, floor: _Fleet, base, now: float):
    """``base``'s way from where it stands back to its start (its parking place), driven
    by its model's own offline law — round the obstacles on a planned route where that
    law would touch one, as a hand-over's base does: floor poses tick by tick, or None
    when it is there already or no way is found."""
    from common.assembly.factory import offline_gains, timing
    from common.assembly.routing import route_follower
    from common.base import base_model
    from common.core.errors import InfeasibleError
    from common.fleet.pairs import to_local
    from common.sim.plant import BaseLimits

    here = floor.base_at(base.name, now)
    home = np.asarray(base.start, float)
    if np.hypot(*(here[:2] - home[:2])) < 0.01:
        return None
    arm = fleet.arms[0]  # any frame will do: the way is the same on the floor
    sc = floor.scenario(base, here)
    model = base_model(sc.base.model)
    gains = offline_gains(sc, sc.base.model)
    goal = to_local(arm.at, home)
    ticks = timing(sc)
    try:
        ctl = route_follower(sc, floor.arm0, sc.base.model, gains, goal, ticks)
    except InfeasibleError:
        return None
    ctl = ctl or model.offline_controller(gains.base, gains, goal)
    limits = BaseLimits.from_scenario(sc)
    pose, prev, out = tuple(float(v) for v in sc.base.start), model.zero(), []
    for _ in range(ticks.n_steps + 1):
        out.append(to_floor(arm.at, pose))
        u, _ = ctl.step(pose, ticks.dt)
        prev = model.limit(u, prev, limits, ticks.dt)
        pose = tuple(float(v) for v in model.step(pose, prev, ticks.dt))
        if math.hypot(pose[0] - goal[0], pose[1] - goal[1]) < 1e-3:
            out.append(to_floor(arm.at, pose))
            break
    return np.asarray(out), float(ticks.dt)


def _home(fleet, floor: _Fleet, base: str, now: float, say) -> None:
    """Send an idle ``base`` back to its parking place, when its way there is clear."""
    way = _way_home(fleet, floor, fleet.base(base), now)
    if way is None:
        return
    poses, dt = way
    start, why = floor.clear_of_others(base, poses, dt, now)
    if start is None:
        say(f"{now:7.1f} s  {base} stays where it is: {why}")
        return
    floor.legs.append(Leg(f"home-{base}", base, "", start, dt, None, None, None, poses, None,
                          len(poses) - 1))  # fmt: skip
    say(f"{start:7.1f} s  {base} drives back to its place")


def _start(fleet, floor: _Fleet, a, now: float):
    """The leg of assignment ``a``: its run, started at the first clear moment from
    ``now``; or ``(None, why)``."""
    now = max(now, floor.free_at(a.base))  # on its way back to its place: from there
    leg = _simulate(fleet, floor, a, now)
    start, why = floor.clear_of_others(a.base, leg.poses, leg.dt, now)
    if start is None:
        return None, f"its way is not clear within {fleet.max_wait_s:g} s: {why}"
    leg.start_s = start
    return leg, ""


def _closest(floor: _Fleet) -> dict:
    """The closest two bases came, footprint to footprint, over the whole run."""
    fleet = floor.fleet
    dt = min((leg.dt for leg in floor.legs), default=0.01)
    n = round(floor.horizon() / dt) + 1
    names = [b.name for b in fleet.bases]
    where = {name: floor.track(name, 0.0, n, dt)[:, :2] for name in names}
    best = {"gap_m": None, "t": None, "bases": None}
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            gap = np.hypot(*(where[a] - where[b]).T) - floor.radius[a] - floor.radius[b]
            k = int(np.argmin(gap))
            if best["gap_m"] is None or gap[k] < best["gap_m"]:
                best = {"gap_m": float(gap[k]), "t": float(k * dt), "bases": [a, b]}
    return best


def _cut(leg: Leg, t: float, why: str) -> None:
    """Stop ``leg`` at fleet time ``t`` (its base stands there from then on)."""
    i = min(max(int((t - leg.start_s) / leg.dt), 0), leg.end_i)
    leg.end_i, leg.stopped = i, why
    leg.poses = leg.poses[: i + 1]
    if leg.meet_i is not None and leg.meet_i > i:
        leg.meet_i = None


def run_fleet(fleet, drops=(), progress=None) -> FleetResult:
    """Run ``fleet``'s queue in one process (see the module): ``drops`` as ``(time s,
    base)``; ``progress(line)`` told of every hand-over started or ended."""
    say = progress or (lambda line: None)
    floor = _Fleet(fleet)

    def cost(fl, arm, base, task, pose):
        return pair_cost(fl, arm, base, task, pose, floor.q[arm.name])

    alloc = Allocator(fleet, cost)
    active: dict = {}  # task -> Leg
    pending = sorted((float(t), b) for t, b in drops)
    dropped: list = []
    now, deadlock = 0.0, None
    while True:
        while new := alloc.assign(now):  # again after a pair given back: another may take it
            for a in new:
                leg, why = _start(fleet, floor, a, now)
                if leg is None:
                    alloc.cancel(a.task, why)
                    say(f"{now:7.1f} s  {a.task}: not {a.base}: {why}")
                    continue
                floor.legs.append(leg)
                active[a.task] = leg
                say(f"{leg.start_s:7.1f} s  {a.task}: {a.base} → {a.arm}")
        for b in sorted(n for n, x in alloc.bases.items() if x.free and x.alive):
            if floor.free_at(b) <= now:  # idle: back to its place, out of the stations' way
                _home(fleet, floor, b, now, say)
        end = min((leg.end_s for leg in active.values()), default=None)
        back = min((g.end_s for g in floor.legs if g.setup is None and g.end_s > now), default=None)
        if back is not None and (end is None or back < end) and alloc.blocked and not (
                pending and pending[0][0] <= back):  # fmt: skip
            now = back  # a base back at its place: a way it blocked may be clear now
            alloc.blocked.clear()
            continue
        if pending and (end is None or pending[0][0] <= end):
            now, base = pending.pop(0)
            dropped.append((now, base, _drop(floor, alloc, active, base, now, say)))
            continue
        if end is None:
            if alloc.pending and alloc.blocked:  # waits that nothing under way will end
                deadlock = _deadlock_line(alloc, now)
                say(f"{now:7.1f} s  {deadlock}")
            break
        now = end
        for task, leg in sorted(active.items(), key=lambda kv: (kv[1].end_s, kv[0])):
            if leg.end_s <= end:
                del active[task]
                _finish(fleet, floor, alloc, leg)
                say(f"{leg.end_s:7.1f} s  {task}: " + ("met" if leg.meet_i is not None
                                                       else "not met within its run"))  # fmt: skip
    unserved = alloc.unserved()
    return FleetResult(floor.legs, unserved, _closest(floor), dropped, deadlock, alloc.solves)


def _finish(fleet, floor: _Fleet, alloc: Allocator, leg: Leg) -> None:
    """A hand-over's end: its base stands where its run left it, the arm too."""
    floor.q[leg.arm] = leg.trajectory.q[leg.end_i].copy()
    if leg.meet_i is None:  # not met: the task is not done; said, not tried again
        alloc.cancel(leg.task, "they did not meet within the run", leg.poses[-1])
        alloc.lost[leg.task] = f"{leg.base} and {leg.arm} did not meet within the run"
        alloc.pending.remove(leg.task)
        return
    alloc.finished(leg.task, tuple(float(v) for v in leg.poses[-1]))


def _until_clear(leg: Leg, here, need: float, t: float) -> float | None:
    """When ``leg``, from fleet time ``t`` on, last keeps ``need`` from the point ``here``
    before coming closer (its tick before), or None when it never comes closer."""
    i0 = max(int((t - leg.start_s) / leg.dt), 0)
    close = np.hypot(*(leg.poses[i0:, :2] - here).T) < need
    if not close.any():
        return None
    return leg.start_s + (i0 + max(int(np.argmax(close)) - 1, 0)) * leg.dt


def _drop(floor: _Fleet, alloc: Allocator, active: dict, base: str, t: float, say):
    """``base`` leaves at ``t``: it stands still there; any other run that would come too
    close to it is stopped at its last clear tick (a hand-over's task given back)."""
    mine = next((k for k, leg in active.items() if leg.base == base), None)
    if mine is not None:
        leg = active.pop(mine)
        _cut(leg, t, "its base dropped out")
        floor.q[leg.arm] = leg.trajectory.q[leg.end_i].copy()
    for leg in [g for g in floor.legs if g.base == base and g.end_s > t]:
        if leg.start_s > t:  # a way back not begun
            floor.legs.remove(leg)
        elif leg.setup is None:
            _cut(leg, t, "its base dropped out")
    task = alloc.dropped(base)
    say(f"{t:7.1f} s  {base} dropped out" + (f" during {task}" if task else ""))
    here = floor.base_at(base, t)[:2]
    why = f"{base} dropped out in its way"
    for leg in [g for g in floor.legs if g.base != base
                and (active.get(g.task) is g if g.setup is not None else g.end_s > t)]:  # fmt: skip
        stop = _until_clear(leg, here, floor.radius[leg.base] + floor.radius[base]
                            + floor.fleet.separation, t)  # fmt: skip
        if stop is None:
            continue
        _cut(leg, stop, why)
        if leg.setup is not None:  # a hand-over: its arm stands there, its task given back
            del active[leg.task]
            floor.q[leg.arm] = leg.trajectory.q[leg.end_i].copy()
            alloc.cancel(leg.task, why, tuple(leg.poses[-1]))
            say(f"{stop:7.1f} s  {leg.task}: {leg.base} stopped, {why}")
    return task


def _deadlock_line(alloc: Allocator, now: float) -> str:
    waits = [f"{base} for {task}: {why}" for (base, task), why in alloc.blocked.items()]
    return (
        f"deadlock at {now:.1f} s: nothing is under way and no task can start ("
        + "; ".join(waits)
        + ")"
    )
