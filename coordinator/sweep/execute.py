"""Where a sweep's runs execute: local processes (the default) or a Dask distributed
cluster (``rendezvous sweep --scheduler ADDRESS``). Either way a run is a pure function
of its grid point (seeded per run, never per worker), so the rows are the same whatever
the number of workers or machines; a run that raises is retried, and one that keeps
failing becomes a row with its ``error`` — reported, never silently lost.
"""

from __future__ import annotations

import multiprocessing as mp
import sys
import time
import traceback

__all__ = ["failed_row", "run_jobs"]

RETRIES = 2  # attempts after the first


def failed_row(job: dict, exc: BaseException | str) -> dict:
    """The row of a run that could not complete: its grid point and why."""
    why = exc if isinstance(exc, str) else f"{type(exc).__name__}: {exc}"
    return {**job, "error": why}


def _attempts(runner, args, retries: int):
    """``runner(args)``, retried ``retries`` times on an exception; the last one's
    message when every attempt failed."""
    last = None
    for _ in range(retries + 1):
        try:
            return runner(args)
        except Exception as exc:  # any failure of one run: the sweep goes on
            last = f"{type(exc).__name__}: {exc} ({traceback.format_exc(limit=1).splitlines()[-1]})"
    return failed_row(args[0], last)


def _local_one(item):
    k, runner, args, retries = item
    return k, _attempts(runner, args, retries)


def _local(jobs, grid, runner, workers: int, retries: int, on_done) -> list:
    rows: list = [None] * len(jobs)
    # not fork: a process that has threads (a Zenoh session, BLAS) can deadlock its children
    ctx = mp.get_context("forkserver" if sys.platform == "linux" else "spawn")
    items = [(k, runner, (job, grid), retries) for k, job in enumerate(jobs)]
    with ctx.Pool(processes=max(1, workers)) as pool:
        for k, row in pool.imap_unordered(_local_one, items):
            rows[k] = row
            on_done(k, row)
    return rows


def _dask(jobs, grid, runner, scheduler: str, retries: int, on_done, timeout: float) -> list:
    try:
        from distributed import Client, as_completed
    except ImportError:
        from common.core.errors import ConfigError

        raise ConfigError(
            "--scheduler needs Dask's distributed scheduler: pip install 'dask[distributed]'"
        ) from None
    from common.core.errors import RendezvousError

    try:
        client = Client(scheduler, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        raise RendezvousError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
    rows: list = [None] * len(jobs)
    try:
        stamp = time.time_ns()
        futures = {
            client.submit(
                runner, (job, grid), key=f"rendezvous-run-{stamp}-{k}", retries=retries, pure=False
            ): k
            for k, job in enumerate(jobs)
        }
        for fut in as_completed(futures):
            k = futures[fut]
            try:
                rows[k] = fut.result()
            except Exception as exc:  # raised by the run on its last attempt, or lost
                rows[k] = failed_row(jobs[k], exc)
            on_done(k, rows[k])
    finally:
        client.close()
    return rows


def run_jobs(
    jobs: list,
    grid,
    runner,
    workers: int = 2,
    scheduler: str | None = None,
    retries: int = RETRIES,
    on_done=lambda k, row: None,
    timeout: float = 10.0,
) -> list:
    """Every job's row in grid order: ``runner((job, grid))`` on ``workers`` local
    processes, or on the Dask cluster at ``scheduler``; ``on_done(k, row)`` after each
    (the caller keeps what finished: an interruption loses no finished row)."""
    if scheduler is None:
        return _local(jobs, grid, runner, workers, retries, on_done)
    return _dask(jobs, grid, runner, scheduler, retries, on_done, timeout)
