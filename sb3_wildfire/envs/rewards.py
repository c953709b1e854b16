"""The reward components of a drone, one registry of them.

A drone's reward in a step is the weighted sum of its reward components (the weights are the config's
``reward_weights``). Each component takes one of a few values, fixed by the config: :attr:`RewardComponent.values`
lists them, and :attr:`RewardComponent.index` says, for every drone of a step, which of them it got. The
drones' reward table is the cartesian product of every component's values, and a drone's reward code is
its row in it (:class:`~sb3_wildfire.envs.drones.Drones`).

:data:`REWARD_COMPONENTS` is the one registry, in order: the built-in ``clean``, ``temperature`` and ``help``
(the paper's reward), then those :func:`register_reward_component` adds. An env takes its components from the
registry when its config is built (:attr:`~sb3_wildfire.envs.config.WildfireConfig.reward_components`), and
every road reads them from there: the info keys ``reward_<name>``, the vector env's ``episode_components``, the
weights, the evaluation summaries (``reward_<name>_mean``), the TensorBoard tags ``wildfire/reward_<name>``,
the curves and the command line's summaries.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sb3_wildfire.common.validation import check_entry_name

if TYPE_CHECKING:
    from sb3_wildfire.envs.config import WildfireConfig
    from sb3_wildfire.envs.drones import Drones

__all__ = [
    "BUILTIN_REWARD_COMPONENTS",
    "CLEAN",
    "HELP",
    "REWARD_COMPONENTS",
    "TEMPERATURE",
    "RewardComponent",
    "RewardStep",
    "register_reward_component",
    "registered_reward_components",
    "reward_strides",
]

#: Cells of a drone's 3x3 window: it douses 0 to 9 burning cells a step.
_WINDOW_CELLS = 9


@dataclass(frozen=True)
class RewardStep:
    """What a reward component sees of one step of a batch, after the drones moved and doused.

    Arrays have a leading ``(n_forests, n_drones)`` shape. Flat cells index a ``(N, N)`` grid (``row * N +
    col``); ``drones.window[:, :, 4]`` is each drone's new cell as a flat index into ``(n_forests, N, N)``
    arrays such as ``old_temperature``.

    :param config: the model's parameters
    :param drones: the drones after their move: ``positions``, ``cell`` and ``window`` are the new ones;
        ``help`` and ``nearest`` (each drone's help flag and nearest drone) are those of the previous observation
    :param doused: ``(n_forests, n_drones)`` the burning cells each drone doused this step (0 to 9)
    :param old_positions: ``(n_forests, n_drones, 2)`` row and column of each drone before its move
    :param old_cells: ``(n_forests, n_drones)`` flat cell of each drone before its move
    :param old_temperature: ``(n_forests, N, N)`` the temperature before this step's fire update
    :param ignition: ``(n_forests, 2)`` row and column of each forest's ignition point (its first, with
        ``n_ignitions`` > 1: the one ``ignition`` placed)
    """

    config: WildfireConfig
    drones: Drones
    doused: np.ndarray
    old_positions: np.ndarray
    old_cells: np.ndarray
    old_temperature: np.ndarray
    ignition: np.ndarray


@dataclass(frozen=True)
class RewardComponent:
    """A registered reward component.

    Use module-level functions (not lambdas) for ``values`` and ``index`` where envs are pickled: an env's
    config holds its components.

    :param name: its name on every road: the info key ``reward_<name>``, the summary key ``reward_<name>_mean``
        and the TensorBoard tag ``wildfire/reward_<name>``
    :param values: ``values(config)`` returns the values the component can take, a 1-D float array (at least one)
    :param index: ``index(step)`` returns each drone's index into those values, an integer (or bool) array of
        shape ``(n_forests, n_drones)``, from a :class:`RewardStep`; array code over the whole batch
    :param description: one line for the docs and help texts
    :param check: whether each step's indices are checked (shape, integer type, range) before they make the
        reward codes; the built-in components, in range by construction, skip it
    """

    name: str
    values: Callable[[WildfireConfig], np.ndarray]
    index: Callable[[RewardStep], np.ndarray]
    description: str = ""
    check: bool = True

    def table_values(self, config: WildfireConfig) -> np.ndarray:
        """Return ``values(config)`` checked: a 1-D array of at least one finite float64."""
        values = np.asarray(self.values(config), dtype=np.float64)
        if values.ndim != 1 or values.size == 0 or not np.all(np.isfinite(values)):
            raise ValueError(
                f"reward component {self.name!r}: `values(config)` must return a 1-D array of at least one finite "
                f"float, got {values!r}"
            )
        return values

    def checked_index(self, step: RewardStep, count: int) -> np.ndarray:
        """Return ``index(step)``, checked to be integers in ``[0, count)`` of shape ``(n_forests, n_drones)``."""
        index = np.asarray(self.index(step))
        shape = step.drones.cell.shape
        if index.shape != shape or index.dtype.kind not in "biu":
            raise ValueError(
                f"reward component {self.name!r}: `index(step)` must return integers in [0, {count - 1}] of shape "
                f"{shape}, got {index.dtype} of shape {index.shape}"
            )
        if index.size and (index.max() >= count or (index.dtype.kind == "i" and index.min() < 0)):
            raise ValueError(
                f"reward component {self.name!r}: `index(step)` must return integers in [0, {count - 1}], got values "
                f"from {index.min()} to {index.max()}"
            )
        return index


#: Every reward component, by name, in the order of ``reward_weights``, the reward table and the infos.
REWARD_COMPONENTS: dict[str, RewardComponent] = {}


def register_reward_component(
    name: str,
    values: Callable[[WildfireConfig], np.ndarray],
    index: Callable[[RewardStep], np.ndarray],
    *,
    description: str = "",
    check: bool = True,
    overwrite: bool = False,
) -> RewardComponent:
    """Add the reward component ``name``, part of the reward of every env built from then on.

    It comes after the components registered before it (the built-in ones first); a replaced one keeps its
    place. Envs built before keep the components they were built with.

    :param name: lower-case letters, digits and ``_``, starting with a letter
    :param values: ``values(config)`` returns the values the component can take (a 1-D float array)
    :param index: ``index(step)`` returns each drone's index into them, shape ``(n_forests, n_drones)``
    :param description: one line for the docs and help texts
    :param check: check each step's indices (shape, integer type, range); ``False`` saves a few microseconds
        a step for a component whose indices are right by construction
    :param overwrite: replace a component of the same name (a built-in one included) instead of refusing
    """
    check_entry_name("reward component", name, REWARD_COMPONENTS, overwrite, "it is part of the info key 'reward_<name>'")
    if not callable(values):
        raise TypeError(f"`values` must be callable as values(config), got {values!r}")
    if not callable(index):
        raise TypeError(f"`index` must be callable as index(step), got {index!r}")
    if not isinstance(description, str):
        raise TypeError(f"`description` must be a str, got {type(description).__name__}")
    REWARD_COMPONENTS[name] = component = RewardComponent(name, values, index, description, bool(check))
    return component


def registered_reward_components() -> tuple[RewardComponent, ...]:
    """Return the components of :data:`REWARD_COMPONENTS` now, in order: what an env built now gets."""
    return tuple(REWARD_COMPONENTS.values())


def reward_strides(counts: tuple[int, ...]) -> tuple[int, ...]:
    """Return the stride of each component in a reward code, from the number of values of each.

    The code of a drone is ``sum(index * stride)``: the row of the cartesian product of the components' values,
    the first component varying slowest (10, 2 and 3 values give 6, 3 and 1).
    """
    strides = [1] * len(counts)
    for i in range(len(counts) - 2, -1, -1):
        strides[i] = strides[i + 1] * counts[i + 1]
    return tuple(strides)


# ------------------------------------------------------------------ the built-in components
def _clean_values(config: WildfireConfig) -> np.ndarray:
    """+1/5 per burning cell doused, for 0 to 9 cells; -1/(10M) for none."""
    doused = np.arange(_WINDOW_CELLS + 1)
    return np.where(doused > 0, doused / 5.0, -1.0 / (10 * max(config.n_drones, 1)))


def _clean_index(step: RewardStep) -> np.ndarray:
    return step.doused


def _temperature_values(config: WildfireConfig) -> np.ndarray:
    return np.array([0.0, 1.0 / (10 * max(config.n_drones, 1))])


def _temperature_index(step: RewardStep) -> np.ndarray:
    """1 where the drone's new cell was hotter than its old cell (temperatures before the fire update)."""
    drones = step.drones
    flat_t = step.old_temperature.reshape(-1)
    new_t = flat_t[drones.window[:, :, 4]]
    old_t = flat_t[drones.forest_offset + step.old_cells]
    return new_t > old_t


def _help_values(config: WildfireConfig) -> np.ndarray:
    n_drones = max(config.n_drones, 1)
    return np.array([0.0, 1.0 / n_drones, -1.0 / n_drones])


def _help_index(step: RewardStep) -> np.ndarray:
    """0 without a help flag, 1 for a step towards the nearest drone's old position, 2 for one away from it."""
    drones = step.drones
    if drones.n_drones < 2 or not step.config.help_feature:
        return np.zeros(drones.cell.shape, dtype=np.int64)
    old_positions = step.old_positions
    target = old_positions.reshape(-1, 2).take(drones.first_drone + drones.nearest, axis=0)
    before = _squared_length(target - old_positions)
    after = _squared_length(target - drones.positions)
    return np.where(drones.help, np.where(after < before, 1, 2), 0)


def _squared_length(offsets: np.ndarray) -> np.ndarray:
    """Return ``np.sum(offsets ** 2, axis=-1)`` of integer (row, col) offsets, without a slow reduction over two values."""
    squares = offsets**2
    return squares[..., 0] + squares[..., 1]


#: The built-in components, the paper's reward.
CLEAN = register_reward_component(
    "clean",
    _clean_values,
    _clean_index,
    description="+1/5 per burning cell doused this step, -1/(10M) for none",
    check=False,
)
TEMPERATURE = register_reward_component(
    "temperature",
    _temperature_values,
    _temperature_index,
    description="+1/(10M) for moving to a hotter cell",
    check=False,
)
HELP = register_reward_component(
    "help",
    _help_values,
    _help_index,
    description="with the help flag: +1/M for a step towards the nearest drone, -1/M for one away",
    check=False,
)
#: The names of the built-in components, in order (what ``REWARD_COMPONENTS`` was before the registry).
BUILTIN_REWARD_COMPONENTS = tuple(REWARD_COMPONENTS)
