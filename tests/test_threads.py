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
