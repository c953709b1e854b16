"""The wildfire as a single Gymnasium env with joint control of all drones (``sb3_wildfire/Wildfire-v0``).

This is the id rl-zoo3 and other Gymnasium tools are given. On its own it is a centralised-control env:
the observation stacks every drone's 15 features, ``(n_drones, 15)``, the action is one move per drone
(``MultiDiscrete([N_ACTIONS] * n_drones)``) and the reward is the team's (the sum of the drones' rewards). For
parameter sharing, :func:`sb3_wildfire.zoo.parameter_sharing` turns a vector env of these into a
:class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` with one slot per drone.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from sb3_wildfire.common.validation import check_seed
from sb3_wildfire.envs.config import RENDER_MODES, WildfireConfig, check_render_mode
from sb3_wildfire.envs.drones import N_ACTIONS
from sb3_wildfire.envs.observations import take
from sb3_wildfire.envs.scenarios import scenario_kwargs
from sb3_wildfire.envs.simulator import WildfireSimulator
from sb3_wildfire.envs.spaces import joint_action_space, joint_observation_space

__all__ = ["WildfireJointEnv"]


class WildfireJointEnv(gym.Env):
    """All drones of one forest under one controller; keyword arguments as :func:`sb3_wildfire.parallel_env`.

    The info of every step holds the team's ``reward_<name>`` of each reward component (``reward_clean``,
    ``reward_temperature``, ``reward_help`` and any registered ones); the last step's also ``score``,
    ``burned_fraction`` and ``episode_length``. :meth:`action_masks` gives the moves that keep each drone
    inside the grid, for sb3-contrib's ``MaskablePPO``.

    :param render_mode: ``None``, ``"rgb_array"``, ``"ansi"`` or ``"human"``
    :param scenario: a named set of keywords that ``env_kwargs`` override
    :param env_kwargs: the model's parameters (:class:`~sb3_wildfire.envs.config.WildfireConfig`)
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 10}  # noqa: RUF012 (Gymnasium's convention)

    def __init__(self, render_mode: str | None = None, scenario: str | None = None, **env_kwargs: Any) -> None:
        self.render_mode = check_render_mode(render_mode)
        env_kwargs = scenario_kwargs(scenario, env_kwargs)
        self.config = WildfireConfig(**env_kwargs).require_drones()
        self.env_kwargs = dict(env_kwargs)
        self.observation_space = joint_observation_space(self.config)
        self.action_space = joint_action_space(self.config)
        self._sim = WildfireSimulator(1, self.config)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        check_seed("seed", seed)  # as the vector env: Gymnasium's own check lets True and seeds >= 2**32 through
        super().reset(seed=seed)
        if seed is not None:
            self._sim.seed(seed)
        return take(self._sim.reset(), 0), {}

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        action = np.asarray(action)
        n_drones = self.config.n_drones
        integers = np.issubdtype(action.dtype, np.integer)
        if action.shape != (n_drones,) or not integers or np.any((action < 0) | (action >= N_ACTIONS)):
            raise ValueError(f"`action` must be {n_drones} integers in [0, {N_ACTIONS - 1}], got {action!r}")
        result = self._sim.step(action.astype(np.int64).reshape(1, -1))
        terminated, truncated = bool(result.terminated[0]), bool(result.truncated[0])
        reward = float(result.rewards[0].sum())
        return take(result.observations, 0), reward, terminated, truncated, result.step_info(0)

    def action_masks(self) -> np.ndarray:
        """Return which moves keep each drone inside the grid, ``(n_drones, 8)`` bool.

        This is sb3-contrib's ``ActionMasker`` convention for a ``MultiDiscrete`` action. ``False`` marks a
        move whose target cell, before clipping, lies outside the grid. ``MaskablePPO`` reads it from this
        method (through the ``DummyVecEnv`` it wraps the env in).
        """
        return self._sim.action_masks()[0]

    def render(self) -> np.ndarray | str | None:
        if self.render_mode == "rgb_array":
            return self._sim.frame(0)
        text = self._sim.text(0)
        if self.render_mode == "ansi":
            return text
        if self.render_mode == "human":
            print(text)
        return None
