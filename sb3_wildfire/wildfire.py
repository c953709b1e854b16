"""Deprecated alias of :mod:`sb3_wildfire.envs.pettingzoo_env`, kept so that code and files of version 0.1 keep working.

In version 0.1 ``raw_env`` here was the ``ParallelEnv`` class; it still is (saved envs name it), while
:func:`sb3_wildfire.wildfire_v0.raw_env` follows PettingZoo's convention, the unwrapped AEC env.
"""

from sb3_wildfire.common.compat import moved_module

__getattr__, __dir__, _moved = moved_module(
    __name__,
    "sb3_wildfire.envs.pettingzoo_env",
    renamed={
        "raw_env": ("sb3_wildfire.envs.pettingzoo_env", "WildfireParallelEnv"),
        "drone_observation_space": ("sb3_wildfire.envs.spaces", "drone_observation_space"),
        "state_space": ("sb3_wildfire.envs.spaces", "state_space"),
    },
    silent=frozenset({"raw_env"}),
)
__all__ = _moved
