"""What an autonomous agent records of itself, session by session, as it runs (nothing
waits for the end: a SIGKILL loses at most the frame being written).

``ROOT/session-<epoch>/`` holds

- ``meta.json``: who (role, pair), the session's epoch, the run (scenario as it ran,
  scheme, clock, dt, ticks), where both robots stood at the handshake, the clocks'
  relation; on the session's end also its outcome and the agent's statistics (written
  whole to a temporary file and renamed: never half a file);
- ``states.bin``: every state message this agent published, in order;
- ``peer.bin``: every state message of the peer it accepted, with its arrival time.

Each ``.bin`` is a sequence of frames ``length (4 bytes) ‖ arrival ns (8) ‖ message``;
a reader stops at a torn last frame. ``rendezvous collect`` merges an arm's and a
base's session into a run folder (:mod:`coordinator.run.collect`).
"""

from __future__ import annotations

import contextlib
import json
import os
import struct
from pathlib import Path

from common.core.errors import ConfigError

__all__ = ["SessionRecord", "read_frames", "read_session", "sessions"]

_FRAME = struct.Struct(">IQ")
MAX_FRAME = 1 << 20


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".json.tmp")
    with open(tmp, "w") as f:
        json.dump(data, f, indent=1, sort_keys=True)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class SessionRecord:
    """One agent's record of one session, appended tick by tick.

    A write that fails (a full disk) is said once through ``log`` and counted in the
    outcome; the robot's session goes on (its safety never waits on a disk).
    """

    def __init__(self, root: Path, epoch: int, meta: dict, log=print):
        self.dir = Path(root) / f"session-{epoch:016x}"
        self.log, self.errors = log, 0
        self.meta = {**meta, "epoch": f"{epoch:016x}"}
        self._files: dict = {}
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            _write_json(self.dir / "meta.json", self.meta)
            for name in ("states", "peer"):
                self._files[name] = open(self.dir / f"{name}.bin", "ab")  # noqa: SIM115
        except OSError as exc:
            self._failed(exc)

    def _failed(self, exc: OSError) -> None:
        self.errors += 1
        if self.errors == 1:
            self.log(f"error: the record in {self.dir} cannot be written ({exc.strerror or exc}); "
                     "the session goes on unrecorded from here")  # fmt: skip

    def _put(self, name: str, payload: bytes, t_ns: int) -> None:
        f = self._files.get(name)
        if f is None:
            return
        try:
            f.write(_FRAME.pack(len(payload), t_ns) + payload)
            f.flush()  # into the kernel: a killed process loses nothing written
        except (OSError, ValueError) as exc:
            self._files.pop(name, None)
            self._failed(exc if isinstance(exc, OSError) else OSError(str(exc)))

    def own(self, payload: bytes, t_ns: int) -> None:
        """A state this agent published (``t_ns``: when)."""
        self._put("states", payload, t_ns)

    def peer(self, payload: bytes, t_ns: int) -> None:
        """A state of the peer accepted at ``t_ns``."""
        self._put("peer", payload, t_ns)

    def close(self, outcome: dict) -> None:
        """The session's end: the files synced, the outcome into ``meta.json``."""
        for f in self._files.values():
            with contextlib.suppress(OSError, ValueError):
                f.flush()
                os.fsync(f.fileno())
            with contextlib.suppress(OSError):
                f.close()
        self._files.clear()
        try:
            _write_json(self.dir / "meta.json", {**self.meta, "outcome": {
                **outcome, "record_errors": self.errors}})  # fmt: skip
        except OSError as exc:
            self._failed(exc)


def read_frames(path: Path) -> list:
    """``[(arrival ns, message bytes)]`` of a ``.bin`` file, up to a torn last frame."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        return []
    out, i = [], 0
    while i + _FRAME.size <= len(data):
        n, t = _FRAME.unpack_from(data, i)
        j = i + _FRAME.size
        if n > MAX_FRAME or j + n > len(data):
            break
        out.append((t, data[j : j + n]))
        i = j + n
    return out


def sessions(root: Path) -> dict:
    """``epoch hex -> session folder`` of an agent's record folder."""
    root = Path(root)
    if not root.is_dir():
        raise ConfigError(f"{root}: not an agent's record folder (no such folder)")
    found = {d.name.removeprefix("session-"): d for d in sorted(root.glob("session-*"))
             if (d / "meta.json").is_file()}  # fmt: skip
    if not found and (root / "meta.json").is_file():  # a session folder itself
        found = {root.name.removeprefix("session-"): root}
    return found


def read_session(folder: Path) -> dict:
    """A session's ``meta`` and its frames (``states``, ``peer``)."""
    folder = Path(folder)
    try:
        meta = json.loads((folder / "meta.json").read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{folder / 'meta.json'}: unreadable ({exc})") from None
    if not isinstance(meta, dict) or meta.get("role") not in ("arm", "base"):
        raise ConfigError(f"{folder / 'meta.json'}: not an agent's session record")
    return {"meta": meta, "states": read_frames(folder / "states.bin"),
            "peer": read_frames(folder / "peer.bin")}  # fmt: skip
