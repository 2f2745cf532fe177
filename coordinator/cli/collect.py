"""``rendezvous collect``: an autonomous pair's two records merged into a run folder."""

from __future__ import annotations

import json
from pathlib import Path

from coordinator.cli._common import PlanFailedError, add_out_args, output_dir, write_outputs

__all__ = ["register", "write_collected"]


def register(sub) -> None:
    p = sub.add_parser(
        "collect",
        help="merge an autonomous pair's two records into a run folder",
        description="Merge what the two agents of an autonomous pair recorded of themselves "
        "('rendezvous agent ROLE --autonomous --record DIR') into the usual run folder: "
        "trajectory, summary (with each robot's outcome, its links and how the two hosts' "
        "clocks related), run.mcap and the figures, which 'plot', 'compare' and 'replay' "
        "read like any run's. Under the sim clock the trajectory is bit for bit the one of "
        "'rendezvous simulate --mode decentralized' with the same options. A session that "
        "did not complete is collected up to where both records end, with the reason as its "
        "failure (exit code 1).",
    )
    p.add_argument("arm_dir", type=Path, metavar="ARM_DIR", help="the arm agent's --record folder")
    p.add_argument("base_dir", type=Path, metavar="BASE_DIR",
                   help="the base agent's --record folder")  # fmt: skip
    p.add_argument(
        "--session",
        metavar="EPOCH",
        help="the session to collect (its 16 hex digits, as in session-<epoch>; default: the "
        "newest both folders hold)",
    )
    add_out_args(p, "run folder")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=run)


def write_collected(arm_dir: Path, base_dir: Path, out: Path, session=None, plots=True):
    """Collect and write the run folder; returns ``(summary, the summary as written)``."""
    from common.sim.simulate import SimResult
    from coordinator.run.collect import collect

    st, T, summary = collect(arm_dir, base_dir, session)
    res = SimResult(st.scheme, T, summary, st.plan, st.arm)
    return summary, write_outputs(out, st.sc, res, plots)


def run(args) -> int:
    from coordinator.cli._common import print_table
    from coordinator.cli.simulate import result_rows

    out = output_dir(args.out, "collected", args.force)
    summary, written = write_collected(args.arm_dir, args.base_dir, out, args.session,
                                       not args.no_plots)  # fmt: skip
    if args.json:
        print(json.dumps(written))
    else:
        d = summary.distributed
        rows = result_rows(summary)
        rows += [("session", f"{d['session']} ({d['clock']} clock, pair {d['pair']})"),
                 ("clocks", _clock_line(d["clocks"])), ("outputs", str(out))]  # fmt: skip
        print_table(rows)
    if summary.failure is not None:
        raise PlanFailedError(f"the session did not complete: {summary.failure['reason']} "
                              f"(collected in {out})")  # fmt: skip
    return 0


def _clock_line(c: dict) -> str:
    parts = []
    hs = c.get("handshake")
    if hs:
        parts.append(f"base {hs['offset_s'] * 1e3:+.2f} ms from the arm at the handshake "
                     f"(round trip {hs['round_trip_s'] * 1e3:.2f} ms)")  # fmt: skip
    sd = c.get("stamp_difference_s")
    if sd:
        parts.append(f"same tick's stamps apart by {sd['p50'] * 1e3:+.2f} ms (median)")
    return "; ".join(parts) or "not measured"
