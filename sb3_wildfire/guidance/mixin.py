"""What every guided algorithm shares: guided exploration, demonstrations, pre-training and the margin loss."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from sb3_wildfire.envs.heuristics import HEURISTICS, HeuristicPolicy, make_heuristic
from sb3_wildfire.envs.vec_env import WildfireVecEnv
from sb3_wildfire.guidance.buffers import DemoReplayBuffer
from sb3_wildfire.guidance.config import DEMO_FORESTS, GUIDE_STREAM, PRETRAIN_TARGET_INTERVAL, check_guidance

__all__ = ["GuidanceMixin", "wildfire_vec_env"]


def wildfire_vec_env(env: VecEnv | None) -> WildfireVecEnv:
    """Return the :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` under ``env``'s wrappers."""
    while isinstance(env, VecEnvWrapper):
        env = env.venv
    if not isinstance(env, WildfireVecEnv):
        raise TypeError(
            "full-map heuristics and the demonstrations need a WildfireVecEnv (the parameter-sharing env), "
            f"got {type(env).__name__}"
        )
    return env


class GuidanceMixin:
    """Guided exploration, demonstrations and the margin loss for an SB3 DQN-style algorithm.

    Put it before the algorithm class (``class GuidedDQN(GuidanceMixin, DQN)``); the keywords are
    described in ``GUIDE_HELP`` and docs/guides/guidance.md, and checked by :func:`check_guidance`.
    """

    guide: str
    guide_fraction: float
    guide_decay: float
    demo_fires: int
    protect_demos: bool
    margin_weight: float
    margin: float
    pretrain_steps: int
    demo_lengths: list[int]
    _guide_rng: np.random.Generator
    _guide_rng_state: dict[str, Any] | None
    _heuristic: HeuristicPolicy | None
    _explored: bool
    # the algorithm's own attributes
    num_timesteps: int
    _current_progress_remaining: float
    _last_obs: Any
    env: VecEnv | None
    replay_buffer: ReplayBuffer | None
    replay_buffer_class: type[ReplayBuffer] | None
    replay_buffer_kwargs: dict[str, Any]
    exploration_rate: float
    batch_size: int
    _n_updates: int
    policy: Any
    action_space: spaces.Space
    _vec_normalize_env: Any

    def _init_guidance(self, **guidance: Any) -> None:
        for name, value in check_guidance(**guidance).items():
            setattr(self, name, value)
        self.demo_lengths = []
        self._guide_rng_state = None
        self._heuristic = None
        self._explored = False

    def _setup_guided_buffer(self) -> None:
        """Use a :class:`DemoReplayBuffer` where demonstrations are asked for (before SB3 builds the buffer)."""
        if self.demo_fires == 0 and self.margin_weight == 0:
            return
        if self.replay_buffer_class is None:
            self.replay_buffer_class = DemoReplayBuffer
        if not issubclass(self.replay_buffer_class, DemoReplayBuffer):
            raise ValueError(
                f"`demo_fires` and `margin_weight` need a DemoReplayBuffer, got `replay_buffer_class` "
                f"{self.replay_buffer_class.__name__}"
            )
        self.replay_buffer_kwargs = {**(self.replay_buffer_kwargs or {}), "protect_demos": self.protect_demos}

    def _setup_model(self) -> None:
        """Build the algorithm's model (with a :class:`DemoReplayBuffer` where needed), then restore the guide's generator."""
        self._setup_guided_buffer()
        super()._setup_model()  # type: ignore[misc]
        self._restore_guide_rng()

    def _restore_guide_rng(self) -> None:
        if self._guide_rng_state is not None:  # a loaded model continues its own generator
            self._guide_rng.bit_generator.state = self._guide_rng_state

    def set_random_seed(self, seed: int | None = None) -> None:
        """Seed SB3's generators as the algorithm does, and the guidance generator with ``[seed, GUIDE_STREAM]``."""
        super().set_random_seed(seed)  # type: ignore[misc]
        self._guide_rng = np.random.default_rng(None if seed is None else [seed, GUIDE_STREAM])
        self._heuristic = None

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_guide_rng", "_heuristic", "_explored"]  # type: ignore[misc]

    def save(self, *args: Any, **kwargs: Any) -> None:
        """Save as SB3 does, with the guidance generator's state."""
        self._guide_rng_state = dict(self._guide_rng.bit_generator.state)
        super().save(*args, **kwargs)  # type: ignore[misc]

    # ------------------------------------------------------------------ exploration
    def current_guide_fraction(self) -> float:
        """Return the share of exploratory actions the heuristic takes now (0 after ``guide_decay`` of training)."""
        if self.guide == "none":
            return 0.0
        if self.guide_decay <= 0:
            return self.guide_fraction
        progress = 1.0 - self._current_progress_remaining
        return self.guide_fraction * max(0.0, 1.0 - progress / self.guide_decay)

    def _make_heuristic(self, name: str, env: VecEnv | None) -> HeuristicPolicy:
        """Return the registered heuristic ``name``, drawing from the guide's generator (one for every decision)."""
        heuristic = make_heuristic(name, wildfire_vec_env(env) if HEURISTICS[name].full_map else None)
        heuristic.rng = self._guide_rng  # one generator for every guidance decision
        return heuristic

    def heuristic_actions(self, observations: np.ndarray) -> np.ndarray:
        """Return the guide's action for every slot of the training env, from its raw ``observations``."""
        stale = HEURISTICS[self.guide].full_map and getattr(self._heuristic, "env", None) is not wildfire_vec_env(self.env)
        if self._heuristic is None or stale:
            self._heuristic = self._make_heuristic(self.guide, self.env)
        return np.asarray(self._heuristic.predict(observations)[0])

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """DQN's epsilon-greedy ``predict``, the same draws, which also records whether it explored."""
        if not deterministic and np.random.rand() < self.exploration_rate:
            self._explored = True
            if self.policy.is_vectorized_observation(observation):
                if isinstance(observation, dict):
                    n_batch = observation[next(iter(observation.keys()))].shape[0]
                else:
                    n_batch = observation.shape[0]
                action = np.array([self.action_space.sample() for _ in range(n_batch)])
            else:
                action = np.array(self.action_space.sample())
        else:
            action, state = self.policy.predict(observation, state, episode_start, deterministic)
        return action, state

    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """SB3's action, where it explores replaced slot by slot by the heuristic's (prob. the guide fraction)."""
        self._explored = False
        action, buffer_action = super()._sample_action(learning_starts, action_noise, n_envs)  # type: ignore[misc]
        explored = self._explored or self.num_timesteps < learning_starts
        fraction = self.current_guide_fraction() if explored else 0.0
        if fraction <= 0:
            return action, buffer_action
        follow = self._guide_rng.random(n_envs) < fraction
        if follow.any():
            observations = self._vec_normalize_env.get_original_obs() if self._vec_normalize_env else self._last_obs
            guided = self.heuristic_actions(observations).astype(action.dtype).reshape(action.shape)
            action = np.where(follow.reshape((-1,) + (1,) * (action.ndim - 1)), guided, action)
        return action, action.copy()

    # ------------------------------------------------------------------ demonstrations
    def _setup_learn(self, total_timesteps: int, *args: Any, **kwargs: Any) -> tuple[int, Any]:
        result = super()._setup_learn(total_timesteps, *args, **kwargs)  # type: ignore[misc]
        buffer = self.replay_buffer
        if self.demo_fires and self.num_timesteps == 0 and isinstance(buffer, DemoReplayBuffer) and buffer.n_demos == 0:
            self.play_demonstrations()
            if self.pretrain_steps:
                self.pretrain()
        return result

    def pretrain(self, steps: int | None = None) -> None:
        """Take ``steps`` (default ``pretrain_steps``) gradient steps on demonstrations only (DQfD's pre-training).

        The algorithm's own ``train`` runs on batches the :class:`DemoReplayBuffer` draws from its
        demonstrations alone; the target network is copied from the online one every
        :data:`PRETRAIN_TARGET_INTERVAL` steps and at the end.
        """
        from stable_baselines3.common.utils import polyak_update

        buffer = self.replay_buffer
        assert isinstance(buffer, DemoReplayBuffer)
        steps = self.pretrain_steps if steps is None else steps
        name = "q_net" if hasattr(self, "q_net") else "quantile_net"  # DQN's networks, or QR-DQN's
        online, target = getattr(self, name), getattr(self, f"{name}_target")
        buffer.demos_only = True
        try:
            done = 0
            while done < steps:
                chunk = min(PRETRAIN_TARGET_INTERVAL, steps - done)
                self.train(gradient_steps=chunk, batch_size=self.batch_size)  # type: ignore[attr-defined]
                polyak_update(online.parameters(), target.parameters(), 1.0)
                done += chunk
        finally:
            buffer.demos_only = False

    def play_demonstrations(self) -> int:
        """Write ``demo_fires`` fires played by the heuristic to the replay buffer; return the transitions written.

        The fires are played on a new :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` of the training
        env's configuration (up to :data:`DEMO_FORESTS` forests at once), seeded from the guidance
        generator; each transition is one drone's step, ``next_obs`` the terminal observation on a fire's
        last step. ``demo_lengths`` records each fire's length.
        """
        buffer = self.replay_buffer
        assert isinstance(buffer, DemoReplayBuffer)
        config = wildfire_vec_env(self.env).config
        n_forests = min(self.demo_fires, DEMO_FORESTS)
        env = WildfireVecEnv(n_envs=n_forests, seed=int(self._guide_rng.integers(2**32)), **dataclasses.asdict(config))
        heuristic = self._make_heuristic(self.guide, env)
        n_drones = env.n_drones
        recording = np.ones(n_forests, dtype=bool)
        started, written = n_forests, 0
        observations = np.asarray(env.reset())
        while recording.any():
            actions = np.asarray(heuristic.predict(observations)[0])
            stepped, rewards, dones, infos = env.step(actions)
            new_observations = np.asarray(stepped)
            next_observations = new_observations.copy()
            for slot in np.flatnonzero(dones):
                next_observations[slot] = infos[slot]["terminal_observation"]
            timeouts = np.array([info.get("TimeLimit.truncated", False) for info in infos])
            keep = np.repeat(recording, n_drones)
            buffer.add_demonstrations(
                observations[keep], next_observations[keep], actions[keep], rewards[keep], dones[keep], timeouts[keep]
            )
            written += int(keep.sum())
            for forest in np.flatnonzero(dones[::n_drones]):
                if recording[forest]:
                    self.demo_lengths.append(int(infos[forest * n_drones]["episode_length"]))
                    recording[forest] = started < self.demo_fires
                    started += int(recording[forest])
            observations = new_observations
        env.close()
        return written

    # ------------------------------------------------------------------ margin loss
    def _margin_loss(self, q_values: th.Tensor, actions: th.Tensor) -> th.Tensor | None:
        """DQfD's large-margin loss over the demonstration rows of the last batch (``None`` without any)."""
        buffer = self.replay_buffer
        mask = getattr(buffer, "last_demo_mask", None)
        if mask is None or not mask.any():
            return None
        rows = th.as_tensor(mask, device=q_values.device)
        q_demo, a_demo = q_values[rows], actions[rows].long()
        margins = th.full_like(q_demo, self.margin)
        margins.scatter_(1, a_demo, 0.0)
        return ((q_demo + margins).max(dim=1).values - q_demo.gather(1, a_demo).squeeze(1)).mean()
