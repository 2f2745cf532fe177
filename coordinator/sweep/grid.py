"""``rendezvous sweep``: a grid of networked runs (scheme × mode × delay × drop ×
estimator × seed) on both cores, with a table (CSV, JSON, Markdown) and heatmaps.

Each run is the in-process networked simulation (:func:`common.assembly.run.simulate` with the
run's faults), which the distributed agents reproduce exactly for the same seeds; the
fault-free run of each (scheme, mode, estimator) is the baseline of its time to
rendezvous.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["SweepGrid", "run_sweep"]


@dataclass(frozen=True)
class SweepGrid:
    schemes: tuple = ("online", "offline")
    modes: tuple = ("centralized", "decentralized")
    delays_ms: tuple = (0.0, 100.0, 200.0)
    drops: tuple = (0.0, 0.3)
    estimators: tuple = ("none", "kf")
    seeds: tuple = (0, 1)
    jitter_ms: float = 0.0
    burst: float = 1.0
    variant: str = "improved"
    overrides: tuple = ()
    record: str | None = None  # a folder: every run's own folder (with run.mcap) under it

    def jobs(self) -> list[dict]:
        out = []
        for scheme, mode, delay, drop, est, seed in itertools.product(
            self.schemes, self.modes, self.delays_ms, self.drops, self.estimators, self.seeds
        ):
            out.append(
                {"scheme": scheme, "mode": mode, "delay_ms": delay, "drop": drop,
                 "estimator": est, "seed": seed}
            )  # fmt: skip
        return out


def run_one(args) -> dict:
    job, grid = args
    from common.assembly.run import simulate
    from common.config.scenario import load_scenario

    ov = [
        "sim.compiled=true",  # the compiled arm tick: statistics, not bit-for-bit replays
        *grid.overrides,
        f'network.mode="{job["mode"]}"',
        f'network.estimator="{job["estimator"]}"',
        f"network.seed={job['seed']}",
        f"faults.delay={job['delay_ms'] / 1000.0}",
        f"faults.jitter={grid.jitter_ms / 1000.0}",
        f"faults.drop={job['drop']}",
        f"faults.burst={grid.burst}",
    ]
    sc = load_scenario(f"thesis-{job['scheme']}", overrides=ov)
    t0 = time.perf_counter()
    r = simulate(sc, job["scheme"], variant=grid.variant)
    s, m = r.summary, r.summary.metrics
    te = m.tracking_error
    extra = {}
    if grid.record is not None:
        from common.io.output import write_run

        d = Path(grid.record) / run_name(job)
        write_run(d, r.trajectory, s, sc, r.plan.history if r.plan is not None else None,
                  arm=r.arm)  # fmt: skip
        extra["run_dir"] = str(d)
    return {
        **job,
        "met": m.met,
        "success": s.rendezvous.success,
        "time_to_rendezvous": m.time_to_rendezvous,
        "final_xy_error": m.final_xy_error,
        "final_heading_error": m.final_heading_error,
        "tracking_rms": te["rms"],
        "tracking_max": te["max"],
        "effort_base": m.control_effort["base"],
        "effort_arm": m.control_effort["arm"],
        "oscillated": m.oscillated,
        "stalled": bool(m.stalled),
        "diverged": m.diverged,
        "wall_s": time.perf_counter() - t0,
        **extra,
    }


def run_name(job: dict) -> str:
    """The folder name of one run of the grid (``sweep --record``)."""
    return (
        f"{job['scheme']}-{job['mode']}-d{job['delay_ms']:g}ms-p{job['drop']:g}-"
        f"{job['estimator']}-s{job['seed']}"
    )


def _progress(done: int, total: int, t0: float, stream=None) -> None:
    stream = stream if stream is not None else sys.stderr  # the current one, not an import's
    width = 30
    filled = int(width * done / total)
    rate = done / max(time.perf_counter() - t0, 1e-9)
    eta = (total - done) / rate if rate > 0 else float("nan")
    line = f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} runs, ETA {eta:5.0f} s"
    if stream.isatty():
        stream.write(line + ("\n" if done == total else ""))
    elif done == total or done % max(1, total // 10) == 0:
        stream.write(line.strip("\r") + "\n")
    stream.flush()


class SweepInterrupted(Exception):  # noqa: N818 - a signal, not an error
    """Ctrl-C during a sweep: ``rows`` holds the runs that finished."""

    def __init__(self, rows: list[dict], total: int):
        super().__init__(f"{len(rows)} of {total} runs finished")
        self.rows, self.total = rows, total


def job_key(row: dict) -> tuple:
    """A run's grid point: what a resumed sweep matches finished rows by."""
    return tuple(row[k] for k in ("scheme", "mode", "delay_ms", "drop", "estimator", "seed"))


def run_sweep(
    grid: SweepGrid,
    workers: int = 2,
    progress=True,
    scheduler: str | None = None,
    runner=None,
    finished: list[dict] | None = None,
) -> list[dict]:
    """All the grid's runs, ``workers`` local processes at a time or on the Dask cluster
    at ``scheduler``; rows in grid order, a run that failed (after its retries) as a row
    with its ``error``. ``runner``: what runs one job (default :func:`run_one`);
    ``finished``: rows of an interrupted sweep, whose grid points are not run again.

    Raises:
        SweepInterrupted: Ctrl-C; it carries every finished row.
    """
    from coordinator.sweep.execute import run_jobs

    jobs = grid.jobs()
    kept = {job_key(r): r for r in finished or () if r.get("error") is None}
    rows: list = [kept.get(job_key(j)) for j in jobs]
    todo = [k for k, r in enumerate(rows) if r is None]
    t0 = time.perf_counter()
    done = len(jobs) - len(todo)

    def on_done(i, row):
        nonlocal done
        rows[todo[i]] = row
        done += 1
        if progress:
            _progress(done, len(jobs), t0)

    try:
        run_jobs([jobs[k] for k in todo], grid, runner or run_one, workers, scheduler,
                 on_done=on_done)  # fmt: skip
    except KeyboardInterrupt:
        raise SweepInterrupted([r for r in rows if r is not None], len(jobs)) from None
    ok = next((r for r in rows if "error" not in r), None)
    keys = [*(ok or jobs[0]), "error"]
    rows = [{k: r.get(k) for k in keys} for r in rows]  # one set of columns, failed or not
    _add_ratios(rows)
    return rows


def _add_ratios(rows: list[dict]) -> None:
    """Time to rendezvous relative to the fault-free run of the same scheme, mode,
    estimator and seed."""
    base = {
        (r["scheme"], r["mode"], r["estimator"], r["seed"]): r["time_to_rendezvous"]
        for r in rows
        if r["delay_ms"] == 0 and r["drop"] == 0 and r.get("error") is None
    }
    for r in rows:
        b = base.get((r["scheme"], r["mode"], r["estimator"], r["seed"]))
        ttr = r.get("time_to_rendezvous")
        r["ttr_ratio"] = ttr / b if (ttr is not None and b) else None


FILES = {"csv": "sweep.csv", "json": "sweep.json", "markdown": "table.md"}
"""What :func:`write_table` writes: its key in the sweep's output → the file's name."""


def write_table(rows: list[dict], out: Path) -> dict:
    """The sweep's table as CSV, JSON and Markdown in ``out`` (each written whole or not
    at all); returns ``{key: path}``."""
    import io

    from common.io.output import atomic_write

    out.mkdir(parents=True, exist_ok=True)
    text = io.StringIO(newline="")
    w = csv.DictWriter(text, fieldnames=list(rows[0].keys()))
    w.writeheader()
    w.writerows(rows)
    content = {
        "csv": text.getvalue(),
        "json": json.dumps(rows, indent=1) + "\n",
        "markdown": markdown(rows),
    }
    paths = {key: out / name for key, name in FILES.items()}
    for key, body in content.items():
        atomic_write(paths[key], lambda f, b=body: f.write(b.encode()))
    return {key: str(p) for key, p in paths.items()}


def _key(r) -> tuple:
    return (r["scheme"], r["mode"], r["estimator"], r["delay_ms"], r["drop"])


def _groups(rows):
    g: dict = {}
    for r in rows:
        if r.get("error") is not None:
            continue
        g.setdefault((r["scheme"], r["mode"], r["estimator"], r["delay_ms"], r["drop"]), []).append(
            r
        )
    return g


def _median(vals):
    vals = [v for v in vals if v is not None and math.isfinite(v)]
    return float(np.median(vals)) if vals else None


def markdown(rows: list[dict]) -> str:
    """One line per (scheme, mode, estimator, delay, drop): over the seeds, how many met
    (1 cm, 0.02 rad), the median final xy error, time to rendezvous and its ratio to the
    fault-free run, the median transient RMS."""
    lines = [
        "| scheme | mode | estimator | delay (ms) | drop | met | final xy (mm) "
        "| time to rendezvous (s) | vs fault-free | transient RMS (mm) |",
        "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for (scheme, mode, est, delay, drop), rs in _groups(rows).items():
        met = sum(r["met"] for r in rs)
        fx = _median([abs(r["final_xy_error"]) for r in rs])
        ttr = _median([r["time_to_rendezvous"] for r in rs])
        ratio = _median([r["ttr_ratio"] for r in rs])
        tr = _median([r["tracking_rms"] for r in rs])

        def fmt(v, scale=1.0, nd=2):
            return "—" if v is None else f"{v * scale:.{nd}f}"

        lines.append(
            f"| {scheme} | {mode} | {est} | {delay:g} | {drop:g} | {met}/{len(rs)} | "
            f"{fmt(fx, 1e3)} | {fmt(ttr)} | {fmt(ratio, 1.0, 3)} | {fmt(tr, 1e3)} |"
        )
    failed = [r for r in rows if r.get("error") is not None]
    if failed:
        lines.append("")
        lines.append(f"{len(failed)} run(s) failed after their retries:")
        lines += [f"- {run_name(r)}: {r['error']}" for r in failed]
    return "\n".join(lines) + "\n"


# metric name, value of a row (None: not defined), log scale, colour map (reversed: low is good)
_METRICS = (
    ("final xy error (mm)", lambda r: abs(r["final_xy_error"]) * 1e3, True, "viridis_r"),
    ("time to rendezvous (s)", lambda r: r["time_to_rendezvous"], False, "viridis_r"),
    ("transient RMS (mm)",
     lambda r: None if r["tracking_rms"] is None else r["tracking_rms"] * 1e3, True, "viridis_r"),
    ("met (1 cm, 0.02 rad) rate", lambda r: float(r["met"]), False, "RdYlGn"),
)  # fmt: skip


def _grid(rows, key, f, delays, drops) -> np.ndarray:
    """The mean over seeds of ``f`` on the delay × drop grid of one (scheme, mode,
    estimator); NaN where it is defined for no seed (never met: no time to rendezvous)."""
    M = np.full((len(delays), len(drops)), np.nan)
    for a, d in enumerate(delays):
        for b, p in enumerate(drops):
            vals = [f(r) for r in rows if _key(r) == (*key, d, p)]
            vals = [v for v in vals if v is not None]
            if vals:
                M[a, b] = float(np.mean(vals))
    return M


def _norm(grids: list, log: bool):
    """One colour scale for a metric across every panel (log for errors)."""
    from matplotlib.colors import LogNorm, Normalize

    vals = np.concatenate([g[np.isfinite(g)] for g in grids]) if grids else np.array([])
    if log:
        vals = vals[vals > 0]
        if vals.size == 0:
            return LogNorm(1e-3, 1.0)
        lo, hi = float(vals.min()), float(vals.max())
        return LogNorm(lo, hi if hi > lo else lo * 10)
    if vals.size == 0:
        return Normalize(0.0, 1.0)
    lo, hi = float(vals.min()), float(vals.max())
    return Normalize(lo, hi if hi > lo else lo + 1.0)


def metric_norm(name: str, grids: list, log: bool):
    """The colour scale of a metric across the panels: a rate on 0 to 1 whatever the
    sweep found (100 % met is the same green on every sweep), the others from the values
    (log for errors)."""
    if name.startswith("met"):
        from matplotlib.colors import Normalize

        return Normalize(0.0, 1.0)
    return _norm(grids, log)


def _panel(ax, M, norm, cmap, delays, drops, missing: str, met=None) -> object:
    """One delay × drop grid. ``met``: the grid's met rate; a cell where not every seed
    met is outlined in red and says how many did (a small final error of a run that never
    met — its heading failed — is not painted as the best cell with nothing said)."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    cm = plt.get_cmap(cmap).with_extremes(bad="#d9d9d9")
    im = ax.imshow(np.ma.masked_invalid(M), origin="lower", aspect="auto", cmap=cm, norm=norm)
    ax.set_xticks(range(len(drops)), [f"{p:g}" for p in drops])
    ax.set_yticks(range(len(delays)), [f"{d:g}" for d in delays])
    ax.set_xlabel("drop rate")
    ax.set_ylabel("delay (ms)")
    for a in range(len(delays)):
        for b in range(len(drops)):
            v = M[a, b]
            if np.isnan(v):
                ax.text(b, a, missing, ha="center", va="center", fontsize=8, color="black")
                continue
            r_, g, b_, _ = cm(norm(v))
            dark = 0.299 * r_ + 0.587 * g + 0.114 * b_ < 0.5  # text readable on its cell
            text = f"{v:.3g}"
            if met is not None and np.isfinite(met[a, b]) and met[a, b] < 1.0:
                text += "\nnot met" if met[a, b] == 0 else f"\n{met[a, b]:.0%} met"
                ax.add_patch(Rectangle((b - 0.47, a - 0.47), 0.94, 0.94, fill=False,
                                       edgecolor="red", lw=2.0))  # fmt: skip
            ax.text(b, a, text, ha="center", va="center", fontsize=9,
                    color="white" if dark else "black")  # fmt: skip
    return im


def heatmaps(rows: list[dict], out: Path) -> list[str]:
    """Per scheme: rows mode × estimator, columns final error, time to rendezvous,
    transient error and success rate, each a delay × drop grid (mean over seeds) — one
    colour scale per metric across the panels, log for the errors, never-met cells
    marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from coordinator.figures.style import save_figure

    files = []
    rows = [r for r in rows if r.get("error") is None]  # failed runs: listed in table.md
    if not rows:
        return files
    delays = sorted({r["delay_ms"] for r in rows})
    drops = sorted({r["drop"] for r in rows})
    for scheme in sorted({r["scheme"] for r in rows}):
        combos = sorted({(r["mode"], r["estimator"]) for r in rows if r["scheme"] == scheme})
        n = len(_METRICS)
        fig, axs = plt.subplots(len(combos), n, figsize=(4.6 * n, 3.1 * len(combos)),
                                squeeze=False, layout="constrained")  # fmt: skip
        rate = [_grid(rows, (scheme, *c), _METRICS[-1][1], delays, drops) for c in combos]
        for j, (name, f, log, cmap) in enumerate(_METRICS):
            grids = [_grid(rows, (scheme, *c), f, delays, drops) for c in combos]
            norm = metric_norm(name, grids, log)
            # what the xy error is measured from: online the offset b, offline the goal
            where = "beyond b" if scheme == "online" else "to the goal"
            label = name.replace("final xy error", f"final xy error {where}")
            for i, ((mode, est), M) in enumerate(zip(combos, grids, strict=True)):
                missing = "never\nmet" if name.startswith("time") else "n/a"
                flag = rate[i] if not name.startswith("met") else None
                im = _panel(axs[i, j], M, norm, cmap, delays, drops, missing, flag)
                axs[i, j].set_title(f"{label}\n{mode}, estimator {est}", fontsize=11)
            # under its column, the width of it: which panels the scale is for
            cb = fig.colorbar(im, ax=axs[:, j].tolist(), location="bottom", shrink=0.9,
                              aspect=30, label=label + (" — log scale" if log else ""))  # fmt: skip
            if log:  # a narrow log range labels its minor ticks on top of each other
                from matplotlib.ticker import FixedLocator, FormatStrFormatter, NullFormatter

                cb.ax.xaxis.set_minor_formatter(NullFormatter())
                if norm.vmax / norm.vmin < 100:  # within two decades: four plain ticks
                    ticks = np.geomspace(norm.vmin, norm.vmax, 4)
                    cb.ax.xaxis.set_major_locator(FixedLocator(ticks))
                    cb.ax.xaxis.set_major_formatter(FormatStrFormatter("%.3g"))
        fig.suptitle(f"sweep: {scheme} scheme (grey: not defined; red outline: not every "
                     "seed met)", fontsize=14)  # fmt: skip
        p = out / f"heatmap_{scheme}.png"
        save_figure(fig, p, dpi=90)
        plt.close(fig)
        files.append(str(p))
    return files
