"""rl-zoo3's registries given our algorithms, samplers and evaluations (the patches :mod:`sb3_wildfire.zoo` applies)."""

from __future__ import annotations

import functools
import math
import os
import threading
from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_wildfire.algos import ALGORITHMS
from sb3_wildfire.algos.presets import merge_hyperparams
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.scenarios import scenario_kwargs
from sb3_wildfire.envs.vec_env import WildfireVecEnv
from sb3_wildfire.evaluation import evaluate, takes_action_masks
from sb3_wildfire.runs.train import ENV_HYPERPARAMS

__all__ = [
    "ZOO_NAMES",
    "TrialScoreCallback",
    "register_with_rl_zoo3",
    "zoo_name",
]


#: rl-zoo3's ``--algo`` name of each algorithm of :data:`~sb3_wildfire.algos.ALGORITHMS` it spells otherwise
#: (rl-zoo3 writes ``ppo_lstm`` for sb3-contrib's RecurrentPPO); every other name is the registry's.
ZOO_NAMES = {"ppo-lstm": "ppo_lstm", "ppo-mask": "ppo_mask"}


def zoo_name(algo: str) -> str:
    """Return rl-zoo3's ``--algo`` name of the registry's algorithm ``algo`` (``"ppo-lstm"`` -> ``"ppo_lstm"``)."""
    return ZOO_NAMES.get(algo, algo)


def _n_drones(env_kwargs: dict[str, Any] | None) -> int:
    """Return the drones per forest of the env ``env_kwargs`` builds (a scenario's keywords included)."""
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
    (:data:`sb3_wildfire.runs.train.ENV_HYPERPARAMS`: PPO's ``normalize_reward``) is left out: the zoo's search
    trains on the rewards as they are, ``sb3-wildfire tune`` searches both.
    """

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


def register_with_rl_zoo3() -> None:
    """Give rl-zoo3 every algorithm of the registry, our samplers and evaluations (docs/guides/rl-zoo3.md).

    rl-zoo3's ``--algo`` names (:data:`ZOO_NAMES`) get the registry's classes; ``--optimize`` samples with the
    registry's samplers (:func:`_sampler_over_the_config`) and scores trials by :class:`TrialScoreCallback`;
    rl-zoo3's evaluations during training hand MaskablePPO the env's action masks.
    """
    try:
        from rl_zoo3 import exp_manager, hyperparams_opt, utils
    except ImportError:  # rl-zoo3 is optional
        return

    for name, algorithm in ALGORITHMS.items():
        if not algorithm.plain_env:  # trains on another env than the parameter-sharing one (MAPPO's observation)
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
