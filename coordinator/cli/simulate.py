"""``rendezvous simulate``: a whole scheme in one process (the baseline)."""

from __future__ import annotations

import json
import sys
import time

from coordinator.cli._common import (
    Progress,
    add_simulate_args,
    fmt_vec,
    output_dir,
    print_table,
    scenario_of,
    write_outputs,
)

__all__ = ["register", "result_rows"]


def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="run the offline or online scheme in one process (the baseline)",
        description="Deterministic fixed-step simulation of a whole scenario in one process "
        "(dt = sim.dt, simulated time). Writes trajectory.npz, trajectory.csv (every step: t, "
        "q, q̇, p_e, a_e, H, base pose, its twist v, vy, ω, wheel speeds, its command u in its "
        "model's own components, errors, phase, and what the drivers applied: qdot_applied, "
        "v_applied, vy_applied, omega_applied), scenario.json (the "
        "scenario as run), plan_history.npz (offline), run.mcap (for Foxglove), "
        "camera_frames.csv (--sensing camera), the figures and summary.json into --out "
        "('rendezvous plot', 'compare' and 'replay' read such a folder back).",
    )
    add_simulate_args(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from common.assembly.setup import setup
    from common.sim.simulate import simulate_setup

    sc = scenario_of(args)
    t0 = time.perf_counter()
    st = setup(sc, args.scheme, args.arm_law, args.base, args.planner, args.variant)
    out = output_dir(args.out, f"simulate-{args.scheme}", args.force)
    progress = Progress("simulating", quiet=args.json)
    res = simulate_setup(st, t0, progress)
    progress.close()
    t_out = time.perf_counter()
    if not args.json:  # the figures take longer than the run itself (≈ 8 s of 9)
        what = "the outputs" + ("" if args.no_plots else ", the figures and the scene's images")
        print(f"rendezvous: writing {what} to {out} ...", file=sys.stderr, flush=True)
    summary = write_outputs(out, sc, res, not args.no_plots)
    t_written = time.perf_counter() - t_out
    if args.json:
        print(json.dumps(summary))
        return 0
    s = res.summary
    rows = result_rows(s)
    rows[2:2] = [("simulated time", f"{s.t_final:.2f} s ({s.steps} steps)")]
    q_err = "n/a (online)" if s.arm.q_error is None else f"{s.arm.q_error:.2e} rad"
    rows[4:4] = [
        ("‖qf − q‖", q_err),
        ("H final", f"{s.arm.H_final:.6f}"),
        ("base pose final", fmt_vec(s.base.pose_final)),
    ]
    if s.base.goal_error is not None:
        ge = s.base.goal_error
        rows.append(("base to goal", f"{ge['xy'] * 1e3:.2f} mm, {ge['heading']:.2e} rad"))
    for name, c in (s.clearance or {}).items():  # each obstacle's closest approach
        rows.append((f"clearance {name}", f"base {c['base_m'] * 1e3:.0f} mm at {c['base_t']:.2f} "
                     f"s, arm {c['arm_m'] * 1e3:.0f} mm at {c['arm_t']:.2f} s"))  # fmt: skip
    if s.route is not None:
        rows.append(
            ("route", f"{s.route['space']}, {s.route['length_m']:.2f} m around the obstacles")
        )
    if s.limits is not None:  # the joints' largest fractions of the URDF's limits
        pos, vel = s.limits["position"], s.limits["velocity"]
        rows.append(("joint limits", f"position {pos['fraction']:.2f} (joint {pos['joint']}), "
                     f"velocity {vel['fraction']:.2f} (joint {vel['joint']} at {vel['t']:.2f} s), "
                     f"q̈ peak {s.limits['qddot_peak']:.0f} rad/s²"))  # fmt: skip
    if s.robots is not None:  # how close the arm came to the base's body and to itself
        r = s.robots
        rows.append(("arm to base", f"{r['min_m'] * 1e3:.0f} mm at {r['t']:.2f} s"))
        if r.get("self_links"):
            rows.append(("arm to itself", f"{r['self_m'] * 1e3:.0f} mm at {r['self_t']:.2f} s "
                         f"({' and '.join(r['self_links'])})"))  # fmt: skip
    rows += [
        ("wall time", f"{time.perf_counter() - t0:.1f} s (the run {s.elapsed_s:.2f} s, its "
                      f"outputs {t_written:.1f} s)"),
        ("outputs", str(out)),
    ]  # fmt: skip
    print_table(rows)
    return 0


def result_rows(s) -> list:
    """The rows every scheme run prints: scheme, laws, final errors, success (with why
    the faithful online variant does not succeed), the switch."""
    a, rz = s.arm, s.rendezvous
    rows = [
        ("scheme", s.scheme + (f" ({s.variant})" if s.variant else "")),
        ("arm law / base", f"{s.arm_law} / {s.base_model}"),
        ("arm z / φ error", f"{a.z_error:.2e} m / {a.phi_error:.2e} rad"),
        ("base–arm xy distance", f"{rz.xy_distance * 1e3:.2f} mm"),
        ("heading error", f"{rz.heading_error:.2e} rad"),
        ("met", "yes" if rz.success else "NO"),
    ]
    if not rz.success:
        why = list(rz.why_not) or ["(not recorded: a summary of an older version)"]
        drift = any(w.startswith("base–end-effector") for w in why)
        if drift and s.scheme == "online" and s.variant == "thesis" and rz.t_switch is not None:
            why.append("the faithful variant drifts after its switch by design (the arm keeps "
                       "optimising H while the base only rotates); --variant improved holds "
                       "the point")  # fmt: skip
        rows += [("why not" if k == 0 else "", w) for k, w in enumerate(why)]
    if rz.t_switch is not None:
        rows.append(("phase switch", f"t = {rz.t_switch:.2f} s"))
    return rows
