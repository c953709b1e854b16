"""The algorithm registry, as rl-zoo3's ``ALGOS``, and loading a model file of any of them.

``ALGOS["dqn"]`` is SB3's ``DQN``; the classes are imported on first access, so the names (``list(ALGOS)``)
cost nothing to read. Every model :func:`sb3_wildfire.train.train` builds carries a ``wildfire`` record
(:data:`MODEL_RECORD`: the algorithm's name, the package version and the environment keywords), which SB3
saves inside the zip with the rest of the model's data; :func:`load_model` takes the algorithm from it.
"""

from __future__ import annotations

import importlib
import json
import os
import pickle
import zipfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sb3_wildfire.common.validation import check_choice

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

__all__ = [
    "ALGOS",
    "ALGO_NAMES",
    "GUIDED_ALGOS",
    "MODEL_DATA_KEYS",
    "MODEL_RECORD",
    "PRESETS",
    "ModelFileError",
    "UnknownAlgorithmError",
    "algo_name",
    "algo_of_model_file",
    "algorithm_class",
    "load_model",
    "model_record",
    "recorded_env_kwargs",
    "safe_custom_objects",
    "stamp_model",
]

#: Hyperparameter presets: ``tuned`` (ours) and ``paper`` (the paper's; SB3's defaults where it is silent).
PRESETS = ("tuned", "paper")
#: Name of the attribute (and of the key in a saved zip's ``data``) holding the model's own record.
MODEL_RECORD = "wildfire"

#: The algorithms, by name: where each class lives, and the extra that installs it.
_ALGO_CLASSES = {
    "dqn": ("stable_baselines3", "DQN", None),
    "ppo": ("stable_baselines3", "PPO", None),
    "a2c": ("stable_baselines3", "A2C", None),
    "qrdqn": ("sb3_contrib", "QRDQN", "contrib"),
    "guided-dqn": ("sb3_wildfire.guidance", "GuidedDQN", None),
    "guided-qrdqn": ("sb3_wildfire.guidance", "GuidedQRDQN", "contrib"),
}
#: The guided algorithms (:mod:`sb3_wildfire.guidance`), by the algorithm each guides.
GUIDED_ALGOS = {"dqn": "guided-dqn", "qrdqn": "guided-qrdqn"}


class UnknownAlgorithmError(KeyError, ValueError):
    """An algorithm name not in :data:`ALGOS` (a ``KeyError``, as mappings raise, and a ``ValueError``)."""

    def __str__(self) -> str:
        return str(self.args[0])


class _Algos(Mapping[str, "type[BaseAlgorithm]"]):
    """A read-only ``{name: class}`` mapping that imports each class on first access."""

    def __getitem__(self, name: str) -> type[BaseAlgorithm]:
        try:
            check_choice("algo", name, _ALGO_CLASSES)
        except ValueError as error:
            raise UnknownAlgorithmError(str(error)) from None
        module, attribute, extra = _ALGO_CLASSES[name]
        try:
            return getattr(importlib.import_module(module), attribute)
        except ImportError as error:
            if extra is None:
                raise
            package = "sb3-contrib" if extra == "contrib" else module.replace("_", "-")
            raise ImportError(
                f"{attribute} needs {package}: install the `{extra}` extra, pip install 'sb3-wildfire[{extra}]'"
            ) from error

    def __iter__(self) -> Iterator[str]:
        return iter(_ALGO_CLASSES)

    def __len__(self) -> int:
        return len(_ALGO_CLASSES)

    def __contains__(self, name: object) -> bool:
        return name in _ALGO_CLASSES


#: Every algorithm sb3-wildfire trains, by name (``dqn``, ``ppo``, ``a2c``, ``qrdqn``, and the guided
#: ``guided-dqn`` and ``guided-qrdqn`` of :mod:`sb3_wildfire.guidance`).
ALGOS: Mapping[str, type[BaseAlgorithm]] = _Algos()
#: The names of the plain algorithms of :data:`ALGOS`, as a tuple (``--algo``'s choices; the guided ones
#: are :data:`GUIDED_ALGOS`' values, which ``train(guide=...)`` picks).
ALGO_NAMES = tuple(name for name in _ALGO_CLASSES if name not in GUIDED_ALGOS.values())


#: The entries of a model zip's ``data`` that SB3 writes for the algorithms of :data:`ALGOS` (plus our
#: record). SB3's ``load`` copies every entry onto the model and gives an ``env`` entry to ``gym.make``,
#: which imports the module it names, so a file with any other entry is refused.
MODEL_DATA_KEYS = frozenset(
    {
        "_current_progress_remaining", "_episode_num", "_last_episode_starts", "_last_obs", "_last_original_obs",
        "_n_calls", "_n_updates", "_num_timesteps_at_start", "_stats_window_size", "_total_timesteps",
        "action_noise", "action_space", "batch_norm_stats", "batch_norm_stats_target", "batch_size",
        "buffer_size", "clip_range", "clip_range_vf", "ent_coef", "ep_info_buffer", "ep_success_buffer",
        "exploration_final_eps", "exploration_fraction", "exploration_initial_eps", "exploration_rate",
        "exploration_schedule", "gae_lambda", "gamma", "gradient_steps", "learning_rate", "learning_starts",
        "lr_schedule", "max_grad_norm", "n_envs", "n_epochs", "n_quantiles", "n_steps", "normalize_advantage",
        "num_timesteps", "observation_space", "optimize_memory_usage", "policy_class", "policy_kwargs",
        "replay_buffer_class", "replay_buffer_kwargs", "rollout_buffer_class", "rollout_buffer_kwargs",
        "sde_sample_freq", "seed", "start_time", "target_kl", "target_update_interval", "tau",
        "tensorboard_log", "train_freq", "use_sde", "use_sde_at_warmup", "verbose", "vf_coef", MODEL_RECORD,
        # the guided algorithms' own (sb3_wildfire.guidance)
        "guide", "guide_fraction", "guide_decay", "demo_fires", "protect_demos", "margin_weight", "margin",
        "pretrain_steps", "demo_lengths", "_guide_rng_state",
    }
)  # fmt: skip


class ModelFileError(ValueError):
    """A model file that is missing, truncated or not a model of an algorithm in :data:`ALGOS`."""


def recorded_env_kwargs(model: Any) -> dict[str, Any] | None:
    """Return the env keywords recorded in ``model``'s :data:`MODEL_RECORD` (:func:`stamp_model`), or ``None``."""
    record = getattr(model, MODEL_RECORD, None)
    env_kwargs = record.get("env_kwargs") if isinstance(record, dict) else None
    return env_kwargs if isinstance(env_kwargs, dict) else None


def model_record(algo: str, env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """Return the record a model carries in its ``wildfire`` attribute, saved inside its zip."""
    from sb3_wildfire import __version__

    return {"algo": algo, "version": __version__, "env_kwargs": dict(env_kwargs)}


def algo_name(model: BaseAlgorithm) -> str | None:
    """Return the name in :data:`ALGOS` of ``model``'s class (``None`` for an algorithm not in the registry)."""
    for name, (module, attribute, _) in _ALGO_CLASSES.items():
        cls = type(model)
        if cls.__name__ == attribute and (cls.__module__ == module or cls.__module__.startswith(module + ".")):
            return name
    return None


def stamp_model(model: BaseAlgorithm, env_kwargs: Mapping[str, Any]) -> None:
    """Give ``model`` its :func:`model_record` (kept if it has one), so every later ``save`` carries it."""
    if isinstance(getattr(model, MODEL_RECORD, None), dict):
        return
    algo = algo_name(model)
    if algo is not None:
        setattr(model, MODEL_RECORD, model_record(algo, env_kwargs))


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
            data = json.loads(archive.read("data"))
            bad = archive.testzip()
    except (zipfile.BadZipFile, json.JSONDecodeError, OSError, EOFError) as error:
        raise ModelFileError(f"{str(path)!r} is damaged or truncated: {error}") from error
    if bad is not None:
        raise ModelFileError(f"{str(path)!r} is damaged: entry {bad!r} fails its CRC check")
    if not isinstance(data, dict):
        raise ModelFileError(f"{str(path)!r} is not a Stable-Baselines3 model (its data is not a JSON object)")
    unexpected = sorted(set(data) - MODEL_DATA_KEYS)
    if unexpected:
        raise ModelFileError(
            f"refusing to load {str(path)!r}: its data has entries SB3 does not write for our algorithms: {unexpected[:5]}"
        )
    return data


def _algo_of_run_folder(path: Path) -> str | None:
    """Return the ``algo`` a run folder records for the model at ``path``, if it lies in one.

    An ``sb3-wildfire train`` run has ``config.json`` one or two levels up; an rl-zoo3 run has
    ``ENV/args.yml`` beside the model, read with a safe YAML loader (rl-zoo3 writes an ``OrderedDict``).
    """
    from sb3_wildfire.runs import run_config_for

    algo = run_config_for(path).get("algo")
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


def algo_of_model_file(path: str | os.PathLike) -> str:
    """Return the name in :data:`ALGOS` of the algorithm that saved the model at ``path``.

    In order: the model's own ``wildfire`` record (every model trained by this package since 0.2), the
    ``algo`` of the run folder's ``config.json`` (runs of 0.1), the package of the saved policy class
    (``stable_baselines3.dqn`` or ``sb3_contrib.qrdqn``: one algorithm each, guided where the data hold
    ``guide``). PPO and A2C share their policy
    class, so a PPO or A2C file with neither record is refused with a message saying so.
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
    for name, package in (("qrdqn", "sb3_contrib.qrdqn."), ("dqn", "stable_baselines3.dqn.")):
        if module.startswith(package):
            return GUIDED_ALGOS[name] if "guide" in data else name  # only the guided classes save `guide`
    raise ModelFileError(
        f"{str(path)!r} does not say which algorithm saved it (policy {module or 'unknown'!r}, no run folder "
        f"config.json beside it): name it (`algo=` or --algo, one of {list(ALGOS)})"
    )


def safe_custom_objects(path: str | os.PathLike) -> dict[str, Any]:
    """Check the SB3 model zip at ``path`` as :func:`load_model` does; return its pickled entries, safely unpickled.

    Given as ``custom_objects`` to SB3's ``load``, they leave SB3 nothing to unpickle (the weights it reads
    with ``torch.load(weights_only=True)``). A missing, damaged or foreign file, or an entry that names or
    builds anything outside :mod:`sb3_wildfire.common.safe_pickle`'s allow-list, raises :class:`ModelFileError`.

    :param path: the model's zip
    """
    from sb3_wildfire.common.safe_pickle import UnsafePickleError, model_custom_objects

    path = Path(path)
    _read_model_data(path)
    try:
        return model_custom_objects(path)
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
    from sb3_wildfire.common.validation import check_device

    check_device("device", device)

    path = Path(path)
    if algo is None:
        algo = algo_of_model_file(path)
    else:
        ALGOS[algo]  # validates the name and the extra
    custom_objects = {**safe_custom_objects(path), **kwargs.pop("custom_objects", {}), "env": None}
    try:
        return ALGOS[algo].load(path, env=env, device=device, custom_objects=custom_objects, **kwargs)
    except (zipfile.BadZipFile, EOFError, RuntimeError, KeyError, ValueError, pickle.UnpicklingError) as error:
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ModelFileError(f"could not load {str(path)!r} as a {algo} model: {reason}") from None


def algorithm_class(algo: str) -> type[BaseAlgorithm]:
    """Return the class of ``algo`` (``ALGOS[algo]``), with an error naming the extra it needs."""
    return ALGOS[algo]
