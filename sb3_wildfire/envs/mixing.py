"""What a mix of configs is, with no RL library: the env keywords' lists, the configs they give and their shares.

:class:`~sb3_wildfire.envs.mixed.MixedWildfireVecEnv` steps a mix; ``train``, the run files and the evaluation
callback read its keywords with these functions.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_wildfire.common.validation import check_int
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.observations import layout
from sb3_wildfire.envs.scenarios import scenario_kwargs
from sb3_wildfire.envs.spaces import drone_observation_space

__all__ = [
    "MIXED_KEYS",
    "check_mixable",
    "config_label",
    "env_configs",
    "is_mixed",
    "reference_config",
    "split_counts",
    "split_env_kwargs",
]

#: The env keywords that may be lists, one entry per config of a mix (zipped; a single value is every config's).
MIXED_KEYS = ("grid_size", "n_drones")


def is_mixed(env_kwargs: Mapping[str, Any]) -> bool:
    """Say whether ``env_kwargs`` describe a mix: a list (or tuple) for one of :data:`MIXED_KEYS`."""
    return any(isinstance(env_kwargs.get(key), (list, tuple)) for key in MIXED_KEYS)


def split_env_kwargs(env_kwargs: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Return the env keywords of each config of a mix, in order (``[env_kwargs]`` when it is no mix).

    The lists of :data:`MIXED_KEYS` are zipped: ``grid_size=[24, 32], n_drones=[2, 5]`` gives the configs
    ``(24, 2)`` and ``(32, 5)``; a single value (or a list of one) is every config's; the other keywords are
    every config's. Lists of different lengths, an empty list and two equal configs raise ``ValueError``.
    """
    kwargs = dict(env_kwargs)
    if not is_mixed(kwargs):
        return [kwargs]
    lists = {key: list(kwargs[key]) for key in MIXED_KEYS if isinstance(kwargs.get(key), (list, tuple))}
    for key, values in lists.items():
        if not values:
            raise ValueError(f"`{key}` must be a value or a non-empty list of values, got []")
    lengths = {len(values) for values in lists.values() if len(values) > 1}
    if len(lengths) > 1:
        given = ", ".join(f"`{key}` has {len(values)}" for key, values in lists.items())
        raise ValueError(f"the lists of a mix are zipped into configs and must have one length (or one value): {given}")
    n_configs = lengths.pop() if lengths else 1
    configs = []
    for i in range(n_configs):
        config = dict(kwargs)
        for key, values in lists.items():
            config[key] = values[i] if len(values) > 1 else values[0]
        configs.append(config)
    labels = [tuple(config.get(key) for key in MIXED_KEYS) for config in configs]
    repeated = sorted({label for label in labels if labels.count(label) > 1}, key=str)
    if repeated:
        raise ValueError(f"the configs of a mix must differ, got (grid_size, n_drones) {repeated} more than once")
    return configs


def env_configs(env_kwargs: Mapping[str, Any], scenario: str | None = None) -> list[WildfireConfig]:
    """Return the validated :class:`WildfireConfig` of each config of ``env_kwargs`` (one when it is no mix).

    Every config needs drones; a mix's configs must observe alike (:func:`check_mixable`).
    """
    configs = [WildfireConfig(**scenario_kwargs(scenario, kw)).require_drones() for kw in split_env_kwargs(env_kwargs)]
    if len(configs) > 1:
        reference = reference_config(configs)
        for config in configs:
            check_mixable(config, reference, config_label(config))
    return configs


def check_mixable(config: WildfireConfig, reference: WildfireConfig, label: str) -> None:
    """Check that one policy can read ``config``'s observations in the units of ``reference``'s (the largest grid).

    Both must name one observation with the same keys, shapes and dtypes. Across grid sizes the observation must
    register a ``rescale`` (the paper's features do: their offsets are multiplied by the grids' ratio); every
    bound it leaves unscaled must be the reference's (the same ``max_temperature``, wind, terrain), so each
    value means the same in every config. Raises ``ValueError`` naming ``label`` and what differs.
    """
    if config.observation != reference.observation:
        raise ValueError(
            f"the configs of a mix must observe the same observation: {label} observes {config.observation!r}, "
            f"{config_label(reference)} {reference.observation!r}"
        )
    space, other = drone_observation_space(reference), drone_observation_space(config)
    if layout(other) != layout(space):
        raise ValueError(
            f"the configs of a mix must observe the same features: {label} gives {_shapes(other)} per drone, "
            f"{config_label(reference)} {_shapes(space)}"
        )
    entry = config.observation_entry
    factor = reference.grid_size / config.grid_size
    if factor != 1 and entry.rescale is None:
        raise ValueError(
            f"observation {entry.name!r} cannot be mixed across grid sizes ({label} and {config_label(reference)}): "
            "it registers no `rescale`"
        )
    boxes: dict[str, Any] = dict(space.spaces) if isinstance(space, spaces.Dict) else {"": space}
    others: dict[str, Any] = dict(other.spaces) if isinstance(other, spaces.Dict) else {"": other}
    ones = {key: np.ones((1, 1, *box.shape), dtype=box.dtype) for key, box in boxes.items()}
    scaled: Any = ones
    if factor != 1 and entry.rescale is not None:
        scaled = entry.rescale(ones if isinstance(space, spaces.Dict) else ones[""], factor)
    scaled = scaled if isinstance(scaled, dict) else {"": scaled}
    for key, box in boxes.items():
        kept = (scaled[key] == 1)[0, 0]  # the values the rescale leaves as they are
        low, high = others[key].low[kept], others[key].high[kept]
        if not (np.array_equal(low, box.low[kept]) and np.array_equal(high, box.high[kept])):
            where = "" if key == "" else f" of {key!r}"
            raise ValueError(
                f"the configs of a mix must bound their features{where} alike beyond the grid's: {label} differs "
                f"from {config_label(reference)} (max_temperature, wind_speed or terrain)"
            )


def _shapes(space: Any) -> Any:
    if isinstance(space, spaces.Dict):
        return {key: box.shape for key, box in space.spaces.items()}
    return space.shape[0] if len(space.shape) == 1 else space.shape


def reference_config(configs: Sequence[WildfireConfig]) -> WildfireConfig:
    """Return the config of the largest grid (the first such): the units and the space of a mix's observations."""
    return max(configs, key=lambda config: config.grid_size)


def config_label(config: WildfireConfig) -> str:
    """Return a config's name in a mix's records, ``grid<grid_size>_drones<n_drones>`` (``grid8_drones2``)."""
    return f"grid{config.grid_size}_drones{config.n_drones}"


def split_counts(total: int, n_parts: int, name: str = "n_envs") -> list[int]:
    """Split ``total`` among ``n_parts`` as evenly as possible, the first parts getting one more; each gets one at least."""
    total = check_int(name, total, 1)
    if total < n_parts:
        raise ValueError(f"`{name}` must be at least the number of configs of the mix ({n_parts}), got {total}")
    return [total // n_parts + (i < total % n_parts) for i in range(n_parts)]
