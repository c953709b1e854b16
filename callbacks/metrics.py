"""Per-fire metrics to TensorBoard: score, burned fraction, length, team return and each reward component."""

from __future__ import annotations

import dataclasses
import sys
import time
import warnings
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import TensorBoardOutputFormat

from sb3_wildfire.algos import stamp_model
from sb3_wildfire.common.validation import check_int
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.simulator import REWARD_INFO_KEYS
from sb3_wildfire.envs.slots import forest_starts_of

__all__ = ["EXPLORATION_TAGS", "METRIC_TAGS", "WildfireMetricsCallback"]

#: The TensorBoard tags written once per finished fire, stepped by the timestep like SB3's own tags;
#: ``wildfire/fires`` is the number of fires finished so far, so each point also has its fire. These are
#: the built-in reward components' tags; each registered component of the env adds ``wildfire/reward_<name>``.
METRIC_TAGS = (
    "wildfire/fires",
    "wildfire/score",
    "wildfire/burned_fraction",
    "wildfire/episode_length",
    "wildfire/team_return",
    *(f"wildfire/{key}" for key in REWARD_INFO_KEYS),
)

#: The tags written with the per-fire points, once per step on which a fire ended, whatever SB3's console
#: table does: ``time/fps`` (SB3's measure: timesteps per second since this ``learn`` started) for every
#: algorithm, and the algorithm's exploration measure, one of these: DQN-style epsilon, the entropy of an
#: on-policy algorithm's acting policy (the mean of -log pi(a|s) over the actions taken since the previous
#: point, an estimate of the mean entropy over the states met), ARS's parameter noise.
EXPLORATION_TAGS = ("rollout/exploration_rate", "rollout/entropy", "train/delta_std")


class WildfireMetricsCallback(BaseCallback):
    """Write one TensorBoard point per finished fire for each tag of :data:`METRIC_TAGS`.

    Every point is stepped by the timestep (``model.num_timesteps``), the one x axis of SB3's own tags, so
    TensorBoard draws ``wildfire/*`` beside ``rollout/*`` and ``train/*``; ``wildfire/fires`` holds the fire
    count at each point, which is what the paper's Fig. 3 (reward and score against episodes) is drawn
    against (``sb3-wildfire plot curves``). No point is merged or dropped when several fires end in one
    step or between two logger dumps. Reward components (every one of the env's, ``wildfire/reward_<name>``,
    named by the ``episode_components`` infos) are summed over the fire's steps and its drones;
    the team return is the sum of the drones' returns. The mean score over the last ``stats_window`` fires
    and the fire count also go to SB3's logger for the console only (``wildfire/score_mean`` and
    ``wildfire/fires``; TensorBoard has every fire already).

    With them, once per step on which fires ended, go ``time/fps`` and the algorithm's exploration measure
    (:data:`EXPLORATION_TAGS`: ``rollout/exploration_rate`` for DQN and QR-DQN, ``rollout/entropy`` for
    the on-policy algorithms, ``train/delta_std`` for ARS), so every run has them on the same interval of
    fires, whatever the console verbosity and ``log_interval`` (SB3 writes its own ``time/fps`` and
    ``rollout/exploration_rate`` only when it dumps its logger, which follows its console table).

    Works with :class:`sb3_wildfire.WildfireVecEnv` and :class:`sb3_wildfire.MixedWildfireVecEnv` (it reads the
    ``score`` and ``episode_components`` infos of a forest's last step; a fire is one forest's episode, whatever
    its team size), with any algorithm.

    :param log_dir: where to write the event file if the model logs to no TensorBoard folder; by default
        the model's own TensorBoard writer is used
    :param stats_window: number of recent fires averaged for the console
    :param start_fire: fires already logged by an earlier part of the run (when resuming), so the x axis
        goes on where it stopped
    :param verbose: 0 silent, 1 a line per 100 fires, 2 a line per fire
    """

    def __init__(self, *, log_dir: str | None = None, stats_window: int = 100, start_fire: int = 0, verbose: int = 0) -> None:
        super().__init__(verbose=verbose)
        check_int("stats_window", stats_window, 1)
        check_int("start_fire", start_fire, 0)
        self.log_dir = log_dir
        self.stats_window = stats_window
        self.n_fires = start_fire
        self.recent_scores: list[float] = []
        self._writer: Any = None
        self._own_writer = False
        self._starts = np.zeros(1, dtype=np.int64)  # the first slot of each forest
        self._ends = np.ones(1, dtype=np.int64)  # and one past its last
        # -log pi(a|s) of the actions taken since the last point, summed, and their number
        self._surprisal, self._actions = 0.0, 0

    def _init_callback(self) -> None:
        self._starts = forest_starts_of(self.training_env)  # forests of one team size or of a mix
        self._ends = np.append(self._starts[1:], self.training_env.num_envs)
        # a model trained elsewhere (rl-zoo3) records its algorithm and env in the files it saves (a mix: its largest grid)
        config = None
        for name in ("reference_config", "config"):
            try:
                (config,) = self.training_env.get_attr(name, [0])
                break
            except AttributeError:
                continue
        if isinstance(config, WildfireConfig):
            stamp_model(self.model, dataclasses.asdict(config))
        for output in self.logger.output_formats:
            if isinstance(output, TensorBoardOutputFormat):
                self._writer = output.writer
                return
        if self.log_dir is None:
            warnings.warn(
                "WildfireMetricsCallback has no TensorBoard folder (create the model with `tensorboard_log=...` or "
                "pass `log_dir=...`): per-fire points are not written, only the means go to SB3's logger",
                UserWarning,
                stacklevel=2,
            )
            return
        from torch.utils.tensorboard import SummaryWriter

        self._writer = SummaryWriter(log_dir=self.log_dir)
        self._own_writer = True

    def _on_step(self) -> bool:
        dones = self.locals["dones"]
        infos = self.locals["infos"]
        log_probs = self.locals.get("log_probs")  # an on-policy algorithm's rollout step
        if log_probs is not None and self._writer is not None:
            self._surprisal -= float(log_probs.sum())
            self._actions += int(log_probs.numel())
        ended = np.flatnonzero(np.asarray(dones)[self._starts]).tolist()
        for forest in ended:
            self._write_fire(infos[self._starts[forest] : self._ends[forest]])
        if ended and self._writer is not None:
            self._write_rates()
        return True

    def _write_rates(self) -> None:
        """Write ``time/fps`` and the model's exploration measure (:data:`EXPLORATION_TAGS`) at this timestep."""
        model: Any = self.model
        elapsed = max((time.time_ns() - model.start_time) / 1e9, sys.float_info.epsilon)  # as SB3's dump_logs
        values: dict[str, float] = {"time/fps": int((self.num_timesteps - model._num_timesteps_at_start) / elapsed)}
        if hasattr(model, "exploration_rate"):
            values["rollout/exploration_rate"] = float(model.exploration_rate)
        elif self._actions:
            values["rollout/entropy"] = self._surprisal / self._actions
            self._surprisal, self._actions = 0.0, 0
        elif hasattr(model, "delta_std_schedule"):
            values["train/delta_std"] = float(model.delta_std_schedule(model._current_progress_remaining))
        for tag, value in values.items():
            self._writer.add_scalar(tag, value, self.num_timesteps)

    def _write_fire(self, slots: list[dict[str, Any]]) -> None:
        first = slots[0]
        self.n_fires += 1
        values = {
            "wildfire/fires": self.n_fires,
            "wildfire/score": first["score"],
            "wildfire/burned_fraction": first["burned_fraction"],
            "wildfire/episode_length": first["episode_length"],
            "wildfire/team_return": sum(info["episode"]["r"] for info in slots),
        }
        for name in first["episode_components"]:  # the env's components, in its order
            values[f"wildfire/reward_{name}"] = sum(info["episode_components"][name] for info in slots)
        if self._writer is not None:
            for tag, value in values.items():
                self._writer.add_scalar(tag, value, self.num_timesteps)
        self.recent_scores = [*self.recent_scores[-(self.stats_window - 1) :], first["score"]]
        self.logger.record("wildfire/score_mean", float(np.mean(self.recent_scores)), exclude="tensorboard")
        self.logger.record("wildfire/fires", self.n_fires, exclude="tensorboard")
        if self.verbose >= 2 or (self.verbose >= 1 and self.n_fires % 100 == 0):
            print(
                f"fire {self.n_fires}: score {first['score']:.3f}, mean of last {len(self.recent_scores)} "
                f"{np.mean(self.recent_scores):.3f}"
            )

    def _on_training_end(self) -> None:
        if self._writer is None:
            return
        self._writer.flush()
        if self._own_writer:
            self._writer.close()
