"""Atomic file writes (a file that exists is complete, whatever stopped the writer) and lock files."""

from __future__ import annotations

import json
import os
import socket
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["FolderInUseError", "atomic_write", "held_lock", "temporary_path", "write_json"]


def temporary_path(path: Path) -> Path:
    """Return a hidden sibling of ``path`` with the same suffix, unique to this process.

    Keeping the suffix matters: ``np.savez`` appends ``.npz`` and ``model.save`` ``.zip`` to a name
    without them, and matplotlib picks the image format from it.
    """
    return path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")


def atomic_write(path: str | os.PathLike, write: Callable[[Path], Any]) -> Path:
    """Call ``write(tmp)`` on a temporary sibling of ``path``, then rename it onto ``path``.

    The rename is atomic on POSIX file systems, so readers see the old file or the new one, never half of
    one. If ``write`` fails, the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    tmp = temporary_path(path)
    try:
        write(tmp)
        with open(tmp, "rb") as handle:  # on disk before the rename, so a power cut leaves the old file or the new
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_json(path: str | os.PathLike, value: Any) -> Path:
    """Write ``value`` as indented JSON to ``path``, atomically."""
    text = json.dumps(value, indent=2) + "\n"
    return atomic_write(path, lambda tmp: tmp.write_text(text))


class FolderInUseError(RuntimeError):
    """A folder whose lock file another live process holds."""


@contextmanager
def held_lock(lock: str | os.PathLike, what: str) -> Iterator[Path]:
    """Hold the lock file ``lock`` while the block runs; raise :class:`FolderInUseError` naming ``what`` if held.

    The lock is an exclusive ``flock`` on the open file, so the operating system releases it when the
    process ends, however it ends (SIGKILL included): there is no stale lock to take over, and no race
    between two processes taking one over. The file says ``host:pid`` of its holder, for the message; it
    is left in place (empty) afterwards.
    """
    import fcntl

    lock = Path(lock)
    handle = open(lock, "a+")
    try:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            raise FolderInUseError(f"{what} is in use by {holder} (host:pid, lock file {str(lock)!r})") from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"{socket.gethostname()}:{os.getpid()}")
        handle.flush()
        try:
            yield lock
        finally:
            handle.seek(0)
            handle.truncate()
            handle.flush()
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)
    finally:
        handle.close()
