"""The replay buffer of a checkpoint, kept as plain arrays (``replay_buffer_N_steps.npz``), read back without pickle."""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_wildfire.common.files import (
    atomic_write,
    checked_npz,
    open_regular,
)
from sb3_wildfire.common.safe_pickle import UnsafePickleError, safe_loads
from sb3_wildfire.common.validation import check_int
from sb3_wildfire.envs.spaces import drone_action_space
from sb3_wildfire.runs.config import RunFileError

if TYPE_CHECKING:
    pass

__all__ = ["buffer_arrays", "check_buffer_content", "load_replay_buffer", "read_buffer_npz", "save_replay_buffer"]


#: The arrays of SB3's ``ReplayBuffer`` a checkpoint keeps (``next_observations`` is absent when the
#: buffer optimises memory).
_BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
#: The demonstrations of a guided model's :class:`~sb3_wildfire.guidance.DemoReplayBuffer` (kept whole).
_DEMO_ARRAYS = ("demo_observations", "demo_next_observations", "demo_actions", "demo_rewards", "demo_dones")


def _base(name: str) -> str:
    """Return the buffer array a member belongs to: ``observations.state`` (a key of a Dict buffer's) is ``observations``."""
    return name.split(".", 1)[0]


def buffer_arrays(buffer: Any) -> dict[str, np.ndarray]:
    """Return the ring arrays of ``buffer`` by member name: a ``DictReplayBuffer``'s observations one per key.

    SB3's ``DictReplayBuffer`` keeps ``observations`` and ``next_observations`` as dicts of arrays (one per key of
    the observation space); each is the member ``observations.KEY`` (``observations.state``).
    """
    arrays: dict[str, np.ndarray] = {}
    for name in _BUFFER_ARRAYS:
        value = getattr(buffer, name, None)
        if isinstance(value, dict):
            arrays.update({f"{name}.{key}": array for key, array in value.items()})
        elif value is not None:
            arrays[name] = value
    return arrays


def check_buffer_content(meta: Any, arrays: dict[str, np.ndarray], n_actions: int | None = None) -> None:
    """Check a saved replay buffer's content; raise ``ValueError`` naming the array and what is wrong.

    The meta (``pos``, ``full``, ``buffer_size``, ``n_envs``) must agree with itself and with the arrays'
    lengths (the filled rows, the same for every array; the demonstrations, all five or none, one length of their own);
    actions must be whole numbers in ``[0, n_actions)`` (the env's, by default); observations, rewards
    and flags finite, flags 0 or 1.
    """
    if not isinstance(meta, dict):
        raise ValueError("its meta is not a JSON object")
    for name, low in (("pos", 0), ("buffer_size", 1), ("n_envs", 1)):
        check_int(name, meta.get(name), low)
    if not isinstance(meta.get("full"), bool) or meta["pos"] > meta["buffer_size"]:
        raise ValueError(f"its meta is inconsistent: {meta}")
    actions = int(drone_action_space().n) if n_actions is None else n_actions
    rows = meta["buffer_size"] if meta["full"] else meta["pos"]
    demos = sorted(name for name in arrays if name in _DEMO_ARRAYS)
    if demos and len(demos) != len(_DEMO_ARRAYS):
        raise ValueError(f"its demonstrations must be all of {list(_DEMO_ARRAYS)} or none, it has only {demos}")
    demo_lengths = {len(array) for name, array in arrays.items() if name in _DEMO_ARRAYS}
    if len(demo_lengths) > 1:
        raise ValueError(f"its demonstrations have different lengths {sorted(demo_lengths)}")
    for name, array in arrays.items():
        if array.dtype.kind not in "biuf" or array.ndim == 0:
            raise ValueError(f"its {name} are of dtype {array.dtype} and shape {array.shape}, not numbers per row")
        base = _base(name)
        if base in _BUFFER_ARRAYS and (len(array) != rows or (array.ndim > 1 and array.shape[1] != meta["n_envs"])):
            raise ValueError(f"its {name} have {array.shape[:2]} rows x envs, its meta says {rows} x {meta['n_envs']}")
        if not np.all(np.isfinite(array)):
            raise ValueError(f"its {name} hold values that are not finite (NaN or infinite)")
        if base.endswith("actions") and not np.all((array >= 0) & (array < actions) & (array == np.floor(array))):
            raise ValueError(f"its {name} hold values outside the actions 0 to {actions - 1}")
        if base.endswith(("dones", "timeouts")) and not np.all((array == 0) | (array == 1)):
            raise ValueError(f"its {name} hold values other than 0 and 1")


#: The most bytes a replay buffer's ``meta`` (JSON: the write position, the sizes) may declare.
_MAX_BUFFER_META_BYTES = 1 << 20
#: The most demonstration rows a replay buffer file may hold beyond its ring's rows times its envs.
_MAX_DEMO_ROWS = 1 << 20


def read_buffer_npz(path: Path, buffer: Any = None) -> tuple[Any, dict[str, np.ndarray]]:
    """Return the meta and the arrays of a replay buffer ``.npz``, each array's size checked before it is read.

    A member must be the meta (a JSON string) or an array of numbers of :data:`_BUFFER_ARRAYS` (a Dict
    buffer's observations one per key, :func:`buffer_arrays`) or :data:`_DEMO_ARRAYS`
    (:func:`~sb3_wildfire.common.files.check_npz_members`); the ring's arrays may have
    at most the meta's ``buffer_size`` rows of its ``n_envs`` slots. With ``buffer`` (the model's), each
    must also have the model's row shape and at most its rows (the demonstrations at most the ring's rows
    times its envs, or :data:`_MAX_DEMO_ROWS`). Anything else raises ``ValueError`` naming the array.
    """
    known = (*_BUFFER_ARRAYS, *_DEMO_ARRAYS)
    ring = buffer_arrays(buffer) if buffer is not None else {}

    def expected(name: str, shape: tuple[int, ...], dtype: np.dtype) -> str | None:
        if name == "meta":
            fits = shape == () and dtype.kind == "U" and dtype.itemsize <= _MAX_BUFFER_META_BYTES
            return None if fits else f"the meta must be one JSON string of at most {_MAX_BUFFER_META_BYTES} bytes"
        if _base(name) not in known or (name != _base(name) and _base(name) not in ("observations", "next_observations")):
            return f"a replay buffer holds only the meta and {list(known)} (observations one per key of a Dict's)"
        if dtype.kind not in "biuf" or not shape:
            return "not numbers per row"
        if buffer is None:
            return None
        live = ring.get(name) if _base(name) in _BUFFER_ARRAYS else getattr(buffer, name, None)
        if live is None:
            return "the model's replay buffer has no such array"
        rows = len(live) if _base(name) in _BUFFER_ARRAYS else max(buffer.buffer_size * buffer.n_envs, _MAX_DEMO_ROWS)
        if shape[1:] != live.shape[1:] or (name in _DEMO_ARRAYS and shape[0] > rows):
            return (
                f"the model's replay buffer holds {'at most ' if name in _DEMO_ARRAYS else ''}{rows} rows of {live.shape[1:]}"
            )
        return None  # the ring's rows: at most the meta's, which must be the model's

    with checked_npz(path, expected) as (data, members):
        if "meta" not in members:
            raise ValueError("it has no meta")
        meta = json.loads(str(data["meta"]))
        size, envs = (meta.get("buffer_size"), meta.get("n_envs")) if isinstance(meta, dict) else (None, None)
        if buffer is not None and (size, envs) != (buffer.buffer_size, buffer.n_envs):
            raise ValueError(
                f"it holds a buffer of {size!r:.20} rows x {envs!r:.20} envs, the model's has "
                f"{buffer.buffer_size} x {buffer.n_envs}"
            )
        for name, (shape, _) in members.items():
            if (
                _base(name) in _BUFFER_ARRAYS
                and isinstance(size, int)
                and (shape[0] > size or shape[1:2] not in ((), (envs,)))
            ):
                raise ValueError(f"its {name} have {shape[:2]} rows x envs, its meta says at most {size} x {envs}")
        arrays = {name: data[name] for name in members if name != "meta"}
    return meta, arrays


def save_replay_buffer(model: Any, path: str | os.PathLike) -> None:
    """Write ``model``'s replay buffer to ``path`` as plain arrays (``.npz``, no pickle), atomically.

    Only the filled rows are written, with the write position and whether the buffer wrapped around, so
    a loaded buffer samples exactly what the saved one did. A ``DictReplayBuffer`` (a ``Dict`` observation)
    keeps each key's observations as an array of its own (:func:`buffer_arrays`).
    """
    buffer = model.replay_buffer
    rows = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {name: array[:rows] for name, array in buffer_arrays(buffer).items()}
    arrays.update({name: getattr(buffer, name) for name in _DEMO_ARRAYS if getattr(buffer, name, None) is not None})
    meta = {
        "pos": int(buffer.pos),
        "full": bool(buffer.full),
        "buffer_size": int(buffer.buffer_size),
        "n_envs": int(buffer.n_envs),
    }
    members: dict[str, Any] = {"meta": np.array(json.dumps(meta)), **arrays}
    atomic_write(path, lambda tmp: np.savez(tmp, **members))


def load_replay_buffer(model: Any, path: str | os.PathLike) -> None:
    """Fill ``model``'s replay buffer from ``path``.

    A ``.npz`` of :func:`save_replay_buffer` is read with ``allow_pickle=False``; a ``.pkl`` of version
    0.1 is unpickled by :func:`sb3_wildfire.common.safe_pickle.safe_loads`, which refuses anything but
    the buffer's own data types. A file that is damaged, unsafe or of another shape (other env, other
    ``buffer_size``) raises :class:`RunFileError` naming it; the size of each array is checked against the
    model's buffer before it is read (:func:`read_buffer_npz`).
    """
    import pickle

    from stable_baselines3.common.buffers import ReplayBuffer

    path = Path(path)
    buffer = model.replay_buffer
    if path.suffix == ".pkl":
        try:
            with open_regular(path) as handle:
                loaded = safe_loads(handle.read())
        except UnsafePickleError as error:
            raise RunFileError(f"refusing to load the replay buffer {str(path)!r}: {error}") from None
        except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError) as error:
            raise RunFileError(f"the replay buffer {str(path)!r} is damaged: {type(error).__name__}: {error}") from None
        if not isinstance(loaded, ReplayBuffer):
            raise RunFileError(f"{str(path)!r} does not hold a replay buffer (it holds a {type(loaded).__name__})")
        meta = {"pos": loaded.pos, "full": loaded.full, "buffer_size": loaded.buffer_size, "n_envs": loaded.n_envs}
        rows = loaded.buffer_size if loaded.full else loaded.pos
        arrays = {name: getattr(loaded, name)[:rows] for name in _BUFFER_ARRAYS if getattr(loaded, name, None) is not None}
        demos = {}
    else:
        try:
            meta, arrays = read_buffer_npz(path, buffer)
        except (OSError, ValueError, TypeError, KeyError, EOFError, RecursionError, zipfile.BadZipFile) as error:
            raise RunFileError(f"the replay buffer {str(path)!r} is damaged: {type(error).__name__}: {error}") from None
        demos = {name: arrays.pop(name) for name in _DEMO_ARRAYS if name in arrays}
    n_actions = getattr(getattr(model, "action_space", None), "n", None)
    try:
        check_buffer_content(meta, {**arrays, **demos}, int(n_actions) if n_actions is not None else None)
    except (ValueError, TypeError) as error:
        raise RunFileError(f"the replay buffer {str(path)!r} is damaged: {error}") from None
    if (meta["buffer_size"], meta["n_envs"]) != (buffer.buffer_size, buffer.n_envs):
        raise RunFileError(
            f"{str(path)!r} holds a buffer of {meta['buffer_size']} rows x {meta['n_envs']} envs, "
            f"the model's has {buffer.buffer_size} x {buffer.n_envs}"
        )
    ring = buffer_arrays(buffer)
    if set(arrays) - set(ring) or not {"observations", "actions"} <= {_base(name) for name in arrays}:
        raise RunFileError(f"{str(path)!r}: its arrays {sorted(arrays)} do not fit the model's replay buffer's {sorted(ring)}")
    for name, array in arrays.items():
        target = ring.get(name)
        if target is None or target.shape[1:] != array.shape[1:] or len(array) > len(target):
            raise RunFileError(f"{str(path)!r}: its {name} do not fit the model's replay buffer")
        target[: len(array)] = array
    if demos:
        target_demos = {name: getattr(buffer, name, None) for name in _DEMO_ARRAYS}
        lengths = {len(array) for array in demos.values()}
        if (
            set(demos) != set(_DEMO_ARRAYS)
            or len(lengths) != 1
            or any(
                target is None or target.shape[1:] != demos[name].shape[1:] or target.dtype != demos[name].dtype
                for name, target in target_demos.items()
            )
        ):
            raise RunFileError(f"{str(path)!r}: its demonstrations do not fit the model's replay buffer")
        for name, array in demos.items():
            setattr(buffer, name, array)
    buffer.pos, buffer.full = int(meta["pos"]), bool(meta["full"])
