"""The ``rendezvous`` command line.

Every user error (bad scenario, unknown key, unreachable target, a planner that did
not converge) ends with one ``rendezvous: error: ...`` line on stderr and a non-zero
exit code: 2 for invalid input, 1 for a request that cannot be met.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from common.cliargs import add_scenario_args as _add_scenario_args
from common.cliargs import add_zenoh_args
from common.cliargs import scenario_from_args as _scenario
from common.errors import ConfigError, RendezvousError

__all__ = ["build_parser", "main"]

EXIT_FAILED = 1
EXIT_USAGE = 2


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
    _network_overrides(args)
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


# ------------------------------------------------------------------------ run
def _scenario_argv(args) -> list[str]:
    """The scenario arguments of this command line, for the spawned agents."""
    out = ["--config", str(args.config.resolve())] if args.config else ["--scenario", args.scenario]
    for o in args.overrides:
        out += ["--set", o]
    return out


def _scheme_argv(scheme, variant, arm_law, planner) -> list[str]:
    """What a decentralized agent must know of the scheme to run its half."""
    out = ["--scheme", scheme, "--variant", variant]
    if arm_law:
        out += ["--arm-law", arm_law]
    if planner:
        out += ["--planner", planner]
    return out


def run_scheme(args, sc, scheme: str, variant: str, arm_law=None, base=None, planner=None):
    """Set up a scheme and run it as distributed agents; returns (trajectory, summary, setup)."""
    from common.keys import validate_pair
    from common.sim import setup
    from coordinator.run import RunOptions, run_distributed

    validate_pair(args.pair)
    for name in ("wait", "tick_timeout", "watchdog", "retransmit"):
        if not getattr(args, name) > 0:
            raise ConfigError(f"--{name.replace('_', '-')} must be > 0")
    st = setup(sc, scheme, arm_law, base, planner, variant)
    opts = RunOptions(
        clock=args.clock,
        pair=args.pair,
        zenoh_config=args.zenoh_config,
        spawn=not args.no_spawn,
        listen=args.listen,
        connect=args.connect,
        wait=args.wait,
        tick_timeout=args.tick_timeout,
        retransmit=args.retransmit,
        watchdog=args.watchdog,
        agent_args=[*_scenario_argv(args), *_scheme_argv(scheme, variant, arm_law, planner)],
    )
    T, summary = run_distributed(st, opts)
    return T, summary, st


class _TerminatedError(Exception):
    pass


def _sigterm_as_exception():
    import signal

    def handler(signum, frame):
        raise _TerminatedError()

    signal.signal(signal.SIGTERM, handler)


def cmd_run(args) -> int:
    from common.output import new_run_dir
    from common.sim import SimResult

    if args.scenario is None and args.config is None:
        args.scenario = f"thesis-{args.scheme}"
    _network_overrides(args)
    sc = _scenario(args)
    _sigterm_as_exception()
    try:
        T, summary, st = run_scheme(
            args, sc, args.scheme, args.variant, args.arm_law, args.base, args.planner
        )
    except _TerminatedError:
        print("rendezvous: terminated", file=sys.stderr)
        return 143
    out = args.out if args.out is not None else new_run_dir(Path("runs"), f"run-{args.scheme}")
    res = SimResult(args.scheme, T, summary, st.plan)
    summary = _write_outputs(out, sc, args.scheme, res, not args.no_plots)
    if args.json:
        print(json.dumps(summary))
    else:
        _print_run(summary, out)
    if "failure" in summary:
        raise PlanFailedError(f"run failed: {summary['failure']['reason']} (outputs in {out})")
    return 0


def _ms(d) -> str:
    if not d or d.get("n", 0) == 0:
        return "-"
    return f"p50 {d['p50'] * 1e3:.2f} / p99 {d['p99'] * 1e3:.2f} ms"


def _print_run(s: dict, out: Path) -> None:
    a, rz, dist = s["arm"], s["rendezvous"], s["distributed"]
    tr = s["transport"]["coordinator"]
    rows = [
        ("scheme", f"{s['scheme']}" + (f" ({s['variant']})" if s["variant"] else "")),
        ("arm law / base", f"{s['arm_law']} / {s['base_model']}"),
        ("clock / pair", f"{dist['clock']} / {dist['pair']}"),
        (
            "ticks",
            f"{s['steps']} ({dist['ticks_per_s']:.0f} ticks/s; start-up {dist['startup_s']:.2f} s)",
        ),
        ("arm z / φ error", f"{a['z_error']:.2e} m / {a['phi_error']:.2e} rad"),
        ("base–arm xy distance", f"{rz['xy_distance'] * 1e3:.2f} mm"),
        ("heading error", f"{rz['heading_error']:.2e} rad"),
        ("success", "yes" if rz["success"] else "NO"),
        (
            "messages",
            f"sent {tr['sent']}, received {tr['received']}, rejected {tr['rejected']}, "
            f"retransmits {tr['retransmits']}",
        ),
        ("round trip arm", _ms(tr["round_trip_s"]["arm"])),
        ("round trip base", _ms(tr["round_trip_s"]["base"])),
    ]
    if "tick_jitter_s" in tr:
        rows.append(
            ("tick jitter", _ms(tr["tick_jitter_s"]) + f", missed {tr['missed_deadlines']}")
        )
    if rz["t_switch"] is not None:
        rows.append(("phase switch", f"t = {rz['t_switch']:.2f} s"))
    if "failure" in s:
        rows.append(("FAILURE", s["failure"]["reason"]))
    rows += [("wall time", f"{s['elapsed_s']:.3f} s"), ("outputs", str(out))]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{width}}  {v}")


def cmd_agent(args, rest) -> int:
    import importlib

    # run-time dispatch: the coordinator's code does not depend on the agents' code
    return importlib.import_module(f"agents.{args.role}").main(rest)


def cmd_router(args) -> int:
    from common.transport import ZenohBus, zenoh_config

    if not args.listen:
        raise ConfigError("rendezvous router needs at least one --listen ENDPOINT")
    bus = ZenohBus(zenoh_config(args.listen, args.connect, args.zenoh_config, mode="router"))
    stop = __import__("threading").Event()
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"rendezvous router listening on {', '.join(args.listen)}", file=sys.stderr, flush=True)
    try:
        stop.wait()
    finally:
        bus.close()
    return 0


# ---------------------------------------------------------------------- sweep
def _floats(text: str, name: str) -> tuple:
    try:
        vals = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ConfigError(f"--{name}: expected comma-separated numbers, got {text!r}") from None
    if not vals or any(not math.isfinite(v) or v < 0 for v in vals):
        raise ConfigError(f"--{name}: expected non-negative numbers, got {text!r}")
    return vals


def _words(text: str, name: str, allowed: tuple) -> tuple:
    vals = tuple(x.strip() for x in text.split(",") if x.strip())
    bad = [v for v in vals if v not in allowed]
    if not vals or bad:
        raise ConfigError(f"--{name}: choose from {', '.join(allowed)}; got {text!r}")
    return vals


def cmd_sweep(args) -> int:
    from common.output import new_run_dir
    from common.scenario import load_scenario
    from coordinator.sweep import SweepGrid, heatmaps, run_sweep, write_table

    grid = SweepGrid(
        schemes=_words(args.schemes, "schemes", ("online", "offline")),
        modes=_words(args.modes, "modes", ("centralized", "decentralized")),
        delays_ms=_floats(args.delays_ms, "delays-ms"),
        drops=_floats(args.drops, "drops"),
        estimators=_words(args.estimators, "estimators", ("none", "kf")),
        seeds=tuple(int(x) for x in _floats(args.seeds, "seeds")),
        jitter_ms=args.jitter_ms,
        burst=args.burst,
        variant=args.variant,
        overrides=tuple(args.overrides),
    )
    if any(p > 1 for p in grid.drops):
        raise ConfigError("--drops: rates must be in [0, 1]")
    for scheme in grid.schemes:  # validate the overrides once, before forking
        load_scenario(f"thesis-{scheme}", overrides=list(grid.overrides))
    if args.workers < 1:
        raise ConfigError("--workers must be >= 1")
    n = len(grid.jobs())
    out = args.out if args.out is not None else new_run_dir(Path("runs"), "sweep")
    if not args.json:
        print(f"sweep: {n} runs on {args.workers} workers -> {out}", file=sys.stderr)
    t0 = time.perf_counter()
    rows = run_sweep(grid, args.workers, progress=not args.json)
    files = write_table(rows, out)
    if not args.no_plots:
        files["heatmaps"] = heatmaps(rows, out)
    result = {"runs": n, "wall_s": time.perf_counter() - t0, "files": files}
    if args.json:
        print(json.dumps({**result, "rows": rows}))
    else:
        print((out / "table.md").read_text(), end="")
        print(f"{n} runs in {result['wall_s']:.1f} s; table and heatmaps in {out}")
    return 0


# ----------------------------------------------------------------------- demo
DEMO_RUNS = (
    ("offline", "thesis-offline", "offline", {"variant": "thesis"}),
    ("online-thesis", "thesis-online", "online", {"variant": "thesis"}),
    ("online-improved", "thesis-online", "online", {"variant": "improved"}),
)


def cmd_demo(args) -> int:
    from common.output import new_run_dir
    from common.scenario import load_scenario
    from common.sim import SimResult, setup, simulate
    from coordinator.run import RunOptions, run_distributed

    root = args.out if args.out is not None else new_run_dir(Path("runs"), "demo")
    results = []
    how = "in one process" if args.in_process else "as distributed agents over Zenoh"
    for k, (label, scenario, scheme, kw) in enumerate(DEMO_RUNS):
        if not args.json:
            print(
                f"[{k + 1}/{len(DEMO_RUNS)}] {label}: {scenario}, {how} ...",
                file=sys.stderr,
                flush=True,
            )
        sc = load_scenario(scenario)
        if args.in_process:
            res = simulate(sc, scheme, **kw)
        else:
            st = setup(sc, scheme, **kw)
            opts = RunOptions(pair=f"demo-{label}", agent_args=["--scenario", scenario])
            T, summary = run_distributed(st, opts)
            if "failure" in summary:
                raise PlanFailedError(f"demo run {label} failed: {summary['failure']['reason']}")
            res = SimResult(scheme, T, summary, st.plan)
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


def _add_simulate_args(p: argparse.ArgumentParser) -> None:
    """The options of 'simulate', shared by 'run'."""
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
    g = p.add_argument_group(
        "network between the robots (each flag sets a scenario key: network.* / faults.*)"
    )
    g.add_argument(
        "--mode",
        choices=("centralized", "decentralized"),
        help="centralized: the coordinator closes both loops; decentralized: each robot runs "
        "its own law from what it hears of the other (network.mode)",
    )
    g.add_argument(
        "--estimator",
        choices=("none", "kf"),
        help="none: hold the last message; kf: Kalman prediction to now (network.estimator)",
    )
    g.add_argument("--delay-ms", type=float, help="fixed delay of every link (faults.delay)")
    g.add_argument("--jitter-ms", type=float, help="uniform ± jitter of every link (faults.jitter)")
    g.add_argument("--drop", type=float, help="loss rate of every link (faults.drop)")
    g.add_argument(
        "--burst", type=float, help="mean loss burst length, Gilbert-Elliott (faults.burst)"
    )
    g.add_argument("--duplicate", type=float, help="duplication probability (faults.duplicate)")
    g.add_argument("--reorder", type=float, help="hold-back probability (faults.reorder)")
    g.add_argument("--seed", type=int, help="seed of the fault streams (network.seed)")
    g.add_argument(
        "--link",
        action="append",
        default=[],
        metavar="LINK:KEY=VALUE",
        help="per-link override, e.g. --link arm_cmd:drop=0.5 --link ee_state:delay=0.3 "
        "(links: arm_state, base_state, arm_cmd, base_cmd, ee_state, base_phase; delays in s)",
    )


def _network_overrides(args) -> None:
    """Turn the network flags into scenario overrides (so spawned agents get them too)."""
    ov = []
    if getattr(args, "mode", None):
        ov.append(f'network.mode="{args.mode}"')
    if getattr(args, "estimator", None):
        ov.append(f'network.estimator="{args.estimator}"')
    for flag, key, scale in (
        ("delay_ms", "faults.delay", 1e-3), ("jitter_ms", "faults.jitter", 1e-3),
        ("drop", "faults.drop", 1.0), ("burst", "faults.burst", 1.0),
        ("duplicate", "faults.duplicate", 1.0), ("reorder", "faults.reorder", 1.0),
    ):  # fmt: skip
        v = getattr(args, flag, None)
        if v is not None:
            if not math.isfinite(v):
                raise ConfigError(f"--{flag.replace('_', '-')} must be finite")
            ov.append(f"{key}={v * scale!r}")
    if getattr(args, "seed", None) is not None:
        ov.append(f"network.seed={args.seed}")
    if getattr(args, "link", None):
        ov.append("faults.links=" + json.dumps(list(args.link)))
    args.overrides = [*args.overrides, *ov]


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
    _add_simulate_args(p)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser(
        "run",
        help="run the offline or online scheme as distributed agents over Zenoh",
        description="Run a scheme with the arm and the base as separate agent processes that "
        "publish their state over Zenoh and a centralized coordinator (this process) that "
        "computes both commands every tick. By default it spawns the two agents, waits for "
        "their liveliness, runs, writes the same outputs as 'simulate' plus transport "
        "statistics, and tears the agents down, also when interrupted or when an agent "
        "fails. With --clock sim (lockstep) the trajectory is bit-for-bit the one of "
        "'rendezvous simulate' with the same options.",
    )
    _add_simulate_args(p)
    p.add_argument(
        "--clock",
        choices=("sim", "wall"),
        default="sim",
        help="sim: lockstep driven by the coordinator, as fast as possible, deterministic; "
        "wall: every process keeps real time at 1/dt (default sim)",
    )
    add_zenoh_args(
        p,
        listen_help="endpoint the coordinator listens on (default: a free tcp/127.0.0.1 port, "
        "which the spawned agents connect to); repeatable",
        connect_help="endpoint the coordinator connects to (e.g. a router); repeatable",
    )
    p.add_argument(
        "--no-spawn",
        action="store_true",
        help="do not spawn the agents: wait for agents started separately",
    )
    p.add_argument(
        "--wait",
        type=float,
        default=30.0,
        help="seconds to wait for the agents' liveliness (default 30)",
    )
    p.add_argument(
        "--tick-timeout",
        type=float,
        default=5.0,
        help="lockstep: seconds of silence after which the run fails (default 5)",
    )
    p.add_argument(
        "--watchdog",
        type=float,
        default=0.5,
        help="spawned agents' watchdog on the coordinator's messages (real seconds, default "
        "0.5); with faults in the loop, network.watchdog (in the run's clock) decides",
    )
    p.add_argument(
        "--retransmit", type=float, default=0.05, help="lockstep re-send interval (s, default 0.05)"
    )
    p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        "agent",
        help="run one robot's agent process (arm or base); see 'rendezvous agent arm --help'",
        description="Run the arm or the base agent (the same as 'python -m agents.arm' / "
        "'python -m agents.base'). Every further option is the agent's: see "
        "'rendezvous agent arm --help'.",
        add_help=True,
    )
    p.add_argument("role", choices=("arm", "base"), help="which robot")
    p.set_defaults(func=cmd_agent, takes_rest=True)

    p = sub.add_parser(
        "router",
        help="run a Zenoh router (for deployments without zenohd)",
        description="Open a Zenoh session in router mode on --listen endpoints and route "
        "until SIGINT/SIGTERM: agents and coordinators in client mode connect to it.",
    )
    add_zenoh_args(
        p,
        listen_help="endpoint to listen on (repeatable, required)",
        connect_help="endpoint of another router (repeatable)",
    )
    p.set_defaults(func=cmd_router)

    p = sub.add_parser(
        "sweep",
        help="a grid of networked runs (mode × delay × drop × estimator × seed) on both cores",
        description="Run every combination of scheme, mode, delay, drop rate, estimator and "
        "seed as the networked in-process simulation, in parallel, with a progress bar; write "
        "sweep.csv, sweep.json, table.md (met rate, final error, time to rendezvous and its "
        "ratio to the fault-free run, transient error) and heatmaps per scheme.",
    )
    p.add_argument(
        "--schemes", default="online,offline", help="comma-separated (default online,offline)"
    )
    p.add_argument(
        "--modes", default="centralized,decentralized", help="comma-separated (default both)"
    )
    p.add_argument(
        "--delays-ms", default="0,100,200", help="comma-separated link delays (default 0,100,200)"
    )
    p.add_argument("--drops", default="0,0.3", help="comma-separated drop rates (default 0,0.3)")
    p.add_argument("--estimators", default="none,kf", help="comma-separated (default none,kf)")
    p.add_argument("--seeds", default="0,1", help="comma-separated seeds (default 0,1)")
    p.add_argument("--jitter-ms", type=float, default=0.0, help="jitter on every link (default 0)")
    p.add_argument(
        "--burst", type=float, default=1.0, help="mean loss burst length (default 1: Bernoulli)"
    )
    p.add_argument(
        "--variant",
        choices=("thesis", "improved"),
        default="improved",
        help="online variant (default improved)",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        help="scenario override for every run (repeatable)",
    )
    p.add_argument("--workers", type=int, default=2, help="parallel processes (default 2)")
    p.add_argument("--out", type=Path, help="output folder (default: a new folder under runs/)")
    p.add_argument("--no-plots", action="store_true", help="skip the heatmaps")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser(
        "demo",
        help="run the thesis's offline and online schemes and compare them (the main job)",
        description="Run the offline scheme (thesis-offline) and the online scheme "
        "(thesis-online, faithful and improved variants) as distributed agents over Zenoh "
        "(spawned on loopback: no router, no Docker), write each run's trajectory, summary "
        "and figures under --out, and print a comparison table.",
    )
    p.add_argument("--out", type=Path, help="output folder (default: a new folder under runs/)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--json", action="store_true", help="print all summaries as one JSON object")
    p.add_argument(
        "--in-process",
        action="store_true",
        help="run each scheme in one process (rendezvous simulate) instead of as agents",
    )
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
    b = bsub.add_parser(
        "run",
        help="the three-process loop: lockstep ticks/s, round trips, wall-clock jitter",
        description="Run thesis-online as three processes in lockstep (ticks/s, command→state "
        "round-trip percentiles, equality with simulate), with the in-process simulate rate "
        "measured beside it as the baseline, then a short wall-clock run at 1/dt for the "
        "tick jitter and missed deadlines of every process.",
    )
    b.add_argument(
        "--wall-seconds", type=float, default=3.0, help="length of the wall-clock run (default 3)"
    )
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
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "agent" and len(argv) >= 2 and argv[1] in ("arm", "base"):
        # everything after the role belongs to the agent's own parser
        args, rest = parser.parse_args(argv[:2]), argv[2:]
        return cmd_agent(args, rest)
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
