"""Heuristic-guided MADQN: DQN (and QR-DQN) whose exploration and replay buffer a heuristic helps.

The second future-work line of the multi-UAV wildfire containment study, "hybrid approaches that combine
reinforcement learning with heuristic guidance", as a plugin for SB3's off-policy algorithms. Three kinds
of guidance, each off by default and each a constructor keyword (so it is saved with the model):

- **Guided exploration** (``guide``, ``guide_fraction``, ``guide_decay``): where DQN explores (its
  epsilon draw, or the warm-up before ``learning_starts``), each slot takes the heuristic's action with
  probability ``guide_fraction`` instead of the uniform random one. With ``guide_decay > 0`` the
  fraction falls linearly to 0 over that share of training (the share of ``total_timesteps``, as
  ``exploration_fraction``). The heuristic is ``"greedy"`` (:class:`~sb3_wildfire.baselines.GreedyPolicy`,
  from the drone's own raw observation: the tuned preset scales features inside the policy network, not
  in the env) or ``"oracle"`` (:class:`~sb3_wildfire.baselines.OraclePolicy`, the full map read through the
  training :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv`: training-time information only; the
  trained Q-network acts on the 15 features, and evaluation never calls the heuristic). SB3's DQN
  draws epsilon once per vector step (every slot explores, or none); the guide decides slot by slot.
- **Demonstrations** (``demo_fires``, ``protect_demos``): before the first timestep, ``demo_fires`` whole
  fires played by the ``guide`` heuristic (``guide_fraction=0`` for demonstrations without guided
  exploration; ``guide="none"`` cannot play them) on a separate vector env of the same
  environment are written to a :class:`DemoReplayBuffer`, one transition per drone per step, with the
  terminal observation as ``next_obs`` on the last step and SB3's timeout handling. They do not count
  towards ``num_timesteps``. Unprotected (default), they are the oldest entries of the buffer and leave it
  as SB3's ring would overwrite them (once ``buffer_size`` transitions came after them, they are gone);
  protected, they are kept for good, beside the ring, and sampled uniformly with it.
- **Large-margin imitation loss** (``margin_weight``, ``margin``; DQN only): DQfD's supervised loss
  (Hester et al. 2018), ``J_E = max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E)`` with ``l = margin`` for
  ``a != a_E`` and 0 otherwise, averaged over the demonstration rows of each batch and added to the TD
  loss with weight ``margin_weight``.
- **Pre-training** (``pretrain_steps``): DQfD's pre-training phase (Hester et al. 2018): after the
  demonstrations are played and before the first environment step, ``pretrain_steps`` gradient steps of
  the algorithm's own loss (with the margin loss where ``margin_weight > 0``) on batches of
  demonstrations only, the target network copied every :data:`PRETRAIN_TARGET_INTERVAL` steps and at the
  end. They count in ``_n_updates``, not in ``num_timesteps``.

Randomness: SB3's own draws (the global NumPy generator for epsilon and uniform actions, the env's
generator) are left exactly as DQN makes them; every guidance decision (which slots follow the heuristic,
the heuristic's tie-breaks, the demonstration fires' seed) comes from the model's own generator, seeded
with ``[seed, GUIDE_STREAM]`` in ``set_random_seed`` and saved with the model (``_guide_rng_state``), so a
seeded guided run repeats bit for bit and ``guide_fraction=0`` is DQN bit for bit. Unguided training
(``sb3-wildfire train`` without guidance) builds SB3's own ``DQN``, untouched.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from torch.nn import functional as F

from sb3_wildfire.common.guidance import GUIDE_KWARGS, GUIDE_STREAM, GUIDES, check_guidance
from sb3_wildfire.common.validation import check_bool

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_wildfire.baselines import BaselinePolicy
    from sb3_wildfire.envs.vec_env import WildfireVecEnv

__all__ = [
    "GUIDES",
    "GUIDE_KWARGS",
    "GUIDE_STREAM",
    "DemoReplayBuffer",
    "GuidanceMixin",
    "GuidedDQN",
    "check_guidance",
]

#: Most forests the demonstrations are played on at once.
DEMO_FORESTS = 16
#: Gradient steps between target-network copies during pre-training.
PRETRAIN_TARGET_INTERVAL = 250


def wildfire_vec_env(env: VecEnv | None) -> WildfireVecEnv:
    """Return the :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` under ``env``'s wrappers."""
    from sb3_wildfire.envs.vec_env import WildfireVecEnv

    while isinstance(env, VecEnvWrapper):
        env = env.venv
    if not isinstance(env, WildfireVecEnv):
        raise TypeError(
            f"the oracle and the demonstrations need a WildfireVecEnv (the parameter-sharing env), got {type(env).__name__}"
        )
    return env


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


class GuidanceMixin:
    """Guided exploration, demonstrations and the margin loss for an SB3 DQN-style algorithm.

    Put it before the algorithm class (``class GuidedDQN(GuidanceMixin, DQN)``); the keywords are
    described in the module docstring and checked by :func:`check_guidance`.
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
    _heuristic: BaselinePolicy | None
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

    def _make_heuristic(self, name: str, env: VecEnv | None) -> BaselinePolicy:
        from sb3_wildfire.baselines import GreedyPolicy, OraclePolicy

        heuristic: BaselinePolicy
        heuristic = OraclePolicy(wildfire_vec_env(env)) if name == "oracle" else GreedyPolicy()
        heuristic.rng = self._guide_rng  # one generator for every guidance decision
        return heuristic

    def heuristic_actions(self, observations: np.ndarray) -> np.ndarray:
        """Return the guide's action for every slot of the training env, from its raw ``observations``."""
        if self._heuristic is None or (self.guide == "oracle" and self._heuristic.env is not wildfire_vec_env(self.env)):  # type: ignore[attr-defined]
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
        from sb3_wildfire.envs.vec_env import WildfireVecEnv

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


class GuidedDQN(GuidanceMixin, DQN):
    """SB3's ``DQN`` with heuristic guidance (the module docstring says what each keyword does).

    :param policy: as ``DQN``
    :param env: the :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` (any VecEnv with ``guide="greedy"``
        and no demonstrations)
    :param guide: ``"none"``, ``"greedy"`` or ``"oracle"``: the heuristic behind exploration
    :param guide_fraction: share of exploratory actions the heuristic takes, in [0, 1]
    :param guide_decay: share of training over which that share falls linearly to 0 (0: constant)
    :param demo_fires: fires played by the heuristic into the replay buffer before learning
    :param protect_demos: keep the demonstrations in the buffer for good
    :param margin_weight: weight of DQfD's large-margin loss on demonstration rows (0: off)
    :param margin: the margin ``l`` of that loss
    :param pretrain_steps: gradient steps on the demonstrations alone before the first environment step
    :param kwargs: ``DQN``'s other keyword arguments
    """

    def __init__(
        self,
        policy: Any,
        env: Any,
        guide: str = "none",
        guide_fraction: float = 1.0,
        guide_decay: float = 0.0,
        demo_fires: int = 0,
        protect_demos: bool = False,
        margin_weight: float = 0.0,
        margin: float = 0.8,
        pretrain_steps: int = 0,
        **kwargs: Any,
    ) -> None:
        self._init_guidance(
            guide=guide,
            guide_fraction=guide_fraction,
            guide_decay=guide_decay,
            demo_fires=demo_fires,
            protect_demos=protect_demos,
            margin_weight=margin_weight,
            margin=margin,
            pretrain_steps=pretrain_steps,
        )
        super().__init__(policy, env, **kwargs)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """DQN's training step; with ``margin_weight > 0``, plus the margin loss on demonstration rows."""
        if self.margin_weight == 0:
            return super().train(gradient_steps, batch_size)
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        losses, margin_losses = [], []
        for _ in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            with th.no_grad():
                next_q_values, _ = self.q_net_target(replay_data.next_observations).max(dim=1)
                target_q_values = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values.reshape(-1, 1)
            all_q_values = self.q_net(replay_data.observations)
            current_q_values = th.gather(all_q_values, dim=1, index=replay_data.actions.long())
            loss = F.smooth_l1_loss(current_q_values, target_q_values)
            margin_loss = self._margin_loss(all_q_values, replay_data.actions)
            if margin_loss is not None:
                loss = loss + self.margin_weight * margin_loss
                margin_losses.append(margin_loss.item())
            losses.append(loss.item())
            self.policy.optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))
        if margin_losses:
            self.logger.record("train/margin_loss", np.mean(margin_losses))


_CONTRIB_CLASSES: dict[str, type] = {}


def _guided_qrdqn() -> type:
    """Build :class:`GuidedQRDQN` on first use (sb3-contrib is an extra)."""
    if "GuidedQRDQN" in _CONTRIB_CLASSES:
        return _CONTRIB_CLASSES["GuidedQRDQN"]
    from sb3_contrib import QRDQN

    class GuidedQRDQN(GuidanceMixin, QRDQN):
        """sb3-contrib's ``QRDQN`` with guided exploration and demonstrations (no margin loss).

        Keywords as :class:`GuidedDQN`, except ``margin_weight``, which must stay 0.
        """

        def __init__(
            self,
            policy: Any,
            env: Any,
            guide: str = "none",
            guide_fraction: float = 1.0,
            guide_decay: float = 0.0,
            demo_fires: int = 0,
            protect_demos: bool = False,
            margin_weight: float = 0.0,
            margin: float = 0.8,
            pretrain_steps: int = 0,
            **kwargs: Any,
        ) -> None:
            if margin_weight:
                raise ValueError(
                    f"`margin_weight` must be 0 for QR-DQN (the margin loss is built for DQN), got {margin_weight}"
                )
            self._init_guidance(
                guide=guide,
                guide_fraction=guide_fraction,
                guide_decay=guide_decay,
                demo_fires=demo_fires,
                protect_demos=protect_demos,
                margin_weight=margin_weight,
                margin=margin,
                pretrain_steps=pretrain_steps,
            )
            super().__init__(policy, env, **kwargs)

    GuidedQRDQN.__module__ = __name__
    _CONTRIB_CLASSES["GuidedQRDQN"] = GuidedQRDQN
    return GuidedQRDQN


def __getattr__(name: str) -> Any:
    if name == "GuidedQRDQN":
        return _guided_qrdqn()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
