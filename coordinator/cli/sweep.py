"""``rendezvous sweep``: a grid of networked runs on both cores."""

from __future__ import annotations

import json
import math
import shlex
import sys
import time
from dataclasses import replace

from common.config.cliargs import add_set_arg
from common.control.estimators import names as estimators
from common.core.errors import ConfigError, clip
from common.core.registry import NETWORK_MODES, SCHEMES, VARIANTS
from coordinator.cli._common import add_out_args, output_dir

__all__ = ["register"]


def register(sub) -> None:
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
        "--variant", choices=VARIANTS, default="improved", help="online variant (default improved)"
    )
    add_set_arg(p, "scenario override for every run (repeatable)")
    p.add_argument(
        "--workers",
        type=int,
        default=2,
        help="parallel local processes (default 2; ignored with --scheduler)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the grid on a Dask distributed cluster (e.g. tcp://10.0.0.5:8786, started "
        "with 'dask scheduler' and 'dask worker ADDRESS' on each machine, each with this "
        "package installed); the rows are the same as locally (every run seeded by its grid "
        "point); a run that raises is retried twice, then reported with its error",
    )
    add_out_args(p)
    p.add_argument("--no-plots", action="store_true", help="skip the heatmaps")
    p.add_argument(
        "--record",
        action="store_true",
        help="also write every run's folder (trajectory, scenario, summary, run.mcap) under "
        "OUT/runs/ — for 'rendezvous plot', 'compare', 'replay' or Foxglove",
    )
    p.add_argument(
        "--resume",
        metavar="DIR",
        help="go on with the interrupted sweep in DIR (its sweep.partial.json, written on "
        "Ctrl-C): its finished runs are kept, the rest run, and the table is written there; "
        "give the same grid options",
    )
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.set_defaults(func=run)


PARTIAL = "sweep.partial.json"  # the finished rows of an interrupted sweep


def _finished(folder) -> list[dict]:
    """The rows an interrupted sweep kept in ``folder`` (``--resume``)."""
    from pathlib import Path

    path = Path(folder) / PARTIAL
    try:
        rows = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"--resume {folder}: no {PARTIAL} there (nothing to resume)") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(f"--resume {folder}: {PARTIAL} is unreadable ({exc})") from None
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise ConfigError(f"--resume {folder}: {PARTIAL} is not a list of rows")
    return rows


def _keep_interrupted(exc, out, argv_hint: str) -> int:
    """Ctrl-C: the finished rows written to ``out``/sweep.partial.json (atomically), and
    how to go on."""
    from common.io.output import atomic_write

    body = (json.dumps(exc.rows, indent=1) + "\n").encode()
    atomic_write(out / PARTIAL, lambda f: f.write(body))
    print(f"\nrendezvous: sweep interrupted: {len(exc.rows)} of {exc.total} runs finished, kept "
          f"in {out / PARTIAL}; go on with: rendezvous sweep {argv_hint}--resume {out}",
          file=sys.stderr)  # fmt: skip
    return 130


def _items(text: str, name: str) -> list[str]:
    items = [x.strip() for x in text.split(",")]
    if any(not x for x in items):
        raise ConfigError(f"--{name}: an empty item in {clip(repr(text))} (comma-separated values)")
    return items


def _floats(text: str, name: str) -> tuple:
    try:
        vals = tuple(float(x) for x in _items(text, name))
    except ValueError:
        raise ConfigError(f"--{name}: expected comma-separated numbers, got {text!r}") from None
    if not vals or any(not math.isfinite(v) or v < 0 for v in vals):
        raise ConfigError(f"--{name}: expected non-negative numbers, got {text!r}")
    return vals


def _words(text: str, name: str, allowed: tuple) -> tuple:
    vals = tuple(_items(text, name))
    bad = [v for v in vals if v not in allowed]
    if not vals or bad:
        raise ConfigError(f"--{name}: choose from {', '.join(allowed)}; got {text!r}")
    return vals


def _same_grid(args) -> str:
    """The options that make the same grid again (for the resume hint), each followed by a
    space."""
    opts = [("--schemes", args.schemes), ("--modes", args.modes),
            ("--delays-ms", args.delays_ms), ("--drops", args.drops),
            ("--estimators", args.estimators), ("--seeds", args.seeds),
            ("--jitter-ms", f"{args.jitter_ms:g}"), ("--burst", f"{args.burst:g}"),
            ("--variant", args.variant), *(("--set", o) for o in args.overrides)]  # fmt: skip
    return "".join(f"{k} {shlex.quote(str(v))} " for k, v in opts)


def run(args) -> int:
    from common.config.scenario import load_scenario
    from coordinator.sweep.grid import SweepGrid, SweepInterrupted, heatmaps, run_sweep, write_table

    grid = SweepGrid(
        schemes=_words(args.schemes, "schemes", tuple(reversed(SCHEMES))),
        modes=_words(args.modes, "modes", NETWORK_MODES),
        delays_ms=_floats(args.delays_ms, "delays-ms"),
        drops=_floats(args.drops, "drops"),
        estimators=_words(args.estimators, "estimators", estimators()),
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
    if args.resume is not None:
        finished = _finished(args.resume)
        out = output_dir(args.resume, "sweep", fresh=False)
    else:
        finished = None
        out = output_dir(args.out, "sweep", args.force)
    if args.record:
        grid = replace(grid, record=str((out / "runs").resolve()))
    if not args.json:
        where = (
            f"the Dask cluster at {args.scheduler}"
            if args.scheduler
            else (f"{args.workers} workers")
        )
        kept = f" ({len(finished)} kept from {args.resume})" if finished else ""
        print(f"sweep: {n} runs{kept} on {where} -> {out}", file=sys.stderr)
    t0 = time.perf_counter()
    try:
        rows = run_sweep(grid, args.workers, progress=not args.json, scheduler=args.scheduler,
                         finished=finished)  # fmt: skip
    except SweepInterrupted as exc:
        return _keep_interrupted(exc, out, _same_grid(args))
    files = write_table(rows, out)
    (out / PARTIAL).unlink(missing_ok=True)  # the table holds every run now
    if not args.no_plots:
        files["heatmaps"] = heatmaps(rows, out)
    result = {"runs": n, "wall_s": time.perf_counter() - t0, "files": files}
    if args.json:
        print(json.dumps({**result, "rows": rows}))
    else:
        print((out / "table.md").read_text(), end="")
        failed = sum(r["error"] is not None for r in rows)
        what = "table" if args.no_plots else "table and heatmaps"
        print(f"{n} runs in {result['wall_s']:.1f} s; {what} in {out}")
        if failed:
            print(f"rendezvous: {failed} run(s) failed (listed in table.md)", file=sys.stderr)
    return 1 if any(r["error"] is not None for r in rows) else 0
