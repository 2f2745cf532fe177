"""``rendezvous plan``: the meeting configuration qf of the offline planners."""

from __future__ import annotations

import json
import sys

from common.config.cliargs import add_scenario_args, scenario_from_args
from common.core.registry import TERMINATIONS
from common.planning.methods import names as planners
from coordinator.cli._common import PlanFailedError, fmt_vec, print_table

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "plan",
        help="find the meeting configuration qf (offline planners)",
        description="Find the arm configuration qf with end-effector height z_f and approach "
        "angle phi_d that maximises H, and the base's goal pose. Exit code 0 when the "
        "constraints are met, 1 when the plan did not converge or the target is out of "
        "reach, 2 for invalid input.",
    )
    add_scenario_args(p, "thesis-offline")
    p.add_argument(
        "--method",
        choices=planners(),
        help="redundancy: null-space iteration (4.24); lagrange: multipliers (4.11); "
        "global: multi-start SLSQP on the constraint set (default: the scenario's "
        "planner.method)",
    )
    p.add_argument(
        "--termination",
        choices=TERMINATIONS,
        help="fixed: the thesis's step count; adaptive: stop at tolerance "
        "(default: the scenario's planner.termination)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def _progress(label: str):
    """A progress printer on stderr when it is a terminal, else None."""
    if not sys.stderr.isatty():
        return None

    def show(done: int, total: int) -> None:
        end = "\n" if done == total else ""
        sys.stderr.write(f"\r{label}: {done}/{total}{end}")
        sys.stderr.flush()

    return show


def run(args) -> int:
    from common.assembly.factory import (
        arm_from_scenario,
        objective_from_scenario,
        plan_from_scenario,
    )
    from common.assembly.feasibility import check_plan
    from common.core.errors import InfeasibleError

    sc = scenario_from_args(args)
    base_dir = args.config.parent if args.config is not None else None
    arm = arm_from_scenario(sc, base_dir)
    objective = objective_from_scenario(sc)
    method = args.method or sc.planner.method
    termination = args.termination or sc.planner.termination
    try:
        res = plan_from_scenario(
            sc, arm, objective, method, termination, progress=_progress("global search")
        )
        if res.converged:
            check_plan(sc, arm, res)
    except InfeasibleError as exc:
        if args.json:
            print(json.dumps({"method": method, "converged": False, "error": str(exc)}))
        raise
    out = res.to_dict()
    out["scenario"] = sc.source
    out["objective"] = objective.describe()
    out["active_joints"] = list(arm.active_joints)
    if args.json:
        print(json.dumps(out))
    else:
        print_table(_rows(sc, res, objective, termination))
    if not res.converged:
        hint = ""
        if res.method == "lagrange":
            hint = (
                "; the Lagrange iteration is only locally convergent "
                "(try --termination adaptive or the redundancy planner)"
            )
        if sc.task.heading_window:
            lo, hi = sc.task.heading_window
            hint += (f"; the meeting pose's heading held in task.heading_window [{lo:g}, "
                     f"{hi:g}] rad ended at {res.base_goal[2]:.3f} rad: a window the arm may "
                     "not reach")  # fmt: skip
        raise PlanFailedError(
            f"plan did not converge ({res.reason}): |z error| = {abs(res.z_error):.3e} m, "
            f"|φ error| = {abs(res.phi_error):.3e} rad after {res.iterations} iterations; "
            f"the target may be out of reach of active joints {list(arm.active_joints)}{hint}"
        )
    return 0


def _rows(sc, res, objective, termination: str) -> list:
    rows = [
        ("scenario", sc.source),
        ("method", f"{res.method} ({termination})" if res.method != "global" else "global"),
        ("objective", f"{objective.name}, {objective.gradient} gradient"),
        ("q_f (rad)", fmt_vec(res.q_f)),
        ("p_f (m)", fmt_vec(res.p_f)),
        ("a_f", fmt_vec(res.a_f)),
        ("base goal [x, y, θ]", fmt_vec(res.base_goal)),
        ("H", f"{res.H:.6f}"),
        ("z error (m)", f"{res.z_error:.3e}"),
        ("φ error (rad)", f"{res.phi_error:.3e}"),
        ("iterations", f"{res.iterations} ({res.reason})"),
        ("converged", "yes" if res.converged else "NO"),
        ("planning time", f"{res.elapsed_s * 1e3:.1f} ms"),
    ]
    if res.method == "global" and "local_H" in res.info:
        i = res.info
        rows[8:8] = [
            ("local H", f"{i['local_H']:.6f} ({i['local_method']})"),
            ("H gap to local", f"{i['H_gap']:+.6f} ({100 * i['H_gap_relative']:+.2f} %)"),
            ("feasible starts", f"{i['feasible_starts']}/{i['starts']}"),
        ]
    return rows
