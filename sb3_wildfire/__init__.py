"""sb3-wildfire: multi-drone wildfire suppression for Stable-Baselines3 and PettingZoo.

``import sb3_wildfire`` registers ``sb3_wildfire/wildfire-v0`` in PettingZoo's registry (parallel and AEC)
and ``sb3_wildfire/Wildfire-v0`` (joint control, for rl-zoo3) in Gymnasium's, and stays light: every name
below is imported on first use.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from gymnasium import register as _register_gymnasium
from pettingzoo import register as _register_pettingzoo

from sb3_wildfire.common.compat import install_moved_modules
from sb3_wildfire.common.lazy import lazy_getattr

__version__ = "0.3.0"

__all__ = [
    "LookaheadPlanner",
    "MixedWildfireVecEnv",
    "WildfireConfig",
    "WildfireParallelEnv",
    "WildfireVecEnv",
    "__version__",
    "env",
    "load_model",
    "make_vec_env",
    "parallel_env",
    "pretrained_info",
    "pretrained_model_path",
    "raw_env",
]

if TYPE_CHECKING:
    from sb3_wildfire.envs.config import WildfireConfig
    from sb3_wildfire.envs.mixed import MixedWildfireVecEnv
    from sb3_wildfire.envs.pettingzoo_env import WildfireParallelEnv, env, parallel_env, raw_env
    from sb3_wildfire.envs.vec_env import WildfireVecEnv, make_vec_env
    from sb3_wildfire.evaluation.planner import LookaheadPlanner
    from sb3_wildfire.runs.model_files import load_model
    from sb3_wildfire.runs.pretrained import pretrained_info, pretrained_model_path

__getattr__ = lazy_getattr(
    __name__,
    {
        "WildfireConfig": "sb3_wildfire.envs.config",
        "WildfireParallelEnv": "sb3_wildfire.envs.pettingzoo_env",
        "env": "sb3_wildfire.envs.pettingzoo_env",
        "parallel_env": "sb3_wildfire.envs.pettingzoo_env",
        "raw_env": "sb3_wildfire.envs.pettingzoo_env",
        "make_vec_env": "sb3_wildfire.envs.vec_env",
        "WildfireVecEnv": "sb3_wildfire.envs.vec_env",
        "MixedWildfireVecEnv": "sb3_wildfire.envs.mixed",
        "load_model": "sb3_wildfire.runs.model_files",
        "LookaheadPlanner": "sb3_wildfire.evaluation.planner",
        "pretrained_model_path": "sb3_wildfire.runs.pretrained",
        "pretrained_info": "sb3_wildfire.runs.pretrained",
    },
)

install_moved_modules()  # the old module paths of earlier versions (sb3_wildfire.common.compat.MOVED_MODULES)
_register_pettingzoo("parallel", "sb3_wildfire/wildfire-v0", entry_point="sb3_wildfire.wildfire_v0:parallel_env")
_register_pettingzoo("aec", "sb3_wildfire/wildfire-v0", entry_point="sb3_wildfire.wildfire_v0:env")
# joint control of all drones, for Gymnasium tools such as rl-zoo3 (see sb3_wildfire.zoo for parameter sharing)
_register_gymnasium("sb3_wildfire/Wildfire-v0", entry_point="sb3_wildfire.envs.gymnasium_env:WildfireJointEnv")
