"""Deprecated alias of :mod:`sb3_wildfire.envs.vec_env`, kept so that code and files of version 0.1 keep working."""

from sb3_wildfire.common.compat import moved_module

__getattr__, __dir__, _moved = moved_module(__name__, "sb3_wildfire.envs.vec_env", silent=frozenset({"WildfireVecEnv"}))
__all__ = _moved
