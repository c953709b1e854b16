"""The simulator's matrix products run on one BLAS thread, whatever the process set, and leave it as it was."""

from __future__ import annotations

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

from sb3_wildfire.common.threads import one_blas_thread
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.forest import Forest
from sb3_wildfire.envs.simulator import WildfireSimulator


def _blas_threads() -> list[int]:
    return [info["num_threads"] for info in threadpool_info() if info["user_api"] == "blas"]


def test_one_blas_thread_pins_and_restores():
    with threadpool_limits(limits=2, user_api="blas"):
        assert set(_blas_threads()) == {2}
        with one_blas_thread():
            assert set(_blas_threads()) == {1}
        assert set(_blas_threads()) == {2}
    with threadpool_limits(limits=1, user_api="blas"), one_blas_thread():
        assert set(_blas_threads()) == {1}


def test_the_simulator_steps_on_one_thread_and_its_fires_do_not_depend_on_the_thread_count(monkeypatch):
    seen = []
    original = Forest.update_temperature

    def spy(self, *args):
        seen.append(set(_blas_threads()))
        original(self, *args)

    monkeypatch.setattr(Forest, "update_temperature", spy)
    traces = []
    for threads in (2, 1):
        with threadpool_limits(limits=threads, user_api="blas"):
            sim = WildfireSimulator(8, WildfireConfig(grid_size=64), np.random.default_rng(0))
            sim.reset()
            rng = np.random.default_rng(1)
            for _ in range(20):
                sim.step(rng.integers(8, size=(8, 5)))
            traces.append(sim.forest.temperature.copy())
    assert seen and all(threads == {1} for threads in seen)
    assert np.array_equal(traces[0], traces[1])


def test_large_grids_filter_heat_over_the_kernels_band_as_the_dense_product_does():
    """From BANDED_FROM_GRID on the calm filter runs as its band: the same values up to float32 rounding."""
    import pickle

    from sb3_wildfire.envs.forest import BANDED_FROM_GRID, band_filter, temperature_kernel

    assert Forest(1, WildfireConfig(grid_size=BANDED_FROM_GRID - 1))._band is None  # dense below: bit for bit as before
    assert Forest(1, WildfireConfig(grid_size=BANDED_FROM_GRID, temperature_sigma=5.0))._band is None  # too wide a band
    config = WildfireConfig(grid_size=BANDED_FROM_GRID)
    forest = Forest(2, config)
    forest.reset(np.random.default_rng(0))
    kernel = temperature_kernel(config.grid_size, config.temperature_sigma)
    left, right = (config.cooling * kernel).astype(np.float32), kernel.T.astype(np.float32)
    for _ in range(3):
        heat = forest.temperature.copy()
        heat[forest.cells == 1] = np.maximum(heat[forest.cells == 1], config.max_temperature)
        dense = np.matmul(left, heat @ right)
        dense[dense < 1e-12] = 0.0
        forest.update_temperature()
        np.testing.assert_allclose(forest.temperature, dense, rtol=1e-5, atol=1e-6 * config.max_temperature)
    # the band at the border: cells off the grid count as 0 (mode="constant"), on any shape of batch
    x = np.random.default_rng(1).random((3, 40, 40)).astype(np.float32)
    small = temperature_kernel(40, 1.0).astype(np.float32)
    np.testing.assert_allclose(band_filter(x, small[20, 16:25], small[20, 16:25]), small @ x @ small.T, rtol=1e-5, atol=1e-7)
    # a forest pickled before the band existed gets it back
    state = forest.__dict__.copy()
    del state["_band"]
    restored = Forest.__new__(Forest)
    restored.__setstate__(state)
    assert restored._band is not None and pickle.loads(pickle.dumps(forest))._band is not None
