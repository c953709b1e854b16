"""Several fires at once (``n_ignitions``): where they start, what the drones' features say, and every road."""

from __future__ import annotations

import hashlib
import pickle

import numpy as np
import pytest
import torch
from conftest import assert_vec_env_plays_parallel_env
from pettingzoo.test import parallel_api_test, parallel_seed_test

import sb3_wildfire
from sb3_wildfire.envs.config import IGNITION_SPACING, WildfireConfig, max_ignitions
from sb3_wildfire.envs.drones import Drones
from sb3_wildfire.envs.forest import BURNING, _box_means
from sb3_wildfire.envs.scenarios import SCENARIOS

torch.set_num_threads(1)


def _trace(seed: int, steps: int = 30, **env_kwargs) -> tuple[tuple[int, int], str]:
    """Play seeded random moves; return the first ignition point and a digest of every step's cells and drones."""
    env = sb3_wildfire.parallel_env(**env_kwargs)
    env.reset(seed=seed)
    rng = np.random.default_rng(1)
    digest = hashlib.sha256()
    for _ in range(steps):
        if not env.agents:
            break
        env.step({agent: int(rng.integers(8)) for agent in env.agents})
        digest.update(env.unwrapped.cells.tobytes())
        digest.update(env.unwrapped.drone_positions.tobytes())
    return env.unwrapped.ignition_point, digest.hexdigest()[:16]


# recorded with the version before n_ignitions (30 steps, seed 7, moves from default_rng(1))
BEFORE = [
    ({"ignition": "random"}, (17, 12), "c387dc0dbeb98868"),
    ({"ignition": "random", "grid_size": 16, "n_drones": 3}, (9, 8), "1736a58638afbcf5"),
    ({}, (16, 16), "051e8032c66c8d5b"),
]


@pytest.mark.parametrize(("kwargs", "point", "digest"), BEFORE)
def test_one_ignition_plays_the_fires_of_before(kwargs, point, digest):
    assert _trace(7, **kwargs) == (point, digest)
    assert _trace(7, n_ignitions=1, **kwargs) == (point, digest)


def _check_starts(env, n_ignitions: int, ignition: str) -> None:
    base = env.unwrapped
    points = base.ignition_points
    size = base.config.grid_size
    assert points.shape == (n_ignitions, 2) and tuple(points[0]) == base.ignition_point
    if ignition == "centre":
        assert tuple(points[0]) == (size // 2, size // 2)
    assert np.all((points >= 1) & (points <= size - 2))  # every 3x3 fits
    apart = np.abs(points[:, None, :] - points[None, :, :]).max(axis=-1) + np.eye(n_ignitions, dtype=int) * size
    assert apart.min() >= IGNITION_SPACING
    expected = np.zeros((size, size), dtype=bool)
    for row, col in points.tolist():
        expected[row - 1 : row + 2, col - 1 : col + 2] = True
    np.testing.assert_array_equal(base.cells == BURNING, expected)
    assert np.count_nonzero(base.cells) == 9 * n_ignitions
    means = _box_means(np.asarray(base.density), 3)
    assert np.all(means[points[:, 0], points[:, 1]] >= base.config.min_ignition_density - 1e-12)


@pytest.mark.parametrize("ignition", ["centre", "random"])
@pytest.mark.parametrize(("grid_size", "n_ignitions"), [(16, 2), (32, 3), (32, 6), (128, 4)])
def test_k_start_fires_at_distinct_spaced_dense_points(ignition, grid_size, n_ignitions):
    env = sb3_wildfire.parallel_env(grid_size=grid_size, n_ignitions=n_ignitions, ignition=ignition, n_drones=2)
    for seed in range(4):
        env.reset(seed=seed)
        _check_starts(env, n_ignitions, ignition)


def test_the_points_vary_between_fires_and_repeat_for_a_seed():
    env = sb3_wildfire.parallel_env(n_ignitions=3)
    seen = set()
    for seed in range(5):
        env.reset(seed=seed)
        seen.add(env.unwrapped.ignition_points.tobytes())
    assert len(seen) == 5
    assert _trace(3, n_ignitions=3) == _trace(3, n_ignitions=3)
    first = sb3_wildfire.parallel_env(n_ignitions=3, ignition="random")
    second = sb3_wildfire.parallel_env(n_ignitions=3, ignition="random")
    obs_a, _ = first.reset(seed=11)
    obs_b, _ = second.reset(seed=11)
    for agent in first.possible_agents:
        assert obs_a[agent].tobytes() == obs_b[agent].tobytes()


def test_the_features_give_the_offset_to_the_nearest_point_by_hand():
    config = WildfireConfig(grid_size=16, n_drones=4, n_ignitions=2)
    drones = Drones(1, config)
    drones.place(np.array([[[7, 7], [0, 0], [15, 15], [5, 7]]]))
    temperature = np.zeros((1, 16, 16), dtype=np.float32)
    # drone 0 at (7, 7): (12, 10) is 5^2 + 3^2 = 34 away, (3, 3) 4^2 + 4^2 = 32: the second, offset (-4, -4)
    # drone 1 at (0, 0): (3, 3), offset (3, 3); drone 2 at (15, 15): (12, 10) at 34 against 288, offset (-3, -5)
    # drone 3 at (5, 7): (12, 10) at 49 + 9 = 58, (3, 3) at 4 + 16 = 20: offset (-2, -4)
    obs = drones.observe(temperature, None, np.array([[[12, 10], [3, 3]]]))
    np.testing.assert_array_equal(obs[0, :, 0:2], [[-4, -4], [3, 3], [-3, -5], [-2, -4]])
    # a tie, (2, 2) and (2, 12) both 3^2 + 5^2 from (5, 7): the first drawn
    obs = drones.observe(temperature, None, np.array([[[2, 2], [2, 12]]]))
    np.testing.assert_array_equal(obs[0, 3, 0:2], [-3, -5])
    obs = drones.observe(temperature, None, np.array([[[2, 12], [2, 2]]]))
    np.testing.assert_array_equal(obs[0, 3, 0:2], [-3, 5])


def test_the_env_features_follow_the_nearest_point_every_step():
    env = sb3_wildfire.parallel_env(n_ignitions=3, ignition="random", n_drones=4)
    observations, _ = env.reset(seed=2)
    base = env.unwrapped
    rng = np.random.default_rng(0)
    for _ in range(20):
        points = base.ignition_points
        for i, agent in enumerate(env.possible_agents):
            position = base.drone_positions[i]
            distances = [float(np.sum((point - position) ** 2)) for point in points]
            nearest = points[int(np.argmin(distances))]
            np.testing.assert_array_equal(observations[agent][0:2], nearest - position)
        observations, *_ = env.step({agent: int(rng.integers(8)) for agent in env.agents})
        if not env.agents:
            break


def test_the_greedy_heuristic_heads_for_the_nearest_point_on_a_flat_map():
    from sb3_wildfire.envs.heuristics import GreedyPolicy

    flat = np.zeros((2, 15), dtype=np.float32)
    flat[0, 0:2] = (-4, -4)  # the nearest point up and to the left
    flat[1, 0:2] = (0, 5)  # to the right
    actions, _ = GreedyPolicy(seed=0).predict(flat)
    assert actions.tolist() == [4, 3]


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"n_ignitions": 0}, ValueError, r"`n_ignitions` must be in \[1, 64\], got 0"),
        ({"n_ignitions": 65, "grid_size": 256}, ValueError, r"`n_ignitions` must be in \[1, 64\], got 65"),
        ({"n_ignitions": 2.0}, TypeError, r"`n_ignitions` must be an int, got 2.0"),
        ({"n_ignitions": True}, TypeError, r"`n_ignitions` must be an int"),
        ({"n_ignitions": 7}, ValueError, r"`n_ignitions` must be <= 6 at grid_size=32 \(start fires are centred at least 7"),
        ({"n_ignitions": 2, "grid_size": 12}, ValueError, r"`n_ignitions` must be <= 1 at grid_size=12"),
    ],
)
def test_bad_n_ignitions_are_refused(kwargs, error, match):
    with pytest.raises(error, match=match):
        sb3_wildfire.parallel_env(**kwargs)


def test_the_bound_is_what_always_fits():
    assert [max_ignitions(size) for size in (5, 15, 16, 32, 64, 128, 1024)] == [1, 1, 2, 6, 23, 64, 64]
    # the densest legal request on the smallest grid it fits, without the density rule: always placed
    env = sb3_wildfire.parallel_env(grid_size=16, n_ignitions=2, min_ignition_density=0.0, ignition="random", n_drones=1)
    for seed in range(20):
        env.reset(seed=seed)
        _check_starts(env, 2, "random")


def test_a_map_too_sparse_for_the_fires_names_the_keywords():
    from sb3_wildfire.envs import forest

    with pytest.warns(UserWarning, match="above 0.75"):
        env = sb3_wildfire.parallel_env(grid_size=16, n_ignitions=2, min_ignition_density=0.9, n_drones=1)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(forest, "MAX_DENSITY_DRAWS", 3)
        with pytest.raises(RuntimeError, match="lower `min_ignition_density` or `n_ignitions`"):
            env.reset(seed=0)


def test_pettingzoo_suite_with_three_fires():
    parallel_api_test(sb3_wildfire.parallel_env(n_ignitions=3), num_cycles=200)
    parallel_seed_test(lambda: sb3_wildfire.parallel_env(n_ignitions=3, ignition="random"), num_cycles=50)


def test_the_vector_env_plays_the_pettingzoo_fires_and_pickles_keep_the_points():
    vec = sb3_wildfire.make_vec_env(n_envs=1, seed=4, n_ignitions=3, n_drones=3)
    par = sb3_wildfire.parallel_env(n_ignitions=3, n_drones=3)
    assert_vec_env_plays_parallel_env(vec, par, seed=4, steps=30)
    copy = pickle.loads(pickle.dumps(par))
    np.testing.assert_array_equal(copy.ignition_points, par.ignition_points)
    twin = par._sim.take([0, 0])
    np.testing.assert_array_equal(twin.forest.ignitions, np.repeat(par._sim.forest.ignitions, 2, axis=0))


def test_a_forest_pickled_before_n_ignitions_unpickles_with_one_point():
    env = sb3_wildfire.parallel_env(ignition="random")
    env.reset(seed=1)
    forest = env._sim.forest
    state = dict(vars(forest))
    state["ignition"] = state.pop("ignitions")[:, 0].copy()  # what an earlier version pickled
    old = type(forest).__new__(type(forest))
    old.__setstate__(state)
    assert old.ignitions.shape == (1, 1, 2) and tuple(old.ignition[0]) == env.unwrapped.ignition_point


def test_the_wildland_scenario_and_the_command_line_flag():
    assert SCENARIOS["wildland"]["n_ignitions"] == 4
    env = sb3_wildfire.parallel_env(scenario="wildland")
    env.reset(seed=0)
    _check_starts(env, 4, "random")
    assert env.unwrapped.config.grid_size == 128 and len(env.possible_agents) == 20

    import argparse

    from sb3_wildfire.cli.common import add_env_arguments, parse_env_kwargs

    parser = argparse.ArgumentParser()
    add_env_arguments(parser)
    args = parser.parse_args(["--n-ignitions", "3", "--grid-size", "64"])
    assert parse_env_kwargs(parser, args) == {"n_ignitions": 3, "grid_size": 64}


def test_every_road_takes_n_ignitions(capsys):
    import json
    from pathlib import Path

    from sb3_wildfire.cli import main
    from sb3_wildfire.envs.scenarios import register_scenario
    from sb3_wildfire.runs.model_files import ModelFileError, _check_record

    vec = sb3_wildfire.make_vec_env(n_envs=2, seed=0, n_ignitions=2, grid_size=16, n_drones=2)
    vec.reset()
    assert vec.config.n_ignitions == 2 and np.count_nonzero(vec.sim.forest.cells == BURNING) == 2 * 2 * 9
    flags = ["--n-ignitions", "2", "--grid-size", "16", "--episodes", "2", "--json"]
    assert main(["baseline", "--policy", "greedy", *flags]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 2
    with pytest.raises(ValueError, match=r"`n_ignitions` must be <= 2 at grid_size=16"):
        register_scenario("toy-fires", {"grid_size": 16, "n_ignitions": 3})
    record = {"algo": "dqn", "version": "0", "env_kwargs": {"n_ignitions": 7}}  # a model file's env keywords
    with pytest.raises(ModelFileError, match=r"`n_ignitions` must be <= 6 at grid_size=32"):
        _check_record(Path("model.zip"), record)
