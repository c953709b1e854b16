"""Callbacks of a training run: periodic checkpoints and a clean stop on SIGINT or SIGTERM."""

from __future__ import annotations

import copy
import random
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from sb3_wildfire.common.validation import check_int
from sb3_wildfire.envs.mixed import MixedWildfireVecEnv
from sb3_wildfire.runs import reward_normalizer_of, save_checkpoint

__all__ = ["CallOnTrainingStart", "RunCheckpointCallback", "StopOnSignalCallback", "UpdateInterrupted"]


class CallOnTrainingStart(BaseCallback):
    """Call ``action()`` once training has started: every callback set up, before the first step.

    A resumed run records its resume in ``config.json`` there, so a resume that fails before (a callback
    that cannot start, a file that does not load) is not recorded.

    :param action: what to call
    :param verbose: 0 silent (it prints nothing)
    """

    def __init__(self, *, action: Callable[[], None], verbose: int = 0) -> None:
        super().__init__(verbose=verbose)
        self.action = action

    def _on_training_start(self) -> None:
        self.action()

    def _on_step(self) -> bool:
        return True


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


class UpdateInterrupted(BaseException):
    """Raised by the signal handler of a training run to cut an on-policy gradient update short.

    A ``BaseException``, like ``KeyboardInterrupt``, so that nothing on the way catches it; the run rolls
    back to :class:`StopOnSignalCallback`'s snapshot and checkpoints that.
    """


class StopOnSignalCallback(BaseCallback):
    """Stop ``learn`` within seconds of ``flag["signum"]`` being set and checkpoint a state that resumes exactly.

    "Exactly": ``--resume`` from that checkpoint repeats the uninterrupted run of the same seed bit for bit.

    Only at the start of a rollout do the weights, the optimizer, the env and the random generators (and
    the replay buffer) hold exactly what the step count says, so that is the state checkpointed:

    - an off-policy algorithm (DQN, QR-DQN) finishes its short rollout (``train_freq`` steps) and its
      gradient steps, and checkpoints at the start of the next rollout;
    - an on-policy algorithm (PPO, A2C, sb3-contrib's) stops at once, mid-rollout or mid-update (a signal
      in the update raises :class:`UpdateInterrupted` from the handler while ``flag["phase"]`` is
      ``"update"``), discards the partial rollout or update, and checkpoints the snapshot taken at the start
      of the rollout: the model as of the end of the last completed update, with its step count, env and
      generators. Timesteps collected after it are collected again on resume.

    :param flag: a dict whose ``"signum"`` a signal handler sets; the callback keeps ``"phase"`` in it
        (``"collect"`` or ``"update"``)
    :param run_dir: the run folder (checkpoints go to ``run_dir/checkpoints``)
    :param fires: a callable returning the fires finished so far (recorded beside the checkpoint)
    :param keep: the newest checkpoints kept (all when ``None``)
    :param verbose: 0 silent, 1 a line when the signal stops training
    """

    def __init__(
        self,
        *,
        flag: dict[str, Any],
        run_dir: Path,
        fires: Callable[[], int] = lambda: 0,
        keep: int | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose=verbose)
        self.flag = flag
        self.run_dir = run_dir
        self.fires = fires
        self.keep = None if keep is None else check_int("keep", keep, 1)
        #: the checkpoint written on the signal, once written
        self.saved: Path | None = None
        self.stopped = False
        self._snapshot: dict[str, Any] | None = None

    def _on_policy(self) -> bool:
        return not isinstance(self.model, OffPolicyAlgorithm)

    def _on_rollout_start(self) -> None:
        if self.flag["signum"] is not None:
            self.checkpoint(rollback=False)  # the state is exact here; the next step stops
            return
        if self._on_policy():
            self._snapshot = self._take_snapshot()  # one assignment: a signal before it keeps the one before
        self.flag["phase"] = "collect"

    def _on_rollout_end(self) -> None:
        if not self._on_policy():
            return
        if self.flag["signum"] is not None:  # came after the rollout's last step: skip the update
            self.flag["phase"] = None
            raise UpdateInterrupted
        self.flag["phase"] = "update"

    def _on_step(self) -> bool:
        if self.flag["signum"] is None:
            return True
        if self.saved is None and not self._on_policy():
            return True  # an off-policy rollout is short: it ends, trains, and the next one checkpoints
        self.stopped = True
        if self.verbose >= 1:
            print(f"Stopping at {self.num_timesteps} timesteps on signal {self.flag['signum']}")
        return False

    def checkpoint(self, rollback: bool) -> Path:
        """Write the checkpoint of the signal (once) and return it.

        :param rollback: whether training stopped mid-rollout or mid-update; an on-policy model is then
            restored to the snapshot of the rollout's start first
        """
        if self.saved is None:
            fires = self.fires()
            if rollback and self._on_policy() and self._snapshot is not None:
                fires = self._restore_snapshot(self._snapshot)
            self.saved = save_checkpoint(self.model, self.run_dir, fires=fires, keep=self.keep)
            if self.verbose >= 1:
                print(f"Checkpoint at {self.model.num_timesteps} timesteps: {self.saved}")
        return self.saved

    def _take_snapshot(self) -> dict[str, Any]:
        """Copy what a rollout and an update change: the model's attributes, weights, optimizer, env and generators."""
        model = self.model
        excluded = {*model._excluded_save_params(), "policy"}
        optimizer = getattr(model.policy, "optimizer", None)  # ARS has none
        env = model.get_env().unwrapped  # type: ignore[union-attr]  # under any wrapper: the slots' own state
        space_rng = getattr(model.action_space, "_np_random", None)
        normalizer = reward_normalizer_of(model)
        return {
            "attributes": {
                name: copy.deepcopy(value)
                for name, value in vars(model).items()
                if name not in excluded and not callable(value)
            },
            "policy": copy.deepcopy(model.policy.state_dict()),
            # RecurrentPPO's memory of each slot, which its zip leaves out (the training state keeps it)
            "lstm": copy.deepcopy(getattr(model, "_last_lstm_states", None)),
            "optimizer": copy.deepcopy(optimizer.state_dict()) if optimizer is not None else None,
            # the reward normalization's running statistics and returns (normalize_reward)
            "reward_normalizer": None if normalizer is None else copy.deepcopy((normalizer.ret_rms, normalizer.returns)),
            "env": copy.deepcopy(_env_state(env)),
            "torch": torch.get_rng_state(),
            "numpy": np.random.get_state(),
            "python": random.getstate(),
            "action_space": None if space_rng is None else copy.deepcopy(space_rng.bit_generator.state),
            "fires": self.fires(),
        }

    def _restore_snapshot(self, snapshot: dict[str, Any]) -> int:
        """Put the model, env and generators back as :meth:`_take_snapshot` found them; return its fires."""
        model = self.model
        vars(model).update(snapshot["attributes"])
        model.policy.load_state_dict(snapshot["policy"])
        if snapshot["optimizer"] is not None:
            model.policy.optimizer.load_state_dict(snapshot["optimizer"])
        if snapshot["lstm"] is not None:
            model._last_lstm_states = snapshot["lstm"]  # type: ignore[attr-defined]
        if snapshot["reward_normalizer"] is not None:
            normalizer = reward_normalizer_of(model)
            normalizer.ret_rms, normalizer.returns = copy.deepcopy(snapshot["reward_normalizer"])
        env = model.get_env().unwrapped  # type: ignore[union-attr]  # under any wrapper: the slots' own state
        _set_env_state(env, snapshot["env"])
        torch.set_rng_state(snapshot["torch"])
        np.random.set_state(snapshot["numpy"])
        random.setstate(snapshot["python"])
        if snapshot["action_space"] is not None:
            model.action_space.np_random.bit_generator.state = snapshot["action_space"]
        return int(snapshot["fires"])


#: The attributes of a :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` that its steps change.
_ENV_STATE = ("sim", "_returns", "_component_sums", "reset_infos")


def _env_state(env: Any) -> dict[str, Any]:
    """Return the :data:`_ENV_STATE` attributes of ``env`` (not copied); a mixed env's each config's under ``"envs"``."""
    state = {name: getattr(env, name) for name in _ENV_STATE if hasattr(env, name)}
    if isinstance(env, MixedWildfireVecEnv):
        state["envs"] = [_env_state(part) for part in env.envs]
    return state


def _set_env_state(env: Any, state: dict[str, Any]) -> None:
    """Put back what :func:`_env_state` returned (a copy of it) into ``env``."""
    for name, value in state.items():
        if name == "envs":
            for part, part_state in zip(env.envs, value, strict=True):
                _set_env_state(part, part_state)
        else:
            setattr(env, name, value)
