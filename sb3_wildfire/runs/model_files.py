"""Model files: read, identify and safely load the zips SB3 saves for the algorithms of the registry.

:func:`load_model` is the way to load a model file from someone else: nothing in it is unpickled by ``pickle``
itself, its entries, sizes, fields, spaces and weight files are checked first, and a bad file raises
:class:`ModelFileError` in one line naming the file and the field. What each algorithm's files may hold comes from
its entry in :data:`sb3_wildfire.algos.ALGORITHMS`.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import pickle
import re
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces

from sb3_wildfire import __version__
from sb3_wildfire.algos import ALGORITHMS, ALGOS, COMMON_DATA_KEYS, MODEL_RECORD, model_data_keys, pickled_classes
from sb3_wildfire.common.compat import resolve_moved
from sb3_wildfire.common.safe_pickle import UnsafePickleError, model_custom_objects
from sb3_wildfire.common.validation import check_device, check_float, check_int
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.runs import run_config_for

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

__all__ = [
    "MAX_INFLATION",
    "MAX_SPACE_SIZE",
    "MODEL_ENTRIES",
    "ModelFileError",
    "algo_of_model_file",
    "load_model",
    "safe_custom_objects",
]


class ModelFileError(ValueError):
    """A model file that is missing, truncated or not a model of an algorithm in :data:`ALGOS`."""


#: The entries of a model zip SB3 writes for the algorithms of :data:`ALGOS` (they all save the state dicts
#: of ``policy`` and ``policy.optimizer``, and no torch variables), with the most bytes each may declare
#: uncompressed. A zip holding any other entry, or declaring more, is refused before anything is inflated.
MODEL_ENTRIES = {
    "data": 64 << 20,
    "policy.pth": 1 << 30,
    "policy.optimizer.pth": 2 << 30,
    "pytorch_variables.pth": 1 << 20,
    "_stable_baselines3_version": 1 << 10,
    "system_info.txt": 1 << 16,
}
#: The most an entry above 1 MiB may inflate (its declared size over its compressed size): a zip bomb's
#: entries inflate a thousandfold, SB3's weights hardly at all.
MAX_INFLATION = 50

#: JSON fields of a model's data, by type: ints with their least value, finite numbers (``None`` where
#: SB3 writes it), bools. A field may also be a pickled entry (SB3 pickles whatever JSON cannot hold).
_INT_FIELDS = {
    "n_envs": 1, "num_timesteps": 0, "_total_timesteps": 0, "_num_timesteps_at_start": 0, "_episode_num": 0,
    "_n_updates": 0, "_n_calls": 0, "_stats_window_size": 1, "buffer_size": 1, "batch_size": 1, "learning_starts": 0,
    "target_update_interval": 1, "n_steps": 1, "n_epochs": 1, "n_quantiles": 1, "verbose": 0,
    "sde_sample_freq": -1, "gradient_steps": -1, "demo_fires": 0, "pretrain_steps": 0, "seed": None,
}  # fmt: skip
_FLOAT_FIELDS = (
    "learning_rate", "gamma", "tau", "exploration_initial_eps", "exploration_final_eps", "exploration_fraction",
    "exploration_rate", "_current_progress_remaining", "gae_lambda", "ent_coef", "vf_coef", "max_grad_norm",
    "target_kl", "clip_range_vf", "start_time", "guide_fraction", "guide_decay", "margin_weight", "margin",
)  # fmt: skip
_BOOL_FIELDS = ("use_sde", "use_sde_at_warmup", "optimize_memory_usage", "normalize_advantage", "protect_demos")
#: Fields SB3 always pickles.
_PICKLED_FIELDS = ("policy_class", "observation_space", "action_space")
#: Fields that may be ``None`` (SB3 writes ``null`` for them when unset).
_OPTIONAL_FIELDS = frozenset({"seed", "max_grad_norm", "target_kl", "clip_range_vf", "tensorboard_log"})


def _check_field(name: str, value: Any) -> None:
    """Check one JSON field of a model's data (see :data:`_INT_FIELDS`); raise ``TypeError``/``ValueError`` naming it."""
    if isinstance(value, dict) and ":serialized:" in value:
        if not isinstance(value[":serialized:"], str):
            raise TypeError(f"`{name}` is a pickled entry whose bytes are not a base64 str")
        return
    if name in _PICKLED_FIELDS:
        raise TypeError(f"`{name}` must be a pickled entry, got {type(value).__name__}")
    if value is None and name in _OPTIONAL_FIELDS:
        return
    if name in _INT_FIELDS:
        check_int(name, value, _INT_FIELDS[name])
    elif name in _FLOAT_FIELDS:
        check_float(name, value)
        if not math.isfinite(value):
            raise ValueError(f"`{name}` must be finite, got {value!r}")
    elif name in _BOOL_FIELDS and not isinstance(value, bool):
        raise TypeError(f"`{name}` must be a bool, got {value!r} of type {type(value).__name__}")
    elif name == "tensorboard_log" and not isinstance(value, str):
        raise TypeError(f"`{name}` must be a str or null, got {type(value).__name__}")


def _check_record(path: Path, record: Any) -> None:
    """Check a model's :data:`MODEL_RECORD`: its algorithm, version and env keywords (all known to this version)."""
    where = f"{str(path)!r}: its {MODEL_RECORD!r} record"
    if not isinstance(record, dict) or not isinstance(record.get("env_kwargs", {}), dict):
        raise ModelFileError(f"{where} must be a JSON object with an `env_kwargs` object, got {record!r:.80}")
    version = record.get("version")
    if record.get("algo") not in ALGOS:
        raise ModelFileError(f"{where} names the algorithm {record.get('algo')!r:.40}; this version knows {list(ALGOS)}")
    env_kwargs = record.get("env_kwargs", {})
    unknown = sorted(str(key) for key in set(env_kwargs) - {field.name for field in dataclasses.fields(WildfireConfig)})
    if unknown:
        raise ModelFileError(
            f"{str(path)!r} was written by a newer or other version (sb3-wildfire {version!r:.20}, this is {__version__}): "
            f"its env keywords {unknown[:5]} are unknown to this version"
        )
    try:
        WildfireConfig(**env_kwargs)
    except (TypeError, ValueError) as error:
        raise ModelFileError(f"{where}'s env_kwargs: {error}") from None
    trained_on = record.get("trained_on")
    if trained_on is not None and not (
        isinstance(trained_on, list)
        and 0 < len(trained_on) <= 1_000
        and all(
            isinstance(config, dict)
            and set(config) == {"grid_size", "n_drones"}
            and all(type(value) is int and 1 <= value <= 100_000 for value in config.values())
            for config in trained_on
        )
    ):
        raise ModelFileError(
            f"{where}'s `trained_on` must be a list of up to 1000 {{grid_size, n_drones}} objects of positive "
            f"integers, got {trained_on!r:.80}"
        )


def _check_sizes(path: Path, archive: zipfile.ZipFile) -> None:
    """Refuse, by the sizes the zip declares, entries SB3 does not write and any that would inflate too far."""
    for info in archive.infolist():
        limit = MODEL_ENTRIES.get(info.filename)
        if limit is None:
            raise ModelFileError(
                f"refusing to load {str(path)!r}: it holds the entry {info.filename!r:.80}, which SB3 does not write "
                f"for our algorithms (only {sorted(MODEL_ENTRIES)})"
            )
        if info.file_size > limit:
            raise ModelFileError(
                f"refusing to load {str(path)!r}: its entry {info.filename!r} declares {info.file_size} bytes, "
                f"more than the {limit} allowed"
            )
        if info.file_size > 1 << 20 and info.file_size > MAX_INFLATION * max(info.compress_size, 1):
            raise ModelFileError(
                f"refusing to load {str(path)!r}: its entry {info.filename!r} would inflate {info.compress_size} bytes "
                f"to {info.file_size} (more than {MAX_INFLATION} times: a zip bomb)"
            )


def _read_model_data(path: Path) -> dict[str, Any]:
    """Return the JSON ``data`` entry of the SB3 zip at ``path``, with clear errors for anything else."""
    if not path.exists():
        raise ModelFileError(f"model file {str(path)!r} does not exist")
    if not path.is_file():
        raise ModelFileError(f"model file {str(path)!r} is not a file")
    if not zipfile.is_zipfile(path):
        raise ModelFileError(f"{str(path)!r} is not a Stable-Baselines3 model (not a zip archive, or truncated)")
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            if "data" not in names or "policy.pth" not in names:
                raise ModelFileError(f"{str(path)!r} is a zip archive but not a Stable-Baselines3 model (no data/policy.pth)")
            _check_sizes(path, archive)
            data = json.loads(archive.read("data"))
            bad = archive.testzip()
    except (zipfile.BadZipFile, json.JSONDecodeError, OSError, EOFError, UnicodeDecodeError, RecursionError) as error:
        raise ModelFileError(f"{str(path)!r} is damaged or truncated: {type(error).__name__}: {error}") from None
    if bad is not None:
        raise ModelFileError(f"{str(path)!r} is damaged: entry {bad!r} fails its CRC check")
    if not isinstance(data, dict):
        raise ModelFileError(f"{str(path)!r} is not a Stable-Baselines3 model (its data is not a JSON object)")
    unexpected = sorted(set(data) - model_data_keys())
    if unexpected:
        raise ModelFileError(
            f"refusing to load {str(path)!r}: its data has entries SB3 does not write for our algorithms: {unexpected[:5]}"
        )
    for name, value in data.items():
        if name == MODEL_RECORD:
            _check_record(path, value)
            continue
        try:
            _check_field(name, value)
        except (TypeError, ValueError) as error:
            raise ModelFileError(f"{str(path)!r} is damaged or foreign: its data field {error}") from None
    return data


#: The most elements a model's observation may have, and actions its action space.
MAX_SPACE_SIZE = 1 << 20


def _check_spaces(path: Path, objects: Mapping[str, Any]) -> None:
    """Refuse spaces none of our envs has: a Box of a sane shape (or a Dict of them), a Discrete of sane size."""
    observation, action = objects.get("observation_space"), objects.get("action_space")
    problem = None
    if isinstance(observation, spaces.Dict):  # MAPPO's: the drone's features and the global state, each a Box
        entries = getattr(observation, "spaces", None)
        if not isinstance(entries, dict) or not entries or not all(isinstance(key, str) for key in entries):
            problem = "`observation_space` is a Dict without named entries"
        else:
            problems = (_box_problem(f"observation_space[{key!r:.40}]", box) for key, box in entries.items())
            problem = next(filter(None, problems), None)
            if problem is None and sum(math.prod(box.shape) for box in entries.values()) > MAX_SPACE_SIZE:
                problem = "`observation_space` is too large"
    else:
        problem = _box_problem("observation_space", observation)
    if problem is None:
        if not isinstance(action, spaces.Discrete):
            problem = f"`action_space` is a {type(action).__name__}, not a Discrete"
        elif not (isinstance(action.n, (int, np.integer)) and 1 <= int(action.n) <= MAX_SPACE_SIZE):
            problem = f"`action_space` has {action.n!r:.40} actions"
    if problem is not None:
        raise ModelFileError(f"{str(path)!r} is damaged or foreign: its data field {problem}")


def _box_problem(name: str, space: Any) -> str | None:
    """Say what is wrong with ``space`` as an observation Box of a sane shape (``None``: nothing)."""
    if not isinstance(space, spaces.Box):
        return f"`{name}` is a {type(space).__name__}, not a Box"
    if not (
        isinstance(space.shape, tuple)
        and all(type(n) is int and n >= 1 for n in space.shape)
        and math.prod(space.shape) <= MAX_SPACE_SIZE
        and getattr(space, "low", None) is not None
        and space.low.shape == space.shape == space.high.shape
    ):
        shape = getattr(space, "_shape", None)
        return f"`{name}` has the shape {shape!r:.80}, which does not fit its bounds or is too large"
    return None


def _check_weight_files(path: Path) -> None:
    """Check the weight files of a model zip before SB3 reads them: the keys and values SB3 writes, nothing else.

    SB3 gives each key of ``pytorch_variables.pth`` to ``recursive_setattr`` (an attribute path: a key
    ending in ``.__class__`` would rewrite a class for the whole process), and each ``NAME.pth`` to
    ``recursive_getattr(model, NAME).load_state_dict``. Our algorithms save no torch variables, the
    policy's state dict and its optimizer's; SB3 then loads the policy's strictly (its keys must be the
    policy's own). A parameter that is not finite (NaN or infinite) is refused: such a model scores nothing
    meaningful, and a run started from it trains NaN.
    """
    import torch

    files: dict[str, Any] = {}
    name = "the zip"
    try:
        with zipfile.ZipFile(path) as archive:
            for name in ("pytorch_variables.pth", "policy.pth", "policy.optimizer.pth"):
                if name in archive.namelist():
                    files[name] = torch.load(io.BytesIO(archive.read(name)), map_location="cpu", weights_only=True)
    except (zipfile.BadZipFile, OSError, EOFError, RuntimeError, ValueError, pickle.UnpicklingError, KeyError) as error:
        first = str(error).splitlines()[0].split(". ")[0] if str(error) else ""  # torch's messages run on for lines
        raise ModelFileError(
            f"{str(path)!r}: its weight file {name!r} is damaged or not a torch weights file: {type(error).__name__}: {first}"
        ) from None
    variables = files.get("pytorch_variables.pth", {})
    if not isinstance(variables, dict) or variables:
        shown = sorted(map(str, variables))[:3] if isinstance(variables, dict) else type(variables).__name__
        raise ModelFileError(
            f"refusing to load {str(path)!r}: its pytorch_variables.pth holds {shown!r:.120}; "
            "our algorithms save no torch variables (an empty dict)"
        )
    policy = files.get("policy.pth")
    key = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z0-9_]+)*")
    if not isinstance(policy, dict) or not all(
        isinstance(name, str) and key.fullmatch(name) and "__" not in name and isinstance(value, torch.Tensor)
        for name, value in policy.items()
    ):
        raise ModelFileError(
            f"refusing to load {str(path)!r}: its policy.pth is not a state dict (names of parameters to tensors)"
        )
    not_finite = next(
        (name for name, value in policy.items() if value.is_floating_point() and not bool(torch.isfinite(value).all())), None
    )
    if not_finite is not None:
        raise ModelFileError(
            f"refusing to load {str(path)!r}: its parameter {not_finite!r} holds values that are not finite (NaN or "
            "infinite): the model diverged or was tampered with"
        )
    optimizer = files.get("policy.optimizer.pth")
    if optimizer is not None and not (
        isinstance(optimizer, dict)
        and set(optimizer) == {"state", "param_groups"}
        and isinstance(optimizer["state"], dict)
        and isinstance(optimizer["param_groups"], list)
        and all(isinstance(group, dict) for group in optimizer["param_groups"])
    ):
        raise ModelFileError(
            f"refusing to load {str(path)!r}: its policy.optimizer.pth is not an optimizer's state dict "
            "(`state` and `param_groups`)"
        )


def _algo_of_run_folder(path: Path) -> str | None:
    """Return the ``algo`` a run folder records for the model at ``path``, if it lies in one.

    An ``sb3-wildfire train`` run has ``config.json`` one or two levels up; an rl-zoo3 run has
    ``ENV/args.yml`` beside the model, read with a safe YAML loader (rl-zoo3 writes an ``OrderedDict``).
    """
    run = run_config_for(path)
    algo = run.algo if run is not None else None
    if algo in ALGOS:
        return str(algo)
    for args_file in sorted(path.parent.glob("*/args.yml")):
        algo = _zoo_args(args_file).get("algo")
        if algo in ALGOS:
            return str(algo)
    return None


def _zoo_args(path: Path) -> dict[str, Any]:
    """Return rl-zoo3's ``args.yml`` as a dict, built by a safe loader (no object is constructed)."""
    try:
        import yaml
    except ImportError:  # rl-zoo3 brings PyYAML; without it, no rl-zoo3 run can be there
        return {}

    class _Loader(yaml.SafeLoader):
        pass

    def ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
        pairs = loader.construct_sequence(node.value[0], deep=True) if node.value else []  # type: ignore[index]
        return {key: value for key, value in pairs}

    _Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered_dict)
    try:
        value = yaml.load(path.read_text(), Loader=_Loader)  # a SafeLoader with one data-only constructor
    except Exception:
        return {}
    return value if isinstance(value, dict) else {}


def _algo_of_data_keys(data: Mapping[str, Any], module: str) -> str | None:
    """Return the algorithm whose policy class is shared (PPO, A2C) that saved ``data``, told by the entries it holds.

    Each such algorithm writes its own entries (PPO its ``clip_range`` and ``n_epochs``, TRPO its ``cg_damping``);
    the one whose entries are the fewest that still cover the file's is the one that wrote it (A2C's are PPO's
    less PPO's own). ``None`` when no algorithm or more than one fits.
    """
    written = set(data) - COMMON_DATA_KEYS - {MODEL_RECORD}
    fitting = sorted(
        (len(algorithm.data_keys), name)
        for name, algorithm in ALGORITHMS.items()
        if algorithm.guides is None
        and not algorithm.policy_modules
        and any(module.startswith(prefix) for prefix in algorithm.pickled_classes)
        and written <= algorithm.data_keys
    )
    if not fitting or (len(fitting) > 1 and fitting[0][0] == fitting[1][0]):
        return None
    return fitting[0][1]


def algo_of_model_file(path: str | os.PathLike) -> str:
    """Return the name in :data:`ALGOS` of the algorithm that saved the model at ``path``.

    In order: the model's own ``wildfire`` record (every model trained by this package since 0.2), the
    ``algo`` of the run folder's ``config.json`` (runs of 0.1), the package of the saved policy class
    (``stable_baselines3.dqn`` or ``sb3_contrib.qrdqn``: one algorithm each, guided where the data hold
    ``guide``), else the entries only one algorithm writes (PPO, A2C and TRPO share their policy class:
    :func:`_algo_of_data_keys`), so a plain SB3 save loads without naming its algorithm. A file none of
    these tell is refused with a message saying so.
    """
    path = Path(path)
    data = _read_model_data(path)
    record = data.get(MODEL_RECORD)
    if isinstance(record, dict) and record.get("algo") in ALGOS:
        return str(record["algo"])
    from_run = _algo_of_run_folder(path)
    if from_run is not None:
        return from_run
    policy = data.get("policy_class")
    module = policy.get("__module__", "") if isinstance(policy, dict) else ""
    module = resolve_moved(module, "")[0]  # the path a file of an earlier version names (MOVED_MODULES)
    guided = {algorithm.guides: name for name, algorithm in ALGORITHMS.items() if algorithm.guides is not None}
    for name, algorithm in ALGORITHMS.items():
        if algorithm.guides is None and any(module.startswith(prefix) for prefix in algorithm.policy_modules):
            return guided.get(name, name) if "guide" in data else name  # only the guided classes save `guide`
    from_keys = _algo_of_data_keys(data, module)
    if from_keys is not None:
        return from_keys
    raise ModelFileError(
        f"{str(path)!r} does not say which algorithm saved it (policy {module or 'unknown'!r}, no run folder "
        f"config.json beside it): name it (`algo=` or --algo, one of {list(ALGOS)})"
    )


def safe_custom_objects(path: str | os.PathLike, algo: str | None = None) -> dict[str, Any]:
    """Check the SB3 model zip at ``path`` as :func:`load_model` does; return its pickled entries, safely unpickled.

    Given as ``custom_objects`` to SB3's ``load``, they leave SB3 nothing to unpickle (the weights it reads
    with ``torch.load(weights_only=True)``). A missing, damaged or foreign file, or an entry that names or
    builds anything outside :mod:`sb3_wildfire.common.safe_pickle`'s allow-list, raises :class:`ModelFileError`.

    :param path: the model's zip
    :param algo: its algorithm, whose :attr:`~sb3_wildfire.algos.Algorithm.rebuilt` entries come back as ``None``
    """
    path = Path(path)
    _read_model_data(path)
    skipped = ALGORITHMS[algo].rebuilt if algo is not None else frozenset()
    try:
        return model_custom_objects(path, extra_allowed=pickled_classes(), skipped=skipped)
    except UnsafePickleError as error:
        raise ModelFileError(f"refusing to load {str(path)!r}: {error}") from None


def load_model(
    path: str | os.PathLike, env: Any = None, *, algo: str | None = None, device: str = "cpu", **kwargs: Any
) -> BaseAlgorithm:
    """Load a model saved by any algorithm of :data:`ALGOS` (on ``device``); a bad file raises :class:`ModelFileError`.

    Nothing in the file is unpickled by ``pickle`` itself: every pickled entry goes through
    :func:`sb3_wildfire.common.safe_pickle.model_custom_objects`, which resolves only plain data types and
    the classes of the libraries we train with, so a crafted file is refused instead of running code
    (SB3 loads the weights with ``torch.load(weights_only=True)``). This is the way to load a model file
    from someone else; ``DQN.load`` unpickles whatever the file holds.

    :param path: the model's zip
    :param env: the env to attach (as SB3's ``load``)
    :param algo: the algorithm, for a file that does not record it (see :func:`algo_of_model_file`); by
        default it is read from the file
    :param device: ``"cpu"`` (default), ``"auto"`` or ``"cuda"`` (:func:`~sb3_wildfire.common.validation.check_device`);
        a model saved on any device loads on any other
    :param kwargs: more keyword arguments of SB3's ``load``
    """
    check_device("device", device)

    path = Path(path)
    if algo is None:
        algo = algo_of_model_file(path)
    else:
        ALGOS[algo]  # validates the name and the extra
    custom_objects = {**safe_custom_objects(path, algo), **kwargs.pop("custom_objects", {}), "env": None}
    _check_spaces(path, custom_objects)
    _check_weight_files(path)
    try:
        return ALGOS[algo].load(path, env=env, device=device, custom_objects=custom_objects, **kwargs)
    except (
        zipfile.BadZipFile, EOFError, RuntimeError, KeyError, ValueError, pickle.UnpicklingError, TypeError,
        AttributeError, AssertionError, ZeroDivisionError, OverflowError, IndexError, MemoryError,
    ) as error:  # fmt: skip
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ModelFileError(f"could not load {str(path)!r} as a {algo} model: {type(error).__name__}: {reason}") from None
