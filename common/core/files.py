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

__all__ = ["refuse_shared_folder", "refuse_untrusted_file", "safe_write", "safe_write_path"]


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


def _owner(st) -> str:
    try:
        import pwd

        return f"{pwd.getpwuid(st.st_uid).pw_name} (uid {st.st_uid})"
    except (KeyError, ImportError):
        return f"uid {st.st_uid}"


def _trusted(st) -> bool:
    """Owned by the running user or by root (ssh's StrictModes)."""
    return st.st_uid in (os.geteuid(), 0)


def _own(path: Path, named: str, kind: str):
    """``os.lstat(path)`` (None: it does not exist) of a path that is no link and belongs
    to the running user or root; else ConfigError, ``named`` first."""
    from common.core.errors import ConfigError

    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    if stat.S_ISLNK(st.st_mode):
        raise ConfigError(f"{named} is a symbolic link: give the {kind} itself")
    if not _trusted(st):
        raise ConfigError(
            f"{named} belongs to {_owner(st)}, not to you or root: they could replace it "
            f"(use a {kind} of your own, or make the material anew)"
        )
    return st


def _refuse_ancestors(folder: Path, what: str) -> None:
    """Every folder above ``folder`` (its real path) owned by the running user or root, and
    none writable by group or others unless sticky: else another user could rename the
    folder away and put theirs in its place."""
    from common.core.errors import ConfigError

    for up in Path(os.path.realpath(folder)).parents:
        try:
            st = os.stat(up)
        except OSError:
            continue
        if not _trusted(st):
            raise ConfigError(
                f"{what} {folder}: the folder above it, {up}, belongs to {_owner(st)}, who could "
                "replace it: keep the keys under folders owned by you or root"
            )
        if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH) and not st.st_mode & stat.S_ISVTX:
            raise ConfigError(
                f"{what} {folder}: the folder above it, {up}, is writable by other users "
                f"without the sticky bit (mode {stat.S_IMODE(st.st_mode):o}): anyone could "
                "replace the keys folder (move it, or chmod go-w / +t that folder)"
            )


def refuse_shared_folder(folder: Path, what: str) -> None:
    """Refuse a folder that another user controls or could write in, as ssh's
    StrictModes does: a symbolic link; owned by someone but the running user or root;
    group- or world-writable; or below a folder owned by another user, or writable by
    others without the sticky bit.

    Args:
        folder: the folder (it may not exist yet: then its ancestors are checked);
            what: how the message names it.

    Raises:
        ConfigError: it is; the message names the path and how to fix it.
    """
    from common.core.errors import ConfigError

    folder = Path(folder)
    st = _own(folder, f"{what} {folder}", "folder")
    if st is None:
        _refuse_ancestors(folder, what)
        return
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise ConfigError(
            f"{what} {folder} is writable by other users (mode {stat.S_IMODE(st.st_mode):o}): "
            f"anyone could plant files in it (chmod go-w {folder})"
        )
    _refuse_ancestors(folder, what)


def refuse_untrusted_file(path: Path, what: str, secret: bool = False) -> None:
    """Refuse a file another user controls: a symbolic link, or owned by someone but the
    running user or root; with ``secret`` also one that group or others may read.

    Raises:
        ConfigError: it is (one line naming the path); a missing file passes (the caller
            says what is missing).
    """
    from common.core.errors import ConfigError

    st = _own(path, f"{what}: {path}", "file")
    if st is None:
        return
    if secret and st.st_mode & 0o077:
        raise ConfigError(
            f"{what}: {path} is readable by other users (mode {stat.S_IMODE(st.st_mode):o}): "
            f"a secret must be yours alone (chmod 600 {path})"
        )
