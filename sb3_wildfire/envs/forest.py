"""A batch of forests: vegetation density, the three-state stochastic fire and the temperature field.

Everything here is array code over the whole batch of shape ``(n_forests, grid_size, grid_size)``;
there is no Python loop over cells. Drones are not known here: they act through :meth:`Forest.douse`.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from sb3_wildfire.envs.config import WildfireConfig

__all__ = ["BURNED", "BURNING", "HEALTHY", "Forest", "filter_matrix", "temperature_kernel"]

HEALTHY, BURNING, BURNED = 0, 1, 2

#: Temperatures below this are flushed to 0 after each update.
FLUSH_BELOW = 1e-12
#: Draws of a vegetation map allowed before a reset gives up (``min_ignition_density`` too strict).
MAX_DENSITY_DRAWS = 10_000


def filter_matrix(grid_size: int, sigma: float, mode: str) -> np.ndarray:
    """``scipy.ndimage.gaussian_filter1d`` along one axis of length ``grid_size``, as a matrix ``K``.

    The filter is linear, so ``gaussian_filter1d(X, sigma, axis=0, mode=mode) == K @ X`` and, being
    separable, ``gaussian_filter(X, sigma, mode=mode) == K @ X @ K.T`` up to rounding. A ``sigma`` below
    1/8 gives scipy's one-tap kernel, the identity (scipy itself divides by zero for tiny ``sigma``).
    """
    from scipy.ndimage import gaussian_filter1d

    if int(4.0 * sigma + 0.5) == 0:  # scipy's radius with its default truncate=4.0
        return np.eye(grid_size)
    return gaussian_filter1d(np.eye(grid_size), sigma, axis=0, mode=mode)


def temperature_kernel(grid_size: int, sigma: float) -> np.ndarray:
    """Return the temperature filter (``mode="constant"``: zero outside the grid) along one axis, as a matrix."""
    return filter_matrix(grid_size, sigma, "constant")


class Forest:
    """``n_forests`` independent N x N forests stepped together.

    Cell states are ``HEALTHY`` (0), ``BURNING`` (1) and ``BURNED`` (2). All randomness comes from the
    ``np.random.Generator`` passed to :meth:`reset` and :meth:`spread`.

    :param n_forests: number of forests in the batch
    :param config: the model's parameters
    """

    def __init__(self, n_forests: int, config: WildfireConfig) -> None:
        size = config.grid_size
        self.n_forests = n_forests
        self.config = config
        self.density = np.zeros((n_forests, size, size), dtype=np.float64)
        self.cells = np.zeros((n_forests, size, size), dtype=np.int8)
        self.temperature = np.zeros((n_forests, size, size), dtype=np.float32)
        # the vegetation filter is linear too ("reflect" mode): density = D @ U @ D.T
        self._density_kernel = filter_matrix(size, config.density_sigma, "reflect")
        kernel = temperature_kernel(size, config.temperature_sigma)
        # T <- (cooling * K) @ X @ K.T, in float32 (BLAS is several times faster than in float64 here)
        self._max_temperature = np.float32(config.max_temperature)
        self._left = np.ascontiguousarray(config.cooling * kernel, dtype=np.float32)
        self._right = np.ascontiguousarray(kernel.T, dtype=np.float32)
        row, col = config.ignition_point
        box = (slice(max(row - 3, 0), row + 4), slice(max(col - 3, 0), col + 4))
        self._ignition_box = box
        self._start_fire = (slice(row - 1, row + 2), slice(col - 1, col + 2))

    # ------------------------------------------------------------------ reset
    def draw_density(self, rng: np.random.Generator) -> np.ndarray:
        """Draw one vegetation map.

        A uniform field is filtered by ``gaussian_filter(..., sigma=density_sigma, mode="reflect")``
        (computed as the equivalent matrix product) and min-max rescaled to [0, 1]; it is redrawn until the
        7x7 box around the ignition point has mean density >= ``min_ignition_density``.
        """
        cfg = self.config
        size = cfg.grid_size
        for _ in range(MAX_DENSITY_DRAWS):
            field = self._density_kernel @ rng.random((size, size)) @ self._density_kernel.T
            low, high = field.min(), field.max()
            density = (field - low) / (high - low) if high > low else np.ones_like(field)
            if density[self._ignition_box].mean() >= cfg.min_ignition_density:
                return density
        raise RuntimeError(
            f"no vegetation map in {MAX_DENSITY_DRAWS} draws had mean density >= "
            f"`min_ignition_density`={cfg.min_ignition_density} around the ignition point; lower it"
        )

    def reset(self, rng: np.random.Generator, indices: Iterable[int] | None = None) -> None:
        """Start a new fire in each forest of ``indices`` (all when ``None``), in index order."""
        cfg = self.config
        for b in range(self.n_forests) if indices is None else indices:
            self.density[b] = self.draw_density(rng)
            self.cells[b] = HEALTHY
            self.cells[b][self._start_fire] = BURNING
            heat = np.where(self.cells[b] == BURNING, np.float32(cfg.max_temperature), np.float32(0.0))
            self.temperature[b] = self._left @ heat @ self._right

    # ------------------------------------------------------------------- step
    def douse(self, flat_indices: np.ndarray) -> None:
        """Turn the cells at ``flat_indices`` (into ``cells.reshape(-1)``) to burned."""
        self.cells.reshape(-1)[flat_indices] = BURNED

    def spread(self, rng: np.random.Generator) -> None:
        """One synchronous fire step: ignition from burning 4-neighbours, then burn-out.

        A healthy cell with ``n`` burning neighbours ignites with ``1 - (1 - ignition_rate * d) ** n``,
        ``d`` its density; a burning cell burns out with ``burnout_rate``. Both read the burning set
        before this step, so a cell ignited now cannot burn out now, and burned cells never reignite.
        Random numbers are drawn only for the cells that can change, in C order (ignition first).
        """
        cells = self.cells
        size = self.config.grid_size
        burning = cells == BURNING
        lit = burning.view(np.int8)
        neighbours = np.zeros_like(cells)
        neighbours[:, 1:, :] += lit[:, :-1, :]
        neighbours[:, :-1, :] += lit[:, 1:, :]
        # left and right neighbours as shifts of the flat array, then undo the wrap across row ends
        flat_lit, flat_neighbours = lit.reshape(-1), neighbours.reshape(-1)
        flat_neighbours[1:] += flat_lit[:-1]
        flat_neighbours[size::size] -= flat_lit[size - 1 : -1 : size]
        flat_neighbours[:-1] += flat_lit[1:]
        flat_neighbours[size - 1 : -1 : size] -= flat_lit[size::size]
        flat_cells = cells.reshape(-1)
        candidates = np.flatnonzero((cells == HEALTHY) & (neighbours > 0))
        burning_now = np.flatnonzero(burning)
        draws = rng.random(candidates.size + burning_now.size)
        keep = 1.0 - self.config.ignition_rate * self.density.reshape(-1)[candidates]
        p_ignite = 1.0 - keep ** neighbours.reshape(-1)[candidates]
        ignited = candidates[draws[: candidates.size] < p_ignite]
        burned_out = burning_now[draws[candidates.size :] < self.config.burnout_rate]
        flat_cells[ignited] = BURNING
        flat_cells[burned_out] = BURNED

    def update_temperature(self) -> None:
        """Update the temperature field: ``T <- cooling * G(max_temperature * 1[burning] + 1[not burning] * T)``.

        G is the Gaussian filter with ``mode="constant"``, computed as ``(cooling * K) @ X @ K.T`` over the
        whole batch in float32.

        Values below :data:`FLUSH_BELOW` are set to 0 (they carry no information and would otherwise
        decay into float32 subnormals, which are slow).
        """
        # 0 <= T <= max_temperature, so the max is where(burning, max_temperature, T), but cheaper
        heat = np.maximum(self.temperature, (self.cells == BURNING) * self._max_temperature)
        temperature = np.matmul(self._left, heat @ self._right)
        temperature[temperature < FLUSH_BELOW] = 0.0
        self.temperature = temperature

    # -------------------------------------------------------------- queries
    def scores(self, indices: np.ndarray | None = None) -> np.ndarray:
        """Return ``1 - (burned cells) / N^2`` of each forest, counting cells still burning as burned.

        With ``indices``, only those forests are counted and the others are NaN.
        """
        size = self.config.grid_size
        if indices is None:
            return np.count_nonzero(self.cells == HEALTHY, axis=(1, 2)) / (size * size)
        scores = np.full(self.n_forests, np.nan)
        if len(indices):
            scores[indices] = np.count_nonzero(self.cells[indices] == HEALTHY, axis=(1, 2)) / (size * size)
        return scores
