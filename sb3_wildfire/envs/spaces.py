"""The spaces of the wildfire model, built once from its config and shared by every face."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.drones import N_ACTIONS
from sb3_wildfire.envs.observations import stacked_space


def check_action(name: str, action: object) -> int:
    """Return one drone's action as an ``int`` in ``[0, N_ACTIONS)``.

    Accepted: an ``int``, a NumPy integer scalar, or an integer array of shape ``()`` or ``(1,)`` (the
    action space's shape). A bool, a float, a string or anything else raises ``TypeError``, a value out
    of range ``ValueError``, both naming ``name`` and the value (no action is silently truncated).
    """
    value = action
    if isinstance(value, np.ndarray) and value.shape in ((), (1,)):
        value = value.reshape(()).item() if np.issubdtype(value.dtype, np.integer) else value
    elif isinstance(value, np.integer):
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(
            f"`{name}` must be an integer action in [0, {N_ACTIONS - 1}], got {action!r} of type {type(action).__name__}"
        )
    if not 0 <= value < N_ACTIONS:
        raise ValueError(f"`{name}` must be an integer action in [0, {N_ACTIONS - 1}], got {value}")
    return value


__all__ = [
    "STATE_FORMATS",
    "check_action",
    "check_state_format",
    "drone_action_space",
    "drone_observation_space",
    "joint_action_space",
    "joint_observation_space",
    "state_space",
]


def drone_observation_space(config: WildfireConfig) -> spaces.Box | spaces.Dict:
    """Return the space of what one drone observes under ``config``: its ``observation``'s.

    For the default ``"features"``, the Box of the paper's 15 features, weather features appended
    (:func:`~sb3_wildfire.envs.observations.features_space`); for ``"global_state"``, a ``Dict`` of those
    (``"obs"``) and the forest's state (``"state"``); a registered observation's own space otherwise.
    """
    return config.observation_entry.space_for(config)


def drone_action_space() -> spaces.Discrete:
    """Return ``Discrete(N_ACTIONS)``: one action per row of :data:`~sb3_wildfire.envs.drones.MOVES`."""
    return spaces.Discrete(N_ACTIONS)


def joint_observation_space(config: WildfireConfig) -> spaces.Box | spaces.Dict:
    """Return the space of every drone's observation stacked, ``(n_drones, ...)`` (each key's, for a ``Dict``)."""
    return stacked_space(drone_observation_space(config), config.n_drones)


def joint_action_space(config: WildfireConfig) -> spaces.MultiDiscrete:
    """Return ``MultiDiscrete([N_ACTIONS] * n_drones)``: one move per drone."""
    return spaces.MultiDiscrete([N_ACTIONS] * config.n_drones)


#: How the global state is laid out: ``"grid"``, ``(3, N, N)`` planes (for a convolutional critic), or
#: ``"flat"``, the same values as one ``(3 * N * N,)`` vector, plane by plane and row by row (for an MLP
#: critic or mixer, such as QMIX's).
STATE_FORMATS = ("grid", "flat")


def check_state_format(value: object) -> str:
    """Return ``value`` if it is one of :data:`STATE_FORMATS`, else raise ``ValueError`` listing them."""
    if not isinstance(value, str) or value not in STATE_FORMATS:
        raise ValueError(f"`state_format` must be one of {list(STATE_FORMATS)}, got {value!r}")
    return value


def state_space(config: WildfireConfig, state_format: str = "grid") -> spaces.Box:
    """Return the Box of the global state: cell states, temperature and drones per cell.

    :param config: the model's parameters
    :param state_format: ``"grid"``, ``(3, N, N)``, or ``"flat"``, ``(3 * N * N,)`` (:data:`STATE_FORMATS`)
    """
    check_state_format(state_format)
    size = config.grid_size
    planes = np.empty((3, size, size), dtype=np.float32)
    planes[0], planes[1], planes[2] = 2.0, config.max_temperature, config.n_drones
    high: np.ndarray = planes.reshape(-1) if state_format == "flat" else planes
    return spaces.Box(low=np.zeros_like(high), high=high, dtype=np.float32)
