"""Feature extractors for the MADQN's policy (Stable-Baselines3's ``features_extractor_class``)."""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import FlattenExtractor

from sb3_wildfire.common.validation import check_int
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.drones import N_FEATURES

__all__ = ["ScaledObservation", "grid_scale", "observation_scale"]


def observation_scale(grid_size: int = 32, weather: WildfireConfig | None = None) -> list[float]:
    """Return one factor per feature: offsets and distances (features 0-4) in units of half the grid.

    The help flag and the temperature map (features 5-14) are already of order 1 and keep factor 1. With
    ``weather`` (an env's config whose drones sense the weather), its features follow: the wind in units
    of 10 m/s, the moisture and the slope as they are.
    """
    grid_size = check_int("grid_size", grid_size, 1)
    scale = [2.0 / grid_size] * 5 + [1.0] * 10
    if weather is not None and weather.weather_features:
        scale += [0.1] * (2 * weather.wind_on) + [1.0] * weather.moisture_on + [1.0] * (2 * weather.terrain_on)
    return scale


def grid_scale(observation_space: spaces.Space) -> list[float]:
    """Return the tuned preset's scale for a drone's 15 features, reading the grid size from the space.

    The five offsets and distances are in units of half the grid (factor ``2 / grid_size``, where the
    first offset's upper bound is ``grid_size - 1``); the help flag and the temperature map keep factor 1.
    This is :func:`sb3_wildfire.hyperparams.observation_scale` for the paper's observation; weather
    features have no factor that their bounds would tell, so a space with them raises ``ValueError``.
    """
    if not isinstance(observation_space, spaces.Box) or observation_space.shape != (N_FEATURES,):
        shape = getattr(observation_space, "shape", None)
        raise ValueError(
            f"`scale='grid'` reads the grid size from a drone's {N_FEATURES} features, got an observation space "
            f"of shape {shape}; with weather features pass the factors: "
            "sb3_wildfire.hyperparams.observation_scale(grid_size, config)"
        )
    return observation_scale(round(float(observation_space.high[0])) + 1)


class ScaledObservation(FlattenExtractor):
    """Flatten, then multiply each feature by a fixed scale (saved with the model, so ``DQN.load`` restores it).

    :param observation_space: the observation space
    :param scale: one factor per feature (default: all 1), or ``"grid"`` for the tuned preset's factors of
        the paper's 15 features at the space's grid size (:func:`grid_scale`; what ``zoo_configs/dqn.yml``
        uses, so that ``--env-kwargs grid_size:N`` scales right)
    """

    def __init__(self, observation_space: spaces.Space, scale: list[float] | str | None = None) -> None:
        super().__init__(observation_space)
        size = int(np.prod(observation_space.shape or (1,)))
        if isinstance(scale, str):
            if scale != "grid":
                raise ValueError(f"`scale` must be a list of factors, 'grid' or None, got {scale!r}")
            scale = grid_scale(observation_space)
        scale = [1.0] * size if scale is None else list(scale)
        if len(scale) != size:
            raise ValueError(f"`scale` must have {size} factors, one per feature, got {len(scale)}")
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.flatten(observations) * self.scale
