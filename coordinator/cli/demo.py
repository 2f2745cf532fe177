"""``rendezvous demo``: the thesis's offline and online schemes, compared (the main job)."""

from __future__ import annotations

import json
import sys

from coordinator.cli._common import (
    COMPARISON,
    PlanFailedError,
    add_out_args,
    output_dir,
    write_outputs,
)

__all__ = ["register"]

DEMO_RUNS = (
    ("offline", "thesis-offline", "offline", {"variant": "thesis"}),
    ("online-thesis", "thesis-online", "online", {"variant": "thesis"}),
    ("online-improved", "thesis-online", "online", {"variant": "improved"}),
)


def register(sub) -> None:
    p = sub.add_parser(
        "demo",
        help="run the thesis's offline and online schemes and compare them (the main job)",
        description="Run the offline scheme (thesis-offline) and the online scheme "
        "(thesis-online, faithful and improved variants) as distributed agents over Zenoh "
        "(spawned on loopback: no router, no Docker), write each run's folder (trajectory, "
        "scenario, run.mcap, summary, figures) under --out, print a comparison table and "
        "save it there as comparison.txt.",
    )
    add_out_args(p)
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--json", action="store_true", help="print all summaries as one JSON object")
    p.add_argument(
        "--in-process",
        action="store_true",
        help="run each scheme in one process (rendezvous simulate) instead of as agents",
    )
    p.set_defaults(func=run)


def _one(label: str, scenario: str, scheme: str, kw: dict, in_process: bool):
    from common.assembly.run import simulate
    from common.assembly.setup import setup
    from common.config.scenario import load_scenario
    from common.sim.simulate import SimResult
    from coordinator.run.driver import RunOptions, run_distributed

    sc = load_scenario(scenario)
    if in_process:
        return sc, simulate(sc, scheme, **kw)
    st = setup(sc, scheme, **kw)
    opts = RunOptions(pair=f"demo-{label}", agent_args=["--scenario", scenario])
    T, summary = run_distributed(st, opts)
    if summary.failure is not None:
        raise PlanFailedError(f"demo run {label} failed: {summary.failure['reason']}")
    return sc, SimResult(scheme, T, summary, st.plan, st.arm)


def run(args) -> int:
    root = output_dir(args.out, "demo", args.force)
    results = []
    how = "in one process" if args.in_process else "as distributed agents over Zenoh"
    for k, (label, scenario, scheme, kw) in enumerate(DEMO_RUNS):
        if not args.json:
            print(f"[{k + 1}/{len(DEMO_RUNS)}] {label}: {scenario}, {how} ...", file=sys.stderr,
                  flush=True)  # fmt: skip
        sc, res = _one(label, scenario, scheme, kw, args.in_process)
        out = output_dir(root / label, label, args.force)
        written = write_outputs(out, sc, res, not args.no_plots)
        results.append((label, res.summary, written))
    if args.json:
        print(json.dumps({"out": str(root), "runs": {label: w for label, _, w in results}}))
        return 0
    from common.io.output import atomic_write

    table = _comparison([(label, s) for label, s, _ in results])
    atomic_write(root / COMPARISON, lambda f: f.write(table.encode()))
    print(table, end="")
    print(f"figures, trajectories and summaries: {root}/<run>/ (this table: comparison.txt)")
    return 0


def _comparison(results: list) -> str:
    head = (
        f"{'run':<16} {'t_switch':>9} {'xy dist':>10} {'heading':>10} {'|z err|':>9} "
        f"{'|φ err|':>9} {'met':>8} {'wall':>7}"
    )
    lines = [head, "-" * len(head)]
    for label, s in results:
        rz, a = s.rendezvous, s.arm
        t_sw = "-" if rz.t_switch is None else f"{rz.t_switch:.2f} s"
        if s.scheme == "offline":
            dist, head_err = s.base.goal_error["xy"], s.base.goal_error["heading"]
        else:
            dist, head_err = rz.xy_distance, rz.heading_error
        lines.append(
            f"{label:<16} {t_sw:>9} {dist * 1e3:>7.2f} mm {head_err:>10.1e} "
            f"{abs(a.z_error):>9.1e} {abs(a.phi_error):>9.1e} "
            f"{'yes' if rz.success else 'NO':>8} {s.elapsed_s:>5.2f} s"
        )
    lines += [
        "",
        "offline: base distance to its planned goal pose; online: base–end-effector xy "
        "distance (the base tracks a point b = 5 mm ahead of its axle). online-thesis is the "
        "faithful variant: it drifts after its switch by design (see docs/reproduction.md).",
    ]
    return "\n".join(lines) + "\n"
