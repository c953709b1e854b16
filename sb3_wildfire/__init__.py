"""sb3-wildfire: multi-drone wildfire suppression for Stable-Baselines3 and PettingZoo.

``import sb3_wildfire`` registers ``sb3_wildfire/wildfire-v0`` in PettingZoo's registry (parallel and AEC)
and ``sb3_wildfire/Wildfire-v0`` (joint control, for rl-zoo3) in Gymnasium's, and stays light:
the environment module is imported on first use of :func:`parallel_env`, :func:`env` or :class:`raw_env`.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from gymnasium import register as _register_gymnasium
from pettingzoo import register as _register_pettingzoo

__version__ = "0.1.0"

__all__ = ["WildfireVecEnv", "__version__", "env", "make_vec_env", "parallel_env", "pretrained_model_path", "raw_env"]

if TYPE_CHECKING:
    from sb3_wildfire.pretrained import pretrained_model_path
    from sb3_wildfire.vec_env import WildfireVecEnv, make_vec_env
    from sb3_wildfire.wildfire import env, parallel_env, raw_env

_LAZY = {
    "env": "sb3_wildfire.wildfire",
    "parallel_env": "sb3_wildfire.wildfire",
    "raw_env": "sb3_wildfire.wildfire",
    "make_vec_env": "sb3_wildfire.vec_env",
    "WildfireVecEnv": "sb3_wildfire.vec_env",
    "pretrained_model_path": "sb3_wildfire.pretrained",
}

_register_pettingzoo("parallel", "sb3_wildfire/wildfire-v0", entry_point="sb3_wildfire.wildfire:parallel_env")
_register_pettingzoo("aec", "sb3_wildfire/wildfire-v0", entry_point="sb3_wildfire.wildfire:env")
# joint control of all drones, for Gymnasium tools such as rl-zoo3 (see sb3_wildfire.zoo for parameter sharing)
_register_gymnasium("sb3_wildfire/Wildfire-v0", entry_point="sb3_wildfire.gym_env:WildfireJointEnv")


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'sb3_wildfire' has no attribute {name!r}")
