"""Checkpoints of a run: the model, its replay buffer and fire count every ``checkpoint_freq`` timesteps."""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import re
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING

from sb3_wildfire.common.files import (
    atomic_write,
    is_regular_file,
    open_regular,
    set_aside,
    write_json,
)
from sb3_wildfire.common.validation import check_int
from sb3_wildfire.runs.replay_buffer import check_buffer_content, read_buffer_npz, save_replay_buffer
from sb3_wildfire.runs.train_state import save_train_state

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

__all__ = ["Checkpoint", "fall_back_from", "latest_checkpoint", "never_checkpointed", "save_checkpoint"]


@dataclasses.dataclass(frozen=True)
class Checkpoint:
    """One checkpoint of a run: the model file, its replay buffer (if any), timesteps and fires finished.

    :param model_file: ``checkpoints/model_N_steps.zip``
    :param buffer_file: ``checkpoints/replay_buffer_N_steps.npz`` (``.pkl`` in runs of version 0.1), or ``None``
    :param timesteps: N
    :param state_file: ``checkpoints/state_N_steps.npz`` (the env's fires and the random generators, for an
        exact resume; :func:`save_train_state`), or ``None`` for a checkpoint written before it existed
    """

    model_file: Path
    buffer_file: Path | None
    timesteps: int
    state_file: Path | None = None

    @property
    def fires(self) -> int:
        """Fires finished in training up to this checkpoint (0 when its record is missing)."""
        try:
            with open_regular(self.model_file.with_suffix(".json"), "r") as handle:
                return int(json.loads(handle.read())["fires"])
        except (OSError, ValueError, KeyError, TypeError):
            return 0


def _checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    """Return ``(timesteps, model file)`` of every checkpoint of ``run_dir``, oldest first."""
    found = []
    for file in (run_dir / "checkpoints").glob("model_*_steps.zip"):
        match = re.fullmatch(r"model_(\d+)_steps\.zip", file.name)
        if match:
            found.append((int(match.group(1)), file))
    return sorted(found)


def _intact(file: Path) -> bool:
    """Say whether a checkpoint zip is complete: a regular file, a zip passing its CRC checks, whose data is JSON."""
    try:
        with open_regular(file) as handle, zipfile.ZipFile(handle) as archive:
            if archive.testzip() is not None:
                return False
            json.loads(archive.read("data"))
    except (zipfile.BadZipFile, KeyError, OSError, EOFError, ValueError):
        return False
    return True


def _damaged_buffer(path: Path) -> str | None:
    """Say what is wrong with the replay buffer ``.npz`` at ``path`` (``None`` when its content is sound)."""
    try:
        meta, arrays = read_buffer_npz(path)
        check_buffer_content(meta, arrays)
    except (OSError, ValueError, TypeError, KeyError, EOFError, RecursionError, zipfile.BadZipFile) as error:
        return f"{type(error).__name__}: {str(error).splitlines()[0] if str(error) else ''}"
    return None


def never_checkpointed(run_dir: Path) -> bool:
    """Say whether ``run_dir`` holds no model at all: no checkpoint (damaged ones included), no final model.

    That is a run killed before its first checkpoint (or one with ``checkpoint_freq=0``, before its end).
    """
    folder = run_dir / "checkpoints"
    models = list(folder.glob("model_*_steps.zip*")) if folder.is_dir() else []
    return not models and not os.path.lexists(run_dir / "final_model.zip")


def latest_checkpoint(run_dir: Path) -> Checkpoint:
    """Return the newest intact checkpoint of ``run_dir`` with its replay buffer, if any.

    A damaged newer checkpoint (truncated, or failing its CRC check) is skipped with a ``UserWarning``, so
    a resume falls back to the one before it. A checkpoint or replay buffer that is not a regular file (a
    FIFO, a device, a link named like one) is never opened: it is set aside (``NAME.damaged-N``), with a
    warning, as a damaged one is.
    """
    import warnings

    checkpoints = _checkpoints(run_dir)
    for steps, file in reversed(checkpoints):
        if not _intact(file):
            what = "damaged" if is_regular_file(file) else "not a regular file"
            aside = set_aside(file)  # kept, but no longer counted as a checkpoint (nor pruned in its place)
            warnings.warn(
                f"checkpoint {str(file)!r} is {what} (kept as {aside.name}): resuming from the one before it",
                UserWarning,
                stacklevel=2,
            )
            continue
        state = run_dir / "checkpoints" / f"state_{steps}_steps.npz"
        buffer = None
        for suffix in (".npz", ".pkl"):
            candidate = run_dir / "checkpoints" / f"replay_buffer_{steps}_steps{suffix}"
            if is_regular_file(candidate):
                buffer = candidate
                break
            if os.path.lexists(candidate):
                aside = set_aside(candidate)
                warnings.warn(
                    f"replay buffer {str(candidate)!r} is not a regular file (kept as {aside.name}): it is not read",
                    UserWarning,
                    stacklevel=2,
                )
        problem = _damaged_buffer(buffer) if buffer is not None and buffer.suffix == ".npz" else None
        if buffer is not None and problem is not None and steps > checkpoints[0][0]:  # the oldest: its load says why
            kept = [set_aside(buffer), set_aside(file)]  # the model without its buffer would not resume exactly
            if os.path.lexists(state):
                set_aside(state)
            warnings.warn(
                f"the replay buffer {str(buffer)!r} is damaged ({problem}); it and its model are kept as "
                f"{kept[0].name} and {kept[1].name}: resuming from the checkpoint before",
                UserWarning,
                stacklevel=2,
            )
            continue
        return Checkpoint(file, buffer, steps, state if is_regular_file(state) else None)
    raise FileNotFoundError(f"no complete checkpoint in {str(run_dir / 'checkpoints')!r} to resume from")


def fall_back_from(run_dir: Path, checkpoint: Checkpoint, damaged: Path | None, error: Exception) -> Checkpoint:
    """Set aside the file of ``checkpoint`` that did not load (``damaged``: its training state or replay buffer).

    Return the checkpoint to load instead, with a ``UserWarning`` naming the file (``error`` says what is
    wrong with it), as :func:`latest_checkpoint` does with a damaged replay buffer: the checkpoint's model
    and its other files are set aside too (``NAME.damaged-N``: without them the model would not resume
    exactly) and the checkpoint before it is returned. The oldest checkpoint has none before it: without
    its training state it resumes with fresh fires (as a checkpoint of an older version does); a replay
    buffer of it that does not load raises ``error`` again.
    """
    import warnings

    checkpoints = _checkpoints(run_dir)
    if damaged is None or (checkpoints and checkpoint.timesteps <= checkpoints[0][0]):
        if damaged is None or damaged != checkpoint.state_file:
            raise error
        aside = set_aside(damaged)
        warnings.warn(
            f"{error} (kept as {aside.name}): resuming from {checkpoint.model_file.name} with fresh fires, not exactly "
            "where the run was (it is the oldest checkpoint)",
            UserWarning,
            stacklevel=3,
        )
        return dataclasses.replace(checkpoint, state_file=None)
    files = (checkpoint.state_file, checkpoint.buffer_file, checkpoint.model_file)
    kept = [set_aside(file) for file in files if file is not None and os.path.lexists(file)]
    warnings.warn(
        f"{error}; it and its checkpoint are kept as {', '.join(file.name for file in kept)}: resuming from the "
        "checkpoint before",
        UserWarning,
        stacklevel=3,
    )
    return latest_checkpoint(run_dir)


def save_checkpoint(model: BaseAlgorithm, run_dir: Path, fires: int = 0, keep: int | None = None) -> Path:
    """Save the model (and the replay buffer of off-policy algorithms) under ``run_dir/checkpoints``.

    ``state_N_steps.npz`` keeps the training env's fires and the random generators
    (:func:`save_train_state`), so that a resume from the checkpoint repeats the uninterrupted run bit for
    bit. ``model_N_steps.json`` records the number of fires finished so far. Every file is written atomically,
    and the model last, so a checkpoint whose zip exists is complete. Older replay buffers (large) are
    deleted once the new checkpoint is complete, but for the one of the previous checkpoint (so a resume
    that has to fall back to it is exact); of the models, the newest ``keep`` are kept (all when ``None``),
    and never the one just written is deleted.

    A file that cannot be written (a full disk) raises ``OSError`` naming it, the last complete checkpoint
    and the command that resumes from it; nothing is deleted then.
    """
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    folder = run_dir / "checkpoints"
    folder.mkdir(parents=True, exist_ok=True)
    steps = model.num_timesteps
    path = folder / f"model_{steps}_steps.zip"
    buffer = folder / f"replay_buffer_{steps}_steps.npz"
    try:
        if isinstance(model, OffPolicyAlgorithm):
            save_replay_buffer(model, buffer)
        save_train_state(model, folder / f"state_{steps}_steps.npz")
        write_json(folder / f"model_{steps}_steps.json", {"timesteps": steps, "fires": fires})
        atomic_write(path, model.save)
    except OSError as error:
        raise _checkpoint_not_written(run_dir, steps, error) from error
    checkpoints = _checkpoints(run_dir)
    keep_buffers = {f"replay_buffer_{steps}_steps" for steps, _ in checkpoints[-2:]} | {buffer.stem}
    for old in [*folder.glob("replay_buffer_*_steps.npz"), *folder.glob("replay_buffer_*_steps.pkl")]:
        if old.stem not in keep_buffers:
            old.unlink()
    if keep is not None:
        for _, old_model in checkpoints[: -check_int("keep", keep, 1)]:
            if old_model != path:
                old_model.unlink(missing_ok=True)
                old_model.with_suffix(".json").unlink(missing_ok=True)
                old_model.with_name(old_model.name.replace("model_", "state_", 1)).with_suffix(".npz").unlink(missing_ok=True)
    return path


def _checkpoint_not_written(run_dir: Path, steps: int, error: OSError) -> OSError:
    """Return the ``OSError`` of a checkpoint not written: the file, the last complete checkpoint, how to resume."""
    earlier = [(n, file) for n, file in _checkpoints(run_dir) if n != steps]
    last = f"the last complete checkpoint is {str(earlier[-1][1])!r}" if earlier else "the run has no complete checkpoint yet"
    what = f"could not write {str(error.filename)!r}" if error.filename else "could not write a file"
    then = "free some space, then continue" if error.errno == errno.ENOSPC else "continue"
    return OSError(
        error.errno,
        f"{what} of the checkpoint at {steps} timesteps: {error.strerror or error}; {last}; "
        f"{then} with: sb3-wildfire train --resume {run_dir}",
    )
