"""Writing a file so that it is the old one or the whole new one, and never anyone
else's: a temporary file of a random name next to it, created exclusively without
following links (``O_CREAT | O_EXCL | O_NOFOLLOW``, through :func:`tempfile.mkstemp`)
with the mode asked for, synced, then renamed over the target (a rename replaces a
planted link itself, it never writes through one)."""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path

__all__ = ["refuse_shared_folder", "safe_write", "safe_write_path"]


@contextlib.contextmanager
def _temp_beside(path: Path, mode: int):
    """``(fd, tmp)``: a fresh temporary file next to ``path`` (exclusive, random name,
    ``mode``); renamed over ``path`` when the block ends, removed if it raises."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, mode)
        yield fd, Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def safe_write(path: Path, write, mode: int = 0o644) -> None:
    """Write a file atomically and safely.

    Args:
        path: the target; its folder must exist.
        write: ``write(file)``, writing the content into a binary file.
        mode: the new file's permissions (0o600 for a secret), whatever a file of that
            name had before.

    Raises:
        OSError: it could not be written; the target is then untouched and no
            temporary file is left.
    """
    with _temp_beside(Path(path), mode) as (fd, _), os.fdopen(fd, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())


def safe_write_path(path: Path, produce, mode: int = 0o644) -> None:
    """:func:`safe_write` for a writer that opens a path itself: ``produce(tmp)`` writes
    the fresh temporary file by its name (made exclusively, so no planted link is
    there to follow); it is synced and renamed over ``path``.

    Raises:
        OSError: as :func:`safe_write`; what ``produce`` raises passes through.
    """
    with _temp_beside(Path(path), mode) as (fd, tmp):
        os.close(fd)
        produce(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())


def refuse_shared_folder(folder: Path, what: str) -> None:
    """Refuse a folder that another user could write in (group- or world-writable,
    without the sticky bit's protection) or that is a symbolic link.

    Args:
        folder: the folder; what: how the message names it.

    Raises:
        ConfigError: it is; the message says how to fix it.
    """
    from common.core.errors import ConfigError

    folder = Path(folder)
    try:
        st = os.lstat(folder)
    except FileNotFoundError:
        return
    if stat.S_ISLNK(st.st_mode):
        raise ConfigError(f"{what} {folder} is a symbolic link: give the folder itself")
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise ConfigError(
            f"{what} {folder} is writable by other users (mode {stat.S_IMODE(st.st_mode):o}): "
            f"anyone could plant files in it (chmod go-w {folder})"
        )
