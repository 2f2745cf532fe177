"""Writing a run's outputs: the full trajectory (.npz and .csv) and summary.json."""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np

from common.errors import RendezvousError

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


def write_run(out: Path, traj: dict, summary: dict) -> dict:
    """Write ``trajectory.npz``, ``trajectory.csv`` and ``summary.json`` into ``out``."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(out / "trajectory.npz", **traj)
        names, table = _columns(traj)
        with (out / "trajectory.csv").open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(names)
            w.writerows(table.tolist())
        files = {
            "trajectory_npz": str(out / "trajectory.npz"),
            "trajectory_csv": str(out / "trajectory.csv"),
        }
        summary = {**summary, "files": {**files, "summary": str(out / "summary.json")}}
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    except OSError as exc:
        raise RendezvousError(f"cannot write run outputs to {out}: {exc.strerror}") from None
    return summary
