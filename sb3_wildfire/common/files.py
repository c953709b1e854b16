"""Atomic file writes: a file that exists is complete, whatever stopped the writer."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["atomic_write", "temporary_path", "write_json"]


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
