"""The wildfire env, version 0, under PettingZoo's names (as ``pettingzoo.butterfly.pistonball_v6``).

``parallel_env`` is the ``ParallelEnv``, ``raw_env`` the unwrapped AEC env and ``env`` the AEC env with
PettingZoo's order-enforcing wrapper. The model is documented in :mod:`sb3_wildfire.envs.pettingzoo_env`.
"""

from sb3_wildfire.envs.pettingzoo_env import WildfireParallelEnv, env, parallel_env, raw_env

__all__ = ["WildfireParallelEnv", "env", "parallel_env", "raw_env"]
