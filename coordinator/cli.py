"""The ``rendezvous`` command line.

Every user error (bad scenario, unknown key, unreachable target, a planner that did
not converge) ends with one ``rendezvous: error: ...`` line on stderr and a non-zero
exit code: 2 for invalid input, 1 for a request that cannot be met.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from common.errors import ConfigError, RendezvousError

__all__ = ["build_parser", "main"]

EXIT_FAILED = 1
EXIT_USAGE = 2


def _add_scenario_args(p: argparse.ArgumentParser, default: str) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--scenario",
        metavar="NAME",
        help=f"a shipped scenario (default: {default}; list them with 'rendezvous scenarios')",
    )
    g.add_argument("--config", metavar="FILE", type=Path, help="a scenario TOML file")
    p.add_argument(
        "--set",
        dest="overrides",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        help="override one scenario key, value as a TOML literal "
        "(e.g. --set task.z_f=0.45 --set arm.active_joints=[1,2,6,7] --set task.phi_d=pi/3); "
        "repeatable",
    )
    p.set_defaults(default_scenario=default)


def _scenario(args):
    from common.scenario import load_scenario

    if args.config is not None:
        return load_scenario(path=args.config, overrides=args.overrides)
    return load_scenario(name=args.scenario or args.default_scenario, overrides=args.overrides)


def _progress(label: str):
    """A progress printer on stderr when it is a terminal, else None."""
    if not sys.stderr.isatty():
        return None

    def show(done: int, total: int) -> None:
        end = "\n" if done == total else ""
        sys.stderr.write(f"\r{label}: {done}/{total}{end}")
        sys.stderr.flush()

    return show


# ----------------------------------------------------------------------- plan
def _fmt_vec(v) -> str:
    return "[" + ", ".join(f"{x: .4f}" for x in v) + "]"


def cmd_plan(args) -> int:
    from common.errors import InfeasibleError
    from common.factory import arm_from_scenario, objective_from_scenario, plan_from_scenario

    sc = _scenario(args)
    base_dir = args.config.parent if args.config is not None else None
    arm = arm_from_scenario(sc, base_dir)
    objective = objective_from_scenario(sc)
    method = args.method or sc.planner.method
    termination = args.termination or sc.planner.termination
    try:
        res = plan_from_scenario(
            sc, arm, objective, method, termination, progress=_progress("global search")
        )
    except InfeasibleError as exc:
        if args.json:
            print(json.dumps({"method": method, "converged": False, "error": str(exc)}))
        raise
    out = res.to_dict()
    out["scenario"] = sc.source
    out["objective"] = objective.params()
    out["active_joints"] = list(arm.active_joints)
    if args.json:
        print(json.dumps(out))
    else:
        rows = [
            ("scenario", sc.source),
            ("method", f"{res.method} ({termination})" if res.method != "global" else "global"),
            ("objective", f"{objective.name}, {objective.gradient} gradient"),
            ("q_f (rad)", _fmt_vec(res.q_f)),
            ("p_f (m)", _fmt_vec(res.p_f)),
            ("a_f", _fmt_vec(res.a_f)),
            ("base goal [x, y, θ]", _fmt_vec(res.base_goal)),
            ("H", f"{res.H:.6f}"),
            ("z error (m)", f"{res.z_error:.3e}"),
            ("φ error (rad)", f"{res.phi_error:.3e}"),
            ("iterations", f"{res.iterations} ({res.reason})"),
            ("converged", "yes" if res.converged else "NO"),
            ("planning time", f"{res.elapsed_s * 1e3:.1f} ms"),
        ]
        if res.method == "global" and "local_H" in res.info:
            i = res.info
            rows.insert(8, ("local H", f"{i['local_H']:.6f} ({i['local_method']})"))
            rows.insert(
                9, ("H gap to local", f"{i['H_gap']:+.6f} ({100 * i['H_gap_relative']:+.2f} %)")
            )
            rows.insert(10, ("feasible starts", f"{i['feasible_starts']}/{i['starts']}"))
        width = max(len(k) for k, _ in rows)
        for k, v in rows:
            print(f"{k:<{width}}  {v}")
    if not res.converged:
        hint = ""
        if res.method == "lagrange":
            hint = (
                "; the Lagrange iteration is only locally convergent "
                "(try --termination adaptive or the redundancy planner)"
            )
        raise PlanFailedError(
            f"plan did not converge ({res.reason}): |z error| = {abs(res.z_error):.3e} m, "
            f"|φ error| = {abs(res.phi_error):.3e} rad after {res.iterations} iterations; "
            f"the target may be out of reach of active joints {list(arm.active_joints)}{hint}"
        )
    return 0


class PlanFailedError(RendezvousError):
    """The plan was printed but did not meet its constraints."""


# ------------------------------------------------------------------- simulate
def cmd_simulate(args) -> int:
    from common.output import new_run_dir
    from common.sim import simulate

    if args.scenario is None and args.config is None:
        args.scenario = f"thesis-{args.scheme}"
    sc = _scenario(args)
    res = simulate(
        sc,
        args.scheme,
        arm_law=args.arm_law,
        base_model=args.base,
        planner=args.planner,
        variant=args.variant,
    )
    out = args.out if args.out is not None else new_run_dir(Path("runs"), f"simulate-{args.scheme}")
    summary = _write_outputs(out, sc, args.scheme, res, not args.no_plots)
    if args.json:
        print(json.dumps(summary))
        return 0
    s = summary
    a, rz = s["arm"], s["rendezvous"]
    rows = [
        ("scheme", f"{s['scheme']}" + (f" ({s['variant']})" if s["variant"] else "")),
        ("arm law / base", f"{s['arm_law']} / {s['base_model']}"),
        ("simulated time", f"{s['t_final']:.2f} s ({s['steps']} steps)"),
        ("arm z / φ error", f"{a['z_error']:.2e} m / {a['phi_error']:.2e} rad"),
        ("‖qf − q‖", "n/a (online)" if a["q_error"] is None else f"{a['q_error']:.2e} rad"),
        ("H final", f"{a['H_final']:.6f}"),
        ("base pose final", _fmt_vec(s["base"]["pose_final"])),
        ("base–arm xy distance", f"{rz['xy_distance'] * 1e3:.2f} mm"),
        ("heading error", f"{rz['heading_error']:.2e} rad"),
        ("success", "yes" if rz["success"] else "NO"),
    ]
    if rz["t_switch"] is not None:
        rows.append(("phase switch", f"t = {rz['t_switch']:.2f} s"))
    if "goal_error" in s["base"]:
        ge = s["base"]["goal_error"]
        rows.append(("base to goal", f"{ge['xy'] * 1e3:.2f} mm, {ge['heading']:.2e} rad"))
    rows += [("wall time", f"{s['elapsed_s']:.3f} s"), ("outputs", str(out))]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{width}}  {v}")
    return 0


def _write_outputs(out: Path, sc, scheme: str, res, plots: bool) -> dict:
    """Trajectory, summary and (unless ``plots`` is false) the figures of one run."""
    from common.output import write_run

    if plots:
        from common.factory import arm_from_scenario
        from coordinator.plots import write_plots

        out.mkdir(parents=True, exist_ok=True)
        goal = res.plan.base_goal if res.plan is not None else None
        b = sc.online.b if scheme == "online" else None
        arm = arm_from_scenario(sc)
        history = res.plan.history if res.plan is not None else None
        res.summary["plots"] = write_plots(
            out, res.trajectory, res.summary, arm, goal, b, plan_history=history
        )
    return write_run(out, res.trajectory, res.summary)


# ----------------------------------------------------------------------- demo
DEMO_RUNS = (
    ("offline", "thesis-offline", "offline", {"variant": "thesis"}),
    ("online-thesis", "thesis-online", "online", {"variant": "thesis"}),
    ("online-improved", "thesis-online", "online", {"variant": "improved"}),
)


def cmd_demo(args) -> int:
    from common.output import new_run_dir
    from common.scenario import load_scenario
    from common.sim import simulate

    root = args.out if args.out is not None else new_run_dir(Path("runs"), "demo")
    results = []
    for k, (label, scenario, scheme, kw) in enumerate(DEMO_RUNS):
        if not args.json:
            print(
                f"[{k + 1}/{len(DEMO_RUNS)}] {label}: {scenario} ...", file=sys.stderr, flush=True
            )
        sc = load_scenario(scenario)
        res = simulate(sc, scheme, **kw)
        results.append((label, _write_outputs(root / label, sc, scheme, res, not args.no_plots)))
    if args.json:
        print(json.dumps({"out": str(root), "runs": dict(results)}))
        return 0
    head = (
        f"{'run':<16} {'t_switch':>9} {'xy dist':>10} {'heading':>10} {'|z err|':>9} "
        f"{'|φ err|':>9} {'success':>8} {'wall':>7}"
    )
    print(head)
    print("-" * len(head))
    for label, s in results:
        rz, a = s["rendezvous"], s["arm"]
        t_sw = "-" if rz["t_switch"] is None else f"{rz['t_switch']:.2f} s"
        if s["scheme"] == "offline":
            dist, head_err = s["base"]["goal_error"]["xy"], s["base"]["goal_error"]["heading"]
        else:
            dist, head_err = rz["xy_distance"], rz["heading_error"]
        print(
            f"{label:<16} {t_sw:>9} {dist * 1e3:>7.2f} mm {head_err:>10.1e} "
            f"{abs(a['z_error']):>9.1e} {abs(a['phi_error']):>9.1e} "
            f"{'yes' if rz['success'] else 'NO':>8} {s['elapsed_s']:>5.2f} s"
        )
    print(
        "\noffline: base distance to its planned goal pose; online: base–end-effector xy "
        "distance (the base tracks a point b = 5 mm ahead of its axle)."
    )
    print(f"figures, trajectories and summaries: {root}/<run>/")
    return 0


# ---------------------------------------------------------------------- bench
def cmd_bench(args) -> int:
    from coordinator import bench

    return bench.run(args)


def cmd_scenarios(args) -> int:
    from common.scenario import SCHEMA, list_scenarios, load_scenario

    if args.keys:

        def walk(schema, prefix=""):
            for key, spec in schema.items():
                if isinstance(spec, dict):
                    yield from walk(spec, f"{prefix}{key}.")
                else:
                    yield f"{prefix}{key}", spec

        rows = list(walk(SCHEMA))
        width = max(len(k) for k, _ in rows)
        for key, spec in rows:
            choices = f" ({' | '.join(spec.choices)})" if spec.choices else ""
            print(
                f"{key:<{width}}  {spec.kind:<6}  default {spec.default!r:<22} {spec.doc}{choices}"
            )
        return 0
    for name in list_scenarios():
        print(f"{name:<18} {load_scenario(name).description}")
    return 0


# --------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rendezvous",
        description="A fixed-base arm and a wheeled mobile robot meet to hand an object over: "
        "meeting-point planners, controllers and distributed agents (a reproduction "
        "and extension of a diploma thesis on arm–base consensus).",
        epilog="Run 'rendezvous COMMAND --help' for each command's options.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser(
        "plan",
        help="find the meeting configuration qf (offline planners)",
        description="Find the arm configuration qf with end-effector height z_f and approach "
        "angle phi_d that maximises H, and the base's goal pose. Exit code 0 when the "
        "constraints are met, 1 when the plan did not converge or the target is out of "
        "reach, 2 for invalid input.",
    )
    _add_scenario_args(p, "thesis-offline")
    p.add_argument(
        "--method",
        choices=("redundancy", "lagrange", "global"),
        help="redundancy: null-space iteration (4.24); lagrange: multipliers (4.11); "
        "global: multi-start SLSQP on the constraint set (default: the scenario's "
        "planner.method)",
    )
    p.add_argument(
        "--termination",
        choices=("fixed", "adaptive"),
        help="fixed: the thesis's step count; adaptive: stop at tolerance "
        "(default: the scenario's planner.termination)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser(
        "simulate",
        help="run the offline or online scheme in one process (the baseline)",
        description="Deterministic fixed-step simulation of a whole scenario in one process "
        "(dt = sim.dt, simulated time). Writes trajectory.npz, trajectory.csv (every step: t, "
        "q, q̇, p_e, a_e, H, base pose, v, ω, wheel speeds, errors, phase) and summary.json "
        "into --out.",
    )
    p.add_argument(
        "scheme",
        choices=("offline", "online"),
        help="offline: plan then drive; online: no meeting point in advance",
    )
    _add_scenario_args(p, "thesis-offline for offline, thesis-online for online")
    p.add_argument(
        "--arm-law",
        choices=("task-space", "z-nullspace", "redundancy", "joint-tracking"),
        help="offline arm law (default: the scenario's arm_control.law)",
    )
    p.add_argument(
        "--base",
        choices=("unicycle", "diff-drive", "car"),
        help="base model (default: base.model); car: offline only (two-phase parking)",
    )
    p.add_argument(
        "--planner",
        choices=("redundancy", "lagrange", "global"),
        help="offline planner for laws task-space and z-nullspace (default: planner.method)",
    )
    p.add_argument(
        "--variant",
        choices=("thesis", "improved"),
        default="thesis",
        help="online variant: thesis (Appendix A.3, faithful) or improved (agree on the "
        "meeting point at the phase switch; see README)",
    )
    p.add_argument("--out", type=Path, help="output folder (default: a new folder under runs/)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser(
        "demo",
        help="run the thesis's offline and online schemes and compare them (the main job)",
        description="Run the offline scheme (thesis-offline) and the online scheme "
        "(thesis-online, faithful and improved variants), write each run's trajectory, "
        "summary and figures under --out, and print a comparison table.",
    )
    p.add_argument("--out", type=Path, help="output folder (default: a new folder under runs/)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--json", action="store_true", help="print all summaries as one JSON object")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser(
        "bench",
        help="performance benchmarks (ratios against a baseline in the same process)",
        description="Performance benchmarks. Each prints absolute times and the ratio "
        "against a baseline measured in the same process.",
    )
    bsub = p.add_subparsers(dest="target", metavar="TARGET", required=True)
    b = bsub.add_parser(
        "plan",
        help="thesis-offline redundancy planning: finite-difference vs exact gradient",
        description="Run the thesis-offline redundancy planning (1800 steps) with the "
        "thesis's finite-difference gradient (baseline) and with the exact gradient, "
        "best of --repeat runs each, and print both times, their ratio and the cost "
        "per iteration.",
    )
    _add_scenario_args(b, "thesis-offline")
    b.add_argument("--repeat", type=int, default=5, help="runs of each variant (default 5)")
    b.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    b.set_defaults(func=cmd_bench)
    b = bsub.add_parser(
        "simulate",
        help="the 18 s offline and 30 s online scenarios: steps/s and real-time factor",
        description="Simulate thesis-offline (18 s) and thesis-online (30 s) in one process, "
        "best of --repeat runs, and print wall time, steps per second, the real-time factor "
        "(simulated / wall time) and the cost of one step as a ratio to one FK + Jacobian "
        "evaluation measured in the same process.",
    )
    b.add_argument("--repeat", type=int, default=3, help="runs of each scenario (default 3)")
    b.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    b.set_defaults(func=cmd_bench)

    p = sub.add_parser(
        "scenarios",
        help="list the shipped scenarios",
        description="List the scenarios shipped with the package (use with --scenario NAME), "
        "or with --keys every scenario key with its type, default and meaning.",
    )
    p.add_argument("--keys", action="store_true", help="list every scenario key instead")
    p.set_defaults(func=cmd_scenarios)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as exc:
        print(f"rendezvous: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except RendezvousError as exc:
        print(f"rendezvous: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("rendezvous: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. piped into head: not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
