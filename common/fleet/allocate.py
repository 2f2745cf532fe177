"""Who meets whom: the free bases assigned to the ready hand-overs by an optimal
assignment of their planned times to rendezvous (SciPy's ``linear_sum_assignment``),
re-solved whenever a hand-over ends or a base drops out; a base that finishes takes the
next task from where it stands.

A task is *ready* when it is the first one left in its arm's queue and its arm is free
(an arm hands over one object at a time, in the order its tasks are listed); a base is
*eligible* for it when it is free and alive, holds nothing for a pickup, and holds the
task's object for a delivery. The same :class:`Allocator` serves the plan (its events the
planned ends, :func:`plan_schedule`) and a run (its events the measured ones).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Allocator", "Assignment", "Schedule", "plan_schedule"]

_BIG = 1e12  # the cost of a pair that cannot be: never chosen over a possible one
# equal times to rendezvous (the arm's fixed approach.T often decides them) go to the
# base with the shorter way: its travel time weighs this much beside the time
_TIE = 1e-6


@dataclass(frozen=True)
class Assignment:
    """A hand-over given to a base at ``start_s``: its planned cost (``cost``, a
    :class:`~common.fleet.pairs.PairCost`), when they meet and when both are free again
    (after ``fleet.handover_s``), and which solve of the allocation gave it."""

    task: str
    base: str
    arm: str
    kind: str
    object: str
    start_s: float
    meet_s: float
    end_s: float
    solve: int
    cost: object

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "cost"}
        c = self.cost
        d.update(goal=list(c.goal), point=list(c.point), path_m=c.path_m, routed=c.routed,
                 arm_s=c.arm_s, base_s=c.base_s)  # fmt: skip
        return d


@dataclass
class _Base:
    pose: tuple
    carrying: str | None
    free: bool = True
    alive: bool = True


class Allocator:
    """The fleet's allocation, event by event.

    Args:
        fleet: the :class:`~common.fleet.spec.Fleet`.
        cost: ``cost(fleet, arm, base, task, pose) -> PairCost`` (default the planners',
            :func:`~common.fleet.pairs.pair_cost`), asked once per base pose and task.
    """

    def __init__(self, fleet, cost=None):
        from common.fleet.pairs import pair_cost

        self.fleet, self._cost = fleet, cost or pair_cost
        self.bases = {b.name: _Base(b.start, b.carries) for b in fleet.bases}
        self.arm_busy: dict = {a.name: None for a in fleet.arms}  # arm -> its task
        self.pending = [t.name for t in fleet.tasks]  # in queue order
        self.active: dict = {}  # task -> Assignment
        self.done: list = []  # assignments ended, in the order they ended
        self.lost: dict = {}  # task -> why it can no longer be done
        self.solves = 0
        self._tasks = {t.name: t for t in fleet.tasks}
        self._base_of = {b.name: b for b in fleet.bases}
        self._cache: dict = {}
        self._arm_moves = {a.name: 0 for a in fleet.arms}  # arm -> hand-overs it moved for
        self.why_not: dict = {}  # task -> why no base took it at the last solve
        self.blocked: dict = {}  # (base, task) -> why it cannot be now (until the next end)

    # ------------------------------------------------------------------ queries
    def ready(self) -> list:
        """The ready tasks: the first left of each free arm's queue, in queue order."""
        out, seen = [], set()
        for name in self.pending:
            t = self._tasks[name]
            if t.arm in seen:
                continue
            seen.add(t.arm)
            if self.arm_busy[t.arm] is None:
                out.append(t)
        return out

    def eligible(self, base: str, task) -> bool:
        b = self.bases[base]
        if not (b.free and b.alive):
            return False
        return b.carrying is None if task.kind == "pickup" else b.carrying == task.object

    def cost(self, base: str, task):
        """The planned cost of ``base`` from where it stands meeting ``task``'s arm."""
        pose = self.bases[base].pose
        key = (base, tuple(round(float(v), 9) for v in pose), task.name, self._arm_moves[task.arm])
        if key not in self._cache:
            self._cache[key] = self._cost(self.fleet, self.fleet.arm(task.arm),
                                          self._base_of[base], task, pose)  # fmt: skip
        return self._cache[key]

    # ------------------------------------------------------------------- events
    def assign(self, now: float) -> list:
        """Solve the assignment of the free bases to the ready tasks at time ``now``;
        returns the new :class:`Assignment` s (none possible: an empty list)."""
        from scipy.optimize import linear_sum_assignment

        tasks = self.ready()
        free = [n for n, b in self.bases.items() if b.free and b.alive]
        self.why_not = {}
        if not tasks or not free:
            return []
        C = np.full((len(free), len(tasks)), _BIG)
        for i, b in enumerate(free):
            for j, t in enumerate(tasks):
                if (b, t.name) in self.blocked:
                    self.why_not.setdefault(t.name, f"{b}: {self.blocked[(b, t.name)]}")
                elif self.eligible(b, t):
                    c = self.cost(b, t)
                    if c.feasible:
                        C[i, j] = c.time_s + _TIE * c.base_s
                    else:
                        self.why_not.setdefault(t.name, f"{b}: {c.why}")
        self.solves += 1
        rows, cols = linear_sum_assignment(C)
        out = []
        for i, j in zip(rows, cols, strict=True):
            if C[i, j] >= _BIG:
                continue
            b, t = free[i], tasks[j]
            c = self.cost(b, t)
            meet = now + c.time_s
            a = Assignment(t.name, b, t.arm, t.kind, t.object, now, meet,
                           meet + self.fleet.handover_s, self.solves, c)  # fmt: skip
            self.active[t.name] = a
            self.pending.remove(t.name)
            self.bases[b].free = False
            self.arm_busy[t.arm] = t.name
            self.why_not.pop(t.name, None)
            out.append(a)
        return out

    def finished(self, task: str, pose=None) -> None:
        """``task``'s hand-over ended; its base stands at floor ``pose`` (None: the
        planned meeting pose) and holds the object (pickup) or no longer (delivery)."""
        a = self.active.pop(task)
        b = self.bases[a.base]
        b.pose = tuple(pose) if pose is not None else tuple(a.cost.goal)
        b.carrying = a.object if a.kind == "pickup" else None
        b.free = True
        self.arm_busy[a.arm] = None
        self._arm_moves[a.arm] += 1  # it stands where it handed over: costs from there
        self.blocked.clear()  # the floor changed: what was in the way may not be
        self.done.append(a)

    def cancel(self, task: str, why: str, pose=None) -> None:
        """Take back ``task``'s assignment before (or while) it is done — its base's way is
        not clear (``why``), or it was stopped at floor ``pose`` — and put it back at its
        place in its arm's queue; that pair is not tried again until a hand-over ends."""
        a = self.active.pop(task)
        b = self.bases[a.base]
        b.free = True
        if pose is not None:
            b.pose = tuple(pose)
            self._arm_moves[a.arm] += 1
        self.arm_busy[a.arm] = None
        self.blocked[(a.base, task)] = why
        self._requeue(task)

    def dropped(self, base: str) -> str | None:
        """``base`` left the fleet (killed, out of service): its task, if it had one, goes
        back to the head of its arm's queue; what it held is lost, and with it the
        delivery of that object. Returns the task it dropped, or None."""
        b = self.bases[base]
        b.alive, b.free = False, False
        task = next((t for t, a in self.active.items() if a.base == base), None)
        if task is not None:
            a = self.active.pop(task)
            self.arm_busy[a.arm] = None
            self._arm_moves[a.arm] += 1
            self._requeue(task)
        self.blocked.clear()
        if b.carrying is not None:
            for name in list(self.pending):
                t = self._tasks[name]
                if t.kind == "deliver" and t.object == b.carrying:
                    self.pending.remove(name)
                    self.lost[name] = f"its object {t.object!r} was on {base}, which dropped out"
        return task

    def _requeue(self, task: str) -> None:
        order = [t.name for t in self.fleet.tasks]
        at = order.index(task)
        i = next((k for k, n in enumerate(self.pending) if order.index(n) > at), len(self.pending))
        self.pending.insert(i, task)

    def unserved(self) -> dict:
        """Each task not done and not under way, and why (when nothing can move)."""
        out = dict(self.lost)
        ready = {t.name for t in self.ready()}
        for name in self.pending:
            t = self._tasks[name]
            if name in self.why_not:
                out[name] = f"no base can meet {t.arm} for it: {self.why_not[name]}"
            elif name not in ready:
                out[name] = f"waits for {t.arm}'s tasks before it"
            elif t.kind == "deliver":
                holder = [n for n, b in self.bases.items() if b.carrying == t.object]
                out[name] = (f"its object {t.object!r} is on {holder[0]}" if holder
                             else f"no base holds its object {t.object!r}")  # fmt: skip
            else:
                out[name] = "every base left holds an object"
        return out


@dataclass
class Schedule:
    """The plan of a fleet's queue: the assignments in the order given, the time the
    last hand-over ends, the tasks left undone and why, how many solves it took."""

    assignments: list
    makespan_s: float
    unserved: dict
    solves: int
    drops: list = field(default_factory=list)  # (time s, base, the task it dropped or None)

    def to_dict(self) -> dict:
        return {
            "assignments": [a.to_dict() for a in self.assignments],
            "makespan_s": self.makespan_s,
            "unserved": dict(self.unserved),
            "solves": self.solves,
            "drops": [{"t": t, "base": b, "task": k} for t, b, k in self.drops],
        }


def plan_schedule(fleet, cost=None, drops=()) -> Schedule:
    """The fleet's queue played out on planned costs: solve at time 0, then at each
    planned end (and at each ``drops`` entry, ``(time s, base)``: that base leaves)."""
    alloc = Allocator(fleet, cost)
    given = list(alloc.assign(0.0))
    pending_drops = sorted((float(t), b) for t, b in drops)
    dropped, now = [], 0.0
    while alloc.active or pending_drops:
        end = min((a.end_s for a in alloc.active.values()), default=None)
        if pending_drops and (end is None or pending_drops[0][0] <= end):
            now, base = pending_drops.pop(0)
            dropped.append((now, base, alloc.dropped(base)))
        elif end is None:
            break
        else:
            now = end
            for a in sorted(alloc.active.values(), key=lambda a: (a.end_s, a.task)):
                if a.end_s <= end:
                    alloc.finished(a.task)
        given += alloc.assign(now)
    makespan = max((a.end_s for a in alloc.done), default=0.0)
    return Schedule(given, makespan, alloc.unserved(), alloc.solves, dropped)
