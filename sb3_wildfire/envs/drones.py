"""Drones over a batch of forests: moves, retardant, the 15-feature observation and the reward components.

All arrays carry a leading batch axis ``(n_forests, n_drones, ...)``; there is no Python loop over drones.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from sb3_wildfire.envs.config import REWARD_COMPONENTS, WildfireConfig
from sb3_wildfire.envs.forest import BURNING
from sb3_wildfire.envs.observations import N_FEATURES
from sb3_wildfire.envs.rewards import RewardStep, reward_strides

__all__ = ["MOVES", "N_ACTIONS", "N_FEATURES", "REWARD_COMPONENTS", "WINDOW", "Drones", "border_cells"]

#: Action encoding: row and column change of each of the 8 moves.
MOVES = np.array(
    [
        [-1, 0],  # 0 up
        [1, 0],  # 1 down
        [0, -1],  # 2 left
        [0, 1],  # 3 right
        [-1, -1],  # 4 up-left
        [-1, 1],  # 5 up-right
        [1, -1],  # 6 down-left
        [1, 1],  # 7 down-right
    ],
    dtype=np.int64,
)
#: Number of actions: one per row of :data:`MOVES`.
N_ACTIONS = len(MOVES)
#: The 3x3 neighbourhood I1 in row-major order; index 4 is the drone's own cell.
WINDOW = np.array([[dr, dc] for dr in (-1, 0, 1) for dc in (-1, 0, 1)], dtype=np.int64)


def border_cells(grid_size: int) -> np.ndarray:
    """Return the ``4 * grid_size - 4`` border cells as ``(row, col)`` rows, clockwise from the top-left corner."""
    last = grid_size - 1
    top = [(0, c) for c in range(last)]
    right = [(r, last) for r in range(last)]
    bottom = [(last, c) for c in range(last, 0, -1)]
    left = [(r, 0) for r in range(last, 0, -1)]
    return np.array(top + right + bottom + left, dtype=np.int64)


class Drones:
    """``n_drones`` drones in each of ``n_forests`` forests.

    ``reward_table`` holds every combination of the values of the reward components (``reward_names``, the
    config's :attr:`~sb3_wildfire.envs.config.WildfireConfig.reward_components`) a drone can get in one step,
    one row per reward code (:meth:`reward_codes`): the cartesian product of the components' values, the first
    varying slowest (60 rows for the built-in clean, temperature and help); ``reward_values`` the reward of each
    code, the components weighted by the config's ``reward_weights``.

    :param n_forests: number of forests in the batch
    :param config: the model's parameters
    """

    def __init__(self, n_forests: int, config: WildfireConfig) -> None:
        self.n_forests = n_forests
        self.config = config
        self.n_drones = n_drones = config.n_drones
        self.positions = np.zeros((n_forests, n_drones, 2), dtype=np.int64)
        # lookup tables over the N*N cells (flat index row * N + col): moves, positions and 3x3 windows
        size = config.grid_size
        grid = np.stack(np.divmod(np.arange(size * size), size), axis=-1)  # (N*N, 2) row, col
        moved = np.clip(grid[:, None, :] + MOVES, 0, size - 1)
        self._move_table = moved[..., 0] * size + moved[..., 1]  # (N*N, N_ACTIONS) cell after each action
        self._position_table = grid
        window = grid[:, None, :] + WINDOW
        self._window_inside_table = np.all((window >= 0) & (window < size), axis=-1)  # (N*N, 9)
        window = np.clip(window, 0, size - 1)
        self._window_table = window[..., 0] * size + window[..., 1]  # (N*N, 9), clipped
        self.cell = np.zeros((n_forests, n_drones), dtype=np.int64)
        # state carried from one observation to the next (help reward of eq. h)
        self.help = np.zeros((n_forests, n_drones), dtype=bool)
        self.nearest = np.zeros((n_forests, n_drones), dtype=np.int64)
        self._border = border_cells(config.grid_size)
        self._forest_offset = (np.arange(n_forests, dtype=np.int64) * config.grid_size**2)[:, None, None]
        self._batch = np.arange(n_forests)[:, None]
        self._drone = np.arange(n_drones)[None, :]
        self._set_tables()
        self._set_cells(self.cell)

    def _set_tables(self) -> None:
        """Build the lookup tables of the step that depend only on the sizes and the config."""
        n_drones, size = self.n_drones, self.config.grid_size
        # which moves keep a drone inside the grid, per flat cell (N*N, N_ACTIONS): the action masks
        cells = np.stack(np.divmod(np.arange(size * size), size), axis=-1)
        target = cells[:, None, :] + MOVES
        self._move_inside_table = np.all((target >= 0) & (target < size), axis=-1)
        self._centre = np.asarray(self.config.ignition_point)  # the ignition point of ignition="centre"
        # flat indices of [b, 0] into (n_forests, n_drones) arrays and of [b, m, 0] into (n_forests, n_drones,
        # n_drones) ones: [b, k] and [b, m, k] are these plus k, one take instead of indexing with three arrays
        self._first_drone = self._batch * n_drones
        self._first_pair = (self._first_drone + self._drone) * n_drones
        # added to the squared distances between drones: a drone is not its own nearest neighbour
        self._not_self = np.where(np.eye(n_drones, dtype=bool), np.inf, 0.0)
        # every combination of the components' values a drone can get in a step (see reward_codes)
        # (the components themselves are read from the config: the drones' attributes are saved with training states)
        components = self.config.reward_components
        self.reward_names = tuple(component.name for component in components)
        self.reward_info_keys = tuple(f"reward_{name}" for name in self.reward_names)
        values = [component.table_values(self.config) for component in components]
        self.reward_counts = tuple(len(value) for value in values)
        self.reward_strides = reward_strides(self.reward_counts)
        grid = np.meshgrid(*values, indexing="ij")
        self.reward_table = np.stack(grid, axis=-1).reshape(-1, len(components))
        # the reward of each code: the components weighted by reward_weights, summed left to right (with the
        # paper's weights of 1, exactly the plain sum of the components)
        weighted = self.reward_table * np.asarray(getattr(self.config, "reward_weights", (1.0,) * len(components)))
        reward_values = weighted[:, 0]
        for column in range(1, len(components)):
            reward_values = reward_values + weighted[:, column]
        self.reward_values = reward_values

    def __setstate__(self, state: dict) -> None:
        """Unpickle, giving drones pickled by an earlier version the lookup tables they lack."""
        self.__dict__.update(state)
        self._set_tables()  # built from the sizes and the config alone: the same whatever version pickled them

    def reset(self, rng: np.random.Generator, indices: Iterable[int] | None = None, *, settle: bool = True) -> None:
        """Place the drones of each forest in ``indices`` on independent uniform border cells.

        ``settle=False`` leaves the positions and windows to :meth:`settle`, so that a caller resetting
        forests one at a time updates them once.
        """
        for b in range(self.n_forests) if indices is None else indices:
            cells = self._border[rng.integers(len(self._border), size=self.n_drones)]
            self.cell[b] = cells[:, 0] * self.config.grid_size + cells[:, 1]
        if settle:
            self.settle()

    def take(self, forests: np.ndarray) -> Drones:
        """Return the drones of a new batch whose forest ``i`` is a copy of forest ``forests[i]`` (repeats allowed).

        The drones' cells and the state carried between observations (help, nearest) are copied; the
        positions and windows are rebuilt from the cells, the tables from the config.
        """
        forests = np.asarray(forests, dtype=np.int64)
        copy = Drones(len(forests), self.config)
        copy.help = self.help.take(forests, axis=0)
        copy.nearest = self.nearest.take(forests, axis=0)
        copy._set_cells(self.cell.take(forests, axis=0))
        return copy

    def settle(self) -> None:
        """Update the positions and windows of the drones after :meth:`reset` with ``settle=False``."""
        self._set_cells(self.cell)

    def place(self, positions: np.ndarray) -> None:
        """Put the drones at ``positions``, shape ``(n_forests, n_drones, 2)`` (row, col), for constructed states."""
        positions = np.asarray(positions, dtype=np.int64)
        size = self.config.grid_size
        if positions.shape != self.positions.shape or np.any((positions < 0) | (positions >= size)):
            raise ValueError(
                f"`positions` must have shape {self.positions.shape} with values in [0, {size - 1}], got {positions!r}"
            )
        self._set_cells(positions[..., 0] * size + positions[..., 1])

    def move(self, actions: np.ndarray) -> None:
        """Apply ``actions`` of shape ``(n_forests, n_drones)``; a move off the grid is clipped per axis."""
        self._set_cells(self._move_table.take(self.cell * N_ACTIONS + actions))

    def action_masks(self) -> np.ndarray:
        """Return which moves keep each drone inside the grid, shape ``(n_forests, n_drones, N_ACTIONS)`` bool.

        A move is masked (``False``) when its target cell, the drone's cell plus its row of :data:`MOVES`
        before any clipping, lies outside the grid: 3 moves stay allowed in a corner, 5 on an edge, all 8
        inside. The array is new; the step never computes it.
        """
        return self._move_inside_table.take(self.cell, axis=0)

    def _set_cells(self, cell: np.ndarray) -> None:
        """Move the drones to the flat cells ``cell`` (``row * N + col``), with their positions and 3x3 windows.

        The windows are flat indices into a ``(n_forests, N, N)`` array (clipped to the grid) and a mask of
        which are inside.
        """
        self.cell = cell
        # the step's gathers use the array methods take and compress: faster than indexing with an array, and
        # than the np.take and np.compress functions
        self.positions = self._position_table.take(cell, axis=0)
        self.window = self._forest_offset + self._window_table.take(cell, axis=0)
        self.window_inside = self._window_inside_table.take(cell, axis=0)

    def douse(self, cells: np.ndarray, temperature: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Retardant: a drone whose own cell is hotter than ``retardant_threshold`` clears its 3x3.

        Returns the number of burning cells each drone doused, shape ``(n_forests, n_drones)`` (a cell in
        two drones' windows counts for both), and the flat indices of the doused cells.
        """
        index, inside = self.window, self.window_inside
        hot = temperature.reshape(-1)[index[:, :, 4]] > self.config.retardant_threshold
        doused = (cells.reshape(-1)[index] == BURNING) & inside & hot[:, :, None]
        return doused.sum(axis=-1), index.compress(doused.reshape(-1))  # the counts, index[doused]

    def observe(
        self, temperature: np.ndarray, forests: np.ndarray | None = None, ignition: np.ndarray | None = None
    ) -> np.ndarray:
        """Return the 15 features of every drone, shape ``(n_forests, n_drones, 15)``, float32.

        With ``forests``, only those forests' rows, ``(len(forests), n_drones, 15)``.

        ``ignition`` is each forest's ignition point ``(n_forests, 2)``, or its ignition points
        ``(n_forests, n_ignitions, 2)``, of which each drone's features 0-1 give the nearest (Euclidean distance,
        the lowest index on ties); ``None`` is the centre of the grid. Also stores each drone's help flag and
        nearest drone for the next step's help reward.
        """
        cfg = self.config
        n_drones = self.n_drones
        sel = slice(None) if forests is None else forests
        positions = self.positions[sel]
        n_forests = len(positions)
        obs = np.zeros((n_forests, n_drones, N_FEATURES), dtype=np.float32)
        if ignition is None:
            obs[:, :, 0:2] = self._centre - positions
        elif ignition.ndim == 3:  # several ignition points: the offset to the nearest
            offsets = ignition[sel][:, None, :, :] - positions[:, :, None, :]  # (n_forests, n_drones, n_ignitions, 2)
            nearest_point = (offsets**2).sum(axis=-1).argmin(axis=-1)  # the first of equals on ties
            obs[:, :, 0:2] = np.take_along_axis(offsets, nearest_point[:, :, None, None], axis=2)[:, :, 0]
        else:
            obs[:, :, 0:2] = ignition[sel][:, None, :] - positions

        index, inside = self.window[sel], self.window_inside[sel]
        window = np.where(inside, temperature.reshape(-1)[index], 0.0)
        seen = np.log1p(window) if cfg.log_temperature else window
        obs[:, :, 6:15] = seen - seen[:, :, 4:5]  # each cell against the drone's own

        if n_drones > 1:
            # [b, m, k] = X_k - X_m, rows and columns apart (faster than broadcasting the (row, col) pairs)
            rows, cols = positions[..., 0], positions[..., 1]
            row_offsets, col_offsets = rows[:, None, :] - rows[:, :, None], cols[:, None, :] - cols[:, :, None]
            dist2 = (row_offsets**2 + col_offsets**2) + self._not_self  # float64, inf for k = m
            nearest = dist2.argmin(axis=-1)
            pair = self._first_pair[:n_forests] + nearest  # flat index of [b, m, nearest[b, m]]
            obs[:, :, 2] = np.sqrt(dist2.take(pair))
            obs[:, :, 3] = row_offsets.take(pair)
            obs[:, :, 4] = col_offsets.take(pair)
            self.nearest[sel] = nearest
            if cfg.help_feature:
                # the max over a leading axis: several times faster than over the short last one
                hottest = window.transpose(2, 0, 1).copy().max(axis=0)
                neighbour_hottest = hottest.take(self._first_drone[:n_forests] + nearest)
                help_flag = (neighbour_hottest > cfg.max_temperature / 2) & (hottest < cfg.max_temperature / 5)
                self.help[sel] = help_flag
                obs[:, :, 5] = help_flag
        return obs

    @property
    def forest_offset(self) -> np.ndarray:
        """``(n_forests, 1)`` the flat index of each forest's first cell in ``(n_forests, N, N)`` arrays."""
        return self._forest_offset[:, :, 0]

    @property
    def first_drone(self) -> np.ndarray:
        """``(n_forests, 1)`` the flat index of each forest's first drone in ``(n_forests, n_drones)`` arrays."""
        return self._first_drone

    def reward_codes(
        self,
        old_positions: np.ndarray,
        old_cells: np.ndarray,
        old_temperature: np.ndarray,
        doused: np.ndarray,
        ignition: np.ndarray | None = None,
    ) -> np.ndarray:
        """Return each drone's reward code after a move, shape ``(n_forests, n_drones)``.

        The reward components of every drone (in the order of ``reward_names``) are
        ``reward_table.take(codes, axis=0)``, shape ``(n_forests, n_drones, len(reward_names))``.

        Each component takes one of a few values, so a drone's components are a row of :attr:`reward_table`:
        code ``= sum(index * stride)`` over the components, ``index`` being what the component's ``index(step)``
        returns and the strides ``reward_strides``. For the built-in ones that is ``6 * cells doused (0 to 9,
        what :meth:`douse` returned) + 3 * moved to a hotter cell + help``, help being 0 without a help flag, 1
        for a step towards the nearest drone and 2 for one away from it.
        The help reward uses the help flags of the previous observation, so call this before :meth:`observe`.

        :param ignition: ``(n_forests, 2)`` each forest's ignition point (``None``: the centre of the grid)
        """
        if ignition is None:
            ignition = np.broadcast_to(self._centre, (self.n_forests, 2))
        step = RewardStep(self.config, self, doused, old_positions, old_cells, old_temperature, ignition)
        codes: np.ndarray | None = None
        components = self.config.reward_components
        for component, count, stride in zip(components, self.reward_counts, self.reward_strides, strict=True):
            index = component.checked_index(step, count) if component.check else component.index(step)
            if codes is None:
                codes = (index * stride).astype(np.int64, copy=False)  # a new array, the index left as it is
            else:
                codes += index * stride if stride != 1 else index
        assert codes is not None  # a config has at least one component
        return codes

    def occupancy(self) -> np.ndarray:
        """Return the number of drones on each cell, shape ``(n_forests, N, N)``."""
        size = self.config.grid_size
        flat = self._forest_offset[:, :, 0] + self.cell
        counts = np.bincount(flat.reshape(-1), minlength=self.n_forests * size * size)
        return counts.reshape(self.n_forests, size, size)
