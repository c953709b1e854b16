"""Drones over a batch of forests: moves, retardant, the 15-feature observation and the reward components.

All arrays carry a leading batch axis ``(n_forests, n_drones, ...)``; there is no Python loop over drones.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.forest import BURNING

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
N_FEATURES = 15
#: The reward components, in the order of the last axis of :meth:`Drones.rewards`.
REWARD_COMPONENTS = ("clean", "temperature", "help")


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
        self._set_cells(self.cell)

    def reset(self, rng: np.random.Generator, indices: Iterable[int] | None = None) -> None:
        """Place the drones of each forest in ``indices`` on independent uniform border cells."""
        for b in range(self.n_forests) if indices is None else indices:
            cells = self._border[rng.integers(len(self._border), size=self.n_drones)]
            self.cell[b] = cells[:, 0] * self.config.grid_size + cells[:, 1]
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
        self._set_cells(self._move_table[self.cell, actions])

    def _set_cells(self, cell: np.ndarray) -> None:
        """Move the drones to the flat cells ``cell`` (``row * N + col``), with their positions and 3x3 windows.

        The windows are flat indices into a ``(n_forests, N, N)`` array (clipped to the grid) and a mask of
        which are inside.
        """
        self.cell = cell
        self.positions = self._position_table[cell]
        self.window = self._forest_offset + self._window_table[cell]
        self.window_inside = self._window_inside_table[cell]

    def douse(self, cells: np.ndarray, temperature: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Retardant: a drone whose own cell is hotter than ``retardant_threshold`` clears its 3x3.

        Returns the number of burning cells each drone doused, shape ``(n_forests, n_drones)`` (a cell in
        two drones' windows counts for both), and the flat indices of the doused cells.
        """
        index, inside = self.window, self.window_inside
        hot = temperature.reshape(-1)[index[:, :, 4]] > self.config.retardant_threshold
        doused = (cells.reshape(-1)[index] == BURNING) & inside & hot[:, :, None]
        return np.count_nonzero(doused, axis=-1), index[doused]

    def observe(
        self, temperature: np.ndarray, forests: np.ndarray | None = None, ignition: np.ndarray | None = None
    ) -> np.ndarray:
        """Return the 15 features of every drone, shape ``(n_forests, n_drones, 15)``, float32.

        With ``forests``, only those forests' rows, ``(len(forests), n_drones, 15)``.

        ``ignition`` is each forest's ignition point ``(n_forests, 2)``; ``None`` is the centre of the grid.
        Also stores each drone's help flag and nearest drone for the next step's help reward.
        """
        cfg = self.config
        n_drones = self.n_drones
        sel = slice(None) if forests is None else forests
        positions = self.positions[sel]
        n_forests = len(positions)
        obs = np.zeros((n_forests, n_drones, N_FEATURES), dtype=np.float32)
        if ignition is None:
            obs[:, :, 0:2] = np.asarray(cfg.ignition_point) - positions
        else:
            obs[:, :, 0:2] = ignition[sel][:, None, :] - positions

        index, inside = self.window[sel], self.window_inside[sel]
        window = np.where(inside, temperature.reshape(-1)[index], 0.0)
        own = window[:, :, 4:5]
        if cfg.log_temperature:
            obs[:, :, 6:15] = np.log1p(window) - np.log1p(own)
        else:
            obs[:, :, 6:15] = window - own

        if n_drones > 1:
            offsets = positions[:, None, :, :] - positions[:, :, None, :]  # [b, m, k] = X_k - X_m
            dist2 = (offsets[..., 0] ** 2 + offsets[..., 1] ** 2).astype(np.float64)
            dist2[:, self._drone[0], self._drone[0]] = np.inf
            nearest = np.argmin(dist2, axis=-1)
            batch = self._batch if forests is None else np.arange(n_forests)[:, None]
            drone = self._drone
            obs[:, :, 2] = np.sqrt(dist2[batch, drone, nearest])
            obs[:, :, 3:5] = offsets[batch, drone, nearest]
            self.nearest[sel] = nearest
            if cfg.help_feature:
                hottest = window.max(axis=-1)
                neighbour_hottest = hottest[batch, nearest]
                help_flag = (neighbour_hottest > cfg.max_temperature / 2) & (hottest < cfg.max_temperature / 5)
                self.help[sel] = help_flag
                obs[:, :, 5] = help_flag
        return obs

    def rewards(
        self,
        old_positions: np.ndarray,
        old_cells: np.ndarray,
        old_temperature: np.ndarray,
        doused: np.ndarray,
    ) -> np.ndarray:
        """Return the three reward components of every drone after a move, shape ``(n_forests, n_drones, 3)``.

        The components are clean, temperature and help, in that order. The help reward uses the help flags
        of the previous observation, so call this before :meth:`observe`.
        """
        n_drones = self.n_drones
        rewards = np.zeros((self.n_forests, n_drones, len(REWARD_COMPONENTS)), dtype=np.float64)
        if n_drones == 0:
            return rewards
        rewards[:, :, 0] = np.where(doused > 0, doused / 5.0, -1.0 / (10 * n_drones))
        flat_t = old_temperature.reshape(-1)
        new_t = flat_t[self.window[:, :, 4]]
        old_t = flat_t[self._forest_offset[:, :, 0] + old_cells]
        rewards[:, :, 1] = np.where(new_t > old_t, 1.0 / (10 * n_drones), 0.0)
        if n_drones > 1 and self.config.help_feature:
            target = old_positions[self._batch, self.nearest]
            before = np.sum((target - old_positions) ** 2, axis=-1)
            after = np.sum((target - self.positions) ** 2, axis=-1)
            rewards[:, :, 2] = np.where(self.help, np.where(after < before, 1.0 / n_drones, -1.0 / n_drones), 0.0)
        return rewards

    def occupancy(self) -> np.ndarray:
        """Return the number of drones on each cell, shape ``(n_forests, N, N)``."""
        size = self.config.grid_size
        counts = np.zeros(self.n_forests * size * size, dtype=np.int64)
        flat = self._forest_offset[:, :, 0] + self.cell
        np.add.at(counts, flat.reshape(-1), 1)
        return counts.reshape(self.n_forests, size, size)
