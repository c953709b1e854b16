"""Run folders: the files a training run writes, and how they are read back.

A run folder holds ``config.json`` (everything needed to resume or evaluate), ``tb/`` (TensorBoard),
``checkpoints/`` (model, replay buffer and fire count every ``checkpoint_freq`` timesteps and on
interruption), ``eval/`` (``best_model.zip``, ``evaluations.npz``) and ``final_model.zip``. The replay
buffer is kept as plain arrays (``replay_buffer_N_steps.npz``), read back without pickle. Every file is
written through :func:`sb3_wildfire.common.files.atomic_write`, so a file that exists is complete.
"""

from __future__ import annotations

import dataclasses
import errno
import importlib
import json
import os
import re
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from sb3_wildfire.common.files import (
    UnsafeFileError,
    atomic_write,
    check_npz_members,
    is_regular_file,
    is_temporary,
    open_regular,
    remove_temporaries,
    set_aside,
    write_json,
)
from sb3_wildfire.common.validation import check_int
from sb3_wildfire.envs.weather import wind_vector

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

__all__ = [
    "CONFIG",
    "KEEP_CHECKPOINTS",
    "LOCK",
    "STATE_REBUILT",
    "STATE_RESTORED",
    "Checkpoint",
    "RunConfig",
    "RunFileError",
    "check_buffer_content",
    "check_evaluations_content",
    "check_folder_name",
    "check_run_config",
    "check_run_subfolders",
    "elapsed_seconds",
    "fall_back_from",
    "from_json",
    "holds_nothing_saved",
    "json_ready",
    "latest_checkpoint",
    "load_evaluations",
    "load_replay_buffer",
    "load_train_state",
    "never_checkpointed",
    "new_run_dir",
    "read_run_config",
    "remove_run_temporaries",
    "run_config_for",
    "save_checkpoint",
    "save_evaluations",
    "save_replay_buffer",
    "save_train_state",
    "set_aside",
    "write_run_config",
]

CONFIG = "config.json"
#: The lock file a run holds in its folder while it trains (see :func:`sb3_wildfire.common.files.held_lock`).
LOCK = ".lock"
#: Checkpoints a run keeps by default (and when its config.json predates the setting): the newest ones.
KEEP_CHECKPOINTS = 5


class RunFileError(ValueError):
    """A file of a run folder that is damaged, does not fit the run, or could run code if loaded."""


def new_run_dir(output: Path, algo: str, run_name: str | None) -> Path:
    """Create and return a new run folder under ``output``: ``run_name``, or ``ALGO_N`` with the first free N.

    An existing folder is never reused, but for one that holds nothing saved (:func:`holds_nothing_saved`:
    a run killed while it started left it); the caller checks that again holding its lock.
    """
    if run_name is not None:
        check_folder_name("run_name", run_name)
    output.mkdir(parents=True, exist_ok=True)
    if run_name is not None:
        run_dir = output / run_name
        if run_dir.is_dir() and not run_dir.is_symlink() and holds_nothing_saved(run_dir):
            return run_dir
        if os.path.lexists(run_dir):
            raise FileExistsError(f"run folder {str(run_dir)!r} already exists; choose another name or --resume it")
        run_dir.mkdir()
        return run_dir
    for index in range(1, 100_000):
        run_dir = output / f"{algo}_{index}"
        try:
            run_dir.mkdir()
        except FileExistsError:
            continue
        return run_dir
    raise RuntimeError(f"no free run folder name under {str(output)!r}")


def holds_nothing_saved(run_dir: Path) -> bool:
    """Say whether ``run_dir`` holds nothing but its :data:`LOCK` and temporaries (a run killed while it started)."""
    return all(name == LOCK or is_temporary(name) for name in os.listdir(run_dir))


def check_folder_name(name: str, value: Any) -> str:
    """Return ``value`` if it names one folder inside its parent (no separator, not ``.`` or ``..``)."""
    if not isinstance(value, str):
        raise TypeError(f"`{name}` must be a str, got {value!r} of type {type(value).__name__}")
    separators = {os.sep, os.altsep or os.sep, "\0"}
    if value in ("", ".", "..") or any(separator in value for separator in separators):
        raise ValueError(f"`{name}` must be the name of one folder (no path separator, not '.' or '..'), got {value!r}")
    return value


def check_run_subfolders(run_dir: Path) -> None:
    """Refuse a run folder whose ``checkpoints``, ``eval`` or ``tb`` is a symbolic link (files would go elsewhere).

    So is one with a link inside ``tb``: a resumed run goes on writing TensorBoard events in the newest
    ``tb/ALGO_N`` (SB3's convention), which would be written through.
    """
    links = [run_dir / name for name in ("checkpoints", "eval", "tb") if (run_dir / name).is_symlink()]
    if not links and (run_dir / "tb").is_dir():
        links = sorted(path for path in (run_dir / "tb").iterdir() if path.is_symlink())
    if links:
        raise RunFileError(f"{str(links[0])!r} is a symbolic link: a run writes and deletes only inside its folder")


def remove_run_temporaries(run_dir: Path) -> list[Path]:
    """Remove the temporaries a writer killed mid-file left in ``run_dir``, ``checkpoints/`` and ``eval/``; return them.

    Call it holding the folder's lock. A subfolder that is a symbolic link is not looked into.
    """
    removed = remove_temporaries(run_dir)
    for name in ("checkpoints", "eval"):
        if not (run_dir / name).is_symlink():
            removed += remove_temporaries(run_dir / name)
    return removed


def write_run_config(run_dir: Path, config: RunConfig) -> None:
    """Write ``config.json`` of ``run_dir`` (atomically)."""
    write_json(run_dir / CONFIG, config.to_json())


def _load_json(path: Path) -> Any:
    try:
        with open_regular(path, "r") as handle:
            return json.loads(handle.read())
    except (OSError, ValueError) as error:  # UnicodeDecodeError, JSONDecodeError, not a regular file
        raise RunFileError(f"{str(path)!r} is damaged: {error}") from None


@dataclasses.dataclass
class RunConfig:
    """A run's settings, as ``config.json`` holds them: what :func:`~sb3_wildfire.train.resume` rebuilds the run from.

    :param algo: the algorithm (:data:`~sb3_wildfire.algos.ALGORITHMS`)
    :param n_envs: forests of the training env
    :param total_timesteps: the timesteps the run trains to
    :param seed: the run's seed
    :param env_kwargs: the environment keywords; lists of ``grid_size`` and ``n_drones`` for a mix of configs
        (:func:`~sb3_wildfire.envs.mixed.split_env_kwargs`), kept as given
    :param hyperparams: the algorithm's keyword arguments, as JSON (:func:`json_ready`; classes as ``{"class": ...}``)
    :param preset: the hyperparameter preset the run started from
    :param checkpoint_freq: timesteps between checkpoints (0: none)
    :param keep_checkpoints: checkpoints kept
    :param eval_freq: timesteps between evaluations (0: none)
    :param eval_episodes: fires per evaluation
    :param stop_score: the evaluation score that ends the run early (``None``: none)
    :param resumes: one record per resume (``from_timesteps``, ``total_timesteps``, ``previous_total``)
    :param init_model: the model file whose policy the run started from (``path``, ``sha256``; ``None``: a new
        policy), see :func:`~sb3_wildfire.train.train`
    :param extra: keys of the file this version does not know, kept as they are when the file is written again
    """

    algo: str
    n_envs: int
    total_timesteps: int
    seed: int
    env_kwargs: dict[str, Any]
    hyperparams: dict[str, Any]
    preset: str = "tuned"
    checkpoint_freq: int = 0
    keep_checkpoints: int = KEEP_CHECKPOINTS
    eval_freq: int = 0
    eval_episodes: int = 200
    stop_score: float | None = None
    resumes: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    init_model: dict[str, str] | None = None
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)

    #: the keys a file must hold (the others have defaults: files of version 0.1 lack some)
    REQUIRED: ClassVar[tuple[str, ...]] = ("algo", "n_envs", "total_timesteps", "seed", "env_kwargs", "hyperparams")

    @classmethod
    def from_json(cls, value: Any, path: Path) -> RunConfig:
        """Return the config a ``config.json`` at ``path`` holds, every field checked, or raise :class:`RunFileError`.

        A file edited by hand or damaged is named, with the field and what is allowed, before anything runs.
        """
        from sb3_wildfire.algos import ALGORITHMS, PRESETS
        from sb3_wildfire.common.validation import check_choice, check_float, check_seed
        from sb3_wildfire.envs.mixing import env_configs, split_counts

        try:
            if not isinstance(value, dict):
                raise TypeError(f"it must hold a JSON object, got {type(value).__name__}")
            missing = sorted(set(cls.REQUIRED) - set(value))
            if missing:
                raise ValueError(f"it has no {missing}")
            check_choice("algo", value["algo"], ALGORITHMS)
            check_choice("preset", value.get("preset", "tuned"), PRESETS)
            check_int("n_envs", value["n_envs"], 1)
            check_int("total_timesteps", value["total_timesteps"], 1)
            check_seed("seed", value["seed"], optional=False)
            for name, low in (("checkpoint_freq", 0), ("eval_freq", 0), ("eval_episodes", 1), ("keep_checkpoints", 1)):
                if value.get(name) is not None:
                    check_int(name, value[name], low)
            if value.get("stop_score") is not None:
                check_float("stop_score", value["stop_score"])
            if not isinstance(value["env_kwargs"], dict) or not isinstance(value["hyperparams"], dict):
                raise TypeError("`env_kwargs` and `hyperparams` must be JSON objects")
            if not isinstance(value.get("resumes", []), list):
                raise TypeError("`resumes` must be a JSON array")
            init = value.get("init_model")
            if init is not None and not (
                isinstance(init, dict) and set(init) == {"path", "sha256"} and all(isinstance(v, str) for v in init.values())
            ):
                raise TypeError(f"`init_model` must be null or a JSON object of strings `path` and `sha256`, got {init!r:.80}")
            configs = env_configs(value["env_kwargs"])  # a mix (lists of grid_size, n_drones) has one config per entry
            if len(configs) > 1:
                split_counts(value["n_envs"], len(configs))
            from_json(value["hyperparams"])  # every class it names must be one of the learning libraries
        except (RunFileError, TypeError, ValueError) as error:
            raise RunFileError(f"{str(path)!r} is not a valid run config: {error}") from None
        fields = {field.name for field in dataclasses.fields(cls)} - {"extra"}
        # a null field keeps its default (files of earlier versions wrote some), but stop_score's default is null
        known = {key: item for key, item in value.items() if key in fields and (item is not None or key == "stop_score")}
        return cls(**known, extra={key: item for key, item in value.items() if key not in fields})

    def to_json(self) -> dict[str, Any]:
        """Return the config as ``config.json`` holds it (the unknown keys it was read with kept)."""
        record = {field.name: getattr(self, field.name) for field in dataclasses.fields(self) if field.name != "extra"}
        if not record["resumes"]:
            del record["resumes"]  # a run never resumed has none, as before
        if record["init_model"] is None:
            del record["init_model"]  # nor a run started from a new policy
        return {**self.extra, **record}


def check_run_config(config: Any, path: Path) -> RunConfig:
    """Return the :class:`RunConfig` a run's ``config.json`` at ``path`` holds (see :meth:`RunConfig.from_json`)."""
    return RunConfig.from_json(config, path)


def read_run_config(run_dir: Path) -> RunConfig:
    """Return ``config.json`` of ``run_dir``, checked; a folder without one raises ``FileNotFoundError``."""
    config_file = run_dir / CONFIG
    if not config_file.is_file():
        if run_dir.is_dir() and not os.path.lexists(config_file) and holds_nothing_saved(run_dir):
            raise FileNotFoundError(
                f"{str(run_dir)!r} holds no {CONFIG}: its run was stopped while it started, before anything was saved; "
                f"start it again with `sb3-wildfire train --output {run_dir.parent} --run-name {run_dir.name}` "
                "(train(output=..., run_name=...)), which reuses the folder"
            )
        raise FileNotFoundError(f"{str(run_dir)!r} is not a run folder (no {CONFIG})")
    return check_run_config(_load_json(config_file), config_file)


def run_config_for(model_path: Path) -> RunConfig | None:
    """Return the :class:`RunConfig` of the run a model file belongs to (one or two folders up), or ``None``.

    A ``config.json`` that is not valid JSON, or a run config with a bad field, raises
    :class:`RunFileError` (a model is never scored on the default env because its run's file is damaged);
    a JSON file of something else (no ``env_kwargs``) is not a run config and is ignored.
    """
    for folder in (model_path.parent, model_path.parent.parent):
        config_file = folder / CONFIG
        if config_file.is_file():
            value = _load_json(config_file)
            if isinstance(value, dict) and "env_kwargs" in value:
                return check_run_config(value, config_file)
            return None
    return None


# ------------------------------------------------------------------ hyperparameters as JSON
def json_ready(value: Any) -> Any:
    """Return hyperparameters as JSON: classes (activation, optimizer, ...) become ``{"class": "module.Name"}``."""
    if isinstance(value, dict):
        return {key: json_ready(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(item) for item in value]
    if isinstance(value, type):
        return {"class": f"{value.__module__}.{value.__qualname__}"}
    return value


#: Packages whose classes a run's ``config.json`` may name (activations, optimizers, extractors, policies).
_CLASS_PACKAGES = ("torch.nn", "torch.optim", "stable_baselines3", "sb3_contrib", "sb3_wildfire")


def from_json(value: Any) -> Any:
    """Return the hyperparameters :func:`json_ready` wrote, with their classes imported again.

    Only classes of :data:`_CLASS_PACKAGES` are imported; any other name (a tampered ``config.json``)
    raises :class:`RunFileError` before its module is imported.
    """
    if isinstance(value, dict):
        if set(value) == {"class"} and isinstance(value["class"], str):
            module, _, name = value["class"].rpartition(".")
            if not any(module == package or module.startswith(package + ".") for package in _CLASS_PACKAGES):
                raise RunFileError(
                    f"a run's hyperparameters may name classes of {list(_CLASS_PACKAGES)}, got {value['class']!r}"
                )
            try:
                found = getattr(importlib.import_module(module), name)
            except (ImportError, AttributeError) as error:
                raise RunFileError(
                    f"the class {value['class']!r} of a run's hyperparameters does not exist: {error}"
                ) from None
            if not isinstance(found, type):
                raise RunFileError(f"{value['class']!r} in a run's hyperparameters is not a class")
            return found
        return {key: from_json(item) for key, item in value.items()}
    if isinstance(value, list):
        return [from_json(item) for item in value]
    return value


# ------------------------------------------------------------------------------ checkpoints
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
        meta, arrays = _read_buffer_npz(path)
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


# ------------------------------------------------------------------------------ training state
#: What a training state restores of each env object: the state its steps change (the fires, the weather
#: drawn for them, the drones, the step counts, the last observations, the generator). Everything else an
#: object holds is built from the run's ``config.json`` (the reward table, the kernels, the lookup tables)
#: or follows from these (a drone's cell and 3x3 window from its position, the wind's vectors and heat
#: kernels from its direction), and is never read from the file.
STATE_RESTORED: dict[str, tuple[str, ...]] = {
    "WildfireSimulator": ("rng", "forest", "drones", "lengths", "observations"),
    "Forest": (
        "density", "cells", "temperature", "ignitions", "wind_direction", "moisture_base", "elevation", "_slope",
        "slope_features",
    ),
    "Drones": ("positions", "help", "nearest"),
}  # fmt: skip
#: The other attributes of each env object, which files of version 0.2 hold too: accepted, never read.
#: A file naming any attribute outside these and :data:`STATE_RESTORED` is refused.
STATE_REBUILT: dict[str, frozenset[str]] = {
    "WildfireSimulator": frozenset({"n_forests", "config"}),
    "Forest": frozenset({
        "n_forests", "config", "_density_kernel", "_max_temperature", "_left", "_right", "_band", "_ignition_box",
        "_start_fire", "_wind_vectors", "_moisture_kernel", "_terrain_kernel", "_advects", "_unsettled",
        "_centre_temperature", "_radius", "_left_b", "_right_b",
    }),
    "Drones": frozenset({
        "n_forests", "config", "n_drones", "cell", "window", "window_inside", "_move_table", "_position_table",
        "_window_inside_table", "_window_table", "_border", "_forest_offset", "_batch", "_drone",
        "_move_inside_table", "_centre", "_first_drone", "_first_pair", "_not_self", "reward_names",
        "reward_info_keys", "reward_counts", "reward_strides", "reward_table", "reward_values",
    }),
}  # fmt: skip
#: The most bytes a training state's ``meta`` (JSON: the generators' states and the layout) may declare.
_MAX_META_BYTES = 16 << 20


def _encode(value: Any, key: str, arrays: dict[str, np.ndarray]) -> Any:
    """Return ``value`` as JSON, its arrays moved to ``arrays`` under names from ``key``.

    An env object keeps its :data:`STATE_RESTORED` attributes, each under ``key.NAME``.
    """
    if isinstance(value, np.ndarray):
        arrays[key] = value
        return {"array": key}
    if isinstance(value, np.random.Generator):
        return {"generator": value.bit_generator.state}
    if value is None:
        return None
    kind = type(value).__name__
    if kind in STATE_RESTORED and type(value).__module__.startswith("sb3_wildfire.envs."):
        return {"object": {name: _encode(getattr(value, name), f"{key}.{name}", arrays) for name in STATE_RESTORED[kind]}}
    raise TypeError(f"cannot save {key} of type {kind} in a training state")


class _StateReader:
    """The checks of one training state against the live env, gathering the assignments to make once all pass.

    Nothing is assigned while reading: :meth:`apply` makes every assignment, after the whole file was checked.

    :param data: the open ``.npz``
    :param layout: the shape and dtype of each array the live env implies, by name (checked from the headers)
    """

    def __init__(self, data: Any, layout: dict[str, tuple[tuple[int, ...], np.dtype]]) -> None:
        self.data = data
        self.layout = layout
        self.steps: list[Callable[[], None]] = []
        #: arrays the file names for attributes that are rebuilt (files of version 0.2): accepted, never read
        self.unread: set[str] = set()
        self.read: set[str] = set()

    def array(self, value: Any, where: str, env: Any) -> np.ndarray:
        """Return the array ``where`` that ``value`` names, checked against the live env's."""
        if not (isinstance(value, dict) and value == {"array": where}) or where not in self.layout:
            raise ValueError(f"its `{where}` must be the array {where!r} of the env's shape, got {value!r:.80}")
        array = self.data[where]
        self.read.add(where)
        _check_state_array(where, array, env)
        return array

    def generator(self, value: Any, target: np.random.Generator, where: str) -> dict[str, Any]:
        """Return the bit generator state ``value`` holds for ``target``, checked on a fresh generator of its kind."""
        state = value.get("generator") if isinstance(value, dict) and set(value) == {"generator"} else None
        _check_bit_generator_state(state, type(target.bit_generator), where)
        return state  # type: ignore[return-value]

    def rebuilt(self, value: Any) -> None:
        """Note the arrays an attribute that is rebuilt names (files of version 0.2), so they are not unknown."""
        if isinstance(value, dict):
            if set(value) == {"array"} and isinstance(value["array"], str):
                self.unread.add(value["array"])
            for item in value.values():
                self.rebuilt(item)
        elif isinstance(value, list):
            for item in value:
                self.rebuilt(item)

    def fields(self, value: Any, target: Any, where: str) -> dict[str, Any]:
        """Return the attributes ``value`` holds for the env object ``target``, every name checked."""
        kind = type(target).__name__
        saved = value.get("object") if isinstance(value, dict) and set(value) == {"object"} else None
        if not isinstance(saved, dict):
            raise ValueError(f"its `{where}` must describe a {kind}, got {value!r:.80}")
        unknown = sorted(set(saved) - set(STATE_RESTORED[kind]) - STATE_REBUILT[kind])
        missing = sorted(set(STATE_RESTORED[kind]) - set(saved))
        if unknown or missing:
            raise ValueError(
                f"its `{where}` ({kind}) must hold {list(STATE_RESTORED[kind])}"
                + (f"; it names the unknown {unknown[:5]}" if unknown else "")
                + (f"; it has no {missing}" if missing else "")
            )
        for name in set(saved) & STATE_REBUILT[kind]:
            self.rebuilt(saved[name])
        return saved

    def part(self, env: Any, saved: Any, prefix: str) -> None:
        """Check the state of one :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` and plan its assignments."""
        if not isinstance(saved, dict):
            raise ValueError(f"its state of the config {prefix or 'part0.'} is not a JSON object")
        returns = self.array(saved.get("returns"), f"{prefix}returns", env)
        sums = self.array(saved.get("component_sums"), f"{prefix}component_sums", env)
        sim = env.sim
        where = f"{prefix}sim"
        simulator = self.fields(saved.get("sim"), sim, where)
        rng = self.generator(simulator["rng"], sim.rng, f"{where}.rng")
        lengths = self.array(simulator["lengths"], f"{where}.lengths", env)
        observations = self.array(simulator["observations"], f"{where}.observations", env)
        forest_fields = self.fields(simulator["forest"], sim.forest, f"{where}.forest")
        forest: dict[str, np.ndarray | None] = {}
        for name in STATE_RESTORED["Forest"]:
            value, live = forest_fields[name], getattr(sim.forest, name)
            if live is None or value is None:  # off in this config (moisture, terrain)
                if (live is None) != (value is None):
                    raise ValueError(
                        f"its `{where}.forest.{name}` is {'an array' if live is None else 'none'} where the env's is not"
                    )
                forest[name] = None
            else:
                forest[name] = self.array(value, f"{where}.forest.{name}", env)
        drone_fields = self.fields(simulator["drones"], sim.drones, f"{where}.drones")
        drones = {name: self.array(drone_fields[name], f"{where}.drones.{name}", env) for name in STATE_RESTORED["Drones"]}

        def assign() -> None:
            env._returns, env._component_sums = returns, sums
            sim.rng.bit_generator.state = rng
            sim.lengths, sim.observations = lengths, observations
            for name, array in forest.items():
                setattr(sim.forest, name, array)
            sim.forest._wind_vectors = wind_vector(sim.forest.wind_direction)  # as each step computes them
            if sim.forest._advects:
                sim.forest._set_heat_kernels(np.arange(sim.n_forests))
            sim.drones.place(drones["positions"])  # the cells and 3x3 windows follow
            sim.drones.help, sim.drones.nearest = drones["help"], drones["nearest"]

        self.steps.append(assign)

    def generators(self, model: BaseAlgorithm, meta: dict[str, Any], env: Any) -> None:
        """Check the state of the generators training draws from, of the LSTM and of the reward normalization; plan them."""
        import random

        import torch

        numpy_keys = self.array({"array": "numpy_keys"}, "numpy_keys", env)
        numpy_state = _numpy_state(meta.get("numpy"), numpy_keys)
        python_state = _python_state(meta.get("python"))
        torch_state = torch.from_numpy(self.array({"array": "torch_rng"}, "torch_rng", env).copy())
        torch.Generator().set_state(torch_state)  # refuses a state of another size
        space_state = meta.get("action_space")
        if space_state is not None:
            _check_bit_generator_state(space_state, np.random.PCG64, "action_space")
        names = [name for name in self.data.files if name.startswith(("lstm_", "reward_")) and name in self.layout]
        extra = {name: self.array({"array": name}, name, env) for name in names}
        normalizer = reward_normalizer_of(model)
        lstm = getattr(model, "_last_lstm_states", None)

        def assign() -> None:
            np.random.set_state(numpy_state)
            random.setstate(python_state)
            torch.set_rng_state(torch_state)
            if space_state is not None:
                model.action_space.seed(0)  # creates its generator, whose state is then replaced
                model.action_space.np_random.bit_generator.state = space_state
            if normalizer is not None and "reward_returns" in extra:
                normalizer.ret_rms.mean, normalizer.ret_rms.var = extra["reward_rms_mean"], extra["reward_rms_var"]
                normalizer.ret_rms.count = float(extra["reward_rms_count"])
                normalizer.returns = extra["reward_returns"]
            if lstm is not None and "lstm_pi_hidden" in extra:
                saved = [extra[f"lstm_{part}_{kind}"] for part in ("pi", "vf") for kind in ("hidden", "cell")]
                current = [lstm.pi[0], lstm.pi[1], lstm.vf[0], lstm.vf[1]]
                tensors = [torch.from_numpy(array).to(tensor.device) for array, tensor in zip(saved, current, strict=True)]
                model._last_lstm_states = type(lstm)((tensors[0], tensors[1]), (tensors[2], tensors[3]))  # type: ignore[attr-defined]

        self.steps.append(assign)

    def apply(self) -> None:
        """Make every assignment planned."""
        for step in self.steps:
            step()


def _check_state_array(where: str, array: np.ndarray, env: Any) -> None:
    """Check the values of a restored array of ``env``'s state (its shape and dtype were checked from its header)."""
    config, name = env.config, where.rsplit(".", 1)[-1]
    if array.dtype.kind == "f" and not np.all(np.isfinite(array)):
        raise ValueError(f"its `{where}` holds values that are not finite (NaN or infinite)")
    allowed = {
        "cells": (0, 2, "0, 1 or 2 (healthy, burning, burned)"),
        "density": (0.0, 1.0, "in [0, 1]"),
        "moisture_base": (0.0, 1.0, "in [0, 1]"),
        "temperature": (0.0, np.inf, ">= 0"),
        "_slope": (np.finfo(np.float64).tiny, np.inf, "> 0"),
        "ignitions": (0, config.grid_size - 1, f"cells of the grid, 0 to {config.grid_size - 1}"),
        "positions": (0, config.grid_size - 1, f"cells of the grid, 0 to {config.grid_size - 1}"),
        "nearest": (0, config.n_drones - 1, f"drones 0 to {config.n_drones - 1}"),
        "lengths": (0, config.max_cycles, f"steps 0 to max_cycles={config.max_cycles}"),
    }
    if name in allowed and array.size:
        low, high, what = allowed[name]
        if array.min() < low or array.max() > high:
            raise ValueError(f"its `{where}` holds values other than {what}: {array.min()} to {array.max()}")


def _check_bit_generator_state(state: Any, kind: type, where: str) -> None:
    """Check ``state`` is a state of the bit generator ``kind`` by setting it on a fresh one; raise ``ValueError``."""
    try:
        kind().state = state
    except (TypeError, ValueError, KeyError, OverflowError) as error:
        raise ValueError(f"its `{where}` is not a {kind.__name__} generator's state: {error}") from None


def _state_layout(env: Any, parts: list[Any], model: BaseAlgorithm) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Return the shape and dtype of each array a training state of ``model`` on ``env`` holds, by name."""
    import torch

    def like(value: Any) -> tuple[tuple[int, ...], np.dtype]:
        return tuple(value.shape), np.dtype(value.dtype)

    layout: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    for c, part in enumerate(parts):
        prefix = f"part{c}." if c else ""
        arrays: dict[str, np.ndarray] = {}
        _encode_part(part, prefix, arrays)
        layout.update({name: like(array) for name, array in arrays.items()})
        sim = part.sim  # a built env has observed nothing yet
        layout[f"{prefix}sim.observations"] = (
            (sim.n_forests, part.n_drones, *part.observation_space.shape),
            np.dtype(part.observation_space.dtype),
        )
    numpy_state: tuple[Any, ...] = np.random.get_state()  # type: ignore[assignment]
    layout["numpy_keys"] = like(np.asarray(numpy_state[1]))
    layout["torch_rng"] = like(torch.get_rng_state().numpy())
    lstm = getattr(model, "_last_lstm_states", None)
    if lstm is not None:
        for name, (hidden, cell) in zip(("pi", "vf"), (lstm.pi, lstm.vf), strict=True):
            layout[f"lstm_{name}_hidden"] = (tuple(hidden.shape), np.dtype(np.float32))
            layout[f"lstm_{name}_cell"] = (tuple(cell.shape), np.dtype(np.float32))
    normalizer = reward_normalizer_of(model)
    if normalizer is not None:
        layout["reward_rms_mean"], layout["reward_rms_var"] = like(normalizer.ret_rms.mean), like(normalizer.ret_rms.var)
        layout["reward_rms_count"] = ((), np.dtype(np.float64))
        layout["reward_returns"] = like(normalizer.returns)
    return layout


def _training_env(model: BaseAlgorithm) -> Any:
    """Return the vector env ``model`` trains on, under its wrappers (MAPPO's global state adds one)."""
    env = model.get_env()
    return None if env is None else env.unwrapped


def _env_parts(env: Any) -> list[Any] | None:
    """Return the :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` of each config of ``env`` (``None``: another env).

    A :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` is its own one part; a
    :class:`~sb3_wildfire.envs.mixed.MixedWildfireVecEnv` has one per config.
    """
    from sb3_wildfire.envs.mixed import MixedWildfireVecEnv
    from sb3_wildfire.envs.vec_env import WildfireVecEnv

    if isinstance(env, WildfireVecEnv):
        return [env]
    if isinstance(env, MixedWildfireVecEnv):
        return list(env.envs)
    return None


def _encode_part(env: Any, prefix: str, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """Return the state of one :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` as JSON, its arrays moved to ``arrays``."""
    return {
        "sim": _encode(env.sim, f"{prefix}sim", arrays),
        "returns": _encode(env._returns, f"{prefix}returns", arrays),
        "component_sums": _encode(env._component_sums, f"{prefix}component_sums", arrays),
    }


def reward_normalizer_of(model: BaseAlgorithm) -> Any:
    """Return the ``VecNormalize`` among the wrappers of ``model``'s env (``normalize_reward``), or ``None``.

    SB3's own record of it (``get_vec_normalize_env``), kept by the model from its constructor and ``set_env``.
    """
    return model.get_vec_normalize_env()


def save_train_state(model: BaseAlgorithm, path: str | os.PathLike) -> None:
    """Write what an exact resume needs beyond the model zip, as plain arrays (``.npz``, no pickle), atomically.

    That is the state of the training env (a :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv`: its fires,
    drones, generator and episode sums, :data:`STATE_RESTORED`; a
    :class:`~sb3_wildfire.envs.mixed.MixedWildfireVecEnv`: that of each config's), of the random
    generators training draws from (torch's, NumPy's global one, Python's and the action space's), a
    recurrent policy's memory of each slot (RecurrentPPO's LSTM states) and the reward normalization's
    running statistics and discounted returns (``normalize_reward``). Nothing
    is written for another kind of env.
    """
    import random

    import torch

    env = _training_env(model)
    parts = _env_parts(env)
    if parts is None:
        return
    arrays: dict[str, Any] = {}
    np_state: tuple[Any, ...] = np.random.get_state()  # type: ignore[assignment]
    arrays["numpy_keys"] = np.asarray(np_state[1])
    arrays["torch_rng"] = torch.get_rng_state().numpy()
    space_rng = getattr(model.action_space, "_np_random", None)
    lstm = getattr(model, "_last_lstm_states", None)  # RecurrentPPO's memory of each slot, which its zip leaves out
    if lstm is not None:
        for part, (hidden, cell) in zip(("pi", "vf"), (lstm.pi, lstm.vf), strict=True):
            arrays[f"lstm_{part}_hidden"], arrays[f"lstm_{part}_cell"] = hidden.cpu().numpy(), cell.cpu().numpy()
    normalizer = reward_normalizer_of(model)
    if normalizer is not None:
        arrays["reward_rms_mean"], arrays["reward_rms_var"] = normalizer.ret_rms.mean, normalizer.ret_rms.var
        arrays["reward_rms_count"] = np.asarray(normalizer.ret_rms.count, dtype=np.float64)
        arrays["reward_returns"] = normalizer.returns
    meta = {
        "n_envs": env.num_envs,
        **_encode_part(parts[0], "", arrays),
        # a mixed env's other configs (the first one's state is above, as a plain env's)
        **(
            {"parts": [_encode_part(part, f"part{c}.", arrays) for c, part in enumerate(parts[1:], 1)]}
            if len(parts) > 1
            else {}
        ),
        "numpy": [np_state[0], *(value.item() if isinstance(value, np.generic) else value for value in np_state[2:])],
        "python": random.getstate(),
        "action_space": None if space_rng is None else space_rng.bit_generator.state,
    }
    atomic_write(path, lambda tmp: np.savez(tmp, meta=np.array(json.dumps(meta)), **arrays))


#: The keys of a training state's ``meta``.
_META_KEYS = frozenset({"n_envs", "sim", "returns", "component_sums", "parts", "numpy", "python", "action_space"})


def load_train_state(model: BaseAlgorithm, path: str | os.PathLike) -> None:
    """Restore what :func:`save_train_state` wrote into ``model``'s env and the random generators.

    The env must be a :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` (or the
    :class:`~sb3_wildfire.envs.mixed.MixedWildfireVecEnv`) of the run's settings; it needs no
    ``reset()`` afterwards (its fires go on). Only the state the steps change is restored
    (:data:`STATE_RESTORED`); what the config sets comes from the env built from the run's ``config.json``.
    The whole file is checked before anything is restored: each array's shape and dtype from its header
    against the live env's (so nothing a header declares is allocated), then its values (finite; cells 0, 1
    or 2; positions and start fires inside the grid; step counts within ``max_cycles``), every generator's
    state on a fresh generator, and every name (an attribute or an array the env does not have is refused).
    A file that fails any check raises :class:`RunFileError` naming it, and nothing is changed.
    """
    path = Path(path)
    env = _training_env(model)
    parts = _env_parts(env)
    try:
        if parts is None:
            raise ValueError(f"the model's env is {env!r}, not a wildfire vector env")
        reader = _read_train_state(model, env, parts, path)
    except (OSError, ValueError, TypeError, KeyError, AttributeError, EOFError, RuntimeError, zipfile.BadZipFile) as error:
        raise RunFileError(
            f"the training state {str(path)!r} is damaged or not this run's: {type(error).__name__}: {error}"
        ) from None
    reader.apply()
    for part in {id(env): env, **{id(part): part for part in parts or []}}.values():
        part._seeds = [None] * part.num_envs  # the generator goes on from its state, not from a seed
        part.reset_infos = [{} for _ in range(part.num_envs)]
        part._actions, part._needs_reset = None, False


def _read_train_state(model: BaseAlgorithm, env: Any, parts: list[Any], path: Path) -> _StateReader:
    """Check the training state at ``path`` against ``model`` and its env; return the reader holding its assignments."""
    layout = _state_layout(env, parts, model)

    def expected(name: str, shape: tuple[int, ...], dtype: np.dtype) -> str | None:
        if name == "meta":
            fits = shape == () and dtype.kind == "U" and dtype.itemsize <= _MAX_META_BYTES
            return None if fits else f"the meta must be one JSON string of at most {_MAX_META_BYTES} bytes"
        if name in layout and (shape, dtype) != layout[name]:
            return f"the env's is {layout[name][0]} of {layout[name][1]}"
        return None  # an array of an attribute that is rebuilt (never read), or unknown (refused below)

    with open_regular(path) as handle:
        members = check_npz_members(handle, expected)
        with np.load(handle, allow_pickle=False) as data:
            if "meta" not in members:
                raise ValueError("it has no meta")
            meta = json.loads(str(data["meta"]))
            if not isinstance(meta, dict) or not set(meta) <= _META_KEYS:
                raise ValueError(f"its meta must be a JSON object of {sorted(_META_KEYS)}, got {str(meta)[:80]!r}")
            saved_parts = [meta, *meta.get("parts", [])]
            if meta.get("n_envs") != env.num_envs or len(saved_parts) != len(parts):
                raise ValueError(
                    f"it holds {meta.get('n_envs')!r:.20} slots of {len(saved_parts)} config(s), the model's env "
                    f"{env.num_envs} of {len(parts)}"
                )
            reader = _StateReader(data, layout)
            for c, (part, saved) in enumerate(zip(parts, saved_parts, strict=True)):
                reader.part(part, saved, f"part{c}." if c else "")
            reader.generators(model, meta, parts[0])
            unknown = sorted(set(members) - reader.read - reader.unread - {"meta"})
            if unknown:
                raise ValueError(f"it holds arrays this run's state has not: {unknown[:5]}")
    return reader


def _numpy_state(value: Any, keys: np.ndarray) -> tuple[Any, ...]:
    """Return NumPy's global generator state from a training state's meta and keys, checked on a fresh generator."""
    if not isinstance(value, list) or len(value) != 4:
        raise ValueError("its NumPy generator state (`numpy`, `numpy_keys`) is missing or not [name, pos, has_gauss, gauss]")
    name, *rest = value
    state = (name, keys, *rest)
    try:
        np.random.RandomState().set_state(state)  # type: ignore[arg-type]  # its parts are checked right here
    except (TypeError, ValueError, OverflowError) as error:
        raise ValueError(f"its NumPy generator state is not one: {error}") from None
    return state


def _python_state(value: Any) -> tuple[Any, ...]:
    """Return Python's generator state from a training state's meta, checked on a fresh generator."""
    import random

    if not (isinstance(value, list) and len(value) == 3 and isinstance(value[1], list)):
        raise ValueError("its Python generator state (`python`) is missing or not [version, [internal state], gauss]")
    state = (value[0], tuple(value[1]), value[2])
    try:
        random.Random().setstate(state)
    except (TypeError, ValueError, OverflowError) as error:
        raise ValueError(f"its Python generator state is not one: {error}") from None
    return state


# ------------------------------------------------------------------------------ replay buffers
#: The arrays of SB3's ``ReplayBuffer`` a checkpoint keeps (``next_observations`` is absent when the
#: buffer optimises memory).
_BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
#: The demonstrations of a guided model's :class:`~sb3_wildfire.guidance.DemoReplayBuffer` (kept whole).
_DEMO_ARRAYS = ("demo_observations", "demo_next_observations", "demo_actions", "demo_rewards", "demo_dones")


def check_buffer_content(meta: Any, arrays: dict[str, np.ndarray], n_actions: int | None = None) -> None:
    """Check a saved replay buffer's content; raise ``ValueError`` naming the array and what is wrong.

    The meta (``pos``, ``full``, ``buffer_size``, ``n_envs``) must agree with itself and with the arrays'
    lengths (the filled rows, the same for every array; the demonstrations, all five or none, one length of their own);
    actions must be whole numbers in ``[0, n_actions)`` (the env's, by default); observations, rewards
    and flags finite, flags 0 or 1.
    """
    from sb3_wildfire.envs.spaces import drone_action_space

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
        if name in _BUFFER_ARRAYS and (len(array) != rows or (array.ndim > 1 and array.shape[1] != meta["n_envs"])):
            raise ValueError(f"its {name} have {array.shape[:2]} rows x envs, its meta says {rows} x {meta['n_envs']}")
        if not np.all(np.isfinite(array)):
            raise ValueError(f"its {name} hold values that are not finite (NaN or infinite)")
        if name.endswith("actions") and not np.all((array >= 0) & (array < actions) & (array == np.floor(array))):
            raise ValueError(f"its {name} hold values outside the actions 0 to {actions - 1}")
        if name.endswith(("dones", "timeouts")) and not np.all((array == 0) | (array == 1)):
            raise ValueError(f"its {name} hold values other than 0 and 1")


#: The most bytes a replay buffer's ``meta`` (JSON: the write position, the sizes) may declare.
_MAX_BUFFER_META_BYTES = 1 << 20
#: The most demonstration rows a replay buffer file may hold beyond its ring's rows times its envs.
_MAX_DEMO_ROWS = 1 << 20


def _read_buffer_npz(path: Path, buffer: Any = None) -> tuple[Any, dict[str, np.ndarray]]:
    """Return the meta and the arrays of a replay buffer ``.npz``, each array's size checked before it is read.

    A member must be the meta (a JSON string) or an array of numbers of :data:`_BUFFER_ARRAYS` or
    :data:`_DEMO_ARRAYS` (:func:`~sb3_wildfire.common.files.check_npz_members`); the ring's arrays may have
    at most the meta's ``buffer_size`` rows of its ``n_envs`` slots. With ``buffer`` (the model's), each
    must also have the model's row shape and at most its rows (the demonstrations at most the ring's rows
    times its envs, or :data:`_MAX_DEMO_ROWS`). Anything else raises ``ValueError`` naming the array.
    """
    known = (*_BUFFER_ARRAYS, *_DEMO_ARRAYS)

    def expected(name: str, shape: tuple[int, ...], dtype: np.dtype) -> str | None:
        if name == "meta":
            fits = shape == () and dtype.kind == "U" and dtype.itemsize <= _MAX_BUFFER_META_BYTES
            return None if fits else f"the meta must be one JSON string of at most {_MAX_BUFFER_META_BYTES} bytes"
        if name not in known:
            return f"a replay buffer holds only the meta and {list(known)}"
        if dtype.kind not in "biuf" or not shape:
            return "not numbers per row"
        live = getattr(buffer, name, None) if buffer is not None else None
        if buffer is None:
            return None
        if live is None:
            return "the model's replay buffer has no such array"
        rows = len(live) if name in _BUFFER_ARRAYS else max(buffer.buffer_size * buffer.n_envs, _MAX_DEMO_ROWS)
        if shape[1:] != live.shape[1:] or (name in _DEMO_ARRAYS and shape[0] > rows):
            return (
                f"the model's replay buffer holds {'at most ' if name in _DEMO_ARRAYS else ''}{rows} rows of {live.shape[1:]}"
            )
        return None  # the ring's rows: at most the meta's, which must be the model's

    with open_regular(path) as handle:
        members = check_npz_members(handle, expected)
        with np.load(handle, allow_pickle=False) as data:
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
                if name in _BUFFER_ARRAYS and isinstance(size, int) and (shape[0] > size or shape[1:2] not in ((), (envs,))):
                    raise ValueError(f"its {name} have {shape[:2]} rows x envs, its meta says at most {size} x {envs}")
            arrays = {name: data[name] for name in members if name != "meta"}
    return meta, arrays


def save_replay_buffer(model: Any, path: str | os.PathLike) -> None:
    """Write ``model``'s replay buffer to ``path`` as plain arrays (``.npz``, no pickle), atomically.

    Only the filled rows are written, with the write position and whether the buffer wrapped around, so
    a loaded buffer samples exactly what the saved one did.
    """
    buffer = model.replay_buffer
    rows = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {name: getattr(buffer, name)[:rows] for name in _BUFFER_ARRAYS if getattr(buffer, name, None) is not None}
    arrays.update({name: getattr(buffer, name) for name in _DEMO_ARRAYS if getattr(buffer, name, None) is not None})
    meta = {
        "pos": int(buffer.pos),
        "full": bool(buffer.full),
        "buffer_size": int(buffer.buffer_size),
        "n_envs": int(buffer.n_envs),
    }
    atomic_write(path, lambda tmp: np.savez(tmp, meta=np.array(json.dumps(meta)), **arrays))


def load_replay_buffer(model: Any, path: str | os.PathLike) -> None:
    """Fill ``model``'s replay buffer from ``path``.

    A ``.npz`` of :func:`save_replay_buffer` is read with ``allow_pickle=False``; a ``.pkl`` of version
    0.1 is unpickled by :func:`sb3_wildfire.common.safe_pickle.safe_loads`, which refuses anything but
    the buffer's own data types. A file that is damaged, unsafe or of another shape (other env, other
    ``buffer_size``) raises :class:`RunFileError` naming it; the size of each array is checked against the
    model's buffer before it is read (:func:`_read_buffer_npz`).
    """
    import pickle

    from stable_baselines3.common.buffers import ReplayBuffer

    from sb3_wildfire.common.safe_pickle import UnsafePickleError, safe_loads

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
            meta, arrays = _read_buffer_npz(path, buffer)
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
    for name, array in arrays.items():
        target = getattr(buffer, name, None)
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


# ------------------------------------------------------------------------------ evaluations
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
        with open_regular(path) as handle:
            check_npz_members(handle, lambda name, shape, dtype: None if dtype.kind in "biuf" else "not numbers")
            with np.load(handle, allow_pickle=False) as data:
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
