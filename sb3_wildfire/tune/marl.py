"""The search of BenchMARL's algorithms on the wildfire: one space per family, the study's trials, the tuned YAML.

A trial trains one of :data:`~sb3_wildfire.experiments.marl.ALGORITHMS` with a point of its space
(:data:`MARL_SEARCH_SPACES`) over its family's base (:func:`base_config`), through
:func:`~sb3_wildfire.experiments.marl.run_marl`, and is scored as the SB3 trials are: the mean score of the
evaluation fires (:data:`~sb3_wildfire.evaluation.EVAL_SEED`). The guide "Tuning and sweeps" says how to run one.
"""

from __future__ import annotations

import dataclasses
import json
import os
import socket
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_wildfire.algos.space import Choice, Uniform
from sb3_wildfire.common.validation import check_choice, check_int, check_seed, check_threads
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.scenarios import scenario_kwargs
from sb3_wildfire.evaluation import EVAL_SEED, mean_ci
from sb3_wildfire.experiments.marl import ALGORITHMS, CONFIG_FOLDER, CONFIG_SECTIONS, run_marl, shipped_config
from sb3_wildfire.tune.study import open_study

if TYPE_CHECKING:
    import optuna

__all__ = [
    "MARL_SEARCH_SPACES",
    "MARL_START",
    "base_config",
    "check_marl_study",
    "marl_config",
    "marl_frames",
    "marl_objective",
    "run_marl_worker",
    "start_point",
    "write_marl_config",
]

#: The networks a search chooses among, by name: the hidden layers of the actor (and critic, and Q-network).
NETWORKS = {"128-128": [128, 128], "256-256": [256, 256], "512-256": [512, 256], "256-256-256": [256, 256, 256]}
_COMMON: dict[str, Uniform | Choice] = {
    "gamma": Choice((0.8, 0.9, 0.95, 0.99)),
    "network": Choice(tuple(NETWORKS)),
    "observation_scale": Choice(("grid", None)),
}
_OFF_POLICY: dict[str, Uniform | Choice] = {
    "lr": Uniform(1e-5, 1e-3, log=True),
    **_COMMON,
    "batch_size": Choice((32, 64, 102, 128, 256)),
    "frames_per_batch": Choice((8, 40, 200, 1000)),
    "updates_per_frame": Choice((0.0625, 0.125, 0.25)),
    "target_update": Choice((100, 250, 500, 1000)),
    "exploration_eps_end": Choice((0.01, 0.05, 0.1)),
    "exploration_fraction": Choice((0.25, 0.5, 1.0)),
}
_ON_POLICY: dict[str, Uniform | Choice] = {
    "lr": Uniform(1e-5, 3e-3, log=True),
    **_COMMON,
    "frames_per_batch": Choice((1000, 2000, 4000)),
    "minibatch_size": Choice((100, 200, 400, 1000)),
    "epochs": Choice((5, 10, 20, 45)),
    "clip_epsilon": Choice((0.1, 0.2, 0.3)),
    "entropy_coef": Uniform(1e-4, 0.05, log=True),
    "lmbda": Choice((0.8, 0.9, 0.95, 0.98, 1.0)),
}
#: The search space of each of BenchMARL's algorithms (``sb3-wildfire tune --marl``), one per family:
#: ``{algorithm: {dimension: range}}``, in the order a trial draws. Off-policy (IQL, VDN, QMIX): the learning
#: rate, the discount, the batch (frames of all the drones), the frames collected per iteration
#: (``frames_per_batch``, from 8 forests), the optimizer steps per frame collected (``updates_per_frame``: at
#: least one an iteration), the hard target copy's interval (optimizer steps), the final exploration rate and
#: the share of the run over which epsilon decays from 1 (``exploration_fraction``), the network and the
#: observation scaling (the task's ``observation_scale``: ``"grid"`` or none). On-policy (IPPO, MAPPO): the
#: learning rate, the discount, the frames per iteration, the minibatch (frames), the epochs over each
#: iteration's frames (BenchMARL's ``on_policy_n_minibatch_iters``), PPO's clip, entropy coefficient and GAE's
#: lambda, the network and the scaling. :func:`marl_config` turns a point into BenchMARL's fields.
MARL_SEARCH_SPACES: dict[str, dict[str, Uniform | Choice]] = {
    "iql": _OFF_POLICY,
    "vdn": _OFF_POLICY,
    "qmix": _OFF_POLICY,
    "ippo": _ON_POLICY,
    "mappo": _ON_POLICY,
}
#: The shipped configuration whose settings an off-policy search keeps where it samples nothing, and whose
#: point of the space is its first trial (:func:`start_point`): IQL configured as the tuned SB3 MADQN.
MARL_START = "iql_madqn"


def _off_policy(algorithm: str) -> bool:
    return MARL_SEARCH_SPACES[check_choice("algorithm", algorithm, MARL_SEARCH_SPACES)] is _OFF_POLICY


def base_config(algorithm: str) -> dict[str, dict[str, Any]]:
    """Return the mappings a trial of ``algorithm`` starts from, before its point is merged over them.

    Off-policy, those of :data:`MARL_START` (ReLU, one network for the drones, Adam's eps of 1e-8, gradients
    clipped at 10, smooth L1 loss, no action mask, epsilon from 1, 8 forests, 20 random frames first); on-policy,
    BenchMARL's own YAMLs (nothing changed).

    :param algorithm: one of :data:`MARL_SEARCH_SPACES`
    """
    if not _off_policy(algorithm):
        return {section: {} for section in CONFIG_SECTIONS}
    shipped = shipped_config(MARL_START)
    return {section: dict(shipped[section]) for section in CONFIG_SECTIONS}


def marl_config(algorithm: str, point: dict[str, Any], frames: int) -> dict[str, dict[str, Any]]:
    """Return the mappings of :func:`~sb3_wildfire.experiments.marl.run_marl` that ``point`` trains with for ``frames``.

    The point's fields over :func:`base_config`, by section.

    :param algorithm: one of :data:`MARL_SEARCH_SPACES`
    :param point: ``{dimension: value}`` of its space
    :param frames: the run's frames (the exploration's decay is a share of them)
    """
    config = base_config(algorithm)
    task, experiment = config["task_config"], config["experiment_config"]
    algo, model = config["algorithm_config"], config["model_config"]
    task["observation_scale"] = point["observation_scale"]
    model["num_cells"] = list(NETWORKS[point["network"]])
    experiment.update(lr=float(point["lr"]), gamma=float(point["gamma"]))
    if _off_policy(algorithm):
        per_batch = int(point["frames_per_batch"])
        experiment.update(
            off_policy_collected_frames_per_batch=per_batch,
            off_policy_n_optimizer_steps=max(1, round(per_batch * point["updates_per_frame"])),
            off_policy_train_batch_size=int(point["batch_size"]),
            soft_target_update=False,
            hard_target_update_frequency=int(point["target_update"]),
            exploration_eps_end=float(point["exploration_eps_end"]),
            exploration_anneal_frames=max(1, round(frames * point["exploration_fraction"])),
        )
    else:
        experiment.update(
            on_policy_collected_frames_per_batch=int(point["frames_per_batch"]),
            on_policy_minibatch_size=int(point["minibatch_size"]),
            on_policy_n_minibatch_iters=int(point["epochs"]),
        )
        algo.update(
            clip_epsilon=float(point["clip_epsilon"]), entropy_coef=float(point["entropy_coef"]), lmbda=float(point["lmbda"])
        )
    return config


def start_point(algorithm: str) -> dict[str, Any] | None:
    """Return the point of ``algorithm``'s space that is :data:`MARL_START`'s settings (off-policy), else ``None``.

    :data:`MARL_START`'s run decays epsilon over all its frames, so its ``exploration_fraction`` is 1.

    :param algorithm: one of :data:`MARL_SEARCH_SPACES`
    """
    if not _off_policy(algorithm):
        return None
    shipped = shipped_config(MARL_START)
    experiment = shipped["experiment_config"]
    per_batch = experiment["off_policy_collected_frames_per_batch"]
    point = {
        "lr": experiment["lr"],
        "gamma": experiment["gamma"],
        "network": next(name for name, cells in NETWORKS.items() if cells == shipped["model_config"]["num_cells"]),
        "observation_scale": shipped["task_config"]["observation_scale"],
        "batch_size": experiment["off_policy_train_batch_size"],
        "frames_per_batch": per_batch,
        "updates_per_frame": experiment["off_policy_n_optimizer_steps"] / per_batch,
        "target_update": experiment["hard_target_update_frequency"],
        "exploration_eps_end": experiment["exploration_eps_end"],
        "exploration_fraction": 1.0,
    }
    space = MARL_SEARCH_SPACES[algorithm]
    outside = sorted(name for name, value in point.items() if value not in space[name])
    if outside:
        raise ValueError(f"{MARL_START!r} is outside the search space of {algorithm!r}: {outside}")
    return point


def marl_frames(timesteps: int, task_config: dict[str, Any] | None = None) -> int:
    """Return the frames of ``timesteps`` drone-steps: one frame is one step of a forest, of all its drones.

    :param timesteps: drone-steps, SB3's timesteps (the SB3 searches' budget), a multiple of the drones
    :param task_config: the task's keywords over the shipped YAML's (its ``n_drones``: 5)
    """
    import yaml  # BenchMARL's dependency, as the task's

    shipped = yaml.safe_load((CONFIG_FOLDER / "task" / "wildfire" / "wildfire.yaml").read_text()) or {}
    config = {**shipped, **dict(task_config or {})}
    fields = {field.name for field in dataclasses.fields(WildfireConfig)}
    model = {key: value for key, value in config.items() if key in fields}
    n_drones = WildfireConfig(**scenario_kwargs(config.get("scenario"), model)).n_drones
    check_int("timesteps", timesteps, n_drones)
    if timesteps % n_drones:
        raise ValueError(
            f"`timesteps` must be a multiple of the {n_drones} drones (a frame is all their steps), got {timesteps}"
        )
    return timesteps // n_drones


def marl_objective(
    trial: optuna.Trial, algorithm: str, *, frames: int, eval_episodes: int, task_config: dict[str, Any] | None = None
) -> float:
    """Train ``algorithm`` with the trial's point for ``frames`` frames, then return its mean score on ``eval_episodes`` fires.

    The fires are those of :data:`~sb3_wildfire.evaluation.EVAL_SEED`, which the SB3 trials play; the policy
    acts greedily. The run's mappings (:func:`marl_config`, ``task_config`` under the point's) are kept in the
    trial's ``config`` user attribute (:func:`write_marl_config`); its BenchMARL folder is removed.
    """
    point = {name: dimension.suggest(trial, name) for name, dimension in MARL_SEARCH_SPACES[algorithm].items()}
    config = marl_config(algorithm, point, frames)
    config["task_config"] = {**dict(task_config or {}), **config["task_config"]}
    trial.set_user_attr("config", json.loads(json.dumps(config)))
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="sb3-wildfire-marl-trial-") as output:
        record = run_marl(
            output,
            algorithm,
            seed=trial.number,
            frames=frames,
            episodes=eval_episodes,
            eval_seed=EVAL_SEED,
            paired=None,
            **config,
        )
    scores = np.asarray(record["scores"], dtype=float)
    trial.set_user_attr("score_ci95", float(mean_ci(scores)[1]))
    trial.set_user_attr("train_seconds", record["train_seconds"])
    trial.set_user_attr("wall_clock_s", time.perf_counter() - started)
    trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
    trial.set_user_attr("frames", record["frames_trained"])
    return float(scores.mean())


def check_marl_study(study: optuna.Study, algorithm: str, frames: int) -> None:
    """Record the study's algorithm and frames on a new study (its first trial :func:`start_point`), or check them.

    A study of another algorithm, another budget or the SB3 searches raises ``ValueError`` naming both.
    """
    attrs = study.user_attrs
    space = {"algo": f"benchmarl-{algorithm}", "frames": int(frames)}
    if "algo" not in attrs and not study.trials:
        study.set_user_attr("preset", "benchmarl")
        study.set_user_attr("guided", False)
        for name, value in space.items():
            study.set_user_attr(name, value)
        point = start_point(algorithm)
        if point is not None:
            study.enqueue_trial(point, user_attrs={"start": MARL_START})
        return
    recorded = {"algo": attrs.get("algo", "dqn"), "frames": attrs.get("frames")}
    if recorded != space:
        raise ValueError(
            f"study {study.study_name!r} searches {recorded['algo']} for {recorded['frames']} frames, this worker "
            f"{space['algo']} for {frames}: pass the study's --marl and --timesteps, or give a new study its own --study-name"
        )


def run_marl_worker(
    storage: optuna.storages.BaseStorage | None,
    study_name: str,
    n_trials: int,
    algorithm: str,
    *,
    timesteps: int = 100_000,
    eval_episodes: int = 100,
    task_config: dict[str, Any] | None = None,
    seed: int | None = None,
    threads: int = 1,
) -> optuna.Study:
    """Run ``n_trials`` trials of the study of ``algorithm`` as one worker; other workers may run beside it.

    :param storage: where the study lives (:func:`~sb3_wildfire.tune.make_storage`)
    :param study_name: the study every worker joins
    :param n_trials: the trials this worker runs
    :param algorithm: one of :data:`MARL_SEARCH_SPACES`
    :param timesteps: drone-steps of each trial (:func:`marl_frames`: 100,000 are 20,000 frames of 5 drones), a
        multiple of every frames per iteration of the space
    :param eval_episodes: the evaluation fires scoring each trial
    :param task_config: the task's keywords over the shipped YAML's
    :param seed: the sampler's seed (:func:`~sb3_wildfire.tune.open_study`)
    :param threads: torch threads
    """
    check_choice("algorithm", algorithm, MARL_SEARCH_SPACES)
    check_int("n_trials", n_trials, 0)
    check_int("eval_episodes", eval_episodes, 1)
    check_threads("threads", threads)
    check_seed("seed", seed)
    frames = marl_frames(timesteps, task_config)
    dimension = MARL_SEARCH_SPACES[algorithm]["frames_per_batch"]
    per_batch = list(dimension.values) if isinstance(dimension, Choice) else []  # both families choose among them
    if any(frames % value for value in per_batch):
        raise ValueError(
            f"`timesteps` must give frames that are a multiple of every frames per iteration {per_batch} of "
            f"{algorithm!r}'s space (BenchMARL trains in whole iterations), got {frames:,} frames"
        )
    import torch

    torch.set_num_threads(threads)
    study = open_study(storage, study_name, seed=seed)
    check_marl_study(study, algorithm, frames)
    study.optimize(
        lambda trial: marl_objective(trial, algorithm, frames=frames, eval_episodes=eval_episodes, task_config=task_config),
        n_trials=n_trials,
    )
    return study


def write_marl_config(study: optuna.Study, path: str | os.PathLike, label: str | None = None) -> Path:
    """Write the best trial of a BenchMARL study as a configuration YAML that ``experiment marl`` runs.

    Put in ``sb3_wildfire/data/benchmarl`` (:data:`~sb3_wildfire.experiments.marl.CONFIG_FOLDER`), its name
    without ``.yaml`` is an ``--algorithm`` of ``sb3-wildfire experiment marl``.

    :param study: a study of :func:`run_marl_worker`
    :param path: the YAML to write
    :param label: the name of its row in the tables (default: ``"VDN tuned"`` for a VDN study)
    """
    import yaml

    algorithm = str(study.user_attrs.get("algo", "")).removeprefix("benchmarl-")
    check_choice("the study's algorithm", algorithm, ALGORITHMS)
    best = study.best_trial
    ci = best.user_attrs.get("score_ci95", float("nan"))
    frames = study.user_attrs["frames"]
    header = (
        f"# BenchMARL's {algorithm.upper()} with the best trial (#{best.number}) of the study {study.study_name!r}: "
        f"score {best.value:.3f} +/- {ci:.3f}\n"
        f"# on {best.user_attrs.get('frames', frames):,} frames, scored on the evaluation fires; point searched: "
        f"{json.dumps(best.params, sort_keys=True)}\n"
        "# Each block changes BenchMARL's own YAML of its config; `sb3-wildfire tune --marl` wrote it.\n"
    )
    body = {"algorithm": algorithm, "label": label or f"{algorithm.upper()} tuned", **best.user_attrs["config"]}
    path = Path(path)
    path.write_text(header + yaml.safe_dump(body, sort_keys=False))
    return path
