"""The wildfire as a single Gymnasium env with joint control of all drones (``sb3_wildfire/Wildfire-v0``).

This is the id rl-zoo3 and other Gymnasium tools are given. On its own it is a centralised-control env:
the observation stacks every drone's 15 features, ``(n_drones, 15)``, the action is one move per drone
(``MultiDiscrete([8] * n_drones)``) and the reward is the team's (the sum of the drones' rewards). For
parameter sharing, :func:`sb3_wildfire.zoo.parameter_sharing` turns a vector env of these into a
:class:`~sb3_wildfire.WildfireVecEnv` with one slot per drone.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_wildfire.config import WildfireConfig, check_render_mode
from sb3_wildfire.simulator import WildfireSimulator
from sb3_wildfire.wildfire import drone_observation_space

__all__ = ["WildfireJointEnv"]


class WildfireJointEnv(gym.Env):
    """All drones of one forest under one controller; keyword arguments as :func:`sb3_wildfire.parallel_env`.

    The info of every step holds the team's ``reward_clean``, ``reward_temperature`` and ``reward_help``;
    the last step's also ``score``, ``burned_fraction`` and ``episode_length``.
    """

    metadata = {"render_modes": ["human", "rgb_array", "ansi"], "render_fps": 10}  # noqa: RUF012 (Gymnasium's convention)

    def __init__(self, render_mode: str | None = None, **env_kwargs: Any) -> None:
        self.render_mode = check_render_mode(render_mode)
        self.config = WildfireConfig(**env_kwargs).require_drones()
        self.env_kwargs = dict(env_kwargs)
        drone = drone_observation_space(self.config)
        n_drones = self.config.n_drones
        self.observation_space = spaces.Box(
            low=np.tile(drone.low, (n_drones, 1)), high=np.tile(drone.high, (n_drones, 1)), dtype=np.float32
        )
        self.action_space = spaces.MultiDiscrete([8] * n_drones)
        self._sim = WildfireSimulator(1, self.config)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            self._sim.seed(seed)
        return self._sim.reset()[0], {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.asarray(action)
        n_drones = self.config.n_drones
        if action.shape != (n_drones,) or not np.issubdtype(action.dtype, np.integer) or np.any((action < 0) | (action >= 8)):
            raise ValueError(f"`action` must be {n_drones} integers in [0, 7], got {action!r}")
        result = self._sim.step(action.astype(np.int64).reshape(1, -1))
        team = result.reward_components[0].sum(axis=0)
        info: dict[str, Any] = {
            "reward_clean": float(team[0]),
            "reward_temperature": float(team[1]),
            "reward_help": float(team[2]),
        }
        terminated, truncated = bool(result.terminated[0]), bool(result.truncated[0])
        if terminated or truncated:
            info.update(result.final_info(0))
        return result.observations[0], float(result.rewards[0].sum()), terminated, truncated, info

    def render(self) -> np.ndarray | str | None:
        if self.render_mode == "rgb_array":
            return self._sim.frame(0)
        text = self._sim.text(0)
        if self.render_mode == "ansi":
            return text
        if self.render_mode == "human":
            print(text)
        return None
