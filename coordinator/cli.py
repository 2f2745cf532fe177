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
