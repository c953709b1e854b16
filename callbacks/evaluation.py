"""Periodic evaluation over whole fires, keeping the best model by mean score."""

from __future__ import annotations

import json
import os
import time
import warnings
import zipfile
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_wildfire.common.files import atomic_write, set_aside, write_json
from sb3_wildfire.common.validation import check_float, check_int, check_seed
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.mixing import config_label, is_mixed, split_counts, split_env_kwargs
from sb3_wildfire.envs.slots import forest_starts_of
from sb3_wildfire.envs.vec_env import WildfireVecEnv
from sb3_wildfire.evaluation import EVAL_SEED, EvaluationResult, batch_forests, evaluate
from sb3_wildfire.runs import elapsed_seconds, load_evaluations, save_evaluations

__all__ = ["WildfireEvalCallback"]

#: What :func:`~sb3_wildfire.evaluation.evaluate` warns when a mix's model acts on one of its grids and team sizes.
_MIX_WARNINGS = (
    "the model's observation scale is grid-relative",
    "the model was trained on another env",
    "the model was trained on observations of other bounds",
)


class WildfireEvalCallback(BaseCallback):
    """Every ``eval_freq`` calls, evaluate the model on ``n_eval_episodes`` fires of a separate env.

    Logs ``eval/score_mean``, ``eval/score_ci95``, ``eval/episode_length`` and ``eval/fires_trained``
    (fires finished in training so far), and SB3's ``eval/mean_reward`` and ``eval/mean_ep_length`` (the
    reward of a fire is its team return, the sum of its drones' returns); saves ``best_model.zip`` in
    ``best_model_save_path`` whenever the mean score improves, and appends every evaluation to
    ``evaluations.npz`` there, in SB3's layout (``timesteps``, ``results`` and ``ep_lengths``, one row
    per evaluation, one column per fire) with our keys beside it (``score_mean``, ``score_ci95``,
    ``fires_trained``, ``train_seconds``: the wall-clock seconds since the run started, summed over its
    resumes, evaluations included; ``eval_seconds``: the evaluation's own seconds, ...). The evaluation
    fires are the same at every evaluation (``seed``), so scores are comparable across evaluations.

    ``eval_freq`` counts calls of the callback, that is vector-env steps: with ``n_envs`` forests of
    ``n_drones`` drones one call is ``n_envs * n_drones`` timesteps. Evaluations fall on the run's
    timesteps that are multiples of ``eval_freq`` calls (counted from the run's first step, not from this
    ``learn``), so a resumed run stays on the grid of the uninterrupted one.

    :param eval_env: a :class:`sb3_wildfire.WildfireVecEnv` to evaluate on, or ``None`` to build one from
        ``env_kwargs``
    :param env_kwargs: environment keyword arguments of the evaluation env (when ``eval_env`` is ``None``); with
        lists of ``grid_size`` and ``n_drones`` (a mix, :func:`~sb3_wildfire.envs.mixed.split_env_kwargs`), one env
        per config, the fires split among them as evenly as possible: the score is the mean over all the fires,
        and each config's mean is logged and recorded too (``eval/score_mean_grid<G>_drones<M>``)
    :param n_eval_episodes: fires per evaluation
    :param eval_freq: calls between evaluations
    :param seed: seed of the evaluation fires
    :param best_model_save_path: folder for ``best_model.zip`` and ``evaluations.npz`` (``None``: no files)
    :param deterministic: greedy actions
    :param stop_score: stop training once an evaluation reaches this mean score (``None``: never)
    :param start_fires: fires trained before this callback started (when resuming a run)
    :param verbose: 0 silent, 1 a line per evaluation, 2 also the per-fire scores' spread

    When ``best_model_save_path`` already holds an ``evaluations.npz`` (a resumed run), its history and best
    score are kept: evaluations are appended and ``best_model.zip`` is replaced only by a better model.
    Records of timesteps past the model's step count (a run killed after its last checkpoint evaluated on
    in a timeline the resume discards) are set aside, appended to ``set_aside/evaluations.npz`` with the
    step they were set aside at (``set_aside_at``); when ``best_model.zip`` came from one of them it goes
    to ``set_aside/best_model_N_steps.zip`` with a warning, and as the weights of the best record that
    remains were not kept, the resumed run's evaluations choose the best model anew.
    """

    def __init__(
        self,
        *,
        eval_env: WildfireVecEnv | None = None,
        env_kwargs: dict[str, Any] | None = None,
        n_eval_episodes: int = 200,
        eval_freq: int = 2_000,
        seed: int = EVAL_SEED,
        best_model_save_path: str | None = None,
        deterministic: bool = True,
        stop_score: float | None = None,
        start_fires: int = 0,
        verbose: int = 1,
    ) -> None:
        super().__init__(verbose=verbose)
        check_int("eval_freq", eval_freq, 1)
        check_int("n_eval_episodes", n_eval_episodes, 1)
        check_seed("seed", seed, optional=False)
        check_int("start_fires", start_fires, 0)
        if stop_score is not None:
            check_float("stop_score", stop_score)
        if eval_env is not None and env_kwargs:
            raise ValueError("pass either `eval_env` or `env_kwargs`, not both")
        #: a mix's evaluation envs, one per config, and the fires each evaluation plays on each (empty: no mix)
        self.eval_envs: list[WildfireVecEnv] = []
        self.eval_counts: list[int] = []
        if eval_env is None and is_mixed(env_kwargs or {}):
            configs = split_env_kwargs(env_kwargs or {})
            self.eval_counts = split_counts(n_eval_episodes, len(configs), "n_eval_episodes")
            self.eval_envs = [
                WildfireVecEnv(n_envs=batch_forests(n, WildfireConfig(**kw).grid_size), **kw)
                for n, kw in zip(self.eval_counts, configs, strict=True)
            ]
        self.eval_env = (
            eval_env
            if eval_env is not None or self.eval_envs
            else WildfireVecEnv(
                n_envs=batch_forests(n_eval_episodes, WildfireConfig(**(env_kwargs or {})).grid_size), **(env_kwargs or {})
            )
        )
        self.n_eval_episodes = n_eval_episodes
        self.eval_freq = eval_freq
        self.seed = seed
        self.best_model_save_path = best_model_save_path
        self.deterministic = deterministic
        self.stop_score = stop_score
        self.best_mean_score = -np.inf
        self.last_result: EvaluationResult | None = None
        self.history: list[dict[str, Any]] = []
        self._fires_trained = start_fires
        self._starts = np.zeros(1, dtype=np.int64)  # the first slot of each training forest
        self._evaluated = 0  # grid points (multiples of eval_freq calls) passed so far
        self._start = time.perf_counter()
        self._seconds_before = 0.0  # training seconds of the earlier parts of a resumed run

    def _init_callback(self) -> None:
        self._starts = forest_starts_of(self.training_env)
        if self.best_model_save_path is not None:
            os.makedirs(self.best_model_save_path, exist_ok=True)
            saved = os.path.join(self.best_model_save_path, "evaluations.npz")
            if os.path.lexists(saved):  # whatever it is: read if a regular file, else set aside
                self.history = self._read_history(saved)
                best = self._set_aside_later_records(saved)
                if best is not None:
                    self.best_mean_score = best
                self._seconds_before = self._earlier_seconds()
        self._evaluated = self.model.num_timesteps // self._period()
        self._start = time.perf_counter()

    def _earlier_seconds(self) -> float:
        """Return the training seconds at the last evaluation kept from the earlier parts of the run (0: none)."""
        try:
            return elapsed_seconds(self.history)[-1] if self.history else 0.0
        except ValueError:  # records of a version that kept no time
            return 0.0

    def _period(self) -> int:
        """Timesteps between evaluations: ``eval_freq`` calls of ``n_envs`` timesteps each."""
        return self.eval_freq * self.training_env.num_envs

    def _set_aside_later_records(self, saved: str) -> float | None:
        """Move the records past the model's step count (and a best model from them) to ``set_aside/``.

        Return the mean score ``best_model.zip`` holds (``None``: none, the best model is chosen anew).
        """
        assert self.best_model_save_path is not None
        now = self.model.num_timesteps
        later = [record for record in self.history if record["timesteps"] > now]
        if later:
            folder = os.path.join(self.best_model_save_path, "set_aside")
            os.makedirs(folder, exist_ok=True)
            aside = os.path.join(folder, "evaluations.npz")
            earlier = self._read_history(aside) if os.path.isfile(aside) else []
            save_evaluations(aside, earlier + [{**record, "set_aside_at": now} for record in later])  # first: none is lost
            if self.verbose >= 1:
                print(f"Set aside {len(later)} evaluations past timestep {now} in {aside}")
        best = self._best_record()
        if later:
            self.history = [record for record in self.history if record["timesteps"] <= now]
            save_evaluations(saved, self.history)
        best_file = os.path.join(self.best_model_save_path, "best_model.zip")
        if best is None or not os.path.isfile(best_file):
            return None
        if best["timesteps"] > now:
            kept = os.path.join(self.best_model_save_path, "set_aside", f"best_model_{best['timesteps']}_steps.zip")
            os.replace(best_file, kept)
            if os.path.isfile(best_file[: -len(".zip")] + ".json"):
                os.replace(best_file[: -len(".zip")] + ".json", kept[: -len(".zip")] + ".json")
            warnings.warn(
                f"best_model.zip came from timestep {best['timesteps']}, past the checkpoint the run resumes from "
                f"({now}); it is kept as {kept!r} and the resumed run's evaluations choose the best model anew",
                UserWarning,
                stacklevel=2,
            )
            return None
        return float(best["score_mean"])

    def _best_record(self) -> dict[str, Any] | None:
        """Return the timestep and mean score of the evaluation ``best_model.zip`` holds, if any.

        ``best_model.json`` says it; for a run written before that file, it is the history's first best.
        """
        assert self.best_model_save_path is not None
        try:
            with open(os.path.join(self.best_model_save_path, "best_model.json")) as file:
                record = json.load(file)
            return {"timesteps": int(record["timesteps"]), "score_mean": float(record["score_mean"])}
        except (OSError, ValueError, KeyError, TypeError):
            return max(self.history, key=lambda record: record["score_mean"]) if self.history else None

    def _read_history(self, saved: str) -> list[dict[str, Any]]:
        """Return the evaluations of an earlier part of the run; a damaged file is set aside with a warning."""
        try:
            return load_evaluations(saved)
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as error:
            kept = str(set_aside(saved))
            warnings.warn(
                f"{saved!r} is damaged ({type(error).__name__}: {error}); it is kept as {kept!r} and a new history starts",
                UserWarning,
                stacklevel=2,
            )
            return []

    def _on_step(self) -> bool:
        dones = np.asarray(self.locals["dones"])
        self._fires_trained += int(np.count_nonzero(dones[self._starts]))
        if self.num_timesteps // self._period() <= self._evaluated:
            return True
        self._evaluated = self.num_timesteps // self._period()
        return self.evaluate_now()

    def evaluate_now(self) -> bool:
        """Evaluate now; return ``False`` when ``stop_score`` is reached."""
        began, began_cpu = time.perf_counter(), time.process_time()
        per_config: dict[str, float] = {}
        if self.eval_envs:
            result, per_config = self._evaluate_mix()
        else:
            result = evaluate(
                self.model, self.n_eval_episodes, seed=self.seed, deterministic=self.deterministic, env=self.eval_env
            )
        self.last_result = result
        mean, half = result.mean_score, result.score_ci95
        now, now_cpu = time.perf_counter(), time.process_time()
        record = {
            "timesteps": self.num_timesteps,
            "fires_trained": self._fires_trained,
            "wall_clock_s": now - self._start,  # since this part of the run started
            "train_seconds": self._seconds_before + now - self._start,  # since the run started
            "eval_seconds": now - began,  # this evaluation's own time
            "process_time": now_cpu,  # the process's CPU seconds (all its threads) so far
            "eval_cpu_seconds": now_cpu - began_cpu,
            "perf_counter": now,
            "score_mean": mean,
            "score_ci95": half,
            "episode_length": float(result.lengths.mean()),
            "results": result.team_returns.tolist(),  # SB3's name: each fire's reward (here the team's)
            "ep_lengths": result.lengths.tolist(),
            **per_config,
        }
        self.history.append(record)
        for key, value in per_config.items():
            self.logger.record(f"eval/{key}", value)
        self.logger.record("eval/mean_reward", float(result.team_returns.mean()))
        self.logger.record("eval/mean_ep_length", record["episode_length"])
        self.logger.record("eval/score_mean", mean)
        self.logger.record("eval/score_ci95", half)
        self.logger.record("eval/episode_length", record["episode_length"])
        self.logger.record("eval/fires_trained", self._fires_trained)
        if self.verbose >= 2:
            low, median, high = np.percentile(result.scores, [5, 50, 95]).tolist()
            print(f"  per-fire scores: 5% {low:.3f}, median {median:.3f}, 95% {high:.3f}")
        if self.verbose >= 1:
            print(
                f"Eval at {self.num_timesteps} timesteps ({self._fires_trained} fires, {record['wall_clock_s']:.0f} s): "
                f"score {mean:.3f} +/- {half:.3f} over {result.n_episodes} fires"
            )
        if self.best_model_save_path is not None:
            save_evaluations(os.path.join(self.best_model_save_path, "evaluations.npz"), self.history)
        if mean > self.best_mean_score:
            self.best_mean_score = mean
            if self.best_model_save_path is not None:
                atomic_write(os.path.join(self.best_model_save_path, "best_model.zip"), self.model.save)
                write_json(
                    os.path.join(self.best_model_save_path, "best_model.json"),
                    {"timesteps": self.num_timesteps, "score_mean": mean},
                )
                if self.verbose >= 1:
                    print("New best mean score!")
        self._dump()
        return self.stop_score is None or mean < self.stop_score

    def _evaluate_mix(self) -> tuple[EvaluationResult, dict[str, float]]:
        """Evaluate on each config of the mix; return all its fires as one result, and each config's mean score.

        Each config plays its share of the fires (:attr:`eval_counts`) from the same ``seed``; the model acts
        on each grid rescaled for it, as it sees that grid's slots in training, so the warnings that
        :func:`~sb3_wildfire.evaluation.evaluate` gives for another grid or team size are expected and silenced.
        """
        results = []
        with warnings.catch_warnings():
            for message in _MIX_WARNINGS:
                warnings.filterwarnings("ignore", message=message, category=UserWarning)
            for env, n_fires in zip(self.eval_envs, self.eval_counts, strict=True):
                results.append(evaluate(self.model, n_fires, seed=self.seed, deterministic=self.deterministic, env=env))
        per_config = {
            f"score_mean_{config_label(env.config)}": result.mean_score
            for env, result in zip(self.eval_envs, results, strict=True)
        }
        merged = EvaluationResult(
            scores=np.concatenate([result.scores for result in results]),
            lengths=np.concatenate([result.lengths for result in results]),
            team_returns=np.concatenate([result.team_returns for result in results]),
            components=np.concatenate([result.components for result in results]),
            component_names=results[0].component_names,
        )
        return merged, per_config

    def _dump(self) -> None:
        """Write the evaluation to every output at this timestep, as SB3's ``EvalCallback`` does.

        Below ``verbose=2`` the console is left out of this dump: it has the one line above, and SB3's
        table comes at its own interval.
        """
        from stable_baselines3.common.logger import HumanOutputFormat

        formats = self.logger.output_formats
        if self.verbose < 2:
            self.logger.output_formats = [f for f in formats if not isinstance(f, HumanOutputFormat)]
        try:
            self.logger.dump(self.num_timesteps)
        finally:
            self.logger.output_formats = formats
