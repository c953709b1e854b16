"""Run folders: the files a training run writes, and how they are read back.

A run folder holds ``config.json`` (everything needed to resume or evaluate), ``tb/`` (TensorBoard),
``checkpoints/`` (model, replay buffer and fire count every ``checkpoint_freq`` timesteps and on
interruption), ``eval/`` (``best_model.zip``, ``evaluations.npz``) and ``final_model.zip``. The replay
buffer is kept as plain arrays (``replay_buffer_N_steps.npz``), read back without pickle. Every file is
written through :func:`sb3_wildfire.common.files.atomic_write`, so a file that exists is complete.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
import re
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from sb3_wildfire.common.files import (
    atomic_write,
    is_regular_file,
    is_temporary,
    open_regular,
    remove_temporaries,
    set_aside,
    write_json,
)
from sb3_wildfire.common.validation import check_int

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

__all__ = [
    "CONFIG",
    "KEEP_CHECKPOINTS",
    "LOCK",
    "Checkpoint",
    "RunConfig",
    "RunFileError",
    "check_buffer_content",
    "check_evaluations_content",
    "check_folder_name",
    "check_run_config",
    "check_run_subfolders",
    "elapsed_seconds",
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
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            arrays = {name: data[name] for name in (*_BUFFER_ARRAYS, *_DEMO_ARRAYS) if name in data.files}
        check_buffer_content(meta, arrays)
    except (OSError, ValueError, TypeError, KeyError, EOFError, zipfile.BadZipFile) as error:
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


def save_checkpoint(model: BaseAlgorithm, run_dir: Path, fires: int = 0, keep: int | None = None) -> Path:
    """Save the model (and the replay buffer of off-policy algorithms) under ``run_dir/checkpoints``.

    ``state_N_steps.npz`` keeps the training env's fires and the random generators
    (:func:`save_train_state`), so that a resume from the checkpoint repeats the uninterrupted run bit for
    bit. ``model_N_steps.json`` records the number of fires finished so far. Every file is written atomically,
    and the model last, so a checkpoint whose zip exists is complete. Older replay buffers (large) are
    deleted once the new checkpoint is complete, but for the one of the previous checkpoint (so a resume
    that has to fall back to it is exact); of the models, the newest ``keep`` are kept (all when ``None``),
    and never the one just written is deleted.
    """
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    folder = run_dir / "checkpoints"
    folder.mkdir(parents=True, exist_ok=True)
    steps = model.num_timesteps
    path = folder / f"model_{steps}_steps.zip"
    buffer = folder / f"replay_buffer_{steps}_steps.npz"
    if isinstance(model, OffPolicyAlgorithm):
        save_replay_buffer(model, buffer)
    save_train_state(model, folder / f"state_{steps}_steps.npz")
    write_json(folder / f"model_{steps}_steps.json", {"timesteps": steps, "fires": fires})
    atomic_write(path, model.save)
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


# ------------------------------------------------------------------------------ training state
def _encode(value: Any, key: str, arrays: dict[str, np.ndarray]) -> Any:
    """Return ``value`` as JSON, its arrays moved to ``arrays`` under names from ``key``."""
    from sb3_wildfire.envs.config import WildfireConfig

    if isinstance(value, np.ndarray):
        arrays[key] = value
        return {"array": key}
    if isinstance(value, np.random.Generator):
        return {"generator": value.bit_generator.state}
    if isinstance(value, np.generic):
        return {"scalar": value.item(), "dtype": value.dtype.str}
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, slice):
        return {"slice": [value.start, value.stop, value.step]}
    if isinstance(value, (list, tuple)):
        items = [_encode(item, f"{key}.{i}", arrays) for i, item in enumerate(value)]
        return {"tuple" if isinstance(value, tuple) else "list": items}
    if isinstance(value, WildfireConfig):
        return {"config": True}  # rebuilt from the run's env keywords
    if type(value).__module__.startswith("sb3_wildfire.envs."):
        return {"object": {name: _encode(item, f"{key}.{name}", arrays) for name, item in vars(value).items()}}
    raise TypeError(f"cannot save {key} of type {type(value).__name__} in a training state")


def _decode(value: Any, target: Any, arrays: dict[str, np.ndarray]) -> Any:
    """Return the value :func:`_encode` described; objects and generators are restored into ``target``."""
    if not isinstance(value, dict):
        return value
    if "array" in value:
        return arrays[value["array"]]
    if "generator" in value:
        if not isinstance(target, np.random.Generator):
            raise ValueError("a generator where the env has none")
        target.bit_generator.state = value["generator"]
        return target
    if "scalar" in value:
        return np.dtype(value["dtype"]).type(value["scalar"])
    if "slice" in value:
        return slice(*value["slice"])
    if "tuple" in value or "list" in value:
        items: list[Any] = value["tuple"] if "tuple" in value else value["list"]
        old = list(target) if isinstance(target, (list, tuple)) and len(target) == len(items) else [None] * len(items)
        decoded = [_decode(item, old_item, arrays) for item, old_item in zip(items, old, strict=True)]
        return tuple(decoded) if "tuple" in value else decoded
    if "config" in value:
        return target
    if "object" in value:
        if target is None or not type(target).__module__.startswith("sb3_wildfire.envs."):
            raise ValueError(f"an env object where the env has {type(target).__name__}")
        for name, item in value["object"].items():
            setattr(target, name, _decode(item, getattr(target, name, None), arrays))
        return target
    raise ValueError(f"an unknown entry {sorted(value)}")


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


def _decode_part(env: Any, saved: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    """Put the state :func:`_encode_part` described back into ``env``."""
    if saved["returns"]["array"] not in arrays or arrays[saved["returns"]["array"]].shape != env._returns.shape:
        raise ValueError(f"a config's state holds another number of slots than the env's {env.num_envs}")
    _decode(saved["sim"], env.sim, arrays)
    env._returns = _decode(saved["returns"], None, arrays)
    env._component_sums = _decode(saved["component_sums"], None, arrays)


def reward_normalizer_of(model: BaseAlgorithm) -> Any:
    """Return the ``VecNormalize`` among the wrappers of ``model``'s env (``normalize_reward``), or ``None``.

    SB3's own record of it (``get_vec_normalize_env``), kept by the model from its constructor and ``set_env``.
    """
    return model.get_vec_normalize_env()


def save_train_state(model: BaseAlgorithm, path: str | os.PathLike) -> None:
    """Write what an exact resume needs beyond the model zip, as plain arrays (``.npz``, no pickle), atomically.

    That is the state of the training env (a :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv`: its fires,
    drones, generator and episode sums, the model zip holds the last observations; a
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


def load_train_state(model: BaseAlgorithm, path: str | os.PathLike) -> None:
    """Restore what :func:`save_train_state` wrote into ``model``'s env and the random generators.

    The env must be a :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` (or the
    :class:`~sb3_wildfire.envs.mixed.MixedWildfireVecEnv`) of the run's settings; it needs no
    ``reset()`` afterwards (its fires go on). A damaged file, or one of another env, raises
    :class:`RunFileError` naming it.
    """
    import random

    import torch

    path = Path(path)
    env = _training_env(model)
    parts = _env_parts(env)
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            arrays = {name: data[name] for name in data.files if name != "meta"}
        saved_parts = [meta, *meta.get("parts", [])]
        if parts is None or meta["n_envs"] != env.num_envs or len(saved_parts) != len(parts):
            raise ValueError(f"it holds {meta['n_envs']} slots of {len(saved_parts)} config(s), the model's env is {env!r}")
        for part, saved in zip(parts, saved_parts, strict=True):
            _decode_part(part, saved, arrays)
        numpy_name, *numpy_rest = meta["numpy"]
        numpy_state = (numpy_name, arrays["numpy_keys"], *numpy_rest)
        python_state = meta["python"]
        python_state = (python_state[0], tuple(python_state[1]), python_state[2])
        torch_state = torch.from_numpy(arrays["torch_rng"].copy())
    except (OSError, ValueError, TypeError, KeyError, AttributeError, EOFError, zipfile.BadZipFile) as error:
        raise RunFileError(
            f"the training state {str(path)!r} is damaged or not this run's: {type(error).__name__}: {error}"
        ) from None
    for part in {id(env): env, **{id(part): part for part in parts}}.values():
        part._seeds = [None] * part.num_envs  # the generator goes on from its state, not from a seed
        part.reset_infos = [{} for _ in range(part.num_envs)]
        part._actions, part._needs_reset = None, False
    np.random.set_state(numpy_state)
    random.setstate(python_state)
    torch.set_rng_state(torch_state)
    if meta["action_space"] is not None:
        model.action_space.seed(0)  # creates its generator, whose state is then replaced
        model.action_space.np_random.bit_generator.state = meta["action_space"]
    normalizer = reward_normalizer_of(model)
    if normalizer is not None and "reward_returns" in arrays:
        if arrays["reward_returns"].shape != normalizer.returns.shape:
            raise RunFileError(f"the training state {str(path)!r} holds reward returns of another shape than the env's")
        normalizer.ret_rms.mean, normalizer.ret_rms.var = arrays["reward_rms_mean"].copy(), arrays["reward_rms_var"].copy()
        normalizer.ret_rms.count = float(arrays["reward_rms_count"])
        normalizer.returns = arrays["reward_returns"].copy()
    lstm = getattr(model, "_last_lstm_states", None)
    if lstm is not None and "lstm_pi_hidden" in arrays:
        saved = [arrays[f"lstm_{part}_{kind}"] for part in ("pi", "vf") for kind in ("hidden", "cell")]
        current = [lstm.pi[0], lstm.pi[1], lstm.vf[0], lstm.vf[1]]
        if any(array.shape != tuple(tensor.shape) for array, tensor in zip(saved, current, strict=True)):
            raise RunFileError(f"the training state {str(path)!r} holds LSTM states of another shape than the model's")
        tensors = [torch.from_numpy(array.copy()).to(tensor.device) for array, tensor in zip(saved, current, strict=True)]
        model._last_lstm_states = type(lstm)((tensors[0], tensors[1]), (tensors[2], tensors[3]))  # type: ignore[attr-defined]


# ------------------------------------------------------------------------------ replay buffers
#: The arrays of SB3's ``ReplayBuffer`` a checkpoint keeps (``next_observations`` is absent when the
#: buffer optimises memory).
_BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
#: The demonstrations of a guided model's :class:`~sb3_wildfire.guidance.DemoReplayBuffer` (kept whole).
_DEMO_ARRAYS = ("demo_observations", "demo_next_observations", "demo_actions", "demo_rewards", "demo_dones")


def check_buffer_content(meta: Any, arrays: dict[str, np.ndarray], n_actions: int | None = None) -> None:
    """Check a saved replay buffer's content; raise ``ValueError`` naming the array and what is wrong.

    The meta (``pos``, ``full``, ``buffer_size``, ``n_envs``) must agree with itself and with the arrays'
    lengths (the filled rows, the same for every array; the demonstrations one length of their own);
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
    ``buffer_size``) raises :class:`RunFileError` naming it.
    """
    import pickle
    import zipfile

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
            with open_regular(path) as handle, np.load(handle, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                arrays = {name: data[name] for name in _BUFFER_ARRAYS if name in data.files}
                demos = {name: data[name] for name in _DEMO_ARRAYS if name in data.files}
        except (OSError, ValueError, TypeError, KeyError, EOFError, zipfile.BadZipFile) as error:
            raise RunFileError(f"the replay buffer {str(path)!r} is damaged: {type(error).__name__}: {error}") from None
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
    """
    with open_regular(path) as handle, np.load(handle, allow_pickle=False) as data:
        arrays = {key: data[key] for key in data.files}  # each access to an NpzFile reads the array again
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
