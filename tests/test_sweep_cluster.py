"""Sweeps beyond one machine: a real ``dask scheduler`` and two ``dask worker``
processes on loopback run the grid; the rows equal the local processes' rows, a run
that raises is retried, one that keeps failing is reported with its error."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from common.net.transport import free_port

distributed = pytest.importorskip("distributed", reason="needs dask[distributed]")

ROOT = Path(__file__).resolve().parents[1]
DASK = shutil.which("dask", path=str(Path(sys.executable).parent)) or shutil.which("dask")
GRID = dict(
    schemes=("online",),
    modes=("centralized", "decentralized"),
    delays_ms=(0.0, 200.0),
    drops=(0.0, 0.3),
    estimators=("kf",),
    seeds=(0,),
)


def _flaky(args):
    """Fails the first attempt of every run (a marker file per run beside the grid's
    record folder), and every attempt of the runs of seed 1."""
    from coordinator.sweep.grid import run_name, run_one

    job, grid = args
    if job["seed"] == 1:
        raise ValueError("this run always fails")
    marker = Path(grid.record).parent / f"{run_name(job)}.tried"
    if not marker.exists():
        marker.touch()
        raise RuntimeError("the first attempt fails")
    return run_one(args)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    if DASK is None:
        pytest.skip("the dask command is not installed")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [
        subprocess.Popen(
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            env=env,
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        DASK,
                        "worker",
                        address,
                        "--nworkers",
                        "1",
                        "--nthreads",
                        "1",
                        "--no-dashboard",
                        "--memory-limit",
                        "2GB",
                    ],
                    env=env,
                    cwd=ROOT,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        with distributed.Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        time.sleep(0.2)


def _stable(rows):
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]


def test_the_cluster_gives_the_rows_of_the_local_processes(cluster, tmp_path, capsys):
    import json

    from coordinator.cli import main
    from coordinator.sweep.grid import SweepGrid, run_sweep

    local = run_sweep(SweepGrid(**GRID), workers=2, progress=False)
    argv = [
        "sweep",
        "--schemes",
        "online",
        "--modes",
        "centralized,decentralized",
        "--delays-ms",
        "0,200",
        "--drops",
        "0,0.3",
        "--estimators",
        "kf",
        "--seeds",
        "0",
        "--scheduler",
        cluster,
        "--no-plots",
        "--out",
        str(tmp_path),
        "--json",
    ]
    assert main(argv) == 0
    remote = json.loads(capsys.readouterr().out)["rows"]
    assert len(remote) == 8
    assert _stable(remote) == _stable(local)
    assert all(r["error"] is None for r in remote)


def test_a_failing_run_is_retried_then_reported(cluster, tmp_path):
    from coordinator.sweep.grid import SweepGrid, markdown, run_sweep

    grid = SweepGrid(
        **{
            **GRID,
            "modes": ("decentralized",),
            "delays_ms": (0.0,),
            "seeds": (0, 1),
            "record": str(tmp_path / "runs"),
        }
    )
    rows = run_sweep(grid, progress=False, scheduler=cluster, runner=_flaky)
    assert len(rows) == 4
    ok = [r for r in rows if r["seed"] == 0]
    bad = [r for r in rows if r["seed"] == 1]
    assert all(r["error"] is None and r["met"] for r in ok)  # retried after the first failure
    assert all("this run always fails" in r["error"] and r["met"] is None for r in bad)
    table = markdown(rows)
    assert "2 run(s) failed after their retries" in table


def test_a_failing_run_on_local_processes_is_reported_too(tmp_path):
    from coordinator.sweep.grid import SweepGrid, run_sweep

    grid = SweepGrid(
        **{
            **GRID,
            "modes": ("decentralized",),
            "delays_ms": (0.0,),
            "seeds": (0, 1),
            "record": str(tmp_path / "runs"),
        }
    )
    rows = run_sweep(grid, workers=2, progress=False, runner=_flaky)
    for r in rows:
        if r["seed"] == 0:
            assert r["error"] is None and r["met"], r["error"]
        else:
            assert "this run always fails" in r["error"]
