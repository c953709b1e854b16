"""A run's ``evaluations.npz``: every evaluation's scores, as SB3's ``EvalCallback`` names them."""

from __future__ import annotations

import os
import zipfile
from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_wildfire.common.files import (
    UnsafeFileError,
    atomic_write,
    checked_npz,
)
from sb3_wildfire.runs.config import RunFileError

if TYPE_CHECKING:
    pass

__all__ = ["check_evaluations_content", "elapsed_seconds", "load_evaluations", "save_evaluations"]


#: The per-fire arrays of ``evaluations.npz``, ``(n_evaluations, n_fires)``, named as SB3's ``EvalCallback`` names them.
PER_FIRE_KEYS = ("results", "ep_lengths")


def load_evaluations(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Return the records of an ``evaluations.npz`` that :class:`~sb3_wildfire.callbacks.WildfireEvalCallback` wrote.

    Scalars are floats (or ints); the per-fire arrays (:data:`PER_FIRE_KEYS`) are lists. Files written
    before those arrays existed give records without them. A path that is not a regular file (a FIFO, a
    device) raises :class:`~sb3_wildfire.common.files.UnsafeFileError` (a ``ValueError``) without blocking.
    Each array's size is checked from its header before it is read: numbers, no more bytes than the file
    holds, and nothing that inflates more than
    :data:`~sb3_wildfire.common.files.MAX_NPZ_INFLATION` times (:class:`RunFileError` naming the file).
    """
    try:
        with checked_npz(path, lambda name, shape, dtype: None if dtype.kind in "biuf" else "not numbers") as (data, _):
            arrays = {key: data[key] for key in data.files}  # each access to an NpzFile reads the array again
    except (zipfile.BadZipFile, EOFError) as error:
        raise RunFileError(f"the evaluations {str(path)!r} are damaged: {type(error).__name__}: {error}") from None
    except ValueError as error:
        if isinstance(error, (RunFileError, UnsafeFileError)):
            raise
        raise RunFileError(f"the evaluations {str(path)!r} are damaged: {error}") from None
    check_evaluations_content(arrays)
    n = len(arrays["timesteps"])
    return [{key: a[i].tolist() if a.ndim > 1 else a[i].item() for key, a in arrays.items()} for i in range(n)]


def elapsed_seconds(history: list[dict[str, Any]]) -> list[float]:
    """Return the seconds of training (wall clock) at each evaluation record, summed over a run's parts.

    A record has ``train_seconds`` (the seconds since the run started, over its resumes) or, written by an
    older version, only ``wall_clock_s``: the seconds since its part of the run started. There a part begins
    where that clock goes back, and it goes on from where the part before it ended (the time between a
    part's last evaluation and the checkpoint the next part resumed from is not counted). A record with
    neither raises ``ValueError``.
    """
    seconds: list[float] = []
    part_start, clock = 0.0, np.inf
    for index, record in enumerate(history):
        value = float(record.get("train_seconds", np.nan))
        wall = float(record.get("wall_clock_s", np.nan))
        if np.isfinite(value):
            part_start = value - wall if np.isfinite(wall) else value
        elif np.isfinite(wall):
            if wall < clock and seconds:  # the clock went back: a resumed part
                part_start = seconds[-1]
            value = part_start + wall
        else:
            raise ValueError(f"its evaluation {index} records no time (`train_seconds` or `wall_clock_s`)")
        seconds.append(value)
        clock = wall
    return seconds


#: The keys of ``evaluations.npz`` that must be finite in every record (a NaN score would stop
#: ``best_model.zip`` from ever being replaced).
FINITE_EVALUATION_KEYS = ("timesteps", "score_mean", "fires_trained")


def check_evaluations_content(arrays: dict[str, np.ndarray]) -> None:
    """Check the arrays of an ``evaluations.npz``; raise ``ValueError`` naming the key and what is wrong.

    ``timesteps`` is there; every array has one row per evaluation, of numbers; the per-fire arrays
    are two-dimensional; :data:`FINITE_EVALUATION_KEYS` are finite (``results`` may hold the NaN rows
    :func:`save_evaluations` writes for records without them).
    """
    if "timesteps" not in arrays:
        raise ValueError("it has no `timesteps`")
    n = len(arrays["timesteps"]) if arrays["timesteps"].ndim == 1 else -1
    for key, array in arrays.items():
        if array.dtype.kind not in "biuf":
            raise ValueError(f"its `{key}` are of dtype {array.dtype}, not numbers")
        if array.ndim != (2 if key in PER_FIRE_KEYS else 1) or len(array) != n:
            raise ValueError(f"its `{key}` has the shape {array.shape}; `timesteps` has {n if n >= 0 else 'no'} rows")
        if key in FINITE_EVALUATION_KEYS and not np.all(np.isfinite(array)):
            raise ValueError(f"its `{key}` hold values that are not finite (NaN or infinite)")


def save_evaluations(path: str | os.PathLike, history: list[dict[str, Any]]) -> None:
    """Write evaluation records to ``evaluations.npz`` (one array per key), atomically.

    The layout is SB3's ``EvalCallback`` one (``timesteps``, ``results`` and ``ep_lengths``, the last two
    ``(n_evaluations, n_fires)``) with our keys beside it, so tools reading SB3's file read ours. Records of
    an older file without the per-fire arrays get rows of NaN (``results``) and 0 (``ep_lengths``).
    """
    keys = list(dict.fromkeys(key for record in history for key in record))
    arrays: dict[str, Any] = {}
    for key in keys:
        if key in PER_FIRE_KEYS:
            width = max(len(record[key]) for record in history if key in record)
            fill = np.nan if key == "results" else 0
            rows = [record[key] if key in record and len(record[key]) == width else [fill] * width for record in history]
            arrays[key] = np.array(rows, dtype=np.float64 if key == "results" else np.int64)
        else:
            arrays[key] = np.array([record.get(key, np.nan) for record in history])
    atomic_write(path, lambda tmp: np.savez(tmp, **arrays))
