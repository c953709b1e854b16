"""rl-zoo3 glue: the parameter-sharing ``vec_env_wrapper``, MADQN hyperparameter samplers, and rl-zoo3's scripts.

``python -m rl_zoo3.train --algo dqn --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo
--conf-file zoo_configs/dqn.yml`` trains the shared MADQN with our tuned preset (``zoo_configs/paper/``
holds the paper's settings): the YAML's ``vec_env_wrapper`` is :func:`parameter_sharing`, which replaces
rl-zoo3's vector env of ``n_envs`` joint-control forests by a :class:`ParameterSharingVecEnv` of
``n_envs`` forests, one slot per drone.

What rl-zoo3's numbers then mean:

- ``n_envs`` (YAML) is the number of forests; the model sees ``n_envs * n_drones`` slots.
- ``n_timesteps`` (YAML) and ``-n`` count SB3 timesteps: one per drone per step.
- ``--eval-freq`` and ``--save-freq`` are divided by ``n_envs`` by rl-zoo3 and counted in vector steps,
  so they count *forest-steps*: ``--eval-freq 10000`` evaluates every 10,000 / ``n_envs`` vector steps,
  that is every 10,000 * ``n_drones`` timesteps.
- ``--eval-episodes K`` counts drones' episodes (SB3's ``evaluate_policy``); with rl-zoo3's single
  evaluation forest that is ``K / n_drones`` fires, so use a multiple of ``n_drones``. The reported reward
  is a drone's return (``--optimize``'s is the score of ``ceil(K / n_drones)`` fires). For the score over
  whole fires use ``sb3-wildfire evaluate`` on the saved model.
- The monitor files (``0.monitor.csv``, ...) hold one row per fire of each training forest: the team's
  return, the fire's length and, with the YAML's ``monitor_kwargs``, its score and burned fraction.

rl-zoo3's other scripts, on a run's folder:

- ``python -m rl_zoo3.enjoy --algo dqn --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo -f
  logs`` plays the model on one forest (``--n-envs`` forests), printing each forest as text unless
  ``--no-render``; its "Episode Reward" is drone 0's return (rl-zoo3 reads the first slot).
- ``record_video`` and ``push_to_hub`` have no ``--gym-packages`` option, so run them through this
  module, which registers the env (and ``guided-dqn``) and then runs rl-zoo3's own script (``enjoy`` too:
  ``python -m sb3_wildfire.zoo enjoy ...``). rl-zoo3 reads a run folder's ``config.yml`` and ``args.yml``
  with ``yaml.UnsafeLoader`` and its model with ``DQN.load``, which run code a crafted folder holds; this
  module runs these three scripts with a loader of plain data and with
  :func:`~sb3_wildfire.model_files.load_model`'s checks instead, and refuses a folder that fails them in one line:
  ``python -m sb3_wildfire.zoo record_video --algo dqn --env sb3_wildfire/Wildfire-v0 -f logs -n 500``
  writes ``logs/dqn/<run>/videos/*.mp4`` (the ``zoo`` extra installs moviepy); ``python -m
  sb3_wildfire.zoo push_to_hub ... -orga ORG`` evaluates, records, writes rl-zoo3's model card and uploads.

Every algorithm of :data:`~sb3_wildfire.algos.ALGORITHMS` that trains on the parameter-sharing env is in
rl-zoo3 once this module is imported, under rl-zoo3's name (:data:`ZOO_NAMES`: ``ppo_lstm`` for ``ppo-lstm``,
``ppo_mask`` for ``ppo-mask``), each with its YAML in ``zoo_configs/`` holding its tuned preset. ``ars`` becomes
:class:`sb3_wildfire.ars.ARS`, which counts one timestep per slot-step. ``guided-dqn``, ``guided-qrdqn`` and
``ppo_mask`` are not rl-zoo3's, and its command reads its ``--algo`` choices before it imports
``--gym-packages``, so run them through this module, which registers first::

    python -m sb3_wildfire.zoo train --algo ppo_mask --env sb3_wildfire/Wildfire-v0 \
        --gym-packages sb3_wildfire.zoo --conf-file zoo_configs/ppo_mask.yml

Importing this module also changes, for the whole process:

- ``--optimize`` samples each algorithm's hyperparameters with the registry's sampler
  (:func:`sb3_wildfire.hyperparams.sample_tuned_madqn_params` for DQN and QR-DQN,
  :func:`~sb3_wildfire.hyperparams.sample_ppo_params`, ...) instead of rl-zoo3's, which replace ``net_arch``:
  the samplers get the slots (rl-zoo3's ``n_envs`` times the YAML's ``n_drones``) and their ``policy_kwargs``
  are merged over the YAML's, so the observation scaling stays;
- ``--optimize`` maximises the mean **score** of whole fires (:class:`TrialScoreCallback`), not a drone's return;
- rl-zoo3's evaluations during training (``--eval-freq``) hand MaskablePPO the env's action masks.

The paper's own search is ``sb3-wildfire tune --preset paper``.
"""

from __future__ import annotations

import functools
import math
import os
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.monitor import Monitor, ResultsWriter
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from sb3_wildfire.envs.simulator import FINAL_INFO_KEYS, REWARD_INFO_KEYS
from sb3_wildfire.envs.vec_env import WildfireVecEnv
from sb3_wildfire.hyperparams import merge_hyperparams

__all__ = [
    "SCRIPTS",
    "ZOO_NAMES",
    "ParameterSharingVecEnv",
    "TeamDones",
    "TrialScoreCallback",
    "config_file",
    "main",
    "parameter_sharing",
    "zoo_name",
]

#: The keys of a fire's last info that a monitor file may add as columns (``Monitor``'s ``info_keywords``),
#: with the built-in reward components' (an env's registered components add theirs).
LAST_INFO_KEYS = (*FINAL_INFO_KEYS, *REWARD_INFO_KEYS)


class TeamDones(np.ndarray):
    """The dones of one vector step, whose truth value is the team's when every slot agrees.

    The drones of a forest end their episode together (the fire ends for all of them), so with one forest
    every slot's done is the same, and ``if dones:`` asks whether the fire ended: rl-zoo3's ``enjoy`` asks
    exactly that of its single test env. Where the slots disagree (several forests, one finished), the
    truth value is ambiguous and raises NumPy's ``ValueError``, as for any array. Everything else is a
    plain boolean array.
    """

    def __bool__(self) -> bool:
        if self.size and bool(np.all(self.view(np.ndarray) == self.flat[0])):
            return bool(self.flat[0])
        return bool(self.view(np.ndarray))  # NumPy's own error for an ambiguous array

    def __reduce_ex__(self, protocol: Any) -> Any:
        """Pickle as a plain array: a model that kept its last dones (PPO, A2C) names no class of ours."""
        return self.view(np.ndarray).__reduce_ex__(protocol)


class ParameterSharingVecEnv(WildfireVecEnv):
    """The :class:`WildfireVecEnv` rl-zoo3 gets from :func:`parameter_sharing`, with what its scripts read.

    - ``dones`` are :class:`TeamDones`, so rl-zoo3's ``enjoy`` can ask ``if done`` of one forest's slots.
    - ``render_mode="human"`` (rl-zoo3's ``enjoy`` without ``--no-render``) prints each forest as text, as
      :class:`~sb3_wildfire.envs.gymnasium_env.WildfireJointEnv` does; ``"rgb_array"`` tiles the forests'
      frames (``record_video``, ``push_to_hub``).
    - ``monitor_files`` (one path or ``None`` per forest) get one row per fire, appended in SB3's
      ``Monitor`` format: the team's return ``r`` (the sum of its drones' returns, which is the joint env's
      reward), the fire's length ``l``, the seconds ``t`` since ``monitor_start``, then each of
      ``info_keywords`` read from the fire's last info (e.g. ``("score",)``; see :data:`LAST_INFO_KEYS`).
      These are the rows rl-zoo3's ``Monitor`` wrappers of the joint envs write to the same files.

    :param monitor_files: a monitor file per forest (``None`` for none), whose header is already written
    :param info_keywords: extra columns of the monitor files, read from the final info
    :param monitor_start: the ``time.time()`` the monitor files count ``t`` from (default: now)
    :param kwargs: :class:`WildfireVecEnv`'s arguments
    """

    def __init__(
        self,
        *,
        monitor_files: list[str | None] | None = None,
        info_keywords: tuple[str, ...] = (),
        monitor_start: float | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        human = render_mode == "human"
        super().__init__(render_mode=None if human else render_mode, **kwargs)
        #: the environment's keyword arguments (``kwargs`` but ``n_envs`` and ``seed``), which evaluations rebuild it from
        self.env_kwargs: dict[str, Any] = {key: value for key, value in kwargs.items() if key not in ("n_envs", "seed")}
        if human:
            self.render_mode = "human"
        files = [None] * self.n_forests if monitor_files is None else list(monitor_files)
        if len(files) != self.n_forests:
            raise ValueError(f"`monitor_files` must have one entry per forest ({self.n_forests}), got {len(files)}")
        last_keys = (*FINAL_INFO_KEYS, *self.sim.reward_info_keys)
        unknown = [key for key in info_keywords if key not in last_keys]
        if unknown:
            raise ValueError(f"`info_keywords` must be keys of a fire's last info {list(last_keys)}, got {unknown}")
        self._info_keywords = tuple(info_keywords)
        self._monitor_start = time.time() if monitor_start is None else float(monitor_start)
        self._writers = [
            None if path is None else ResultsWriter(path, extra_keys=self._info_keywords, override_existing=False)
            for path in files
        ]

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = super().step_wait()
        if any(self._writers) and dones.any():
            n_drones = self.n_drones
            for forest in np.flatnonzero(dones[::n_drones]).tolist():
                writer = self._writers[forest]
                if writer is None:
                    continue
                slots = infos[forest * n_drones : (forest + 1) * n_drones]
                row = {
                    "r": round(sum(info["episode"]["r"] for info in slots), 6),
                    "l": slots[0]["episode"]["l"],
                    "t": round(time.time() - self._monitor_start, 6),
                }
                row.update({key: slots[0][key] for key in self._info_keywords})
                writer.write_row(row)
        return observations, rewards, dones.view(TeamDones), infos

    def render(self, mode: str | None = None) -> np.ndarray | None:
        if self.render_mode == "human" and mode in (None, "human"):
            for forest in range(self.n_forests):
                print(self.sim.text(forest))
            return None
        return super().render(mode)

    def close(self) -> None:
        for writer in self._writers:
            if writer is not None:
                writer.close()
        self._writers = [None] * self.n_forests
        super().close()


def parameter_sharing(venv: VecEnv, seed: int | None = None) -> ParameterSharingVecEnv:
    """Turn rl-zoo3's vector env into the parameter-sharing one (an rl-zoo3 ``vec_env_wrapper``).

    A vector env of ``n`` :class:`WildfireJointEnv` becomes a :class:`ParameterSharingVecEnv` of ``n``
    forests with the same environment keyword arguments and render mode, one slot per drone. Where
    rl-zoo3 wrapped a joint env in a ``Monitor`` writing a file, that forest's fires are written to the
    same file (with the ``Monitor``'s ``info_keywords``).

    The joint envs are closed and not used again. The first reset uses ``seed``, or else the seed rl-zoo3
    gave the joint envs (so its evaluation env is seeded too); a model built on the env re-seeds it.
    """
    if not isinstance(venv, VecEnv):
        raise TypeError(f"`venv` must be a VecEnv, got {type(venv).__name__}")
    try:
        (env_kwargs,) = venv.get_attr("env_kwargs", [0])
    except AttributeError:
        env_kwargs = None
    if not isinstance(env_kwargs, dict):
        raise TypeError("parameter_sharing() wraps vector envs of sb3_wildfire/Wildfire-v0 (WildfireJointEnv)")
    n_forests = venv.num_envs
    if seed is None:  # rl-zoo3's make_vec_env(seed=...) left its seed for the first reset
        seed = getattr(venv, "_seeds", [None])[0]
    (render_mode,) = venv.get_attr("render_mode", [0])
    monitor_files: list[str | None] = [None] * n_forests
    info_keywords: tuple[str, ...] = ()
    monitor_start = None
    for forest, wrapped in enumerate(venv.env_is_wrapped(Monitor)):
        if wrapped:
            (writer,) = venv.get_attr("results_writer", [forest])
            if writer is not None:
                monitor_files[forest] = writer.file_handler.name
                (keywords,) = venv.get_attr("info_keywords", [forest])
                (monitor_start,) = venv.get_attr("t_start", [forest])
                info_keywords = tuple(keywords)
    venv.close()  # the Monitors' files are closed with their header; the forests' rows are appended
    return ParameterSharingVecEnv(
        n_envs=n_forests,
        seed=seed,
        render_mode=render_mode,
        monitor_files=monitor_files,
        info_keywords=info_keywords,
        monitor_start=monitor_start,
        **env_kwargs,
    )


#: rl-zoo3's ``--algo`` name of each algorithm of :data:`~sb3_wildfire.algos.ALGORITHMS` it spells otherwise
#: (rl-zoo3 writes ``ppo_lstm`` for sb3-contrib's RecurrentPPO); every other name is the registry's.
ZOO_NAMES = {"ppo-lstm": "ppo_lstm", "ppo-mask": "ppo_mask"}


def zoo_name(algo: str) -> str:
    """Return rl-zoo3's ``--algo`` name of the registry's algorithm ``algo`` (``"ppo-lstm"`` -> ``"ppo_lstm"``)."""
    return ZOO_NAMES.get(algo, algo)


def _n_drones(env_kwargs: dict[str, Any] | None) -> int:
    """Return the drones per forest of the env ``env_kwargs`` builds (a scenario's keywords included)."""
    from sb3_wildfire.envs.config import WildfireConfig
    from sb3_wildfire.envs.scenarios import scenario_kwargs

    kwargs = dict(env_kwargs or {})
    kwargs.pop("render_mode", None)
    return WildfireConfig(**scenario_kwargs(kwargs.pop("scenario", None), kwargs)).n_drones


#: What the trial rl-zoo3's ``objective`` is sampling reads from its experiment (one per Optuna thread).
_TRIAL_CONFIG = threading.local()


def _sampler_over_the_config(sample: Callable[..., dict[str, Any]]) -> Callable[..., dict[str, Any]]:
    """Return ``sample`` as rl-zoo3's ``objective`` calls it: ``n_envs`` in forests, the YAML's network kept.

    rl-zoo3 passes its ``n_envs`` (forests) and updates the YAML's keyword arguments with the sample, key by
    key; our samplers take the vector env's slots (forests x drones) and return only the part of
    ``policy_kwargs`` they sample. The returned sampler multiplies ``n_envs`` by the drones of the YAML's
    ``env_kwargs`` and merges the sampled ``policy_kwargs`` over the YAML's (the observation scaling stays).
    rl-zoo3 wraps the env (its ``normalize``) before it samples, so a sampled env hyperparameter
    (:data:`sb3_wildfire.train.ENV_HYPERPARAMS`: PPO's ``normalize_reward``) is left out: the zoo's search
    trains on the rewards as they are, ``sb3-wildfire tune`` searches both.
    """
    from sb3_wildfire.train import ENV_HYPERPARAMS

    def sampler(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
        config = getattr(_TRIAL_CONFIG, "hyperparams", None) or {}
        params = sample(trial, n_actions, n_envs * _n_drones(getattr(_TRIAL_CONFIG, "env_kwargs", None)), additional_args)
        params = {name: value for name, value in params.items() if name not in ENV_HYPERPARAMS}
        return merge_hyperparams({"policy_kwargs": config["policy_kwargs"]}, params) if "policy_kwargs" in config else params

    sampler.__name__ = sampler.__qualname__ = getattr(sample, "__name__", "sampler")
    sampler.__doc__ = sample.__doc__
    return sampler


class TrialScoreCallback(EvalCallback):
    """rl-zoo3's ``TrialEvalCallback`` (``--optimize``) with the mean score of whole fires as the trial's value.

    Every ``eval_freq`` calls it plays ``ceil(n_eval_episodes / n_drones)`` fires (``--eval-episodes`` counts
    drones' episodes, as for rl-zoo3's other evaluations) with :func:`sb3_wildfire.evaluation.evaluate` on the
    evaluation env's keyword arguments, the same fires at every evaluation of every trial, and sets
    ``last_mean_reward`` to their mean score (in [0, 1]), which rl-zoo3's objective returns. As rl-zoo3's
    callback, it reports each value to the trial and stops the trial when the pruner says so (``is_pruned``).
    With ``log_path`` the scores go to ``evaluations.npz`` (``results``, one row of fire scores per
    evaluation; ``ep_lengths``, the fires' lengths); with ``best_model_save_path`` the best model is saved.

    :param eval_env: rl-zoo3's evaluation env (a :class:`ParameterSharingVecEnv`, whose keyword arguments are used)
    :param trial: the Optuna trial
    :param n_eval_episodes: drones' episodes per evaluation
    :param eval_freq: evaluate every ``eval_freq`` calls (vector steps)
    :param deterministic: greedy actions
    :param verbose: 0 silent, 1 a line per evaluation
    :param best_model_save_path: folder for ``best_model.zip`` (``None``: not saved)
    :param log_path: folder for ``evaluations.npz`` (``None``: not written)
    """

    def __init__(
        self,
        eval_env: VecEnv,
        trial: Any,
        n_eval_episodes: int = 5,
        eval_freq: int = 10000,
        deterministic: bool = True,
        verbose: int = 0,
        best_model_save_path: str | None = None,
        log_path: str | None = None,
    ) -> None:
        super().__init__(
            eval_env=eval_env,
            n_eval_episodes=n_eval_episodes,
            eval_freq=eval_freq,
            deterministic=deterministic,
            verbose=verbose,
            best_model_save_path=best_model_save_path,
            log_path=log_path,
        )
        env_kwargs = getattr(eval_env.unwrapped, "env_kwargs", None)
        if not isinstance(env_kwargs, dict) or not isinstance(eval_env.unwrapped, WildfireVecEnv):
            raise TypeError(
                "TrialScoreCallback evaluates on the parameter-sharing env: give the YAML "
                "`vec_env_wrapper: sb3_wildfire.zoo.parameter_sharing`"
            )
        self.env_kwargs = dict(env_kwargs)
        self.n_fires = max(1, math.ceil(n_eval_episodes / eval_env.unwrapped.n_drones))
        self.trial = trial
        self.eval_idx = 0
        self.is_pruned = False

    def _on_step(self) -> bool:
        if self.eval_freq <= 0 or self.n_calls % self.eval_freq != 0:
            return True
        from sb3_wildfire.evaluation import evaluate

        result = evaluate(self.model, self.n_fires, deterministic=self.deterministic, **self.env_kwargs)
        score = result.mean_score
        self.last_mean_reward = score
        if self.log_path is not None:
            self.evaluations_timesteps.append(self.num_timesteps)
            self.evaluations_results.append(result.scores.tolist())
            self.evaluations_length.append(result.lengths.tolist())
            np.savez(
                self.log_path,
                timesteps=self.evaluations_timesteps,
                results=self.evaluations_results,
                ep_lengths=self.evaluations_length,
            )
        if self.verbose >= 1:
            print(f"Eval num_timesteps={self.num_timesteps}, score={score:.4f} over {result.n_episodes} fires")
        self.logger.record("eval/mean_score", score)
        if score > self.best_mean_reward:
            self.best_mean_reward = score
            if self.best_model_save_path is not None:
                self.model.save(os.path.join(self.best_model_save_path, "best_model"))
        self.eval_idx += 1
        self.trial.report(score, self.eval_idx)
        if self.trial.should_prune():
            self.is_pruned = True
            return False
        return True


def _masked_eval_callback() -> type[EvalCallback]:
    """Return an ``EvalCallback`` for rl-zoo3's training runs that hands MaskablePPO the env's action masks.

    SB3's ``EvalCallback``, which rl-zoo3 builds, calls ``predict`` without masks; sb3-contrib's
    ``MaskableEvalCallback`` passes them. This one does for a model whose ``predict`` takes ``action_masks``
    and is SB3's for every other model.
    """
    from sb3_contrib.common.maskable.callbacks import MaskableEvalCallback

    from sb3_wildfire.evaluation import takes_action_masks

    class MaskedEvalCallback(MaskableEvalCallback):
        __doc__ = _masked_eval_callback.__doc__

        def _on_step(self) -> bool:
            if takes_action_masks(self.model):
                return super()._on_step()
            return super(MaskableEvalCallback, self)._on_step()  # SB3's EvalCallback

    MaskedEvalCallback.__module__ = __name__
    MaskedEvalCallback.__qualname__ = "MaskedEvalCallback"
    return MaskedEvalCallback


def _objective_with_the_trials_config(objective: Callable[..., float]) -> Callable[..., float]:
    """Return rl-zoo3's ``ExperimentManager.objective`` with the experiment's YAML visible to our samplers."""
    if getattr(objective, "__wrapped__", None) is not None:  # already wrapped (module reloaded)
        return objective

    @functools.wraps(objective)
    def wrapped(self: Any, trial: Any) -> float:
        _TRIAL_CONFIG.hyperparams, _TRIAL_CONFIG.env_kwargs = self._hyperparams, self.env_kwargs
        try:
            return objective(self, trial)
        finally:
            _TRIAL_CONFIG.hyperparams = _TRIAL_CONFIG.env_kwargs = None

    return wrapped


def _register_with_rl_zoo3() -> None:
    """Give rl-zoo3 every algorithm of the registry, our samplers and evaluations (see the module docstring)."""
    try:
        from rl_zoo3 import exp_manager, hyperparams_opt, utils
    except ImportError:  # rl-zoo3 is optional
        return
    from sb3_wildfire.algos import ALGORITHMS

    for name, algorithm in ALGORITHMS.items():
        if algorithm.env_wrapper is not None:  # trains on another env than the parameter-sharing one (MAPPO)
            continue
        try:
            algo_class = algorithm.load_class()
        except ImportError:  # an extra that is not installed
            continue
        known = utils.ALGOS.get(zoo_name(name))
        # the dict rl_zoo3.train reads its --algo choices from; an entry that is already the class or a subclass
        # (the safe loader's, when a run folder's YAML imports this module again) is kept
        if not (isinstance(known, type) and issubclass(known, algo_class)):
            utils.ALGOS[zoo_name(name)] = algo_class
        if algorithm.sampler is not None:
            hyperparams_opt.HYPERPARAMS_SAMPLER[zoo_name(name)] = _sampler_over_the_config(algorithm.load_sampler())
    exp_manager.TrialEvalCallback = TrialScoreCallback  # type: ignore[misc, assignment]
    exp_manager.EvalCallback = _masked_eval_callback()  # type: ignore[misc]
    manager = exp_manager.ExperimentManager
    manager.objective = _objective_with_the_trials_config(manager.objective)  # type: ignore[method-assign]


_register_with_rl_zoo3()

#: rl-zoo3's scripts that ``python -m sb3_wildfire.zoo SCRIPT`` runs, by the module that holds each.
SCRIPTS = {
    "train": "rl_zoo3.train",
    "enjoy": "rl_zoo3.enjoy",
    "record_video": "rl_zoo3.record_video",
    "push_to_hub": "rl_zoo3.push_to_hub",
    "all_plots": "rl_zoo3.plots.all_plots",
}


def _restore_generate_metadata() -> None:
    """Give ``huggingface_sb3`` back the ``generate_metadata`` that rl-zoo3 2.9's ``push_to_hub`` imports.

    sb3-team-hf-integration 3.x (``huggingface_sb3``, the only release rl-zoo3 2.9 accepts) renamed it
    ``_generate_metadata``, with the same arguments, so rl-zoo3's script fails on its imports. The alias is
    added only where the name is missing.
    """
    import importlib

    module = importlib.import_module("huggingface_sb3.push_to_hub")  # the package exports a function of that name
    if not hasattr(module, "generate_metadata") and hasattr(module, "_generate_metadata"):
        module.generate_metadata = module._generate_metadata  # type: ignore[attr-defined]


#: The scripts that read a run folder someone else may have written; :func:`main` runs them with :func:`_load_safely`.
RUN_FOLDER_SCRIPTS = ("enjoy", "record_video", "push_to_hub")
#: The YAML tags rl-zoo3 writes in a run's ``config.yml`` and ``args.yml`` (``yaml.dump`` of an ``OrderedDict``
#: holding tuples); every other tag is refused.
_ZOO_YAML_TAGS = ("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", "tag:yaml.org,2002:python/tuple")
#: The keys of ``config.yml`` whose values rl-zoo3 imports and calls (wrapper and callback classes).
_IMPORTED_KEYS = ("env_wrapper", "vec_env_wrapper", "callback")


class UnsafeRunFolderError(ValueError):
    """A run folder file that rl-zoo3 would turn into code: a foreign YAML tag, an import, an ``eval``, a pickle."""


def _imported_names(value: Any) -> list[Any]:
    """Return the names rl-zoo3 imports for a wrapper or callback entry (a name, ``{name: kwargs}`` or a list)."""
    if value is None:
        return []
    if isinstance(value, dict):
        return list(value)
    if isinstance(value, list):
        return [name for item in value for name in (item if isinstance(item, dict) else [item])]
    return [value]


def _zoo_yaml_loader() -> type:
    """Return a YAML loader that builds plain data and the two tags rl-zoo3 writes, then checks the document.

    It stands in for ``yaml.UnsafeLoader`` in rl-zoo3's scripts. A document that is a mapping may not name
    wrappers or callbacks outside this package (rl-zoo3 imports and calls them), nor give ``normalize`` as a
    string (rl-zoo3 passes it to ``eval``).
    """
    import yaml

    class ZooLoader(yaml.SafeLoader):
        def construct_undefined(self, node: yaml.Node) -> Any:
            raise UnsafeRunFolderError(
                f"refusing to read {self.name!r}: YAML tag {node.tag!r} builds a Python object "
                "(rl-zoo3's files hold plain data, OrderedDicts and tuples only)"
            )

        def get_single_data(self) -> Any:
            data = super().get_single_data()
            if isinstance(data, dict):
                for key in _IMPORTED_KEYS:
                    for name in _imported_names(data.get(key)):
                        if not (isinstance(name, str) and name.startswith("sb3_wildfire.")):
                            raise UnsafeRunFolderError(
                                f"refusing to read {self.name!r}: its {key} {name!r} would be imported and run "
                                "(only names in sb3_wildfire are allowed)"
                            )
                if isinstance(data.get("normalize"), str):
                    raise UnsafeRunFolderError(
                        f"refusing to read {self.name!r}: its normalize {data['normalize']!r} would be run by eval()"
                    )
            return data

    def ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> OrderedDict[Any, Any]:
        if not isinstance(node, yaml.SequenceNode) or len(node.value) != 1:
            raise UnsafeRunFolderError(f"refusing to read {loader.name!r}: an OrderedDict that rl-zoo3 does not write")
        return OrderedDict(loader.construct_sequence(node.value[0], deep=True))  # as rl-zoo3 wrote it (its card prints it)

    def python_tuple(loader: yaml.SafeLoader, node: yaml.Node) -> tuple[Any, ...]:
        if not isinstance(node, yaml.SequenceNode):
            raise UnsafeRunFolderError(f"refusing to read {loader.name!r}: a tuple that is not a sequence")
        return tuple(loader.construct_sequence(node, deep=True))

    ordered, tuple_tag = _ZOO_YAML_TAGS
    ZooLoader.add_constructor(ordered, ordered_dict)
    ZooLoader.add_constructor(tuple_tag, python_tuple)
    ZooLoader.add_constructor(None, ZooLoader.construct_undefined)  # every other tag
    return ZooLoader


def _load_safely() -> None:
    """Make this process's rl-zoo3 read run folders without running code from them.

    - ``yaml.UnsafeLoader``, with which rl-zoo3 reads ``config.yml`` and ``args.yml``, becomes
      :func:`_zoo_yaml_loader`'s loader;
    - the models of rl-zoo3's ``ALGOS`` load through :func:`sb3_wildfire.model_files.safe_custom_objects` (the
      checks and the restricted unpickler of :func:`~sb3_wildfire.model_files.load_model`), so SB3 unpickles nothing;
    - ``VecNormalize.load``, which unpickles ``vecnormalize.pkl``, is refused (our env needs no normalization).

    A file that fails raises :class:`UnsafeRunFolderError` or :class:`~sb3_wildfire.model_files.ModelFileError`.
    """
    import yaml
    from rl_zoo3 import utils
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_wildfire.model_files import safe_custom_objects

    yaml.UnsafeLoader = _zoo_yaml_loader()  # type: ignore[misc]

    def refuse_statistics(cls: type, load_path: str, venv: VecEnv) -> VecNormalize:
        raise UnsafeRunFolderError(
            f"refusing to read {load_path!r}: VecNormalize statistics are a pickle, which can run code "
            "(sb3-wildfire's runs do not normalize: drop `normalize` from config.yml)"
        )

    VecNormalize.load = classmethod(refuse_statistics)  # type: ignore[assignment, method-assign]
    for name, algo in list(utils.ALGOS.items()):

        def load(cls: type, path: Any, *args: Any, _load: Any = algo.load, **kwargs: Any) -> Any:
            custom_objects = {**safe_custom_objects(path), **(kwargs.pop("custom_objects", None) or {})}
            return _load(path, *args, custom_objects=custom_objects, **kwargs)

        utils.ALGOS[name] = type(algo.__name__, (algo,), {"load": classmethod(load), "__module__": algo.__module__})


def config_file(name: str, paper: bool = False) -> Path:
    """Return the path of the shipped rl-zoo3 hyperparameter file ``NAME.yml`` (``zoo_configs/`` of the repository).

    The files are package data, so ``--conf-file`` works from an install as from a clone.

    :param name: the file's name without ``.yml``, rl-zoo3's ``--algo`` name (``dqn``, ``ppo_lstm``, ``guided-dqn``)
    :param paper: the paper's settings (``zoo_configs/paper/``) instead of the tuned preset
    """
    folder = resources.files("sb3_wildfire.zoo_configs")
    folder = folder / "paper" if paper else folder
    names = sorted(entry.name[: -len(".yml")] for entry in folder.iterdir() if entry.name.endswith(".yml"))
    if name not in names:
        raise ValueError(f"`name` must be one of {names}{' (paper=True)' if paper else ''}, got {name!r}")
    return Path(str(folder / f"{name}.yml"))


def main(argv: list[str] | None = None) -> None:
    """Run one of rl-zoo3's :data:`SCRIPTS` as ``python -m`` would, with the env and ``guided-dqn`` registered.

    ``argv`` is ``[SCRIPT, *its arguments]`` (default: the command line). Without a script name the
    arguments are ``train``'s, as in earlier versions (``python -m sb3_wildfire.zoo --algo guided-dqn ...``).
    """
    import runpy
    import sys

    args = sys.argv[1:] if argv is None else list(argv)
    script = args.pop(0) if args and args[0] in SCRIPTS else "train"
    if args and not args[0].startswith("-"):
        raise SystemExit(f"python -m sb3_wildfire.zoo: unknown script {args[0]!r}, choose from {sorted(SCRIPTS)}")
    module = SCRIPTS[script]
    if script == "push_to_hub":
        _restore_generate_metadata()
    sys.argv = [module, *args]
    if script not in RUN_FOLDER_SCRIPTS:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
        return
    from sb3_wildfire.model_files import ModelFileError

    _load_safely()
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    except (UnsafeRunFolderError, ModelFileError) as error:
        raise SystemExit(f"python -m sb3_wildfire.zoo {script}: error: {error}") from None


if __name__ == "__main__":
    main()
