"""Feature extractors for the MADQN's policy (Stable-Baselines3's ``features_extractor_class``)."""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import FlattenExtractor

__all__ = ["ScaledObservation"]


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
