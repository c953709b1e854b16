"""Callbacks of a training run: periodic checkpoints and a clean stop on SIGINT or SIGTERM."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from sb3_wildfire.common.validation import check_int
from sb3_wildfire.runs import save_checkpoint

__all__ = ["RunCheckpointCallback", "StopOnSignalCallback"]


class RunCheckpointCallback(BaseCallback):
    """Save a checkpoint of the run (model, replay buffer, fires) every ``save_freq`` timesteps.

    A checkpoint is written at the start of the rollout that follows the one in which ``num_timesteps``
    passed a multiple of ``save_freq``: SB3 stores a step's transitions after the step's callbacks and
    trains after the rollout, so only then do the replay buffer and the weights hold exactly the
    transitions and the gradient steps of the step count (and an on-policy rollout is never half
    collected). Counting multiples of the timestep, not calls, keeps a resumed run on the cadence of the
    original one.

    :param run_dir: the run folder (checkpoints go to ``run_dir/checkpoints``)
    :param save_freq: timesteps between checkpoints
    :param fires: a callable returning the fires finished so far (recorded beside each checkpoint)
    :param keep: the newest checkpoints kept (all when ``None``)
    :param verbose: 0 silent, 1 a line per checkpoint
    """

    def __init__(
        self,
        *,
        run_dir: Path,
        save_freq: int,
        fires: Callable[[], int] = lambda: 0,
        keep: int | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose=verbose)
        self.run_dir = run_dir
        self.save_freq = check_int("save_freq", save_freq, 1)
        self.fires = fires
        self.keep = None if keep is None else check_int("keep", keep, 1)
        self._saved = 0

    def _on_training_start(self) -> None:
        self._saved = self.num_timesteps // self.save_freq

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        if self.num_timesteps // self.save_freq > self._saved:
            self._saved = self.num_timesteps // self.save_freq
            path = save_checkpoint(self.model, self.run_dir, fires=self.fires(), keep=self.keep)
            if self.verbose >= 1:
                print(f"Checkpoint at {self.num_timesteps} timesteps: {path}")


class StopOnSignalCallback(BaseCallback):
    """End ``learn`` cleanly at the next step once ``flag["signum"]`` is set (by a signal handler).

    :param flag: a dict whose ``"signum"`` a signal handler sets
    :param verbose: 0 silent, 1 a line when the signal stops training
    """

    def __init__(self, *, flag: dict[str, int | None], verbose: int = 0) -> None:
        super().__init__(verbose=verbose)
        self.flag = flag

    def _on_step(self) -> bool:
        if self.flag["signum"] is None:
            return True
        if isinstance(self.model, OffPolicyAlgorithm) and "replay_buffer" in self.locals:
            # SB3 stops before storing this step's transition, though it already counted the step: store it,
            # as collect_rollouts would have, so the checkpoint's buffer matches its step count
            loc = self.locals
            self.model._update_info_buffer(loc["infos"], loc["dones"])
            self.model._store_transition(
                loc["replay_buffer"], loc["buffer_actions"], loc["new_obs"], loc["rewards"], loc["dones"], loc["infos"]
            )
        if self.verbose >= 1:
            print(f"Stopping at {self.num_timesteps} timesteps on signal {self.flag['signum']}")
        return False
