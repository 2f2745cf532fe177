"""``rendezvous plot RUN_DIR``: the figures of a saved run, re-created from its files."""

from __future__ import annotations

from pathlib import Path

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "plot",
        help="re-create the figures of a saved run",
        description="Re-create every figure of a run folder written by simulate, run or demo "
        "(the plots and the scene's images) from its trajectory.npz, summary.json, "
        "scenario.json and plan_history.npz — after a run made with --no-plots, or after a "
        "change to the figures.",
    )
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="the run folder")
    p.add_argument("--out", help="where to write the figures (default: RUN_DIR)")
    p.set_defaults(func=run)


def run(args) -> int:
    from common.assembly.saved import load_run
    from coordinator.cli._common import output_dir
    from coordinator.figures.plots import figures_of_run

    saved = load_run(args.run_dir)
    out = output_dir(args.out if args.out is not None else args.run_dir, "plot", fresh=False)
    files = figures_of_run(out, saved.scenario, saved.trajectory, saved.summary, saved.plan_history)
    for f in files:
        print(f)
    return 0
