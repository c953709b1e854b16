"""One SB3 ``VecEnv`` over forests of several grid sizes and team sizes, for one policy trained on them all.

:class:`MixedWildfireVecEnv` is one :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` per config, its slots the
concatenation of theirs. :func:`~sb3_wildfire.envs.vec_env.make_vec_env` builds it when ``grid_size`` or
``n_drones`` is a list: ``make_vec_env(n_envs=8, grid_size=[24, 32, 48, 64], n_drones=[2, 3, 5, 8])``. Both live
in :mod:`sb3_wildfire.envs.vec_env`, beside the env they compose; this module names them, with the mix's helpers.
"""

from __future__ import annotations

from sb3_wildfire.envs.mixing import (
    MIXED_KEYS,
    config_label,
    env_configs,
    is_mixed,
    reference_config,
    split_counts,
    split_env_kwargs,
)
from sb3_wildfire.envs.vec_env import MixedWildfireVecEnv, make_mixed_vec_env

__all__ = [
    "MIXED_KEYS",
    "MixedWildfireVecEnv",
    "config_label",
    "env_configs",
    "is_mixed",
    "make_mixed_vec_env",
    "reference_config",
    "split_counts",
    "split_env_kwargs",
]
