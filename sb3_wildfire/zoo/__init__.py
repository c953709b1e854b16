"""rl-zoo3 glue: the parameter-sharing ``vec_env_wrapper``, our algorithms and samplers in rl-zoo3, and its scripts.

Importing this package (``--gym-packages sb3_wildfire.zoo``) registers them with rl-zoo3 for the whole process;
``python -m sb3_wildfire.zoo SCRIPT`` runs one of rl-zoo3's scripts, and :mod:`sb3_wildfire.zoo.configs` writes
``zoo_configs/`` from the presets. The guide "rl-zoo3" of the documentation (docs/guides/rl-zoo3.md) says how.
"""

from __future__ import annotations

from sb3_wildfire.zoo.optimize import ZOO_NAMES, TrialScoreCallback, register_with_rl_zoo3, zoo_name
from sb3_wildfire.zoo.scripts import SCRIPTS, config_file, main
from sb3_wildfire.zoo.vec_env import ParameterSharingVecEnv, TeamDones, parameter_sharing

__all__ = [
    "SCRIPTS",
    "ZOO_NAMES",
    "ParameterSharingVecEnv",
    "TeamDones",
    "TrialScoreCallback",
    "config_file",
    "main",
    "parameter_sharing",
    "zoo_name",
]

register_with_rl_zoo3()  # process-wide: rl-zoo3 (when installed) learns our algorithms, samplers and evaluations
