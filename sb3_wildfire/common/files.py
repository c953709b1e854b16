"""Atomic file writes (a file that exists is complete, whatever stopped the writer) and lock files."""

from __future__ import annotations

import json
import os
import socket
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["FolderInUseError", "atomic_write", "claim_lock", "held_lock", "temporary_path", "write_json"]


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


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, under another user
        return True
    return True


def claim_lock(lock: str | os.PathLike) -> bool:
    """Take the lock file ``lock`` for this process (an exclusive create of ``host:pid``).

    Return ``False`` when another live process holds it; a lock left by a dead process on this host is
    taken over.
    """
    lock = Path(lock)
    me = f"{socket.gethostname()}:{os.getpid()}"
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                host, _, pid = lock.read_text().partition(":")
            except FileNotFoundError:  # released meanwhile
                continue
            if host != socket.gethostname() or not pid.isdigit() or _alive(int(pid)):
                return False
            lock.unlink(missing_ok=True)  # stale: its process is gone
            continue
        with os.fdopen(fd, "w") as handle:
            handle.write(me)
        return True
    return False


@contextmanager
def held_lock(lock: str | os.PathLike, what: str) -> Iterator[Path]:
    """Hold the lock file ``lock`` while the block runs; raise :class:`FolderInUseError` naming ``what`` if it is held."""
    lock = Path(lock)
    if not claim_lock(lock):
        try:
            holder = lock.read_text() or "another process"
        except OSError:
            holder = "another process"
        raise FolderInUseError(f"{what} is in use by {holder} (host:pid, lock file {str(lock)!r})")
    try:
        yield lock
    finally:
        lock.unlink(missing_ok=True)
