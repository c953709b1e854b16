"""Invariants of the simulator over random keyword sets and action sequences (hypothesis)."""

from __future__ import annotations

import warnings

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from sb3_wildfire import parallel_env
from sb3_wildfire.envs.forest import BURNED, HEALTHY

keyword_sets = st.fixed_dictionaries(
    {
        "grid_size": st.integers(5, 20),
        "n_drones": st.integers(1, 7),
        "ignition_rate": st.floats(0.0, 1.0),
        "burnout_rate": st.floats(0.01, 1.0),
        "density_sigma": st.floats(0.0, 10.0),  # at most 2 * grid_size
        "min_ignition_density": st.floats(0.0, 0.6),
        "temperature_sigma": st.floats(0.0, 3.0),
        "cooling": st.floats(0.0, 1.0),
        "max_temperature": st.floats(1.0, 500.0),
        "retardant_threshold": st.floats(0.0, 5.0),
        "help_feature": st.booleans(),
        "log_temperature": st.booleans(),
        "max_cycles": st.integers(1, 80),
    }
)


@given(kwargs=keyword_sets, seed=st.integers(0, 2**32 - 1), action_seed=st.integers(0, 2**16))
def test_invariants(kwargs, seed, action_seed):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        env = parallel_env(**kwargs)
    size, max_temperature = kwargs["grid_size"], kwargs["max_temperature"]
    actions = np.random.default_rng(action_seed)
    observations, _ = env.reset(seed=seed)
    space = env.observation_space("drone_0")
    burned, healthy = 0, size * size
    steps = 0
    while env.agents:
        for agent, observation in observations.items():
            assert space.contains(observation), (agent, observation)
        action = {agent: int(actions.integers(8)) for agent in env.agents}
        observations, _, terms, truncs, infos = env.step(action)
        steps += 1
        cells = env.unwrapped.cells
        now_burned = int(np.count_nonzero(cells == BURNED))
        now_healthy = int(np.count_nonzero(cells == HEALTHY))
        assert now_burned >= burned, "burned count fell"
        assert now_healthy <= healthy, "a cell returned to healthy"
        burned, healthy = now_burned, now_healthy
        temperature = env.unwrapped.temperature
        assert temperature.min() >= 0.0 and temperature.max() <= max_temperature
        positions = env.unwrapped.drone_positions
        assert positions.min() >= 0 and positions.max() < size
        assert steps <= kwargs["max_cycles"]
        assert env.state_space.contains(env.state())
    assert all(terms.values()) or all(truncs.values())
    assert infos["drone_0"]["episode_length"] == steps
    for observation in observations.values():
        assert space.contains(observation)
