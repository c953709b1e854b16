"""The algorithms: the registry, the presets, the torch layers, MAPPO and ARS.

:mod:`~sb3_wildfire.algos.registry` (one entry per algorithm), :mod:`~sb3_wildfire.algos.presets`
(hyperparameters), :mod:`~sb3_wildfire.algos.torch_layers` (the observation-scaling extractor),
:mod:`~sb3_wildfire.algos.mappo` (the centralised critic) and :mod:`~sb3_wildfire.algos.ars`.

The package re-exports the registry, which imports neither torch nor SB3.
"""

from __future__ import annotations

from typing import Any

from sb3_wildfire.algos import registry
from sb3_wildfire.algos.registry import (
    ALGORITHMS,
    ALGOS,
    COMMON_DATA_KEYS,
    MODEL_RECORD,
    OFF_POLICY_DATA_KEYS,
    ON_POLICY_DATA_KEYS,
    PRESETS,
    Algorithm,
    UnknownAlgorithmError,
    algo_name,
    algo_names,
    algorithm_class,
    guided_algos,
    is_guided,
    model_data_keys,
    model_record,
    pickled_classes,
    recorded_env_kwargs,
    register_algorithm,
    stamp_model,
    trained_configs,
    with_model_observation,
)
from sb3_wildfire.common.compat import moved_name

__all__ = [
    "ALGORITHMS",
    "ALGOS",
    "ALGO_NAMES",
    "COMMON_DATA_KEYS",
    "GUIDED_ALGOS",
    "MODEL_DATA_KEYS",
    "MODEL_RECORD",
    "OFF_POLICY_DATA_KEYS",
    "ON_POLICY_DATA_KEYS",
    "PRESETS",
    "Algorithm",
    "UnknownAlgorithmError",
    "algo_name",
    "algo_names",
    "algorithm_class",
    "guided_algos",
    "is_guided",
    "model_data_keys",
    "model_record",
    "pickled_classes",
    "recorded_env_kwargs",
    "register_algorithm",
    "stamp_model",
    "trained_configs",
    "with_model_observation",
]


def __getattr__(name: str) -> Any:
    if name in ("ALGO_NAMES", "GUIDED_ALGOS", "MODEL_DATA_KEYS"):  # names of version 0.2, read from the registry
        return getattr(registry, name)
    return moved_name(__name__, name)  # the model-file reader of 0.2 (sb3_wildfire.common.compat.MOVED_NAMES)
