"""Atomic file writes (a file that exists is complete, whatever stopped the writer) and lock files.

Nothing here writes through a symbolic link: temporaries are created exclusively under unpredictable
names (:func:`tempfile.mkstemp`), locks are opened with ``O_NOFOLLOW``, and files a run reads back are
opened only if they are regular files (a FIFO or a device named like one is never opened so as to block).
"""

from __future__ import annotations

import json
import os
import re
import socket
import stat
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = [
    "MAX_NPZ_INFLATION",
    "FolderInUseError",
    "UnsafeFileError",
    "atomic_write",
    "check_npz_members",
    "checked_npz",
    "held_lock",
    "is_regular_file",
    "is_temporary",
    "open_regular",
    "remove_temporaries",
    "set_aside",
    "temporary_path",
    "write_json",
]


class UnsafeFileError(ValueError):
    """A path that is a symbolic link, or not a regular file, where a lock is taken or a file is read back."""


#: The names of :func:`temporary_path` (and of the ``.NAME.PID.tmp.SUFFIX`` of earlier versions).
_TEMPORARY = re.compile(r"\..+\.[A-Za-z0-9_]+\.tmp(\.[^.]*)?")


def _umask() -> int:
    """Return the process's umask (read from ``/proc`` where it can be, so that it is never changed)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def temporary_path(path: Path) -> Path:
    """Create and return a new empty hidden sibling of ``path`` with the same suffix and an unpredictable name.

    The file is created exclusively (``O_EXCL``, so never through a link planted under its name) by
    :func:`tempfile.mkstemp`. Keeping the suffix matters: ``np.savez`` appends ``.npz`` and ``model.save``
    ``.zip`` to a name without them, and matplotlib picks the image format from it.
    """
    handle, name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(handle)
    return Path(name)


def atomic_write(path: str | os.PathLike, write: Callable[[Path], Any]) -> Path:
    """Call ``write(tmp)`` on a temporary sibling of ``path``, then rename it onto ``path``.

    The rename is atomic on POSIX file systems, so readers see the old file or the new one, never half of
    one. If ``write`` fails, the temporary file is removed and ``path`` is left as it was. The temporary is
    created exclusively under an unpredictable name (:func:`temporary_path`); one left by a kill is removed
    by :func:`remove_temporaries` when the run or sweep starts again.
    An ``OSError`` that names no file (a full disk: ``[Errno 28] No space left on device``) is raised again
    naming ``path``.
    """
    path = Path(path)
    tmp = temporary_path(path)
    try:
        write(tmp)
        # on disk before the rename, so a power cut leaves the old file or the new; the file gets the
        # permissions of any other new file (mkstemp made it private)
        with open_regular(tmp) as handle:
            os.fchmod(handle.fileno(), 0o666 & ~_umask())
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except OSError as error:
        tmp.unlink(missing_ok=True)
        if error.filename is None and error.errno is not None:
            raise OSError(error.errno, error.strerror or str(error), str(path)) from error
        raise
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_json(path: str | os.PathLike, value: Any) -> Path:
    """Write ``value`` as indented JSON to ``path``, atomically."""
    text = json.dumps(value, indent=2) + "\n"
    return atomic_write(path, lambda tmp: tmp.write_text(text))


def remove_temporaries(folder: str | os.PathLike, stem: str | None = None) -> list[Path]:
    """Remove the temporaries :func:`atomic_write` left in ``folder`` (a writer killed mid-file); return them.

    With ``stem``, only those of the files named ``stem.*`` (a sweep's folder, where each worker cleans the
    temporaries of its own job). Only the entries themselves go: a link is removed, never what it points to.
    """
    removed: list[Path] = []
    try:
        entries = list(os.scandir(os.fspath(folder)))
    except FileNotFoundError:
        return removed
    for entry in entries:
        match = _TEMPORARY.fullmatch(entry.name)
        if match is None or entry.is_dir(follow_symlinks=False):
            continue
        if stem is not None and not re.fullmatch(rf"\.{re.escape(stem)}\.[A-Za-z0-9_]+\.tmp(\.[^.]*)?", entry.name):
            continue
        Path(entry.path).unlink(missing_ok=True)
        removed.append(Path(entry.path))
    return removed


def is_temporary(name: str) -> bool:
    """Say whether ``name`` is the name of a temporary of :func:`atomic_write`."""
    return _TEMPORARY.fullmatch(name) is not None


def is_regular_file(path: str | os.PathLike) -> bool:
    """Say whether ``path`` is a regular file, and not a link (``lstat``: nothing is opened)."""
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def open_regular(path: str | os.PathLike, mode: str = "rb") -> IO[Any]:
    """Open the regular file ``path`` for reading (``"rb"`` or ``"r"``); anything else raises :class:`UnsafeFileError`.

    The file is opened without blocking and checked on the open descriptor, so a FIFO or a device under
    the name (even one swapped in after a check) is refused rather than waited on.
    """
    if mode not in ("rb", "r"):
        raise ValueError(f"`mode` must be 'rb' or 'r', got {mode!r}")
    descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    try:
        if not stat.S_ISREG(os.fstat(descriptor).st_mode):
            raise UnsafeFileError(f"{str(path)!r} is not a regular file (a FIFO, a device or a folder): it is not read")
        os.set_blocking(descriptor, True)
        return open(descriptor, mode, closefd=True)
    except BaseException:
        os.close(descriptor)
        raise


class FolderInUseError(RuntimeError):
    """A folder whose lock file another live process holds."""


def _open_lock(lock: Path) -> int:
    """Open (or create) the lock file ``lock`` without following a link; refuse anything but a plain file."""
    try:
        descriptor = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, 0o644)
    except OSError as error:
        if os.path.islink(lock):
            raise UnsafeFileError(
                f"the lock file {str(lock)!r} is a symbolic link: it is not followed (remove it to go on)"
            ) from None
        raise error
    try:
        status = os.fstat(descriptor)
        if not stat.S_ISREG(status.st_mode) or status.st_nlink != 1:
            raise UnsafeFileError(
                f"the lock file {str(lock)!r} is not a plain file of its own (a FIFO, a device or a hard link): "
                "it is not used (remove it to go on)"
            )
        os.set_blocking(descriptor, True)
    except BaseException:
        os.close(descriptor)
        raise
    return descriptor


@contextmanager
def held_lock(lock: str | os.PathLike, what: str) -> Iterator[Path]:
    """Hold the lock file ``lock`` while the block runs; raise :class:`FolderInUseError` naming ``what`` if held.

    The lock is an exclusive ``flock`` on the open file, so the operating system releases it when the
    process ends, however it ends (SIGKILL included): there is no stale lock to take over, and no race
    between two processes taking one over. The file says ``host:pid`` of its holder, for the message; it
    is left in place (empty) afterwards. A lock that is a symbolic link, a hard link or not a regular file
    raises :class:`UnsafeFileError` (nothing is created, truncated or written through it).
    """
    import fcntl

    lock = Path(lock)
    handle = open(_open_lock(lock), "r+", closefd=True)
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


def set_aside(path: str | os.PathLike) -> Path:
    """Rename a damaged or unsafe ``path`` (a link as a link) to ``PATH.damaged-N``, the first free N; return it.

    Nothing is overwritten: an earlier ``.damaged-1`` stays, and the next one is ``.damaged-2``.
    """
    path = Path(path)
    kept = next(
        path.with_name(f"{path.name}.damaged-{n}")
        for n in range(1, 10_000)
        if not os.path.lexists(path.with_name(f"{path.name}.damaged-{n}"))
    )
    os.replace(path, kept)
    return kept


#: The most a member of an ``.npz`` above :data:`_SMALL_MEMBER` bytes may inflate (its declared size over its
#: compressed size): ``np.savez`` stores arrays uncompressed, and a zip bomb's members inflate a thousandfold.
MAX_NPZ_INFLATION = 50
#: Members up to this many bytes may inflate any amount (a small array of zeros compresses well).
_SMALL_MEMBER = 1 << 20


def check_npz_members(
    handle: IO[bytes], limit: Callable[[str, tuple[int, ...], np.dtype], str | None]
) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Return the shape and dtype of each array of the ``.npz`` open in ``handle``, having read none of them.

    Only the zip's directory and each member's ``.npy`` header are read, so nothing is inflated or allocated
    by what a file declares. Refused, with a ``ValueError`` naming the member: a member that is not
    ``NAME.npy``; one that would inflate more than :data:`MAX_NPZ_INFLATION` times; one whose header is not
    an ``.npy`` header of version 1 or 2, or is of objects (they need pickle); one whose header declares more
    bytes (its shape times its item size) than the member holds; and one that ``limit(name, shape, dtype)``
    refuses: it returns ``None`` for an array the caller expects, or says what is wrong (an unknown name, a
    shape or a dtype the live env or buffer does not have, more bytes than it could hold). ``handle`` is
    left at its start, for ``np.load``.
    """
    import zipfile
    import zlib

    found: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    try:
        with zipfile.ZipFile(handle) as archive:
            for info in archive.infolist():
                name = info.filename.removesuffix(".npy")
                if name == info.filename or name in found:
                    raise ValueError(f"its member {info.filename!r:.80} is not one .npy array")
                if info.file_size > _SMALL_MEMBER and info.file_size > MAX_NPZ_INFLATION * max(info.compress_size, 1):
                    raise ValueError(
                        f"its member {name!r:.80} would inflate {info.compress_size} bytes to {info.file_size} "
                        f"(more than {MAX_NPZ_INFLATION} times)"
                    )
                try:
                    with archive.open(info) as member:
                        version = np.lib.format.read_magic(member)
                        if version == (1, 0):
                            shape, _, dtype = np.lib.format.read_array_header_1_0(member)
                        elif version == (2, 0):
                            shape, _, dtype = np.lib.format.read_array_header_2_0(member)
                        else:
                            raise ValueError(f"its member {name!r:.80} is an .npy of version {version}, not 1.0 or 2.0")
                        header = member.tell()
                except (
                    NotImplementedError,
                    RuntimeError,
                    EOFError,
                    zlib.error,
                ) as error:  # a method or encryption zipfile lacks
                    raise ValueError(f"its member {name!r:.80} cannot be read: {error}") from None
                if dtype.hasobject:
                    raise ValueError(f"its member {name!r:.80} holds Python objects (dtype {dtype}), which need pickle")
                declared = int(np.prod(shape, dtype=object)) * dtype.itemsize
                if declared > info.file_size - header:
                    raise ValueError(
                        f"its member {name!r:.80} declares {shape} of {dtype} ({declared} bytes) in {info.file_size} bytes"
                    )
                problem = limit(name, tuple(shape), dtype)
                if problem is not None:
                    raise ValueError(f"its member {name!r:.80} ({shape} of {dtype}): {problem}")
                found[name] = (tuple(shape), dtype)
    finally:
        handle.seek(0)
    return found


@contextmanager
def checked_npz(
    path: str | os.PathLike, limit: Callable[[str, tuple[int, ...], np.dtype], str | None]
) -> Iterator[tuple[Any, dict[str, tuple[tuple[int, ...], np.dtype]]]]:
    """Open the ``.npz`` at ``path`` (a regular file only), check its members, then give it to ``np.load``.

    Yields NumPy's open file (``allow_pickle=False``) and the shape and dtype of each member, as
    :func:`check_npz_members` found them with ``limit`` before anything was read.
    """
    with open_regular(path) as handle:
        members = check_npz_members(handle, limit)
        with np.load(handle, allow_pickle=False) as data:
            yield data, members
