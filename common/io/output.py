"""Writing a run's outputs — the full trajectory (.npz and .csv), the scenario it ran,
the offline planner's history, ``run.mcap`` and summary.json, each written under a
temporary name and renamed, so a full disk never leaves a half file — and reading them
back (:func:`load_run`, for ``rendezvous plot``, ``compare`` and ``replay``)."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import sys
import threading
import time
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from common.core.errors import RendezvousError
from common.core.files import safe_write, safe_write_path
from common.sim.recorder import Trajectory
from common.sim.summary import RunSummary

__all__ = ["SavedRun", "conditions", "new_run_dir", "read_run", "write_run", "write_summary"]


def new_run_dir(root: Path, label: str) -> Path:
    """A new, unique run folder.

    Args:
        root: where it is made; label: what ran (the folder name's tail).

    Returns:
        ``root/YYYYmmdd-HHMMSS-label[-k]``, made.
    """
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


def atomic_write(path: Path, write) -> None:
    """``write(file)`` (a binary file) to ``path``: the old file or the whole new one,
    never a part (a full disk, a kill), and never through a planted link
    (:func:`~common.core.files.safe_write`)."""
    safe_write(path, write, 0o644)


_HISTORY = ("q", "qdot", "H", "z_error", "phi_error")
_FRAME_COLUMNS = (
    "t",
    "camera",
    "detected",
    "faces",
    "position_error_m",
    "axis_error_deg",
    "range_m",
    "fix_x",  # the position the view took of the frame (m), empty when nothing was seen
    "fix_y",
    "fix_z",
)


def _frames_csv(frames: list) -> bytes:
    rows = io.StringIO(newline="")
    w = csv.writer(rows)
    w.writerow(_FRAME_COLUMNS)
    for f in frames:  # a sensor of a plug-in may give no fix (7 fields)
        t, cam, seen, faces, perr, aerr, rng = f[:7]
        fix = f[7] if len(f) > 7 and f[7] is not None else ("", "", "")
        w.writerow(
            (
                t,
                cam,
                int(seen),
                " ".join(map(str, faces)),
                "" if perr is None else perr,
                "" if aerr is None else aerr,
                rng,
                *fix,
            )
        )
    return rows.getvalue().encode()


def _read_frames(path: Path) -> list:
    """``camera_frames.csv`` back as the sensor's tuples (a folder written before the
    fix columns existed: no fix)."""
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    return [
        (
            float(r["t"]),
            r["camera"],
            r["detected"] == "1",
            [int(x) for x in r["faces"].split()],
            float(r["position_error_m"]) if r["position_error_m"] else None,
            float(r["axis_error_deg"]) if r["axis_error_deg"] else None,
            float(r["range_m"]),
            [float(r[k]) for k in ("fix_x", "fix_y", "fix_z")] if r.get("fix_x") else None,
        )
        for r in rows
    ]


@contextlib.contextmanager
def _native_stderr_gathered():
    """File descriptor 2 gathered while the MCAP writer runs: once a disk is full its
    native code prints a line for every message it can no longer write (19,760 for a
    30 s run). Yields ``seen``: after the block, ``seen["mcap"]`` counts those lines and
    ``seen["first"]`` is the first; every other line is passed on to stderr."""
    seen = {"mcap": 0, "first": None}
    sys.stderr.flush()
    r, w = os.pipe()
    saved = os.dup(2)
    os.dup2(w, 2)
    os.close(w)
    other: list = []

    def drain():
        with os.fdopen(r, "r", errors="replace") as f:
            for line in f:
                if "McapError" in line:
                    seen["mcap"] += 1
                    seen["first"] = seen["first"] or line.strip()
                elif len(other) < 100:
                    other.append(line)

    t = threading.Thread(target=drain, name="mcap-stderr", daemon=True)
    t.start()
    try:
        yield seen
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)  # the pipe's last write end closes: the reader ends
        os.close(saved)
        t.join(5.0)
        for line in other:
            sys.stderr.write(line)


def _write_mcap(path: Path, traj: Trajectory, summary: RunSummary, sc, arm) -> None:
    from common.io.recording import write_mcap

    def produce(tmp: Path) -> None:
        with _native_stderr_gathered() as seen:
            try:
                write_mcap(tmp, traj, summary, sc, arm)
                failed = None
            except RuntimeError as exc:  # foxglove-sdk reports I/O errors as RuntimeError
                failed = str(exc)
        if failed is not None or seen["mcap"]:
            first = seen["first"] or failed
            why = "No space left on device" if "StorageFull" in str(first) else first
            raise OSError(0, f"run.mcap: {why}" + (
                f" ({seen['mcap']} write errors of the MCAP writer)" if seen["mcap"] > 1 else ""
            ))  # fmt: skip

    safe_write_path(path, produce)


FILES = {
    "trajectory_npz": "trajectory.npz",
    "trajectory_csv": "trajectory.csv",
    "scenario": "scenario.json",
    "plan_history": "plan_history.npz",
    "camera_frames": "camera_frames.csv",
    "run_mcap": "run.mcap",
    "summary": "summary.json",
}
"""What :func:`write_run` writes: the summary's ``files`` key → the file's name."""


def _write_files(p: dict, arrays, csv_bytes, summary, sc, plan_history, mcap, traj, arm):
    """Every file of the run folder but the summary, each whole or not at all: ``(files,
    missing)`` — what was written, and ``(name, why)`` of what was not (a full disk: what
    fits is still written)."""
    files: dict = {}
    missing: list = []

    def attempt(key: str, write) -> None:
        try:
            write()
            files[key] = str(p[key])
        except OSError as exc:
            missing.append((FILES[key], exc.strerror or str(exc)))

    def whole(key: str, write) -> None:
        attempt(key, lambda: atomic_write(p[key], write))

    whole("trajectory_npz", lambda f: np.savez_compressed(f, **arrays))
    whole("trajectory_csv", lambda f: f.write(csv_bytes))
    if sc is not None:
        saved = {"source": sc.source, "scenario": sc.to_dict()}
        text = (json.dumps(saved, indent=1) + "\n").encode()
        whole("scenario", lambda f: f.write(text))
    if plan_history is not None:
        h = {k: getattr(plan_history, k) for k in _HISTORY}
        whole("plan_history", lambda f: np.savez_compressed(f, **h))
    if summary.camera_frames:
        frames = _frames_csv(summary.camera_frames)
        whole("camera_frames", lambda f: f.write(frames))
    if mcap and sc is not None and arm is not None:
        attempt("run_mcap", lambda: _write_mcap(p["run_mcap"], traj, summary, sc, arm))
    return files, missing


def write_run(out: Path, traj: Trajectory, summary: RunSummary, sc=None, plan_history=None,
              mcap=True, arm=None) -> dict:  # fmt: skip
    """Write a run's folder, each file whole or not at all, the summary last.

    Args:
        out: the folder (made if missing).
        traj: the trajectory (``trajectory.npz``, ``trajectory.csv``).
        summary: the summary (``summary.json``; its ``camera_frames`` also as
            ``camera_frames.csv``).
        sc: the scenario as run (``scenario.json``, and the ``run.mcap``), or None.
        plan_history: the planner's history (``plan_history.npz``, offline), or None.
        mcap: write ``run.mcap`` (with ``sc`` and ``arm``).
        arm: the run's :class:`~common.arm.model.ArmModel` (the arm ``run.mcap`` draws).

    Returns:
        The summary as written, with its ``files``.

    Raises:
        RendezvousError: a file cannot be written (what was written whole stays).
    """
    arrays = traj.to_dict()
    names, table = _columns(arrays)

    rows = io.StringIO(newline="")
    w = csv.writer(rows)
    w.writerow(names)
    w.writerows(table.tolist())
    csv_bytes = rows.getvalue().encode()

    p = {key: out / name for key, name in FILES.items()}
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RendezvousError(f"cannot write run outputs to {out}: {exc.strerror}") from None
    files, missing = _write_files(p, arrays, csv_bytes, summary, sc, plan_history, mcap, traj,
                                  arm)  # fmt: skip
    if missing:
        summary.incomplete = {"not_written": [n for n, _ in missing], "reason": missing[0][1]}
    summary.files = {**files, "summary": str(p["summary"])}
    try:
        d = write_summary(out, summary)
    except RendezvousError:
        _mark_incomplete(out)
        names = ", ".join(n for n, _ in missing) or "summary.json"
        why = missing[0][1] if missing else "the summary could not be written"
        raise RendezvousError(f"cannot write run outputs to {out}: {why} ({names} and "
                              f"summary.json not written; {out / INCOMPLETE} marks the folder)"
                              ) from None  # fmt: skip
    if missing:
        names = ", ".join(n for n, _ in missing)
        raise RendezvousError(f"cannot write run outputs to {out}: {missing[0][1]} ({names} not "
                              "written; summary.json says so)")  # fmt: skip
    return d


INCOMPLETE = "INCOMPLETE"  # an empty file: a run folder whose summary could not be written


def _mark_incomplete(out: Path) -> None:
    """An empty marker (a full disk has room for a name, if not for bytes)."""
    with contextlib.suppress(OSError):
        (out / INCOMPLETE).touch()


def write_summary(out: Path, summary: RunSummary) -> dict:
    """(Re)write ``summary.json`` alone — after the figures, to list them.

    Args:
        out: the run's folder; summary: the summary.

    Returns:
        The summary as written.

    Raises:
        RendezvousError: it cannot be written (the old file stays whole).
    """
    d = summary.to_dict()
    text = (json.dumps(d, indent=2) + "\n").encode()
    try:
        atomic_write(out / FILES["summary"], lambda f: f.write(text))
    except OSError as exc:
        raise RendezvousError(f"cannot write {out / FILES['summary']}: {exc.strerror}") from None
    return d


@dataclass
class SavedRun:
    """A run read back from its folder."""

    path: Path
    trajectory: Trajectory
    summary: RunSummary
    # the scenario as run: a Scenario (common.assembly.saved.load_run), or the saved table
    # {"source": ..., "scenario": {...}} as read_run finds it
    scenario: object
    plan_history: object | None  # common.planning.plan.PlanHistory

    @property
    def label(self) -> str:
        """A short name of the run for legends: its folder and what it ran."""
        return f"{self.path.name} ({conditions(self.summary, self.scenario)})"


def conditions(summary: RunSummary, sc=None) -> str:
    """What a run ran under, in a few words for titles and legends.

    Args:
        summary: the run's summary; sc: its scenario, when known (for the plant).

    Returns:
        The scheme with its law or variant, the base, the plant, the network mode and
        sensing, the faults and the estimator, comma-separated.
    """
    s = summary
    what = [f"{s.scheme} {s.variant}" if s.scheme == "online" else f"{s.scheme} {s.arm_law}"]
    if s.base_model not in ("unicycle", None):
        what.append(f"{s.base_model} base")
    plant = sc.sim.plant if sc is not None else ("mujoco" if s.physics else "kinematic")
    if plant != "kinematic":
        what.append(f"{plant} plant")
    net = s.network or {}
    if net.get("mode") == "decentralized":
        what.append("decentralized")
    if net.get("sensing", "network") != "network":
        what.append(f"{net['sensing']} sensing")
    if sc is not None:
        f = sc.faults
        faults = [f"{f.delay * 1e3:g} ms delay" if f.delay else "",
                  f"±{f.jitter * 1e3:g} ms jitter" if f.jitter else "",
                  f"{f.drop:.0%} drop" if f.drop else ""]  # fmt: skip
        what += [x for x in faults if x] + (["per-link faults"] if f.links else [])
    elif any(v.get("dropped") for v in (net.get("links") or {}).values()):
        what.append("faulted")
    if net.get("estimator") not in (None, "none"):
        what.append(f"{net['estimator'].upper()} estimator")
    return ", ".join(what)


def read_run(path: Path) -> SavedRun:
    """Read back a run folder written by ``simulate``, ``run`` or ``demo``, its scenario
    as the saved table (:func:`common.assembly.saved.load_run` validates it).

    Args:
        path: the folder.

    Returns:
        The :class:`SavedRun`: trajectory, summary, the saved scenario table
        (``{"source", "scenario"}``) and plan history.

    Raises:
        RendezvousError: a missing or unreadable file, named.
    """
    from common.planning.plan import PlanHistory

    path = Path(path)
    if not path.is_dir():
        raise RendezvousError(f"{path}: not a run folder")

    def need(name: str) -> Path:
        p = path / name
        if not p.is_file():
            raise RendezvousError(
                f"{path}: no {name} (not a run folder, or written by an older version)"
            )
        return p

    try:
        traj = _trajectory(need(FILES["trajectory_npz"]))
        summary = RunSummary.from_dict(json.loads(need(FILES["summary"]).read_text()))
        sc = json.loads(need(FILES["scenario"]).read_text())
        if not isinstance(sc, dict) or not {"source", "scenario"} <= set(sc):
            raise ValueError(f"{FILES['scenario']} holds no saved scenario")
        if (path / "camera_frames.csv").is_file():
            summary.camera_frames = _read_frames(path / "camera_frames.csv")
        history = None
        if (path / FILES["plan_history"]).is_file():
            history = PlanHistory(**_arrays(path / FILES["plan_history"], list(_HISTORY)))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise RendezvousError(
            f"{path}: cannot read the run ({type(exc).__name__}: {exc})"
        ) from None
    return SavedRun(path, traj, summary, sc, history)


def _trajectory(p: Path) -> Trajectory:
    """A run's trajectory; arrays added since it was written are read back as zeros."""
    import zipfile

    try:
        with np.load(p, allow_pickle=False) as z:
            have = set(z.files)
    except (zipfile.BadZipFile, EOFError, ValueError, OSError):
        have = set()  # _arrays says what is wrong with it
    names = [f.name for f in fields(Trajectory)]
    old = [n for n in Trajectory.OPTIONAL if n not in have]
    legacy = ["steer"] if "u" in old and "steer" in have else []  # the fixed (v, ω, ψ) of then
    arrays = _arrays(p, [n for n in names if n not in old] + legacy)
    for n in old:
        if n == "u":
            cols = [arrays["v"], arrays["omega"], *(arrays.pop(k) for k in legacy)]
            arrays[n] = np.column_stack(cols)
            continue
        like = arrays["qdot"] if n == "qdot_applied" else arrays["v"]
        arrays[n] = np.zeros_like(like)
    return Trajectory(**arrays)


def _arrays(p: Path, names: list[str]) -> dict:
    """The named numeric arrays of an .npz a run wrote; a damaged or foreign file (cut
    short, not a zip, pickled objects, a missing array) is one clear RendezvousError."""
    import zipfile

    try:
        with np.load(p, allow_pickle=False) as z:
            missing = [n for n in names if n not in z.files]
            if missing:
                raise RendezvousError(f"{p}: not written by rendezvous (no {missing[0]!r} array)")
            out = {n: z[n] for n in names}
    except PermissionError:
        raise RendezvousError(f"{p}: not readable (permission denied)") from None
    except IsADirectoryError:
        raise RendezvousError(f"{p}: a folder, not a trajectory file") from None
    except OSError as exc:
        if exc.strerror:  # the system's own word: an I/O error, too many open files
            raise RendezvousError(f"{p}: cannot be read ({exc.strerror})") from None
        raise RendezvousError(f"{p}: damaged or not written by rendezvous (cut short or not "
                              "an .npz)") from None  # fmt: skip
    except (zipfile.BadZipFile, EOFError, ValueError) as exc:
        why = "not numeric arrays" if isinstance(exc, ValueError) else "cut short or not an .npz"
        raise RendezvousError(f"{p}: damaged or not written by rendezvous ({why})") from None
    bad = [n for n, a in out.items() if a.dtype.kind not in "fiub"]
    if bad:
        raise RendezvousError(
            f"{p}: damaged or not written by rendezvous ({bad[0]!r} is not numeric)"
        )
    return out
