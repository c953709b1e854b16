"""The wildfire model and its three faces.

The core, with no RL library in it: :mod:`~sb3_wildfire.envs.config` (every parameter and its default),
:mod:`~sb3_wildfire.envs.forest` (vegetation, fire and temperature over a batch of forests),
:mod:`~sb3_wildfire.envs.drones` (moves, retardant, observations, rewards),
:mod:`~sb3_wildfire.envs.rewards` (the registry of reward components),
:mod:`~sb3_wildfire.envs.observations` (the registry of what a drone observes),
:mod:`~sb3_wildfire.envs.simulator` (the two stepped together), :mod:`~sb3_wildfire.envs.spaces` and
:mod:`~sb3_wildfire.envs.render`. The faces over the same simulator:
:mod:`~sb3_wildfire.envs.pettingzoo_env` (``ParallelEnv`` and AEC), :mod:`~sb3_wildfire.envs.gymnasium_env`
(joint control, for Gymnasium tools) and :mod:`~sb3_wildfire.envs.vec_env` (parameter sharing for SB3).
No face imports another.

Names are imported on first use, so ``import sb3_wildfire.envs`` loads neither PettingZoo nor SB3.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sb3_wildfire.common.lazy import lazy_getattr

__all__ = [
    "MixedWildfireVecEnv",
    "WildfireConfig",
    "WildfireJointEnv",
    "WildfireParallelEnv",
    "WildfireSimulator",
    "WildfireVecEnv",
    "env",
    "make_vec_env",
    "parallel_env",
    "raw_env",
]

if TYPE_CHECKING:
    from sb3_wildfire.envs.config import WildfireConfig
    from sb3_wildfire.envs.gymnasium_env import WildfireJointEnv
    from sb3_wildfire.envs.mixed import MixedWildfireVecEnv
    from sb3_wildfire.envs.pettingzoo_env import WildfireParallelEnv, env, parallel_env, raw_env
    from sb3_wildfire.envs.simulator import WildfireSimulator
    from sb3_wildfire.envs.vec_env import WildfireVecEnv, make_vec_env

__getattr__ = lazy_getattr(
    __name__,
    {
        "WildfireConfig": "sb3_wildfire.envs.config",
        "WildfireJointEnv": "sb3_wildfire.envs.gymnasium_env",
        "WildfireParallelEnv": "sb3_wildfire.envs.pettingzoo_env",
        "env": "sb3_wildfire.envs.pettingzoo_env",
        "parallel_env": "sb3_wildfire.envs.pettingzoo_env",
        "raw_env": "sb3_wildfire.envs.pettingzoo_env",
        "WildfireSimulator": "sb3_wildfire.envs.simulator",
        "WildfireVecEnv": "sb3_wildfire.envs.vec_env",
        "MixedWildfireVecEnv": "sb3_wildfire.envs.mixed",
        "make_vec_env": "sb3_wildfire.envs.vec_env",
    },
)
