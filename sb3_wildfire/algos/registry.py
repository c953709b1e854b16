"""The algorithm registry, as rl-zoo3's ``ALGOS``: one entry per algorithm, from which everything else derives.

An :class:`Algorithm` entry names the class (imported on first use, so ``list(ALGOS)`` costs nothing), the extra
that installs it, the entries its model files hold beyond SB3's common ones and the classes they pickle (what the
safe loader of :mod:`sb3_wildfire.runs.model_files` accepts), how its files are recognised, and its hyperparameter
defaults. ``train --algo``, the presets, the run folders, the sweeps and the loader all read :data:`ALGORITHMS`;
:func:`register_algorithm` adds one. Every model :func:`sb3_wildfire.runs.train.train` builds carries a ``wildfire``
record (:data:`MODEL_RECORD`: the algorithm's name, the package version and the environment keywords), which SB3
saves inside the zip with the rest of the model's data.

This module is a leaf of the import graph: it imports nothing of the package but :mod:`sb3_wildfire.common`.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Iterator, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from sb3_wildfire.common.extras import MissingExtraError
from sb3_wildfire.common.validation import check_choice, check_registry_name
from sb3_wildfire.envs.observations import registered_observation

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

    from sb3_wildfire.envs.config import WildfireConfig

__all__ = [
    "ALGORITHMS",
    "ALGOS",
    "ALGO_NAMES",  # noqa: F822 (served by __getattr__ from the registry)
    "COMMON_DATA_KEYS",
    "GUIDED_ALGOS",  # noqa: F822 (served by __getattr__ from the registry)
    "MODEL_DATA_KEYS",  # noqa: F822 (served by __getattr__ from the registry)
    "MODEL_RECORD",
    "OFF_POLICY_DATA_KEYS",
    "ON_POLICY_DATA_KEYS",
    "PRESETS",
    "Algorithm",
    "UnknownAlgorithmError",
    "algo_name",
    "algo_names",
    "algorithm_class",
    "guided_algos",
    "is_guided",
    "model_data_keys",
    "model_record",
    "pickled_classes",
    "recorded_env_kwargs",
    "register_algorithm",
    "stamp_model",
    "trained_configs",
    "with_model_observation",
]

#: Hyperparameter presets: ``tuned`` (ours) and ``paper`` (the paper's; SB3's defaults where it is silent).
PRESETS = ("tuned", "paper")
#: Name of the attribute (and of the key in a saved zip's ``data``) holding the model's own record.
MODEL_RECORD = "wildfire"

#: The entries of a model zip's ``data`` that SB3 writes for every algorithm (plus our record). SB3's ``load``
#: copies every entry onto the model and gives an ``env`` entry to ``gym.make``, which imports the module it
#: names, so a file with an entry neither here nor in its algorithm's :attr:`Algorithm.data_keys` is refused.
COMMON_DATA_KEYS = frozenset(
    {
        "_current_progress_remaining", "_episode_num", "_last_episode_starts", "_last_obs", "_last_original_obs",
        "_n_calls", "_n_updates", "_num_timesteps_at_start", "_stats_window_size", "_total_timesteps",
        "action_noise", "action_space", "ep_info_buffer", "ep_success_buffer", "learning_rate", "lr_schedule",
        "n_envs", "num_timesteps", "observation_space", "policy_class", "policy_kwargs", "seed", "start_time",
        "tensorboard_log", "verbose", "sde_sample_freq", "use_sde", "gamma", MODEL_RECORD,
    }
)  # fmt: skip
#: The entries SB3's off-policy algorithms (DQN's family) add to a model zip's ``data``.
OFF_POLICY_DATA_KEYS = frozenset(
    {
        "batch_norm_stats", "batch_norm_stats_target", "batch_size", "buffer_size", "exploration_final_eps",
        "exploration_fraction", "exploration_initial_eps", "exploration_rate", "exploration_schedule",
        "gradient_steps", "learning_starts", "max_grad_norm", "optimize_memory_usage", "replay_buffer_class",
        "replay_buffer_kwargs", "target_update_interval", "tau", "train_freq", "use_sde_at_warmup",
    }
)  # fmt: skip
#: The entries SB3's on-policy algorithms (A2C's family) add; PPO adds ``_PPO_KEYS`` to them.
ON_POLICY_DATA_KEYS = frozenset(
    {
        "ent_coef", "gae_lambda", "max_grad_norm", "n_steps", "normalize_advantage", "rollout_buffer_class",
        "rollout_buffer_kwargs", "vf_coef",
    }
)  # fmt: skip
_PPO_KEYS = frozenset({"batch_size", "clip_range", "clip_range_vf", "n_epochs", "target_kl"})
#: The guided algorithms' own entries (:mod:`sb3_wildfire.guidance`).
_GUIDANCE_KEYS = frozenset(
    {
        "guide", "guide_fraction", "guide_decay", "demo_fires", "protect_demos", "margin_weight", "margin",
        "pretrain_steps", "demo_lengths", "_guide_rng_state",
    }
)  # fmt: skip


@dataclasses.dataclass(frozen=True)
class Algorithm:
    """One entry of :data:`ALGORITHMS`.

    :param name: its name on every road (``--algo``, run folders ``NAME_N``, model records)
    :param module: the module that holds its class
    :param class_name: the class's name there
    :param extra: the extra of this package that installs it (``None``: a core dependency)
    :param data_keys: the entries its model zips' ``data`` hold beyond :data:`COMMON_DATA_KEYS`
    :param pickled_classes: ``{module: names}`` of the classes its files pickle (its policy classes, its
        buffer class), which the safe unpickler may resolve for it
    :param policy_modules: prefixes of the policy class's module that identify a file of this algorithm
        when nothing else says (``stable_baselines3.dqn.``); empty where the policy class is shared
    :param guides: the algorithm it adds heuristic guidance to (``None`` for a plain algorithm)
    :param off_policy: whether it learns from a replay buffer (checkpoints keep it)
    :param defaults: ``"module:function"`` returning its keyword arguments, called as
        ``function(preset, total_timesteps, grid_size, weather)`` (:func:`sb3_wildfire.algos.presets.default_hyperparams`)
    :param policy: the policy its models are built with (SB3's alias: ``"MlpPolicy"``, ``"MlpLstmPolicy"``; or a
        class as ``"module:Class"``, imported when a model is built: :meth:`policy_class`)
    :param sampler: ``"module:function"``, its hyperparameter sampler for ``sb3-wildfire tune --algo`` (rl-zoo3's
        sampler signature ``function(trial, n_actions, n_envs, additional_args)``; ``None``: not tunable)
    :param recurrent: whether its policy carries a memory, which ``predict`` takes and returns with the
        episode starts (RecurrentPPO)
    :param masked: whether its ``predict`` takes the env's ``action_masks()`` (MaskablePPO)
    :param rebuilt: pickled entries of its model files that the loader does not unpickle, because loading
        rebuilds them from the weights (ARS's ``weights``, a pickled tensor)
    :param env_wrapper: ``"module:function"`` (or class) applied to the :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv`
        its models train on (``None``: the env as it is)
    :param observation: the observation its models need, a name in
        :data:`~sb3_wildfire.envs.observations.OBSERVATIONS` (MAPPO's critic reads ``"global_state"``); ``None``: the
        env's, the paper's features by default. Every road that builds its env takes it from :meth:`env_kwargs_for`
    """

    name: str
    module: str
    class_name: str
    extra: str | None = None
    data_keys: frozenset[str] = frozenset()
    pickled_classes: Mapping[str, frozenset[str]] = dataclasses.field(default_factory=dict)
    policy_modules: tuple[str, ...] = ()
    guides: str | None = None
    off_policy: bool = True
    defaults: str = "sb3_wildfire.algos.presets:shared_network_defaults"
    policy: str = "MlpPolicy"
    sampler: str | None = None
    recurrent: bool = False
    masked: bool = False
    rebuilt: frozenset[str] = frozenset()
    env_wrapper: str | None = None
    observation: str | None = None

    def load_class(self) -> type[BaseAlgorithm]:
        """Import and return the class, with an error naming the extra it needs."""
        try:
            return getattr(importlib.import_module(self.module), self.class_name)
        except ImportError as error:
            if self.extra is None:
                raise
            package = "sb3-contrib" if self.extra == "contrib" else self.module.split(".")[0].replace("_", "-")
            raise MissingExtraError(
                f"{self.class_name} needs {package}: install the `{self.extra}` extra, "
                f"pip install 'sb3-wildfire[{self.extra}]'"
            ) from error

    def load_sampler(self) -> Any:
        """Return its hyperparameter sampler (:attr:`sampler`); ``ValueError`` when it has none."""
        if self.sampler is None:
            raise ValueError(f"algorithm {self.name!r} has no search space (its entry names no `sampler`)")
        module, function = self.sampler.split(":")
        return getattr(importlib.import_module(module), function)

    def policy_class(self, observation_space: Any = None) -> Any:
        """Return :attr:`policy` as SB3's algorithm takes it: the alias itself, or the class a ``"module:Class"`` names.

        For a ``Dict`` ``observation_space`` (an observation of several arrays), ``"MlpPolicy"`` is SB3's
        ``"MultiInputPolicy"``, the same networks over each key's features concatenated.
        """
        if ":" not in self.policy:
            if self.policy == "MlpPolicy" and type(observation_space).__name__ == "Dict":
                return "MultiInputPolicy"
            return self.policy
        module, name = self.policy.split(":")
        return getattr(importlib.import_module(module), name)

    @property
    def plain_env(self) -> bool:
        """Whether its models train on the parameter-sharing env as it is: no :attr:`env_wrapper`, no :attr:`observation`."""
        return self.env_wrapper is None and self.observation is None

    def env_kwargs_for(self, env_kwargs: Mapping[str, Any] | None) -> dict[str, Any]:
        """Return ``env_kwargs`` (a new dict) with the :attr:`observation` this algorithm needs, when it needs one.

        ``ValueError`` when ``env_kwargs`` name another observation.
        """
        env_kwargs = dict(env_kwargs or {})
        if self.observation is None:
            return env_kwargs
        given = env_kwargs.setdefault("observation", self.observation)
        if given != self.observation:
            raise ValueError(
                f"`algo` {self.name!r} needs observation={self.observation!r} (its policy reads it), got "
                f"observation={given!r}: leave `observation` out of the env keywords, or give {self.observation!r}"
            )
        return env_kwargs

    def wrap_env(self, env: Any) -> Any:
        """Return ``env`` in :attr:`env_wrapper` (``env`` itself when there is none).

        ``ValueError`` for an env that does not give :attr:`observation` (build it from :meth:`env_kwargs_for`).
        """
        observed = getattr(getattr(env, "config", None), "observation", None)
        if self.observation is not None and observed != self.observation:
            raise ValueError(
                f"`algo` {self.name!r} needs an env built with observation={self.observation!r}, got one that observes "
                f"{observed!r}: build it from ALGORITHMS[{self.name!r}].env_kwargs_for(env_kwargs)"
            )
        if self.env_wrapper is None:
            return env
        module, name = self.env_wrapper.split(":")
        return getattr(importlib.import_module(module), name)(env)

    def default_kwargs(self, preset: str, total_timesteps: int, grid_size: int = 32, weather: Any = None) -> dict[str, Any]:
        """Return its keyword arguments for ``preset`` (a new dict), from :attr:`defaults`."""
        module, function = self.defaults.split(":")
        return dict(getattr(importlib.import_module(module), function)(preset, total_timesteps, grid_size, weather))


#: Every algorithm sb3-wildfire trains, by name, in the order the command line lists them.
ALGORITHMS: dict[str, Algorithm] = {}


def register_algorithm(algorithm: Algorithm, *, overwrite: bool = False) -> Algorithm:
    """Add ``algorithm`` to :data:`ALGORITHMS`: ``--algo``, the loader, the run folders and the presets see it.

    :param algorithm: the entry
    :param overwrite: replace an entry of the same name instead of refusing
    """
    if not isinstance(algorithm, Algorithm):
        raise TypeError(f"`algorithm` must be an Algorithm entry, got {type(algorithm).__name__}")
    name = check_registry_name(algorithm.name)
    if name in ALGORITHMS and not overwrite:
        raise ValueError(f"algorithm {name!r} is already registered; pass overwrite=True to replace it")
    if algorithm.guides is not None and algorithm.guides not in ALGORITHMS:
        raise ValueError(f"`guides` must name a registered algorithm, got {algorithm.guides!r}")
    for field in ("defaults", "sampler", "env_wrapper"):
        value = getattr(algorithm, field)
        if value is not None and (not isinstance(value, str) or value.count(":") != 1):
            raise ValueError(f"`{field}` must be 'module:function', got {value!r}")
    if algorithm.observation is not None:
        registered_observation(algorithm.observation)
    ALGORITHMS[name] = algorithm
    return algorithm


class UnknownAlgorithmError(KeyError, ValueError):
    """An algorithm name not in :data:`ALGOS` (a ``KeyError``, as mappings raise, and a ``ValueError``)."""

    def __str__(self) -> str:
        return str(self.args[0])


class _Algos(Mapping[str, "type[BaseAlgorithm]"]):
    """A read-only ``{name: class}`` view of :data:`ALGORITHMS` that imports each class on first access."""

    def __getitem__(self, name: str) -> type[BaseAlgorithm]:
        try:
            check_choice("algo", name, ALGORITHMS)
        except ValueError as error:
            raise UnknownAlgorithmError(str(error)) from None
        return ALGORITHMS[name].load_class()

    def __iter__(self) -> Iterator[str]:
        return iter(ALGORITHMS)

    def __len__(self) -> int:
        return len(ALGORITHMS)

    def __contains__(self, name: object) -> bool:
        return name in ALGORITHMS


#: Every algorithm's class, by name (``ALGOS["dqn"]`` is SB3's ``DQN``), as rl-zoo3's ``ALGOS``.
ALGOS: Mapping[str, type[BaseAlgorithm]] = _Algos()


def algo_names() -> tuple[str, ...]:
    """Return the names of the plain algorithms (``--algo``'s choices; ``train(guide=...)`` picks a guided one)."""
    return tuple(name for name, algorithm in ALGORITHMS.items() if algorithm.guides is None)


def guided_algos() -> dict[str, str]:
    """Return ``{plain algorithm: its guided algorithm}`` (``{"dqn": "guided-dqn", "qrdqn": "guided-qrdqn"}``)."""
    return {algorithm.guides: name for name, algorithm in ALGORITHMS.items() if algorithm.guides is not None}


def is_guided(algo: str) -> bool:
    """Say whether ``algo`` adds heuristic guidance to another algorithm (``guided-dqn``, ``guided-qrdqn``)."""
    return ALGORITHMS[check_choice("algo", algo, ALGORITHMS)].guides is not None


def model_data_keys(algo: str | None = None) -> frozenset[str]:
    """Return the ``data`` entries a model zip of ``algo`` may hold (of any registered algorithm when ``None``)."""
    algorithms = ALGORITHMS.values() if algo is None else [ALGORITHMS[algo]]
    return COMMON_DATA_KEYS.union(*(algorithm.data_keys for algorithm in algorithms))


def pickled_classes() -> dict[str, frozenset[str]]:
    """Return ``{module: names}`` of the classes the registered algorithms' files pickle (the safe loader's share)."""
    merged: dict[str, set[str]] = {}
    for algorithm in ALGORITHMS.values():
        for module, names in algorithm.pickled_classes.items():
            merged.setdefault(module, set()).update(names)
    return {module: frozenset(names) for module, names in merged.items()}


def __getattr__(name: str) -> Any:
    # the names of version 0.2, read from the registry each time
    if name == "ALGO_NAMES":
        return algo_names()
    if name == "GUIDED_ALGOS":
        return guided_algos()
    if name == "MODEL_DATA_KEYS":
        return model_data_keys()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def recorded_env_kwargs(model: Any) -> dict[str, Any] | None:
    """Return the env keywords recorded in ``model``'s :data:`MODEL_RECORD` (:func:`stamp_model`), or ``None``.

    A record written before the registry of observations names none: it gets its algorithm's (MAPPO's
    ``"global_state"``), else the paper's ``"features"``, which every model of those versions observed.
    """
    record = getattr(model, MODEL_RECORD, None)
    env_kwargs = record.get("env_kwargs") if isinstance(record, dict) else None
    if not isinstance(env_kwargs, dict):
        return None
    if "observation" not in env_kwargs:
        entry = ALGORITHMS.get(record.get("algo"))  # type: ignore[union-attr, arg-type]
        env_kwargs = {**env_kwargs, "observation": entry.observation if entry and entry.observation else "features"}
    return env_kwargs


def with_model_observation(model: Any, env_kwargs: Mapping[str, Any] | None) -> dict[str, Any]:
    """Return ``env_kwargs`` (a new dict) observing what ``model`` observes, unless they name an observation.

    The model's record (:func:`recorded_env_kwargs`) says which; a model without one, or of the default
    observation (the paper's features), keeps the env's default and ``env_kwargs`` as they are.
    """
    env_kwargs = dict(env_kwargs or {})
    recorded = recorded_env_kwargs(model)
    if "observation" not in env_kwargs and recorded is not None and recorded["observation"] != "features":
        env_kwargs["observation"] = recorded["observation"]
    return env_kwargs


def trained_configs(model: Any) -> list[tuple[int, int]] | None:
    """Return the ``(grid_size, n_drones)`` of each config a model trained on a mix records, or ``None``.

    ``None`` for a model trained on one config, or without a record (:func:`model_record`'s ``trained_on``).
    """
    record = getattr(model, MODEL_RECORD, None)
    configs = record.get("trained_on") if isinstance(record, dict) else None
    if not isinstance(configs, list):
        return None
    return [(int(config["grid_size"]), int(config["n_drones"])) for config in configs]


def model_record(algo: str, env_kwargs: Mapping[str, Any], configs: Sequence[WildfireConfig] | None = None) -> dict[str, Any]:
    """Return the record a model carries in its ``wildfire`` attribute, saved inside its zip.

    :param algo: its name in :data:`ALGOS`
    :param env_kwargs: the env keywords it plays by default
    :param configs: the configs of the mix it trained on; with more than one, each one's grid and team is
        recorded as ``trained_on``, so that playing any of them is not reported as transfer
    """
    from sb3_wildfire import __version__

    record: dict[str, Any] = {"algo": algo, "version": __version__, "env_kwargs": dict(env_kwargs)}
    if configs is not None and len(configs) > 1:
        record["trained_on"] = [{"grid_size": config.grid_size, "n_drones": config.n_drones} for config in configs]
    return record


def algo_name(model: BaseAlgorithm) -> str | None:
    """Return the name in :data:`ALGOS` of ``model``'s class (``None`` for an algorithm not in the registry).

    Where entries share the class (``ppo`` and ``mappo`` are both SB3's ``PPO``), the one whose
    :attr:`~Algorithm.policy_modules` hold the model's policy class wins, then the first registered.
    """
    cls = type(model)
    policy_module = type(getattr(model, "policy", None)).__module__
    matches = [
        name
        for name, algorithm in ALGORITHMS.items()
        if cls.__name__ == algorithm.class_name
        and (cls.__module__ == algorithm.module or cls.__module__.startswith(algorithm.module + "."))
    ]
    for name in matches:
        if any(policy_module.startswith(prefix) for prefix in ALGORITHMS[name].policy_modules):
            return name
    return matches[0] if matches else None


def stamp_model(
    model: BaseAlgorithm,
    env_kwargs: Mapping[str, Any],
    algo: str | None = None,
    configs: Sequence[WildfireConfig] | None = None,
) -> None:
    """Give ``model`` its :func:`model_record` (kept if it has one), so every later ``save`` carries it.

    :param model: the model
    :param env_kwargs: the keywords of the env it trains on
    :param algo: its name in :data:`ALGOS` (default: :func:`algo_name`)
    :param configs: the configs of the mix it trains on (:func:`model_record`)
    """
    if isinstance(getattr(model, MODEL_RECORD, None), dict):
        return
    algo = algo_name(model) if algo is None else algo
    if algo is not None:
        setattr(model, MODEL_RECORD, model_record(algo, env_kwargs, configs))


def algorithm_class(algo: str) -> type[BaseAlgorithm]:
    """Return the class of ``algo`` (``ALGOS[algo]``), with an error naming the extra it needs."""
    return ALGOS[algo]


# ------------------------------------------------------------------ the built-in algorithms
# each with its ``MultiInput`` twin, the policy of a ``Dict`` observation (:meth:`Algorithm.policy_class`)
_DQN_POLICIES = {"stable_baselines3.dqn.policies": frozenset({"DQNPolicy", "MultiInputPolicy"})}
_QRDQN_POLICIES = {"sb3_contrib.qrdqn.policies": frozenset({"QRDQNPolicy", "MultiInputPolicy"})}
_ACTOR_CRITIC = {"stable_baselines3.common.policies": frozenset({"ActorCriticPolicy", "MultiInputActorCriticPolicy"})}
_ARS_POLICIES = {"sb3_contrib.ars.policies": frozenset({"ARSPolicy", "ARSLinearPolicy"})}
_RECURRENT_POLICIES = {
    "sb3_contrib.common.recurrent.policies": frozenset({"RecurrentActorCriticPolicy", "RecurrentMultiInputActorCriticPolicy"})
}
_MASKABLE_POLICIES = {
    "sb3_contrib.common.maskable.policies": frozenset({"MaskableActorCriticPolicy", "MaskableMultiInputActorCriticPolicy"}),
    "sb3_contrib.common.maskable.buffers": frozenset({"MaskableRolloutBuffer"}),
}
#: The entries TRPO adds beyond A2C's (sb3-contrib's conjugate-gradient step and its line search).
_TRPO_KEYS = frozenset(
    {
        "batch_size", "cg_damping", "cg_max_steps", "line_search_max_iter", "line_search_shrinking_factor",
        "n_critic_updates", "sub_sampling_factor", "target_kl",
    }
)  # fmt: skip
#: The entries of an ARS model zip (sb3-contrib's augmented random search: no optimizer, no rollout buffer).
#: ``weights`` (the policy's parameters as one pickled tensor) is not unpickled: :mod:`sb3_wildfire.runs.model_files`
#: rebuilds it from the policy's own weights.
ARS_DATA_KEYS = frozenset(
    {
        "alive_bonus_offset", "delta_std_schedule", "n_delta", "n_eval_episodes", "n_params", "n_top", "old_count",
        "pop_size", "processes", "weights", "zero_policy",
    }
)  # fmt: skip
_DEMO_BUFFER = {"sb3_wildfire.guidance": frozenset({"DemoReplayBuffer"})}
_TUNED = "sb3_wildfire.algos.presets:dqn_defaults"
_DQN_SAMPLER = "sb3_wildfire.algos.presets:sample_tuned_madqn_params"
_PPO_SAMPLER = "sb3_wildfire.algos.presets:sample_ppo_params"

register_algorithm(
    Algorithm(
        "dqn", "stable_baselines3", "DQN", data_keys=OFF_POLICY_DATA_KEYS, pickled_classes=_DQN_POLICIES,
        policy_modules=("stable_baselines3.dqn.",), defaults=_TUNED, sampler=_DQN_SAMPLER,
    )
)  # fmt: skip
register_algorithm(
    Algorithm(
        "ppo", "stable_baselines3", "PPO", data_keys=ON_POLICY_DATA_KEYS | _PPO_KEYS, pickled_classes=_ACTOR_CRITIC,
        off_policy=False, defaults="sb3_wildfire.algos.presets:ppo_defaults", sampler=_PPO_SAMPLER,
    )
)  # fmt: skip
register_algorithm(
    Algorithm(
        "a2c", "stable_baselines3", "A2C", data_keys=ON_POLICY_DATA_KEYS, pickled_classes=_ACTOR_CRITIC, off_policy=False,
        defaults="sb3_wildfire.algos.presets:a2c_defaults", sampler="sb3_wildfire.algos.presets:sample_a2c_params",
    )
)  # fmt: skip
register_algorithm(
    Algorithm(
        "qrdqn", "sb3_contrib", "QRDQN", extra="contrib", data_keys=OFF_POLICY_DATA_KEYS | {"n_quantiles"},
        pickled_classes=_QRDQN_POLICIES, policy_modules=("sb3_contrib.qrdqn.",),
        defaults="sb3_wildfire.algos.presets:qrdqn_defaults", sampler=_DQN_SAMPLER,
    )
)  # fmt: skip
register_algorithm(
    Algorithm(
        "guided-dqn", "sb3_wildfire.guidance", "GuidedDQN", data_keys=OFF_POLICY_DATA_KEYS | _GUIDANCE_KEYS,
        pickled_classes={**_DQN_POLICIES, **_DEMO_BUFFER}, guides="dqn", defaults=_TUNED,
        sampler="sb3_wildfire.algos.presets:sample_guided_madqn_params",
    )
)  # fmt: skip
register_algorithm(
    Algorithm(
        "guided-qrdqn", "sb3_wildfire.guidance", "GuidedQRDQN", extra="contrib",
        data_keys=OFF_POLICY_DATA_KEYS | _GUIDANCE_KEYS | {"n_quantiles"}, pickled_classes={**_QRDQN_POLICIES, **_DEMO_BUFFER},
        guides="qrdqn", defaults="sb3_wildfire.algos.presets:qrdqn_defaults",
    )
)  # fmt: skip
register_algorithm(
    Algorithm(
        "trpo", "sb3_contrib", "TRPO", extra="contrib", data_keys=ON_POLICY_DATA_KEYS | _TRPO_KEYS,
        pickled_classes=_ACTOR_CRITIC, off_policy=False,
        defaults="sb3_wildfire.algos.presets:trpo_defaults", sampler="sb3_wildfire.algos.presets:sample_trpo_params",
    )
)  # fmt: skip
register_algorithm(
    Algorithm(
        "ars", "sb3_wildfire.algos.ars", "ARS", extra="contrib", data_keys=ARS_DATA_KEYS, pickled_classes=_ARS_POLICIES,
        policy_modules=("sb3_contrib.ars.",), off_policy=False, rebuilt=frozenset({"weights"}),
        defaults="sb3_wildfire.algos.presets:ars_defaults", sampler="sb3_wildfire.algos.presets:sample_ars_params",
    )
)  # fmt: skip
register_algorithm(
    Algorithm(
        "ppo-lstm", "sb3_contrib", "RecurrentPPO", extra="contrib", data_keys=ON_POLICY_DATA_KEYS | _PPO_KEYS,
        pickled_classes=_RECURRENT_POLICIES, policy_modules=("sb3_contrib.common.recurrent.",), off_policy=False,
        defaults="sb3_wildfire.algos.presets:recurrent_ppo_defaults", policy="MlpLstmPolicy", recurrent=True,
        sampler="sb3_wildfire.algos.presets:sample_recurrent_ppo_params",
    )
)  # fmt: skip
register_algorithm(
    Algorithm(
        "ppo-mask", "sb3_contrib", "MaskablePPO", extra="contrib", data_keys=ON_POLICY_DATA_KEYS | _PPO_KEYS,
        pickled_classes=_MASKABLE_POLICIES, policy_modules=("sb3_contrib.common.maskable.",), off_policy=False,
        defaults="sb3_wildfire.algos.presets:maskable_ppo_defaults", masked=True,
        sampler="sb3_wildfire.algos.presets:sample_maskable_ppo_params",
    )
)  # fmt: skip
#: MAPPO's policy and extractors (:mod:`sb3_wildfire.algos.mappo`), and the rollout buffer SB3 names for Dict observations.
_CENTRAL_CRITIC = {
    "sb3_wildfire.algos.mappo": frozenset({"CentralCriticPolicy", "DictEntry", "StateCNN", "StateFlatten"}),
    "stable_baselines3.common.buffers": frozenset({"DictRolloutBuffer"}),
}
register_algorithm(
    Algorithm(
        "mappo", "stable_baselines3", "PPO", data_keys=ON_POLICY_DATA_KEYS | _PPO_KEYS, pickled_classes=_CENTRAL_CRITIC,
        policy_modules=("sb3_wildfire.algos.mappo",), off_policy=False, defaults="sb3_wildfire.algos.presets:mappo_defaults",
        policy="sb3_wildfire.algos.mappo:CentralCriticPolicy", observation="global_state",
    )
)  # fmt: skip
