"""The replay buffer of the guided algorithms: SB3's ring plus a store of demonstration transitions."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from sb3_wildfire.common.validation import check_bool

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecNormalize

__all__ = ["DemoReplayBuffer"]


def _demo_array(name: str, what: str) -> property:
    """Return the property of the demonstration array ``name``: the filled rows of its storage.

    Setting it (a checkpoint's whole array) makes that array the storage.
    """

    def get(self: DemoReplayBuffer) -> np.ndarray:
        return self._demo_store[name][: self._demo_sizes[name]]

    def set(self: DemoReplayBuffer, value: np.ndarray) -> None:
        self._demo_store[name] = np.asarray(value)
        self._demo_sizes[name] = len(self._demo_store[name])

    return property(get, set, doc=f"The demonstrations' {what}, one row per drone-step.")


class DemoReplayBuffer(ReplayBuffer):
    """SB3's ``ReplayBuffer`` plus a store of demonstration transitions, one row per drone-step.

    The demonstrations are kept apart from the ring (so ``buffer_size`` and the ring's rows of ``n_envs``
    slots are SB3's), and a batch samples uniformly over the live demonstrations and the ring's filled
    rows together. Unprotected, the demonstrations count as the oldest entries of one buffer of
    ``buffer_size`` transitions: as the ring fills, the oldest of them drop out (all are gone when it is
    full). Protected, they stay for good. ``last_demo_mask`` says which rows of the last batch were
    demonstrations (the margin loss reads it). Memory-optimised buffers are not supported.

    :param protect_demos: keep the demonstrations for good
    """

    #: The demonstration arrays (saved in checkpoints beside SB3's).
    DEMO_ARRAYS = ("demo_observations", "demo_next_observations", "demo_actions", "demo_rewards", "demo_dones")
    demo_observations = _demo_array("demo_observations", "observations")
    demo_next_observations = _demo_array("demo_next_observations", "next observations")
    demo_actions = _demo_array("demo_actions", "actions")
    demo_rewards = _demo_array("demo_rewards", "rewards")
    demo_dones = _demo_array("demo_dones", "dones (0 where a time limit cut the fire)")

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        protect_demos: bool = False,
    ) -> None:
        if optimize_memory_usage:
            raise ValueError("DemoReplayBuffer does not support `optimize_memory_usage=True`")
        super().__init__(
            buffer_size, observation_space, action_space, device, n_envs, optimize_memory_usage, handle_timeout_termination
        )
        self.protect_demos = check_bool("protect_demos", protect_demos)
        self._demo_store: dict[str, np.ndarray] = {}
        self._demo_sizes: dict[str, int] = {}
        self.demo_observations = np.zeros((0, *self.obs_shape), dtype=observation_space.dtype)
        self.demo_next_observations = np.zeros((0, *self.obs_shape), dtype=observation_space.dtype)
        self.demo_actions = np.zeros((0, self.action_dim), dtype=self.actions.dtype)
        self.demo_rewards = np.zeros((0,), dtype=np.float32)
        self.demo_dones = np.zeros((0,), dtype=np.float32)
        self.last_demo_mask = np.zeros(0, dtype=bool)
        #: Sample demonstrations only (pre-training), whatever the ring holds.
        self.demos_only = False

    @property
    def n_demos(self) -> int:
        """Number of demonstration transitions stored."""
        return len(self.demo_rewards)

    def live_demos(self) -> int:
        """Return how many demonstrations are still sampled (the newest ones, when unprotected)."""
        if self.protect_demos:
            return self.n_demos
        filled = (self.buffer_size if self.full else self.pos) * self.n_envs
        return max(0, min(self.n_demos, self.buffer_size * self.n_envs - filled))

    def add_demonstrations(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        dones: np.ndarray,
        timeouts: np.ndarray,
    ) -> None:
        """Append transitions (one per row); ``dones`` cut by a time limit are not terminal, as in SB3."""
        dones = np.asarray(dones, dtype=np.float32)
        if self.handle_timeout_termination:
            dones = dones * (1.0 - np.asarray(timeouts, dtype=np.float32))
        self._append_demos("demo_observations", np.asarray(obs).reshape(-1, *self.obs_shape))
        self._append_demos("demo_next_observations", np.asarray(next_obs).reshape(-1, *self.obs_shape))
        self._append_demos("demo_actions", np.asarray(actions).reshape(-1, self.action_dim))
        self._append_demos("demo_rewards", np.asarray(rewards, dtype=np.float32).reshape(-1))
        self._append_demos("demo_dones", dones.reshape(-1))

    def _append_demos(self, name: str, rows: np.ndarray) -> None:
        """Append ``rows`` to the demonstration array ``name``, in place, doubling its storage when full.

        A fire's steps are appended one at a time, so copying the whole store at every step (as
        ``np.concatenate`` does) would cost time quadratic in the number of demonstrations; doubling
        costs amortised constant time per row.
        """
        store, size = self._demo_store[name], self._demo_sizes[name]
        end = size + len(rows)
        if end > len(store):
            grown = np.empty((max(end, 2 * len(store), 1024), *store.shape[1:]), dtype=store.dtype)
            grown[:size] = store[:size]
            store = self._demo_store[name] = grown
        store[size:end] = rows
        self._demo_sizes[name] = end

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> ReplayBufferSamples:
        """Sample uniformly over the live demonstrations and the ring (SB3's own sampling when none is live)."""
        live = self.n_demos if self.demos_only else self.live_demos()
        if self.demos_only and live == 0:
            raise ValueError("pre-training needs demonstrations in the buffer, and there are none")
        if live == 0:
            samples = super().sample(batch_size, env=env)
            self.last_demo_mask = np.zeros(batch_size, dtype=bool)
            return samples
        ring = 0 if self.demos_only else (self.buffer_size if self.full else self.pos) * self.n_envs
        index = np.random.randint(0, live + ring, size=batch_size)
        demo = index < live
        demo_rows = index[demo] + self.n_demos - live
        ring_index = index[~demo] - live
        rows, slots = ring_index // self.n_envs, ring_index % self.n_envs
        observations = np.empty((batch_size, *self.obs_shape), dtype=self.observations.dtype)
        next_observations = np.empty_like(observations)
        actions = np.empty((batch_size, self.action_dim), dtype=self.actions.dtype)
        rewards = np.empty((batch_size, 1), dtype=np.float32)
        dones = np.empty((batch_size, 1), dtype=np.float32)
        observations[demo], observations[~demo] = self.demo_observations[demo_rows], self.observations[rows, slots]
        next_observations[demo] = self.demo_next_observations[demo_rows]
        next_observations[~demo] = self.next_observations[rows, slots]
        actions[demo], actions[~demo] = self.demo_actions[demo_rows], self.actions[rows, slots]
        rewards[demo, 0], rewards[~demo, 0] = self.demo_rewards[demo_rows], self.rewards[rows, slots]
        dones[demo, 0] = self.demo_dones[demo_rows]
        dones[~demo, 0] = self.dones[rows, slots] * (1 - self.timeouts[rows, slots])
        self.last_demo_mask = demo
        data = (
            self._normalize_obs(observations, env),
            actions,
            self._normalize_obs(next_observations, env),
            dones,
            self._normalize_reward(rewards, env),
        )
        return ReplayBufferSamples(*(self.to_torch(np.asarray(array)) for array in data))


DemoReplayBuffer.__module__ = "sb3_wildfire.guidance"  # the path saved models name (stable across the layout)
