"""The paper's MADQN network and hyperparameters, as Stable-Baselines3 keyword arguments.

With :func:`sb3_wildfire.make_vec_env` every drone is one slot of the vector env, so ``DQN`` built with
these arguments is the paper's MADQN: one Q-network and one target network shared by all drones (two
hidden layers of 512 and 256 ReLU units), trained from one replay buffer that every drone feeds::

    from stable_baselines3 import DQN
    from sb3_wildfire import make_vec_env
    from sb3_wildfire.policies import PAPER_DQN_KWARGS

    model = DQN("MlpPolicy", make_vec_env(n_envs=8, seed=0), seed=0, **PAPER_DQN_KWARGS)

:func:`tuned_dqn_kwargs` gives our settings, which keep the paper's network and reach its score far sooner.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import FlattenExtractor
from torch import nn

__all__ = ["MADQN_POLICY_KWARGS", "PAPER_DQN_KWARGS", "ScaledObservation", "observation_scale", "tuned_dqn_kwargs"]

#: Two fully connected hidden layers of 512 and 256 ReLU units (PAPER.md section II-B).
MADQN_POLICY_KWARGS: dict[str, Any] = {"net_arch": [512, 256], "activation_fn": nn.ReLU}

#: The paper's random-search optimum: learning rate 1e-4, discount 0.98, epsilon fixed at 0.15, batch 32.
#: Everything the paper does not state keeps SB3's ``DQN`` default.
PAPER_DQN_KWARGS: dict[str, Any] = {
    "learning_rate": 1e-4,
    "gamma": 0.98,
    "exploration_initial_eps": 0.15,
    "exploration_final_eps": 0.15,
    "batch_size": 32,
    "policy_kwargs": MADQN_POLICY_KWARGS,
}


class ScaledObservation(FlattenExtractor):
    """Flatten, then multiply each feature by a fixed scale (saved with the model, so ``DQN.load`` restores it).

    :param observation_space: the observation space
    :param scale: one factor per feature (default: all 1)
    """

    def __init__(self, observation_space: spaces.Space, scale: list[float] | None = None) -> None:
        super().__init__(observation_space)
        size = int(np.prod(observation_space.shape or (1,)))
        scale = [1.0] * size if scale is None else list(scale)
        if len(scale) != size:
            raise ValueError(f"`scale` must have {size} factors, one per feature, got {len(scale)}")
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.flatten(observations) * self.scale


def observation_scale(grid_size: int = 32) -> list[float]:
    """Offsets and distances (features 0-4) in units of half the grid; the help flag and the temperature map
    (features 5-14, already of order 1) unchanged."""
    return [2.0 / grid_size] * 5 + [1.0] * 10


def tuned_dqn_kwargs(total_timesteps: int, grid_size: int = 32) -> dict[str, Any]:
    """Our DQN settings for the shared MADQN, which reach the paper's 0.90 in minutes (``docs/results.md``).

    Against :data:`PAPER_DQN_KWARGS`: observations scaled to order 1 (:func:`observation_scale`), discount
    0.90 (not 0.98), batch 128, four gradient steps per vector step (``train_freq=1``), a target network
    copied every 20,000 timesteps, and exploration decaying linearly from 1.0 to 0.05 over the first 150,000
    timesteps (hence the dependence on ``total_timesteps``). Network (512-256 ReLU) and learning rate (1e-4)
    are the paper's.
    """
    if total_timesteps < 1:
        raise ValueError(f"`total_timesteps` must be >= 1, got {total_timesteps}")
    return {
        "learning_rate": 1e-4,
        "gamma": 0.90,
        "batch_size": 128,
        "buffer_size": 1_000_000,
        "learning_starts": 100,
        "train_freq": 1,
        "gradient_steps": 4,
        "target_update_interval": 20_000,
        "exploration_initial_eps": 1.0,
        "exploration_final_eps": 0.05,
        "exploration_fraction": min(1.0, 150_000 / total_timesteps),
        "policy_kwargs": {
            **MADQN_POLICY_KWARGS,
            "features_extractor_class": ScaledObservation,
            "features_extractor_kwargs": {"scale": observation_scale(grid_size)},
        },
    }
