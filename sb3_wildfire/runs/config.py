"""Run folders: the rules of a run folder, its ``config.json`` (:class:`RunConfig`) and hyperparameters as JSON.

A run folder holds ``config.json`` (everything needed to resume or evaluate), ``tb/`` (TensorBoard),
``checkpoints/`` (model, replay buffer and fire count every ``checkpoint_freq`` timesteps and on
interruption), ``eval/`` (``best_model.zip``, ``evaluations.npz``) and ``final_model.zip``. Every file is
written through :func:`sb3_wildfire.common.files.atomic_write`, so a file that exists is complete.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from sb3_wildfire.common.files import (
    is_temporary,
    open_regular,
    remove_temporaries,
    set_aside,
    write_json,
)
from sb3_wildfire.common.validation import check_int

if TYPE_CHECKING:
    pass

__all__ = [
    "CONFIG",
    "KEEP_CHECKPOINTS",
    "LOCK",
    "RunConfig",
    "RunFileError",
    "check_folder_name",
    "check_run_config",
    "check_run_subfolders",
    "from_json",
    "holds_nothing_saved",
    "json_ready",
    "new_run_dir",
    "read_run_config",
    "remove_run_temporaries",
    "run_config_for",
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
    """A run's settings, as ``config.json`` holds them: what :func:`~sb3_wildfire.runs.train.resume` rebuilds the run from.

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
        policy), see :func:`~sb3_wildfire.runs.train.train`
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
