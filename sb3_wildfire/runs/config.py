"""Run folders: the rules of a run folder, its ``config.json`` (:class:`RunConfig`) and hyperparameters as JSON.

A run folder holds ``config.json`` (everything needed to resume or evaluate), ``tb/`` (TensorBoard),
``checkpoints/`` (model, replay buffer and fire count every ``checkpoint_freq`` timesteps and on
interruption), ``eval/`` (``best_model.zip``, ``evaluations.npz``) and ``final_model.zip``. Every file is
written through :func:`sb3_wildfire.common.files.atomic_write`, so a file that exists is complete.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import inspect
import json
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

from sb3_wildfire.algos import ALGORITHMS, PRESETS, algo_names, is_guided
from sb3_wildfire.common.files import (
    is_temporary,
    open_regular,
    remove_temporaries,
    set_aside,
    write_json,
)
from sb3_wildfire.common.validation import check_choice, check_float, check_int, check_seed
from sb3_wildfire.envs.mixing import env_configs, split_counts
from sb3_wildfire.guidance.config import GUIDE_HELP, GUIDE_KWARGS, check_guidance, guide_names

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
    "setting_help",
    "settings_fields",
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


def _at_least(low: int) -> Callable[[str, Any], Any]:
    return lambda name, value: check_int(name, value, low)


def _algo(name: str, value: Any) -> Any:
    return check_choice(name, value, ALGORITHMS)  # the guided ones too: a guided run's file names its algorithm


def _seed(name: str, value: Any) -> Any:
    return check_seed(name, value, optional=False)


def _score(name: str, value: Any) -> Any:
    return None if value is None else check_float(name, value)


def _guide_check(name: str, value: Any) -> Any:
    """Check a guidance keyword on its own (:func:`~sb3_wildfire.guidance.config.check_guidance`, the others allowing it).

    How the guidance keywords go together is :meth:`RunConfig.check`'s to check.
    """
    allowing = {} if name == "guide" else {"guide": guide_names()[-1], "demo_fires": 1}
    return check_guidance(**{**allowing, name: value})[name]


def _guidance(name: str, **metadata: Any) -> dict[str, Any]:
    """Return the ``metadata`` of a guidance keyword's field: its check and help from :mod:`sb3_wildfire.guidance`.

    Not a key of ``config.json``: the guided algorithm's ``hyperparams`` hold it.
    """
    return {"check": _guide_check, "file": False, "help": GUIDE_HELP[name], **metadata}


@dataclasses.dataclass
class RunConfig:
    """A run's settings: what :func:`~sb3_wildfire.runs.train.train` takes and ``config.json`` holds.

    Each field is a keyword of ``train()`` and a flag of ``sb3-wildfire train``, with its default, its check and its
    help written here once; :func:`~sb3_wildfire.runs.train.resume` rebuilds the run from the file.

    :param algo: the algorithm, one of the registry's (a ``guide`` trains the guided one: ``guided-dqn`` for ``dqn``)
    :param n_envs: forests stepped together
    :param total_timesteps: total timesteps, one per drone per step
    :param seed: seed of the model and the training fires
    :param env_kwargs: the environment keywords; lists of ``grid_size`` and ``n_drones`` for a mix of configs
        (:func:`~sb3_wildfire.envs.mixing.split_env_kwargs`), kept as given
    :param hyperparams: keyword arguments updating the preset's (a JSON object or file on the command line);
        ``config.json`` holds the resolved ones (:func:`json_ready`: classes as ``{"class": ...}``)
    :param preset: hyperparameters: tuned (ours: each algorithm's own, the best of a random search of the same budget)
        or paper (the paper's settings for DQN's family; the paper's network on the libraries' defaults for the others)
    :param checkpoint_freq: timesteps between checkpoints, 0 for none
    :param keep_checkpoints: how many of the newest checkpoints are kept
    :param eval_freq: timesteps between evaluations, 0 for none
    :param eval_episodes: fires per evaluation
    :param stop_score: stop once an evaluation reaches this mean score (``None``: never)
    :param resumes: one record per resume (``from_timesteps``, ``total_timesteps``, ``previous_total``)
    :param init_model: start from this model's policy (same algorithm and network; fresh buffer, schedules and
        exploration): a model file's path; ``config.json`` records its ``path`` and ``sha256`` (``None``: a new policy)
    :param guide: heuristic guidance (:mod:`sb3_wildfire.guidance`; DQN and QR-DQN): the heuristic, or ``"none"``
    :param guide_fraction: share of the exploratory actions the guide takes
    :param guide_decay: share of training over which that share falls linearly to 0 (0: constant)
    :param demo_fires: fires the guide plays into the replay buffer before learning
    :param protect_demos: keep the demonstrations in the replay buffer for good
    :param margin_weight: weight of DQfD's large-margin loss on the demonstrations (DQN only)
    :param pretrain_steps: gradient steps on the demonstrations alone before the first environment step
    :param extra: keys of the file this version does not know, kept as they are when the file is written again
    """

    # metadata: `check` (check(name, value): the value checked on its own, or an error naming it), `choices` (a function
    # returning the values the command line offers), `flag` (when not --field-name), `cli=False` (no flag),
    # `resumable=True` (a flag that goes with --resume too), `file=False` (not a key of config.json), `help` (when
    # not the field's :param: line), `metavar`
    algo: str = dataclasses.field(default="dqn", metadata={"check": _algo, "choices": algo_names})
    n_envs: int = dataclasses.field(default=8, metadata={"check": _at_least(1)})
    total_timesteps: int = dataclasses.field(
        default=400_000, metadata={"check": _at_least(1), "flag": "--timesteps", "resumable": True}
    )
    seed: int = dataclasses.field(default=0, metadata={"check": _seed})
    # the environment's own flags are WildfireConfig's fields
    env_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict, metadata={"cli": False})
    hyperparams: dict[str, Any] = dataclasses.field(default_factory=dict)
    preset: str = dataclasses.field(default="tuned", metadata={"choices": lambda: PRESETS})
    checkpoint_freq: int = dataclasses.field(default=100_000, metadata={"check": _at_least(0)})
    keep_checkpoints: int = dataclasses.field(default=KEEP_CHECKPOINTS, metadata={"check": _at_least(1)})
    eval_freq: int = dataclasses.field(default=25_000, metadata={"check": _at_least(0)})
    eval_episodes: int = dataclasses.field(default=200, metadata={"check": _at_least(1)})
    stop_score: float | None = dataclasses.field(default=None, metadata={"check": _score})
    resumes: list[dict[str, Any]] = dataclasses.field(default_factory=list, metadata={"cli": False})
    init_model: str | os.PathLike | dict[str, str] | None = dataclasses.field(default=None, metadata={"metavar": "FILE"})
    guide: str = dataclasses.field(default=GUIDE_KWARGS["guide"], metadata=_guidance("guide", choices=guide_names))
    guide_fraction: float = dataclasses.field(default=GUIDE_KWARGS["guide_fraction"], metadata=_guidance("guide_fraction"))
    guide_decay: float = dataclasses.field(default=GUIDE_KWARGS["guide_decay"], metadata=_guidance("guide_decay"))
    demo_fires: int = dataclasses.field(default=GUIDE_KWARGS["demo_fires"], metadata=_guidance("demo_fires"))
    protect_demos: bool = dataclasses.field(default=GUIDE_KWARGS["protect_demos"], metadata=_guidance("protect_demos"))
    margin_weight: float = dataclasses.field(default=GUIDE_KWARGS["margin_weight"], metadata=_guidance("margin_weight"))
    pretrain_steps: int = dataclasses.field(default=GUIDE_KWARGS["pretrain_steps"], metadata=_guidance("pretrain_steps"))
    extra: dict[str, Any] = dataclasses.field(default_factory=dict, metadata={"cli": False})

    #: the keys a file must hold (the others have defaults: files of version 0.1 lack some)
    REQUIRED: ClassVar[tuple[str, ...]] = ("algo", "n_envs", "total_timesteps", "seed", "env_kwargs", "hyperparams")
    #: the value of a key a file lacks or holds as null, where it is not the field's default (files of 0.1)
    FILE_DEFAULTS: ClassVar[dict[str, Any]] = {"checkpoint_freq": 0, "eval_freq": 0}

    @classmethod
    def check_setting(cls, name: str, value: Any) -> Any:
        """Return ``value`` checked as the setting ``name`` on its own (an error names it, the value and what is allowed)."""
        metadata = {field.name: field for field in dataclasses.fields(cls)}[name].metadata
        if "check" in metadata:
            return metadata["check"](name, value)
        if "choices" in metadata:
            return check_choice(name, value, metadata["choices"]())
        return value

    def check(self) -> RunConfig:
        """Check every setting and how they go together (before any file is written); return ``self``.

        The guidance keywords are normalised as :func:`~sb3_wildfire.guidance.config.check_guidance` returns them.
        """
        self.check_setting("algo", self.algo)
        if not isinstance(self.env_kwargs, dict) or not isinstance(self.hyperparams, dict):
            raise TypeError("`env_kwargs` and `hyperparams` must be dicts (JSON objects)")
        configs = env_configs(self.env_kwargs)  # validates the env (a mix: each of its configs)
        for name in settings_fields(type(self)):
            self.check_setting(name, getattr(self, name))
        if len(configs) > 1:
            self._check_mix(len(configs))
        init = self.init_model
        if isinstance(init, dict) and not (
            set(init) == {"path", "sha256"} and all(isinstance(item, str) for item in init.values())
        ):
            raise TypeError(f"`init_model` must be null or a JSON object of strings `path` and `sha256`, got {init!r:.80}")
        if not isinstance(init, (str, os.PathLike, dict, type(None))):
            raise TypeError(f"`init_model` must be a model file's path or None, got {init!r} of type {type(init).__name__}")
        names = [name for name in GUIDE_KWARGS if name != "margin"]
        margin = self.hyperparams.get("margin", GUIDE_KWARGS["margin"])
        guidance = check_guidance(**{name: getattr(self, name) for name in names}, margin=margin)
        for name in names:
            setattr(self, name, guidance[name])
        return self

    def _check_mix(self, n_configs: int) -> None:
        """Refuse a mix of configs that ``algo``, ``n_envs`` or ``eval_episodes`` cannot serve."""
        if ALGORITHMS[self.algo].env_wrapper is not None or is_guided(self.algo):
            raise ValueError(
                f"`algo` {self.algo!r} wraps its env (heuristic guidance), which needs one config: "
                "a mix of `grid_size` and `n_drones` lists trains the algorithms without a wrapper "
                f"({[name for name, entry in ALGORITHMS.items() if entry.env_wrapper is None and not is_guided(name)]})"
            )
        split_counts(self.n_envs, n_configs, "n_envs")
        if self.eval_freq:
            split_counts(self.eval_episodes, n_configs, "eval_episodes")

    @classmethod
    def from_json(cls, value: Any, path: Path) -> RunConfig:
        """Return the config a ``config.json`` at ``path`` holds, every field checked, or raise :class:`RunFileError`.

        A file edited by hand or damaged is named, with the field and what is allowed, before anything runs.
        """
        try:
            if not isinstance(value, dict):
                raise TypeError(f"it must hold a JSON object, got {type(value).__name__}")
            missing = sorted(set(cls.REQUIRED) - set(value))
            if missing:
                raise ValueError(f"it has no {missing}")
            if not isinstance(value["env_kwargs"], dict) or not isinstance(value["hyperparams"], dict):
                raise TypeError("`env_kwargs` and `hyperparams` must be JSON objects")
            if not isinstance(value.get("resumes", []), list):
                raise TypeError("`resumes` must be a JSON array")
            init = value.get("init_model")
            if not isinstance(init, (dict, type(None))):  # a file records a dict (train() takes a path)
                raise TypeError(f"`init_model` must be null or a JSON object of strings `path` and `sha256`, got {init!r:.80}")
            fields = {field.name for field in dataclasses.fields(cls) if field.metadata.get("file", True)} - {"extra"}
            known: dict[str, Any] = dict(cls.FILE_DEFAULTS)
            for key, item in value.items():
                # a null field keeps its default (files of earlier versions wrote some), but stop_score's default is null
                if key in fields and (item is not None or key == "stop_score"):
                    known[key] = item
            # the guidance keywords are the guided algorithm's: the file keeps them in `hyperparams` only
            guidance = {name: item for name, item in value["hyperparams"].items() if name in GUIDE_KWARGS and name != "margin"}
            config = cls(**known, **guidance, extra={key: item for key, item in value.items() if key not in fields})
            config.check()
            from_json(value["hyperparams"])  # every class it names must be one of the learning libraries
        except (RunFileError, TypeError, ValueError) as error:
            raise RunFileError(f"{str(path)!r} is not a valid run config: {error}") from None
        return config

    def to_json(self) -> dict[str, Any]:
        """Return the config as ``config.json`` holds it (the unknown keys it was read with kept)."""
        record = {
            field.name: getattr(self, field.name)
            for field in dataclasses.fields(self)
            if field.name != "extra" and field.metadata.get("file", True)
        }
        if not record["resumes"]:
            del record["resumes"]  # a run never resumed has none, as before
        if record["init_model"] is None:
            del record["init_model"]  # nor a run started from a new policy
        return {**self.extra, **record}


def settings_fields(config_class: type[RunConfig] | None = None) -> dict[str, dataclasses.Field]:
    """Return the fields of :class:`RunConfig` (or ``config_class``) that are settings of a run, by name.

    All but ``resumes`` and ``extra``, which record what happened to the run and what the file held.
    """
    fields = dataclasses.fields(config_class or RunConfig)
    return {field.name: field for field in fields if field.name not in ("resumes", "extra")}


@functools.cache
def setting_help() -> dict[str, str]:
    """Return what each setting is: its ``help``, else its ``:param:`` line of :class:`RunConfig`'s docstring."""
    doc = inspect.getdoc(RunConfig) or ""
    found = re.finditer(r"^:param (\w+): (.+?)(?=\n:|\Z)", doc, re.S | re.M)
    lines = {match.group(1): " ".join(match.group(2).split()) for match in found}
    return {name: field.metadata.get("help", lines.get(name, "")) for name, field in settings_fields().items()}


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
