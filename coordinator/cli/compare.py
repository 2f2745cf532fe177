"""``rendezvous compare RUN_DIR...``: the same signals of several runs on one figure."""

from __future__ import annotations

from pathlib import Path

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "compare",
        help="overlay the signals of several saved runs",
        description="Overlay the same signals of several run folders — |z error|, |φ error|, "
        "H, the base's distance to its target, v (and vy dotted, for a base that moves "
        "sideways) and ω — on one figure, compare.png, with a "
        "legend naming each run (its folder, scheme and variant or law, and the network mode; "
        "'faulted' where messages were dropped). Prints a table of their final errors.",
    )
    p.add_argument("run_dirs", type=Path, nargs="+", metavar="RUN_DIR", help="run folders")
    p.add_argument("--out", help="where to write compare.png (default: a new folder under runs/)")
    p.set_defaults(func=run)


def run(args) -> int:
    from common.assembly.saved import load_run
    from common.core.errors import ConfigError
    from coordinator.cli._common import output_dir, print_table
    from coordinator.figures.compare import compare_figure

    if len(args.run_dirs) > 10:
        raise ConfigError("compare draws at most 10 runs on one figure")
    runs = [load_run(d) for d in args.run_dirs]
    out = output_dir(args.out, "compare", fresh=False)
    path = compare_figure(runs, out)
    rows = []
    for r in runs:
        s = r.summary
        rows.append(
            (
                r.label,
                f"xy {s.rendezvous.xy_distance * 1e3:.2f} mm, heading "
                f"{s.rendezvous.heading_error:+.2e} rad, "
                f"{'success' if s.rendezvous.success else 'FAILED'}",
            )
        )
    rows.append(("figure", str(path)))
    print_table(rows)
    return 0
