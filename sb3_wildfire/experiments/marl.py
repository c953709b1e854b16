"""BenchMARL's algorithms on the wildfire: one algorithm, one seed, a number of frames, then the trained policy scored.

``sb3-wildfire experiment marl --algorithm qmix --seed 0 --frames N`` trains BenchMARL's ``ALGORITHM`` on
:attr:`~sb3_wildfire.envs.benchmarl_task.WildfireTask.WILDFIRE` (the batched TorchRL env, the task's shipped config) for
``N`` frames (a frame is one step of one forest, BenchMARL's count), then scores the trained policy, acting
greedily, on ``episodes`` fires with the project's semantics: :func:`~sb3_wildfire.evaluation.evaluate` plays
it (:class:`TorchRLPredictor`) on the fires of :data:`~sb3_wildfire.experiments.sweeps.FINAL_SEED`, the very
fires every experiment's final evaluation plays, and each fire's score is ``1 - burned / N^2`` (cells still
burning counted as burned). Each job writes ``OUTPUT/marl/[SCENARIO-]ALGORITHM_seedS_framesN.json`` and
BenchMARL's own folder beside it. ``ALGORITHM`` is one of BenchMARL's algorithms on its default configs
(:data:`ALGORITHMS`) or a configuration shipped with the package (:data:`CONFIGS`: ``iql_madqn``, IQL configured
as the tuned SB3 MADQN). A job whose JSON exists is not run again, so a stopped sweep goes on where
it stopped, unless that JSON was written for other settings (refused, as a sweep's job is), and a job another
process runs (``.lock``) is refused. BenchMARL trains in whole iterations, so ``N`` must be a multiple of its
frames per iteration (6,000 by default), and the off-policy replay memory is capped at :data:`MEMORY_BYTES`.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

import numpy as np

from sb3_wildfire.common.files import held_lock, open_regular, remove_temporaries, write_json
from sb3_wildfire.common.validation import check_choice, check_int, check_seed
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.drones import N_ACTIONS
from sb3_wildfire.envs.scenarios import scenario_kwargs
from sb3_wildfire.evaluation import check_episodes, evaluate, mean_ci
from sb3_wildfire.evaluation.paired import PAIRED_HEURISTICS, evaluate_on_same_fires
from sb3_wildfire.experiments.results import check_fields, load_checked, load_results
from sb3_wildfire.experiments.sweeps import COMPARISON_SCENARIO, FINAL_SEED

__all__ = [
    "ALGORITHMS",
    "CONFIGS",
    "CONFIG_FOLDER",
    "DRIVER_FRAMES",
    "MEMORY_BYTES",
    "RECORD_FIELDS",
    "TorchRLPredictor",
    "check_frames",
    "frames_per_iteration",
    "job_path",
    "load_marl",
    "marl_summary",
    "marl_table",
    "memory_size",
    "paired_with",
    "run_marl",
    "score_policy",
    "shipped_config",
    "transition_bytes",
]

#: BenchMARL's algorithms for discrete actions, by the name the command takes: their config classes.
ALGORITHMS = {"iql": "IqlConfig", "vdn": "VdnConfig", "qmix": "QmixConfig", "ippo": "IppoConfig", "mappo": "MappoConfig"}
#: The folder of the configurations shipped with the package.
CONFIG_FOLDER = resources.files("sb3_wildfire") / "data" / "benchmarl"
#: Configurations shipped with the package, by the name the command takes: each YAML of :data:`CONFIG_FOLDER`
#: (:func:`shipped_config`), one of :data:`ALGORITHMS` with settings of its own: ``iql_madqn`` (IQL configured as
#: the tuned SB3 MADQN) and the best trials of the BenchMARL searches (``vdn_tuned``, ...). A YAML added there is
#: a configuration of the command.
CONFIGS: dict[str, Traversable] = {
    entry.name.removesuffix(".yaml"): entry
    for entry in sorted(CONFIG_FOLDER.iterdir(), key=lambda entry: entry.name)
    if entry.is_file() and entry.name.endswith(".yaml")
}
#: The mappings of :func:`run_marl` that a shipped configuration may give (each changes BenchMARL's YAML of it).
CONFIG_SECTIONS = ("task_config", "experiment_config", "algorithm_config", "model_config", "critic_model_config")
#: Most bytes the off-policy replay memory may take. BenchMARL's storage allocates its whole memory at once, and
#: its default of 1,000,000 transitions of the flat 3 x 32 x 32 state would take about 25 GB: 2 GiB holds
#: 84,000 transitions of the shipped task (grid 32, 5 drones), 5,400 of grid 128.
MEMORY_BYTES = 2**31
#: The fields of BenchMARL's ``ExperimentConfig`` that ``frames`` sets, which ``experiment_config`` may not.
DRIVER_FRAMES = ("max_n_frames", "max_n_iters")


def shipped_config(name: str) -> dict[str, Any]:
    """Return the shipped configuration ``name`` (:data:`CONFIGS`), as its YAML holds it.

    The mapping has ``algorithm`` (one of :data:`ALGORITHMS`), ``label`` (the name of its row in
    :func:`marl_table`) and the mappings of :data:`CONFIG_SECTIONS`, each ``{}`` when the YAML has none.

    :param name: one of :data:`CONFIGS`
    """
    import yaml  # BenchMARL's dependency (the benchmarl extra), as every BenchMARL road here is

    name = check_choice("algorithm", name, CONFIGS)
    config = yaml.safe_load(CONFIGS[name].read_text())
    unknown = sorted(set(config) - {"algorithm", "label", *CONFIG_SECTIONS})
    if unknown:
        allowed = ["algorithm", "label", *CONFIG_SECTIONS]
        raise ValueError(f"the configuration {name!r} has keys {unknown}, not among {allowed}")
    check_choice(f"the configuration {name!r}'s algorithm", config.get("algorithm"), ALGORITHMS)
    return {
        "algorithm": config["algorithm"],
        "label": str(config.get("label", name)),
        **{section: dict(config.get(section) or {}) for section in CONFIG_SECTIONS},
    }


def _resolve(algorithm: str, **given: Mapping[str, Any] | None) -> tuple[str, dict[str, dict[str, Any]]]:
    """Return the BenchMARL algorithm of ``algorithm`` and its mappings: the shipped configuration's, then ``given``'s."""
    algorithm = check_choice("algorithm", algorithm, (*ALGORITHMS, *CONFIGS))
    shipped: dict[str, Any] = shipped_config(algorithm) if algorithm in CONFIGS else {"algorithm": algorithm}
    mappings = {section: {**shipped.get(section, {}), **dict(given.get(section) or {})} for section in CONFIG_SECTIONS}
    return str(shipped["algorithm"]), mappings


def job_path(output: str | os.PathLike, algorithm: str, seed: int, frames: int, scenario: str | None = None) -> Path:
    """Return the JSON of one job: ``OUTPUT/marl/[SCENARIO-]ALGORITHM_seedS_framesN.json``."""
    prefix = "" if scenario is None else f"{scenario}-"
    return Path(output) / "marl" / f"{prefix}{algorithm}_seed{seed}_frames{frames}.json"


class TorchRLPredictor:
    """A trained TorchRL multi-agent policy behind SB3's ``predict``, so :func:`~sb3_wildfire.evaluation.evaluate` scores it.

    ``predict`` takes the vector env's slots (forest-major, ``n_drones`` per forest; a ``Dict`` observation's
    entries each so) and their action masks, lays them out as the batched env's ``("drone", "observation")``
    (``("drone", "observation", KEY)`` per entry) and ``("drone", "action_mask")`` (``(forests, n_drones,
    ...)``), runs the policy (greedy with ``deterministic=True``: TorchRL's ``ExplorationType.DETERMINISTIC``,
    else ``RANDOM``) and returns one action per slot.

    :param policy: a TorchRL policy that reads those keys and writes ``("drone", "action")``
    :param n_drones: the drones of each forest
    :param transform: a TorchRL transform applied to those keys before the policy reads them (the task's
        :func:`~sb3_wildfire.envs.benchmarl_task.observation_transforms`, which the policy was trained behind)
    """

    def __init__(self, policy: Any, n_drones: int, transform: Any = None) -> None:
        self.policy = policy
        self.n_drones = check_int("n_drones", n_drones, 1)
        self.transform = transform

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
        action_masks: np.ndarray | None = None,
    ) -> tuple[np.ndarray, None]:
        import torch
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        from sb3_wildfire.envs.torchrl_env import GROUP

        def by_forest(values: Any) -> torch.Tensor:
            values = np.asarray(values, dtype=np.float32)
            return torch.from_numpy(values.reshape(values.shape[0] // self.n_drones, self.n_drones, *values.shape[1:]))

        observed: dict[tuple[str, ...], torch.Tensor]
        if isinstance(observation, dict):  # a Dict observation: one entry per key, as the batched env nests them
            observed = {(GROUP, "observation", key): by_forest(value) for key, value in observation.items()}
        else:
            observed = {(GROUP, "observation"): by_forest(observation)}
        slots = next(iter(observed.values())).shape[:2].numel()
        forests = slots // self.n_drones
        if action_masks is None:
            action_masks = np.ones((slots, N_ACTIONS), dtype=bool)
        masks = np.asarray(action_masks, dtype=bool).reshape(forests, self.n_drones, -1)
        entries: dict[tuple[str, ...], torch.Tensor] = {**observed, (GROUP, "action_mask"): torch.from_numpy(masks)}
        inputs = TensorDict(entries, batch_size=[forests])
        exploration = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
        with torch.no_grad(), set_exploration_type(exploration):
            if self.transform is not None:
                inputs = self.transform(inputs)
            actions = self.policy(inputs)[GROUP, "action"]
        return actions.reshape(-1).numpy().astype(np.int64), None


def _predictor(policy: Any, env_kwargs: Mapping[str, Any]) -> tuple[TorchRLPredictor, str | None, dict[str, Any]]:
    """Return ``policy`` as a :class:`TorchRLPredictor` behind the task's transforms, its scenario and its env keywords."""
    from torchrl.envs import Compose

    from sb3_wildfire.envs.benchmarl_task import TASK_OPTIONS, observation_transforms

    transforms = observation_transforms(dict(env_kwargs))  # none when the task's options are their defaults
    transform = Compose(*transforms) if transforms else None
    dropped = ("state_format", *TASK_OPTIONS)  # the state's layout and what the learner sees: not the env's
    kwargs = {key: value for key, value in env_kwargs.items() if key not in dropped}
    scenario = kwargs.pop("scenario", None)
    n_drones = WildfireConfig(**scenario_kwargs(scenario, kwargs)).n_drones
    return TorchRLPredictor(policy, n_drones, transform), scenario, kwargs


def score_policy(policy: Any, n_episodes: int, seed: int = FINAL_SEED, **env_kwargs: Any) -> np.ndarray:
    """Return the score of ``policy`` (greedy) on ``n_episodes`` fires, each played to its end.

    The fires are those :func:`~sb3_wildfire.evaluation.evaluate` plays for ``seed``, the project's semantics,
    as the SB3 models' final evaluations play them: each of its forests (128 at once) starts its first fire
    alike whatever the policy, and its later fires follow from the earlier ones, so the means compare, not the
    fires one by one (:func:`paired_with` pairs them).

    :param policy: a TorchRL policy that reads the env's keys and writes ``("drone", "action")``
    :param n_episodes: the number of fires
    :param seed: the seed of the fires (by default the experiments' final evaluation seed)
    :param env_kwargs: the task's keywords (``scenario``, ``grid_size``, ``observation``, ...; the state's
        options and ``action_mask`` are dropped: the policy acts on each drone's own observation, and takes the
        env's masks if it reads them; an ``observation_scale`` and ``channels_last`` transform what the policy
        reads, as the task's transforms did in training:
        :func:`~sb3_wildfire.envs.benchmarl_task.observation_transforms`)
    """
    predictor, scenario, kwargs = _predictor(policy, env_kwargs)
    return evaluate(predictor, check_episodes(n_episodes), seed=seed, scenario=scenario, **kwargs).scores


def paired_with(policy: Any, reference: str, n_episodes: int, seed: int = FINAL_SEED, **env_kwargs: Any) -> dict[str, Any]:
    """Return ``policy``'s scores and a heuristic's on the same fires, and their mean paired difference.

    :func:`~sb3_wildfire.evaluation.paired.evaluate_on_same_fires` plays both (fire ``i`` the first fire of
    forest ``i``, so each fire starts alike for both), unlike :func:`score_policy`, whose later fires of a
    forest follow the policy's earlier ones. The mapping: ``reference``, ``difference_mean`` and
    ``difference_ci95`` (the policy's score minus the reference's, fire by fire, and the half-width of its 95%
    Student-t interval), ``scores`` and ``reference_scores`` (fire by fire).

    :param policy: a TorchRL policy, as :func:`score_policy` takes it
    :param reference: one of :data:`~sb3_wildfire.evaluation.paired.PAIRED_HEURISTICS`
    :param n_episodes: the number of fires
    :param seed: the seed of the fires
    :param env_kwargs: the task's keywords, as :func:`score_policy` takes them
    """
    reference = check_choice("reference", reference, PAIRED_HEURISTICS)
    predictor, scenario, kwargs = _predictor(policy, env_kwargs)
    policies: dict[str, Any] = {"policy": predictor, reference: reference}
    comparison = evaluate_on_same_fires(policies, check_episodes(n_episodes), seed=seed, scenario=scenario, **kwargs)
    mean, half = comparison.difference("policy", reference)
    return {
        "reference": reference,
        "difference_mean": mean,
        "difference_ci95": half,
        "scores": comparison.scores["policy"].tolist(),
        "reference_scores": comparison.scores[reference].tolist(),
    }


def _model(model_config: Mapping[str, Any] | None, label: str) -> tuple[Any, dict[str, Any]]:
    """Return the BenchMARL model config that ``model_config`` names (``name``: ``"mlp"`` by default) and its changes.

    ``name`` is one of BenchMARL's models (its ``model_config_registry``: ``mlp``, ``cnn``, ...), whose YAML the
    other fields change; a field named ``*_class`` may be given as a dotted path (``"torch.nn.ReLU"``), as
    BenchMARL's YAMLs name classes.
    """
    from benchmarl.models import model_config_registry
    from benchmarl.models.common import parse_model_config

    fields = {"name": "mlp", **dict(model_config or {})}
    name = check_choice(f"{label}['name']", fields["name"], model_config_registry)
    return model_config_registry[name].get_from_yaml(), parse_model_config(fields)


def _configs(
    algorithm: str,
    experiment_config: Mapping[str, Any] | None,
    algorithm_config: Mapping[str, Any] | None,
    model_config: Mapping[str, Any] | None,
    critic_model_config: Mapping[str, Any] | None = None,
) -> tuple[Any, Any, Any, Any]:
    """Return BenchMARL's experiment, algorithm, model and critic model configs: its YAMLs', changed by the mappings.

    The critic's (MAPPO's, IPPO's) is the model's unless ``critic_model_config`` gives fields (:func:`_model`).
    """
    import benchmarl.algorithms
    from benchmarl.experiment import ExperimentConfig

    config = ExperimentConfig.get_from_yaml()
    algo = getattr(benchmarl.algorithms, ALGORITHMS[algorithm]).get_from_yaml()
    model, model_changes = _model(model_config, "model_config")
    critic, critic_changes = (model, {}) if not critic_model_config else _model(critic_model_config, "critic_model_config")
    for target, changes, label in (
        (config, experiment_config, "experiment_config"),
        (algo, algorithm_config, "algorithm_config"),
        (model, model_changes, "model_config"),
        (critic, critic_changes, "critic_model_config"),
    ):
        for name, value in (changes or {}).items():
            if not hasattr(target, name):
                raise ValueError(f"`{label}` names {name!r}, which {type(target).__name__} does not have")
            if target is config and name in DRIVER_FRAMES:
                raise ValueError(f"`experiment_config` may not set {name!r}: `frames` gives the frames to train")
            setattr(target, name, value)
    return config, algo, model, critic


def frames_per_iteration(algorithm: str, experiment_config: Mapping[str, Any] | None = None) -> int:
    """Return the frames BenchMARL collects in one iteration of ``algorithm``: ``frames`` must be a multiple of it.

    BenchMARL trains in whole iterations (a run of 600 frames collects one iteration of 6,000), so the frames
    trained are exactly those asked only when they are a multiple of the experiment's
    ``on_policy_collected_frames_per_batch`` (IPPO, MAPPO) or ``off_policy_collected_frames_per_batch`` (IQL,
    VDN, QMIX): 6,000 in BenchMARL's YAML.

    :param algorithm: one of :data:`ALGORITHMS` or :data:`CONFIGS` (whose experiment config holds its own: 8
        for ``iql_madqn``)
    :param experiment_config: fields of BenchMARL's ``ExperimentConfig`` to change
    """
    algorithm, mappings = _resolve(algorithm, experiment_config=experiment_config)
    config, algo, _, _ = _configs(algorithm, mappings["experiment_config"], None, None)
    return int(config.collected_frames_per_batch(algo.on_policy()))


def check_frames(frames: int, per_iteration: int, name: str = "`frames`") -> int:
    """Return ``frames`` if it is a multiple of ``per_iteration`` (:func:`frames_per_iteration`), else raise ``ValueError``.

    The message names ``name`` and the nearest frames allowed.
    """
    if frames % per_iteration:
        below, above = frames // per_iteration * per_iteration, -(-frames // per_iteration) * per_iteration
        nearest = f"{below:,} or {above:,}" if below else f"{above:,}"
        raise ValueError(
            f"{name} must be a multiple of {per_iteration:,} (BenchMARL trains in whole iterations of that many "
            f"frames), got {frames:,}: e.g. {nearest}"
        )
    return frames


def transition_bytes(env: Any) -> int:
    """Return the bytes one transition of ``env`` (a TorchRL env) takes in a replay memory.

    A transition holds the observations (each drone's, their masks and infos, the global state) twice (now and
    next), the actions, the rewards and the done flags (twice).
    """
    import torch

    def size(spec: Any) -> int:
        return sum(leaf.shape.numel() * torch.empty((), dtype=leaf.dtype).element_size() for _, leaf in spec.items(True, True))

    observed = size(env.full_observation_spec_unbatched) + size(env.full_done_spec_unbatched)
    return 2 * observed + size(env.full_reward_spec_unbatched) + size(env.full_action_spec_unbatched)


def memory_size(configured: int, frames: int, transition: int) -> int:
    """Return the off-policy replay memory of a run: ``configured``, at most the run's ``frames`` and :data:`MEMORY_BYTES`.

    A memory beyond the run's frames is never filled, and one beyond :data:`MEMORY_BYTES` may not fit (BenchMARL
    allocates it whole).

    :param configured: BenchMARL's ``off_policy_memory_size``
    :param frames: the run's frames
    :param transition: the bytes of one transition (:func:`transition_bytes`)
    """
    return max(1, min(configured, frames, MEMORY_BYTES // transition))


def _read_record(path: Path) -> dict[str, Any]:
    """Return the record of ``path`` (a regular file: a FIFO under its name is refused, not waited on)."""
    with open_regular(path, "r") as handle:
        record = json.loads(handle.read())
    if not isinstance(record, dict):
        raise ValueError(f"{str(path)!r} is not a marl job's record (a JSON object): move it away")
    return record


#: What a record written before the settings were recorded in full ran with: BenchMARL's own configs.
_UNRECORDED: dict[str, Any] = {"experiment_config": {}, "algorithm_config": {}, "model_config": {}, "critic_model_config": {}}


def _check_same_settings(settings: dict[str, Any], record: dict[str, Any], path: Path) -> None:
    """Raise ``ValueError`` if the record of ``path`` was written for other ``settings`` than these."""
    expected = json.loads(json.dumps(settings))  # as JSON gives it back
    differ = [
        f"{key}: {record.get(key, _UNRECORDED.get(key))!r} there, {value!r} here"
        for key, value in expected.items()
        if record.get(key, _UNRECORDED.get(key)) != value
    ]
    if differ:
        raise ValueError(
            f"{str(path)!r} holds the result of another job of the same name ({'; '.join(differ)}): "
            "move it away or give another output folder"
        )


def run_marl(
    output: str | os.PathLike,
    algorithm: str = "qmix",
    seed: int = 0,
    frames: int = 3_000_000,
    episodes: int = 100,
    task_config: Mapping[str, Any] | None = None,
    experiment_config: Mapping[str, Any] | None = None,
    algorithm_config: Mapping[str, Any] | None = None,
    model_config: Mapping[str, Any] | None = None,
    eval_seed: int = FINAL_SEED,
    critic_model_config: Mapping[str, Any] | None = None,
    paired: str | None = "coordinated",
) -> dict[str, Any]:
    """Train BenchMARL's ``algorithm`` for ``frames`` frames with ``seed``, score it, and return (and write) its record.

    A job whose JSON (:func:`job_path`) exists is read, not run, if it was written for the same settings (every
    argument but ``output`` and ``paired``, and the task's whole config); for other settings it raises ``ValueError``, and a
    job another process runs (its ``.lock`` held) raises
    :class:`~sb3_wildfire.common.files.FolderInUseError`. BenchMARL's defaults (its YAML configs) hold except
    where the mappings given change them, and but for the replay memory of the off-policy algorithms
    (:func:`memory_size`: at most ``frames`` transitions, all the run collects, and at most
    :data:`MEMORY_BYTES`, since BenchMARL allocates its whole memory at once; a larger
    ``off_policy_memory_size`` given in ``experiment_config`` is refused); BenchMARL's folder goes under
    ``OUTPUT/marl`` and it logs nothing else (no loggers, no evaluation of its own, no checkpoints, no videos).

    A shipped configuration (:data:`CONFIGS`) gives its algorithm and its mappings, which those given here
    change key by key; the record holds the mappings merged.

    :param output: the results folder
    :param algorithm: one of :data:`ALGORITHMS` (BenchMARL's defaults) or :data:`CONFIGS` (a shipped
        configuration of one of them)
    :param seed: the training seed
    :param frames: the frames to train for (BenchMARL's ``max_n_frames``), a multiple of
        :func:`frames_per_iteration` (6,000 by default)
    :param episodes: the fires scoring the trained policy
    :param task_config: the task's keywords, over the shipped YAML's
    :param experiment_config: fields of BenchMARL's ``ExperimentConfig`` to change (not ``max_n_frames`` or
        ``max_n_iters``: ``frames`` sets them)
    :param algorithm_config: fields of the algorithm's config to change
    :param model_config: fields of the actor's (and the critic's) model config to change: BenchMARL's
        ``MlpConfig`` unless ``name`` names another of its models (``"cnn"``: its ``CnnConfig``)
    :param eval_seed: the seed of the scoring fires (:func:`score_policy`; by default the experiments' final
        evaluation's, the fires the SB3 MADQN's final evaluation plays)
    :param critic_model_config: the critic's model config, if not the actor's (the same fields as
        ``model_config``): MAPPO's critic reads the global state, so ``{"name": "cnn", ...}`` with the task's
        ``state_format="grid"`` and ``channels_last`` gives it convolutions over the grid
    :param paired: a heuristic to play the trained policy against on the same fires (:func:`paired_with`; the
        record's ``paired``), or ``None``. A measurement, not a setting: a record without it is read as well
    """
    choice = check_choice("algorithm", algorithm, (*ALGORITHMS, *CONFIGS))
    algorithm, mappings = _resolve(
        choice,
        task_config=task_config,
        experiment_config=experiment_config,
        algorithm_config=algorithm_config,
        model_config=model_config,
        critic_model_config=critic_model_config,
    )
    task_config, experiment_config = mappings["task_config"], mappings["experiment_config"]
    algorithm_config, model_config = mappings["algorithm_config"], mappings["model_config"]
    critic_model_config = mappings["critic_model_config"]
    seed = int(check_seed("seed", seed, optional=False))  # type: ignore[arg-type]
    frames = check_int("frames", frames, 1)
    episodes = check_episodes(episodes)
    eval_seed = int(check_seed("eval_seed", eval_seed, optional=False))  # type: ignore[arg-type]
    if paired is not None:
        check_choice("paired", paired, PAIRED_HEURISTICS)
    from benchmarl.experiment import Experiment

    from sb3_wildfire.envs.benchmarl_task import WildfireTask

    wildfire: Any = WildfireTask.WILDFIRE  # an enum member, whose value BenchMARL's Task sets at class creation
    task = wildfire.get_task({**wildfire.get_from_yaml().config, **dict(task_config or {})})
    cnns = [label for label, fields in (("model_config", model_config), ("critic_model_config", critic_model_config))
            if (fields or {}).get("name") == "cnn"]  # fmt: skip
    if cnns and not task.config.get("channels_last", False):
        raise ValueError(
            f"BenchMARL's Cnn ({' and '.join(f'`{label}`' for label in cnns)}) reads images as (H, W, planes), the "
            "env's are (planes, H, W): set `task_config['channels_last']` to true"
        )
    config, algo, model, critic = _configs(algorithm, experiment_config, algorithm_config, model_config, critic_model_config)
    check_frames(frames, int(config.collected_frames_per_batch(algo.on_policy())))
    from torchrl.envs import Compose, TransformedEnv

    env = task.get_env_fun(1, False, seed, "cpu")()
    transition = transition_bytes(TransformedEnv(env, Compose(*task.get_env_transforms(env))))  # what the memory holds
    env.close()
    memory = memory_size(config.off_policy_memory_size, frames, transition)
    if "off_policy_memory_size" in (experiment_config or {}):
        memory = check_int("experiment_config['off_policy_memory_size']", config.off_policy_memory_size, 1)
        if memory * transition > MEMORY_BYTES:
            raise ValueError(
                f"`experiment_config['off_policy_memory_size']` must be <= {MEMORY_BYTES // transition:,} here "
                f"({transition:,} bytes a transition, at most {MEMORY_BYTES:,} bytes), got {memory:,}"
            )
    settings = {
        "algorithm": choice,
        "seed": seed,
        "frames": frames,
        "task_config": dict(task.config),
        "eval_seed": eval_seed,
        "episodes": episodes,
        "experiment_config": dict(experiment_config or {}),
        "algorithm_config": dict(algorithm_config or {}),
        "model_config": dict(model_config or {}),
        "critic_model_config": dict(critic_model_config or {}),
    }
    path = job_path(output, choice, seed, frames, task.config.get("scenario"))
    if os.path.lexists(path):
        record = _read_record(path)
        _check_same_settings(settings, record, path)
        return record
    path.parent.mkdir(parents=True, exist_ok=True)
    with held_lock(path.parent / f"{path.stem}.lock", f"marl job {path.stem!r}"):
        if os.path.lexists(path):  # finished by another process between the look and the lock
            record = _read_record(path)
            _check_same_settings(settings, record, path)
            return record
        remove_temporaries(path.parent, stem=path.stem)
        folder = path.parent / path.stem
        folder.mkdir(parents=True, exist_ok=True)
        driver = {
            "loggers": [],
            "save_folder": str(folder),
            "max_n_frames": frames,
            "max_n_iters": None,
            "evaluation": False,
            "render": False,
            "create_json": False,
            "checkpoint_at_end": False,
            "checkpoint_interval": 0,
            "off_policy_memory_size": memory,
        }
        for name, value in {**driver, **dict(experiment_config or {})}.items():
            setattr(config, name, value)
        config.off_policy_memory_size = memory
        experiment = Experiment(
            task=task, algorithm_config=algo, model_config=model, critic_model_config=critic, seed=seed, config=config
        )
        start = time.perf_counter()
        experiment.run()
        seconds = time.perf_counter() - start
        scores = score_policy(experiment.policy, episodes, eval_seed, **task.config)
        compared: dict[str, Any] = {}
        if paired is not None:
            compared["paired"] = paired_with(experiment.policy, paired, episodes, eval_seed, **task.config)
        record = {
            **settings,
            "frames_trained": int(experiment.total_frames),
            "train_seconds": round(seconds, 3),
            "off_policy_memory_size": memory,
            "scores": scores.tolist(),
            "score_mean": float(scores.mean()),
            "score_std": float(scores.std()),
            **compared,
        }
        write_json(path, record)
    return record


#: The fields of a job's record that the table and the figure read (:func:`~sb3_wildfire.experiments.results.check_fields`).
RECORD_FIELDS: dict[str, Any] = {
    "algorithm": "str",
    "seed": "int",
    "frames": "int",
    "task_config": {"scenario?": "str?"},
    "episodes": "int",
    "score_mean": "number",
    "train_seconds?": "number?",
    "paired?": {"reference": "str", "difference_mean": "number", "difference_ci95": "number"},
}


def _check_record(record: Any) -> None:
    check_fields(record, RECORD_FIELDS)
    check_choice("algorithm", record["algorithm"], (*ALGORITHMS, *CONFIGS))


def load_marl(output: str | os.PathLike) -> list[dict[str, Any]]:
    """Return the finished jobs' records under ``OUTPUT/marl``, in file-name order (none: an empty list).

    A file that does not hold a job's record (:data:`RECORD_FIELDS`) is skipped with a warning naming it.
    """
    return [record for _, record in load_checked(sorted((Path(output) / "marl").glob("*.json")), _check_record)]


def _reference_rows(output: str | os.PathLike) -> dict[tuple[str | None, str], list[dict[str, Any]]]:
    """Return the ``algorithms`` sweep's tuned MADQN and heuristics finished under ``output``, by (scenario, label)."""
    labels = {
        "dqn_tuned": "MADQN (SB3 DQN, tuned)",
        "baseline_oracle": "full-map oracle",
        "baseline_coordinated": "coordinated heuristic",
    }
    rows: dict[tuple[str | None, str], list[dict[str, Any]]] = {}
    for result in load_results("algorithms", output):
        config = result["job"]["config"]
        scenario = COMPARISON_SCENARIO if config.startswith(f"{COMPARISON_SCENARIO}-") else None
        label = labels.get(config.removeprefix(f"{COMPARISON_SCENARIO}-"))
        if label is not None:
            rows.setdefault((scenario, label), []).append(result)
    return rows


def _row(
    scenario: str | None, label: str, records: list[dict[str, Any]], frames: int | None, reference: bool
) -> dict[str, Any]:

    scores = [float(record["score_mean"]) for record in records]
    mean, half = mean_ci(np.array(scores))
    seconds = [record["train_seconds"] for record in records if record.get("train_seconds")]
    compared = [record["paired"] for record in records if isinstance(record.get("paired"), dict)]
    paired: dict[str, Any] = {"paired_reference": None, "paired_mean": None, "paired_ci95": None}
    if compared and len(compared) == len(records) and len({one["reference"] for one in compared}) == 1:
        differences = np.array([float(one["difference_mean"]) for one in compared])
        paired_mean, paired_half = mean_ci(differences)
        if len(differences) == 1:  # one seed: the interval over its fires
            paired_half = float(compared[0]["difference_ci95"])
        paired = {"paired_reference": compared[0]["reference"], "paired_mean": paired_mean, "paired_ci95": paired_half}
    return {
        "scenario": scenario,
        "label": label,
        "reference": reference,
        "frames": frames,
        "seeds": len(records),
        "episodes": records[0]["episodes"],
        "score_mean": mean,
        "score_ci95": half,
        "per_seed": scores,
        "train_seconds": float(np.mean(seconds)) if seconds else None,
        **paired,
    }


def marl_summary(output: str | os.PathLike) -> list[dict[str, Any]]:
    """Return one row per scenario and algorithm of the finished jobs under ``OUTPUT/marl``, then the references.

    Each row: ``scenario`` (``None``: calm air), ``label``, ``reference`` (``True`` for the ``algorithms``
    sweep's rows), ``frames`` (``None`` for a heuristic), ``seeds``,
    ``episodes`` (fires per model), ``score_mean`` and ``score_ci95`` over seeds (Student t, 0 with one seed),
    ``per_seed``, ``train_seconds`` (mean; ``None`` for a heuristic) and, when every seed's record holds its
    paired comparison with one heuristic (:func:`paired_with`), ``paired_reference``, ``paired_mean`` (the mean
    over seeds of each seed's mean paired difference) and ``paired_ci95`` (Student t over seeds; with one seed,
    over its fires), else ``None``. The references are the ``algorithms``
    sweep's tuned MADQN, full-map oracle and coordinated heuristic found under ``output``: their final
    evaluations play the same fires (:data:`FINAL_SEED`'s).
    """
    groups: dict[tuple[str | None, str, int], list[dict[str, Any]]] = {}
    for record in load_marl(output):
        groups.setdefault((record["task_config"].get("scenario"), record["algorithm"], record["frames"]), []).append(record)
    order = [*ALGORITHMS, *CONFIGS]
    labels = {**{name: name.upper() for name in ALGORITHMS}, **{name: shipped_config(name)["label"] for name in CONFIGS}}
    rows = []
    for (scenario, algorithm, frames), records in sorted(
        groups.items(), key=lambda item: (item[0][0] or "", order.index(item[0][1]), item[0][2])
    ):
        rows.append(_row(scenario, labels[algorithm], sorted(records, key=lambda record: record["seed"]), frames, False))
    for (scenario, label), results in sorted(_reference_rows(output).items(), key=lambda item: (item[0][0] or "", item[0][1])):
        job = results[0]["job"]
        n_drones = job["env_kwargs"].get("n_drones", WildfireConfig().n_drones)
        trained = None if job["algo"] == "baseline" else job["timesteps"] // n_drones
        rows.append(_row(scenario, label, sorted(results, key=lambda result: result["job"]["seed"]), trained, True))
    return rows


def marl_table(output: str | os.PathLike) -> str:
    """Return :func:`marl_summary` as a Markdown table."""
    lines = [
        "| weather | algorithm | frames | seeds | fires | score (mean ± 95% CI over seeds) | per seed | train s (mean) "
        "| paired difference on the same fires (95% CI over seeds; one seed: over its fires) |",
        "|---|---|---:|---:|---:|---:|---|---:|---:|",
    ]
    for row in marl_summary(output):
        frames = "" if row["frames"] is None else f"{row['frames']:,}"
        interval = f" ± {row['score_ci95']:.3f}" if row["seeds"] > 1 else ""
        seconds = "" if row["train_seconds"] is None else f"{row['train_seconds']:.0f}"
        per_seed = ", ".join(f"{score:.3f}" for score in row["per_seed"])
        cells = [row["scenario"] or "calm", row["label"], frames, str(row["seeds"]), str(row["episodes"])]
        paired = ""
        if row.get("paired_reference") is not None:
            paired = f"{row['paired_mean']:+.4f} ± {row['paired_ci95']:.4f} ({row['paired_reference']})"
        lines.append("| " + " | ".join([*cells, f"{row['score_mean']:.3f}{interval}", per_seed, seconds, paired]) + " |")
    return "\n".join(lines)
