"""``rendezvous fleet``: several stations and bases, a queue of hand-overs — who meets
whom, and where (docs/fleet.md)."""

from __future__ import annotations

import itertools
import json
import sys

from common.core.errors import ConfigError

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "fleet",
        help="several arms and bases: allocate and run a queue of hand-overs",
        description="A fleet file places stations (fixed arms) and mobile bases on one floor "
        "with its obstacles and lists the hand-overs to do (docs/fleet.md). 'fleet plan' "
        "prints who meets whom, where and when, from the planners' costs; 'fleet run' runs "
        "the queue in one process.",
    )
    fsub = p.add_subparsers(dest="fleet_command", metavar="ACTION", required=True)
    q = fsub.add_parser(
        "plan",
        help="the allocation and the meeting points of a fleet's queue",
        description="Plan every pair's meeting point (the scenario's offline planner, in the "
        "arm's frame) and its time to rendezvous (the later of the arm's approach.T and the "
        "base's way: its route round the obstacles at route.speed where its own law would "
        "touch one, else the straight distance at base_control.v_max); assign the free bases "
        "to the ready tasks by an optimal assignment of those times (linear_sum_assignment), "
        "re-solved at each planned end (and at each --drop); print the schedule. Exit code "
        "0 when every task is allocated, 1 when some cannot be, 2 for invalid input.",
    )
    q.add_argument("fleet", metavar="FLEET", help="a shipped fleet's name (two-stations) or a "
                   "fleet TOML file")  # fmt: skip
    _add_drop(q, "that base leaves the fleet at that time of the plan (its task goes back to "
              "its arm's queue, the allocation is solved again); repeatable")  # fmt: skip
    q.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    q.set_defaults(func=run_plan)
    r = fsub.add_parser(
        "run",
        help="run a fleet's queue in one process",
        description="Run the fleet's queue in one process: each hand-over the allocation "
        "gives is its pair's own run (fleet.scheme, in the arm's frame), started at the "
        "first moment its base's motion keeps fleet.separation from every other base at "
        "every tick — those under way and those standing (bases under way never swerve, "
        "so each trajectory is its pair's own); an idle base drives back to its place. A "
        "hand-over whose way is not clear within fleet.max_wait_s is given back; when "
        "nothing is under way and nothing can start, the run ends with one line saying who "
        "stands in whose way. Prints each hand-over (start, meeting, the base's clearance "
        "to the obstacles) and the closest two bases came. Exit code 0 when every task is "
        "done, 1 when some is not (each said with why), 2 for invalid input.",
    )
    r.add_argument("fleet", metavar="FLEET", help="a shipped fleet's name or a fleet TOML file")
    _add_drop(r, "that base stops for good at that time (killed): it stands where it is, its "
              "task goes back to its arm's queue and the allocation is solved again; "
              "repeatable")  # fmt: skip
    r.add_argument("--out", help="also write fleet.json, each hand-over's trajectory "
                   "(legs/*.npz) and fleet.png into this folder")  # fmt: skip
    r.add_argument("--force", action="store_true", help="write into an --out that holds files")
    r.add_argument("--no-plots", action="store_true", help="with --out: no fleet.png (the floor "
                   "seen from above, every base's track)")  # fmt: skip
    r.add_argument(
        "--agents",
        action="store_true",
        help="then run every hand-over again over agent processes (a coordinator here, the "
        "arm and the base each a process, ephemeral TLS keys and a pair secret per "
        "hand-over, lockstep) and check each trajectory against the in-process one, bit for bit",
    )
    r.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    r.set_defaults(func=run_run)


def _add_drop(p, help: str) -> None:
    p.add_argument("--drop", metavar="BASE@SECONDS", action="append", default=[], help=help)


def _drops(fleet, texts) -> list:
    names = [b.name for b in fleet.bases]
    out = []
    for text in texts:
        base, sep, when = text.partition("@")
        if not sep or base not in names:
            raise ConfigError(f"--drop expects BASE@SECONDS with BASE one of {', '.join(names)}; "
                              f"got {text!r}")  # fmt: skip
        try:
            t = float(when)
        except ValueError:
            raise ConfigError(f"--drop {text}: {when!r} is not a number of seconds") from None
        if not 0.0 <= t < 1e6:
            raise ConfigError(f"--drop {text}: the time must be within 0 .. 1e6 s")
        out.append((t, base))
    return out


def _progress():
    """A line on stderr per planned pair when it is a terminal (each may plan a route)."""
    if not sys.stderr.isatty():
        return None
    counted = itertools.count(1)

    def show(task, base) -> None:
        sys.stderr.write(f"\rplanning pairs: {next(counted)} ({base} for {task})   ")
        sys.stderr.flush()

    return show


def run_plan(args) -> int:
    from common.fleet.allocate import plan_schedule
    from common.fleet.pairs import pair_cost
    from common.fleet.spec import load_fleet

    fleet = load_fleet(args.fleet)
    drops = _drops(fleet, args.drop)
    show = _progress()

    def cost(fl, arm, base, task, pose):
        if show is not None:
            show(task.name, base.name)
        return pair_cost(fl, arm, base, task, pose)

    sched = plan_schedule(fleet, cost, drops)
    if show is not None:
        sys.stderr.write("\n")
    if args.json:
        print(json.dumps({"fleet": fleet.name, "source": fleet.source, **sched.to_dict()}))
    else:
        _print(fleet, sched)
    return 1 if sched.unserved else 0


def _print(fleet, sched) -> None:
    print(
        f"fleet {fleet.name}: {len(fleet.arms)} arms, {len(fleet.bases)} bases, "
        f"{len(fleet.tasks)} tasks ({fleet.scenario.source}'s offline scheme; planned costs)"
    )
    dropped = {(k, b) for _, b, k in sched.drops}
    head = (f"{'task':<12} {'kind':<8} {'arm':<6} {'base':<6} {'start s':>8} {'meet s':>8} "
            f"{'way m':>6}  meeting pose on the floor (x, y, θ)")  # fmt: skip
    print(head)
    for a in sched.assignments:
        c = a.cost
        way = f"{c.path_m:6.2f}" + ("r" if c.routed else " ")
        mark = "  (dropped)" if (a.task, a.base) in dropped else ""
        print(f"{a.task:<12} {a.kind:<8} {a.arm:<6} {a.base:<6} {a.start_s:8.1f} {a.meet_s:8.1f} "
              f"{way} ({c.goal[0]:.3f}, {c.goal[1]:.3f}, {c.goal[2]:.3f}){mark}")  # fmt: skip
    print("way: the base's path length to the meeting pose, r: a route round the obstacles")
    for t, b, k in sched.drops:
        print(f"{b} dropped out at {t:.1f} s" + (f" during {k} (back in the queue)" if k else ""))
    if sched.unserved:
        for task, why in sched.unserved.items():
            print(f"not allocated: {task}: {why}")
    else:
        print(f"every task allocated; the queue ends at {sched.makespan_s:.1f} s (planned, "
              f"{sched.solves} solves of the assignment)")  # fmt: skip


def run_run(args) -> int:
    from common.fleet.run import run_fleet
    from common.fleet.spec import load_fleet
    from coordinator.cli._common import output_dir

    fleet = load_fleet(args.fleet)
    drops = _drops(fleet, args.drop)
    out = output_dir(args.out, "fleet", args.force) if args.out is not None else None

    def say(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    result = run_fleet(fleet, drops, progress=say)
    d = {"fleet": fleet.name, "source": fleet.source, "scheme": fleet.scheme, **result.to_dict()}
    if args.agents:
        from coordinator.run.fleet import legs_over_agents

        d["over_agents"] = legs_over_agents(fleet, result, progress=say)
    if out is not None:
        _write(out, result, d)
        if not args.no_plots:
            from coordinator.figures.fleet import fleet_figure

            fleet_figure(fleet, result, out / "fleet.png")
    if args.json:
        print(json.dumps(d))
    else:
        _print_run(fleet, d)
    unequal = [r for r in d.get("over_agents", []) if not r["equal"]]
    return 1 if d["unserved"] or unequal else 0


def _write(out, result, d: dict) -> None:
    """``fleet.json`` and each hand-over's trajectory with its base's floor poses."""
    import numpy as np

    from common.io.output import atomic_write

    legs = out / "legs"
    legs.mkdir(exist_ok=True)
    k = 0
    for leg in result.legs:
        if leg.setup is None:
            continue
        k += 1
        arrays = {**leg.trajectory.head(leg.end_i + 1).to_dict(), "base_floor": leg.poses}
        atomic_write(legs / f"{k:02d}-{leg.task}-{leg.base}.npz",
                     lambda f, a=arrays: np.savez_compressed(f, **a))  # fmt: skip
    text = (json.dumps(d, indent=2) + "\n").encode()
    atomic_write(out / "fleet.json", lambda f: f.write(text))
    print(f"rendezvous: wrote {out}/fleet.json and {k} trajectories in {legs}/", file=sys.stderr)


def _print_run(fleet, d: dict) -> None:
    print(
        f"fleet {fleet.name}: {len(fleet.arms)} arms, {len(fleet.bases)} bases, "
        f"{len(fleet.tasks)} tasks, each hand-over the {fleet.scheme} scheme, one process"
    )
    print(
        f"{'task':<12} {'base':<6} {'arm':<6} {'start s':>8} {'met at s':>9} "
        f"{'xy mm':>7} {'clearance m':>12}"
    )
    for leg in d["legs"]:
        rv = leg["rendezvous"] or {}
        clear = min((c["base_m"] for c in (leg["clearance"] or {}).values()), default=None)
        met = f"{leg['meet_s']:9.1f}" if leg["met"] else f"{'no':>9}"
        xy = f"{rv['xy_distance'] * 1e3:7.2f}" if rv.get("xy_distance") is not None else "      -"
        cl = f"{clear:12.3f}" if clear is not None else f"{'-':>12}"
        why = f"  ({leg['stopped']})" if leg["stopped"] else ""
        print(f"{leg['task']:<12} {leg['base']:<6} {leg['arm']:<6} {leg['start_s']:8.1f} {met} "
              f"{xy} {cl}{why}")  # fmt: skip
    c = d["closest_bases"]
    if c["bases"]:
        print(f"closest two bases came: {c['gap_m']:.3f} m between their footprints "
              f"({' and '.join(c['bases'])}, at {c['t']:.1f} s; fleet.separation "
              f"{fleet.separation:g} m)")  # fmt: skip
    for drop in d["drops"]:
        print(f"{drop['base']} dropped out at {drop['t']:.1f} s"
              + (f" during {drop['task']}" if drop["task"] else ""))  # fmt: skip
    if d["deadlock"]:
        print(d["deadlock"])
    for task, why in d["unserved"].items():
        print(f"not done: {task}: {why}")
    if not d["unserved"]:
        print(f"every task done in {d['makespan_s']:.1f} s ({d['tasks_done']} hand-overs, "
              f"{d['solves']} solves of the assignment)")  # fmt: skip
    if "over_agents" in d:
        runs = d["over_agents"]
        same = sum(r["equal"] for r in runs)
        bad = [f"{r['task']}: {r['failure'] or 'differs in ' + ', '.join(r['differ'])}"
               for r in runs if not r["equal"]]  # fmt: skip
        print(
            f"over agent processes: {same} of {len(runs)} hand-overs the same trajectory, "
            "bit for bit" + "".join(f"; {b}" for b in bad)
        )
