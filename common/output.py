"""Writing a run's outputs: the full trajectory (.npz and .csv) and summary.json, each
written under a temporary name and renamed, so a full disk never leaves a half file."""

from __future__ import annotations

import csv
import io
import json
import os
import time
from pathlib import Path

import numpy as np

from common.errors import RendezvousError
from common.recorder import Trajectory
from common.summary import RunSummary

__all__ = ["new_run_dir", "write_run"]


def new_run_dir(root: Path, label: str) -> Path:
    """A new, unique folder ``root/YYYYmmdd-HHMMSS-label[-k]``."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for k in range(1000):
        d = root / (f"{stamp}-{label}" + (f"-{k}" if k else ""))
        try:
            d.mkdir(parents=True)
            return d
        except FileExistsError:
            continue
    raise RendezvousError(f"cannot create a new run folder under {root}")


def _columns(traj: dict) -> tuple[list[str], np.ndarray]:
    names, cols = [], []
    for key, arr in traj.items():
        a = np.asarray(arr, dtype=float)
        if a.ndim == 1:
            names.append(key)
            cols.append(a[:, None])
        else:
            names += [f"{key}_{j}" for j in range(a.shape[1])]
            cols.append(a)
    return names, np.hstack(cols)


def _atomic(path: Path, write) -> None:
    """``write(file)`` into ``path.tmp``, then rename it to ``path``."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        with tmp.open("wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_run(out: Path, traj: Trajectory, summary: RunSummary) -> dict:
    """Write ``trajectory.npz``, ``trajectory.csv`` and ``summary.json`` into ``out``;
    returns the summary as written (with its ``files``)."""
    arrays = traj.to_dict()
    names, table = _columns(arrays)

    rows = io.StringIO(newline="")
    w = csv.writer(rows)
    w.writerow(names)
    w.writerows(table.tolist())
    csv_bytes = rows.getvalue().encode()

    try:
        out.mkdir(parents=True, exist_ok=True)
        _atomic(out / "trajectory.npz", lambda f: np.savez_compressed(f, **arrays))
        _atomic(out / "trajectory.csv", lambda f: f.write(csv_bytes))
        summary.files = {
            "trajectory_npz": str(out / "trajectory.npz"),
            "trajectory_csv": str(out / "trajectory.csv"),
            "summary": str(out / "summary.json"),
        }
        d = summary.to_dict()
        text = (json.dumps(d, indent=2) + "\n").encode()
        _atomic(out / "summary.json", lambda f: f.write(text))
    except OSError as exc:
        raise RendezvousError(f"cannot write run outputs to {out}: {exc.strerror}") from None
    return d
