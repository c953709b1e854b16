"""The model against its formulas (the env docstring), on constructed states."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from sb3_wildfire import parallel_env
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.drones import MOVES, border_cells
from sb3_wildfire.envs.forest import BURNED, BURNING, HEALTHY, Forest
from sb3_wildfire.envs.simulator import WildfireSimulator

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def simulator(n_forests=1, seed=0, **kwargs):
    sim = WildfireSimulator(n_forests, WildfireConfig(**kwargs), np.random.default_rng(seed))
    sim.reset()
    return sim


# ---------------------------------------------------------------- vegetation
def test_density_is_the_filtered_field_rescaled():
    config = WildfireConfig(grid_size=20, density_sigma=3.0, min_ignition_density=0.0)
    forest = Forest(1, config)
    density = forest.draw_density(np.random.default_rng(5))
    field = gaussian_filter(np.random.default_rng(5).random((20, 20)), sigma=3.0, mode="reflect")
    expected = (field - field.min()) / (field.max() - field.min())
    np.testing.assert_allclose(density, expected, atol=1e-12)
    assert density.min() == 0.0 and density.max() == pytest.approx(1.0)


def test_regeneration_keeps_dense_ignition_boxes():
    config = WildfireConfig(min_ignition_density=0.5)
    forest = Forest(1, config)
    rng = np.random.default_rng(0)
    means = [forest.draw_density(rng)[13:20, 13:20].mean() for _ in range(60)]
    assert min(means) >= 0.5
    unfiltered = Forest(1, config.replace(min_ignition_density=0.0))
    means = [unfiltered.draw_density(rng)[13:20, 13:20].mean() for _ in range(60)]
    assert min(means) < 0.5  # without the rule, sparse starts do happen


def test_impossible_regeneration_fails_clearly(monkeypatch):
    monkeypatch.setattr("sb3_wildfire.envs.forest.MAX_DENSITY_DRAWS", 3)
    forest = Forest(1, WildfireConfig(min_ignition_density=0.9))
    with pytest.raises(RuntimeError, match="min_ignition_density"):
        forest.draw_density(np.random.default_rng(0))


# ------------------------------------------------------------------- start
@pytest.mark.parametrize("grid_size", [5, 8, 9, 32])
def test_start_fire_is_the_centred_3x3(grid_size):
    sim = simulator(grid_size=grid_size)
    expected = np.zeros((grid_size, grid_size), dtype=np.int8)
    c = grid_size // 2
    expected[c - 1 : c + 2, c - 1 : c + 2] = BURNING
    np.testing.assert_array_equal(sim.forest.cells[0], expected)


def test_initial_temperature():
    sim = simulator(grid_size=16)
    heat = np.where(sim.forest.cells[0] == BURNING, 100.0, 0.0)
    expected = 0.965 * gaussian_filter(heat, sigma=1.0, mode="constant")
    np.testing.assert_allclose(sim.forest.temperature[0], expected, rtol=1e-5, atol=1e-4)


def test_drones_start_on_the_border_uniformly():
    sim = simulator(n_forests=400, grid_size=5, n_drones=3)
    positions = sim.drones.positions.reshape(-1, 2)
    border = {tuple(cell) for cell in border_cells(5)}
    assert len(border) == 16
    seen = [tuple(p) for p in positions]
    assert set(seen) == border  # every border cell, nothing inside
    counts = np.array([seen.count(cell) for cell in sorted(border)])
    expected = len(seen) / 16
    chi2 = np.sum((counts - expected) ** 2 / expected)
    assert chi2 < 45.0  # 15 degrees of freedom: p < 1e-4


# --------------------------------------------------------------- temperature
def test_one_temperature_step_matches_scipy():
    rng = np.random.default_rng(1)
    config = WildfireConfig(grid_size=24, temperature_sigma=1.3, cooling=0.9, max_temperature=80.0)
    forest = Forest(3, config)
    forest.cells[...] = rng.integers(0, 3, size=forest.cells.shape)
    forest.temperature[...] = rng.random(forest.temperature.shape) * 70
    before = forest.temperature.astype(np.float64)
    forest.update_temperature()
    for b in range(3):
        heat = np.where(forest.cells[b] == BURNING, 80.0, before[b])
        expected = 0.9 * gaussian_filter(heat, sigma=1.3, mode="constant")
        np.testing.assert_allclose(forest.temperature[b], expected, rtol=1e-5, atol=1e-4)


def test_temperature_is_bounded_and_cools():
    config = WildfireConfig(grid_size=10)
    forest = Forest(1, config)
    forest.cells[0, 5, 5] = BURNING
    for _ in range(20):
        forest.update_temperature()
        assert 0.0 <= forest.temperature.min() and forest.temperature.max() <= 0.965 * 100
    forest.cells[0, 5, 5] = BURNED
    hottest = forest.temperature.max()
    forest.update_temperature()
    assert forest.temperature.max() < hottest


# ---------------------------------------------------------------------- fire
def ignition_layout(n_forests):
    """Four healthy targets with 1, 2, 3 and 4 burning 4-neighbours; every other cell burned."""
    config = WildfireConfig(grid_size=9, ignition_rate=0.25, burnout_rate=0.1)
    forest = Forest(n_forests, config)
    forest.cells[...] = BURNED
    targets = {
        (1, 1): [(0, 1)],
        (1, 5): [(0, 5), (1, 4)],
        (5, 1): [(4, 1), (6, 1), (5, 0)],
        (5, 5): [(4, 5), (6, 5), (5, 4), (5, 6)],
    }
    densities = {(1, 1): 0.9, (1, 5): 0.5, (5, 1): 0.3, (5, 5): 0.7}
    for target, sources in targets.items():
        forest.cells[:, target[0], target[1]] = HEALTHY
        forest.density[:, target[0], target[1]] = densities[target]
        for source in sources:
            forest.cells[:, source[0], source[1]] = BURNING
    return forest, targets, densities


def test_ignition_and_burnout_frequencies():
    trials = 20_000
    forest, targets, densities = ignition_layout(trials)
    burning_before = forest.cells == BURNING
    forest.spread(np.random.default_rng(2))
    for target, sources in targets.items():
        p = 1 - (1 - 0.25 * densities[target]) ** len(sources)
        states = forest.cells[:, target[0], target[1]]
        assert not np.any(states == BURNED)  # ignited this step: cannot burn out this step
        rate = np.mean(states == BURNING)
        assert abs(rate - p) < 4.5 * math.sqrt(p * (1 - p) / trials), (target, rate, p)
    burned_out = np.mean(forest.cells[burning_before] == BURNED)
    n = burning_before.sum()
    assert abs(burned_out - 0.1) < 4.5 * math.sqrt(0.09 / n)
    assert np.all(forest.cells[burning_before] != HEALTHY)


def test_burned_cells_never_reignite():
    forest = Forest(200, WildfireConfig(grid_size=7, ignition_rate=1.0, burnout_rate=0.0))
    forest.density[...] = 1.0
    forest.cells[...] = BURNING
    forest.cells[:, 3, 3] = BURNED
    rng = np.random.default_rng(0)
    for _ in range(10):
        forest.spread(rng)
        assert np.all(forest.cells[:, 3, 3] == BURNED)


def test_full_density_ignites_surely_and_zero_density_never():
    forest = Forest(50, WildfireConfig(grid_size=7, ignition_rate=1.0, burnout_rate=0.0))
    forest.cells[:, 3, 3] = BURNING
    forest.density[:, 2, 3] = 1.0
    forest.density[:, 4, 3] = 0.0
    forest.spread(np.random.default_rng(0))
    assert np.all(forest.cells[:, 2, 3] == BURNING)
    assert np.all(forest.cells[:, 4, 3] == HEALTHY)


def test_fire_does_not_wrap_around_rows_or_forests():
    forest = Forest(2, WildfireConfig(grid_size=6, ignition_rate=1.0, burnout_rate=0.0))
    forest.density[...] = 1.0
    forest.cells[0, 2, 5] = BURNING  # last column of a row
    forest.cells[1, 0, 0] = BURNING  # first cell of the second forest
    forest.spread(np.random.default_rng(0))
    assert forest.cells[0, 3, 0] == HEALTHY and forest.cells[0, 2, 4] == BURNING
    assert forest.cells[0, 5, 5] == HEALTHY  # nothing leaks from forest 1 into forest 0
    assert forest.cells[1, 0, 1] == BURNING and forest.cells[1, 1, 0] == BURNING
    assert np.count_nonzero(forest.cells[1] == BURNING) == 3


# ------------------------------------------------------------ drones, retardant
def still_fire_simulator(**kwargs):
    """Return a simulator whose fire neither spreads nor burns out, so only drones change cells."""
    return simulator(ignition_rate=0.0, burnout_rate=0.0, **kwargs)


def test_retardant_clears_exactly_the_burning_cells_of_a_hot_drones_3x3():
    sim = still_fire_simulator(grid_size=10, n_drones=2)
    cells = np.full((10, 10), BURNING, dtype=np.int8)
    cells[0, 0] = HEALTHY
    sim.forest.cells[0] = cells
    sim.forest.temperature[0] = 5.0
    sim.drones.place([[[4, 3], [8, 8]]])  # will move to (5, 4) and (9, 9)
    result = sim.step(np.array([[7, 7]]))
    expected = cells.copy()
    expected[4:7, 3:6] = BURNED
    expected[8:10, 8:10] = BURNED  # the corner drone's window is clipped to the grid
    np.testing.assert_array_equal(sim.forest.cells[0], expected)
    np.testing.assert_allclose(result.reward_components[0, :, 0], [9 / 5, 4 / 5])


@pytest.mark.parametrize("own_temperature, doused", [(1.0, False), (1.0001, True)])
def test_retardant_needs_a_cell_hotter_than_the_threshold(own_temperature, doused):
    sim = still_fire_simulator(grid_size=10, n_drones=1)
    sim.forest.cells[0] = BURNING
    sim.forest.temperature[0] = 50.0
    sim.forest.temperature[0, 5, 5] = own_temperature
    sim.drones.place([[[4, 5]]])
    result = sim.step(np.array([[1]]))  # down, onto (5, 5)
    assert np.count_nonzero(sim.forest.cells[0] == BURNED) == (9 if doused else 0)
    clean = result.reward_components[0, 0, 0]
    assert clean == pytest.approx(9 / 5 if doused else -1 / 10)


def test_doubly_covered_cells_are_credited_to_both_drones():
    sim = still_fire_simulator(grid_size=10, n_drones=2)
    sim.forest.cells[0] = HEALTHY
    sim.forest.cells[0, 5, 5] = BURNING
    sim.forest.temperature[0] = 10.0
    sim.drones.place([[[3, 5], [7, 5]]])
    result = sim.step(np.array([[1, 0]]))  # both to the cell's neighbourhood
    np.testing.assert_allclose(result.reward_components[0, :, 0], [1 / 5, 1 / 5])


@pytest.mark.parametrize(
    "start, action, end",
    [
        ((0, 0), 4, (0, 0)),
        ((0, 5), 5, (0, 6)),
        ((9, 9), 7, (9, 9)),
        ((9, 0), 6, (9, 0)),
        ((5, 9), 3, (5, 9)),
        ((5, 5), 0, (4, 5)),
        ((5, 5), 1, (6, 5)),
        ((5, 5), 2, (5, 4)),
        ((5, 5), 6, (6, 4)),
        ((0, 9), 5, (0, 9)),
    ],
)
def test_moves_and_clipping(start, action, end):
    sim = still_fire_simulator(grid_size=10, n_drones=1)
    sim.drones.place([[start]])
    sim.step(np.array([[action]]))
    assert tuple(sim.drones.positions[0, 0]) == end


def test_action_encoding():
    assert MOVES.tolist() == [[-1, 0], [1, 0], [0, -1], [0, 1], [-1, -1], [-1, 1], [1, -1], [1, 1]]


# ------------------------------------------------------------ observation features
def constructed(log_temperature=True, help_feature=True):
    sim = simulator(grid_size=10, n_drones=3, log_temperature=log_temperature, help_feature=help_feature)
    temperature = np.zeros((10, 10), dtype=np.float32)
    temperature[0:3, 0:3] = 60.0  # around drone 1 at (1, 1): hot
    temperature[2, 2] = 80.0
    temperature[7, 8] = 3.0  # near drone 0 at (8, 8): cold
    temperature[9, 9] = 10.0
    sim.forest.temperature[0] = temperature
    sim.drones.place([[[8, 8], [1, 1], [5, 1]]])
    return sim, temperature


@pytest.mark.parametrize("log_temperature", [True, False])
@pytest.mark.parametrize("help_feature", [True, False])
def test_each_observation_feature_by_hand(log_temperature, help_feature):
    sim, temperature = constructed(log_temperature, help_feature)
    obs = sim.drones.observe(sim.forest.temperature)[0]
    padded = np.pad(temperature.astype(np.float64), 1)
    for m, (row, col) in enumerate([(8, 8), (1, 1), (5, 1)]):
        np.testing.assert_array_equal(obs[m, 0:2], [5 - row, 5 - col])  # u: ignition centre (5, 5) minus position
        window = padded[row : row + 3, col : col + 3].reshape(-1)
        own = temperature[row, col]
        expected_t = np.log(window + 1) - np.log(own + 1) if log_temperature else window - own
        np.testing.assert_allclose(obs[m, 6:15], expected_t, rtol=1e-6, atol=1e-6)
    # nearest drones: 0 -> 2 (dist sqrt(9 + 49)), 1 -> 2 (4), 2 -> 1 (4)
    np.testing.assert_allclose(obs[:, 2], [math.sqrt(58), 4.0, 4.0], rtol=1e-6)
    np.testing.assert_array_equal(obs[:, 3:5], [[-3, -7], [4, 0], [-4, 0]])
    # help: drone 2's nearest (drone 1) is above 50 and drone 2's own 3x3 (rows 4-6, cols 0-2) is below 20
    expected_help = [0.0, 0.0, 1.0] if help_feature else [0.0, 0.0, 0.0]
    np.testing.assert_array_equal(obs[:, 5], expected_help)


def test_single_drone_has_no_neighbour_features():
    sim = simulator(grid_size=10, n_drones=1)
    obs = sim.drones.observe(sim.forest.temperature)[0, 0]
    np.testing.assert_array_equal(obs[2:6], [0, 0, 0, 0])


def test_nearest_ties_go_to_the_lowest_index():
    sim = simulator(grid_size=10, n_drones=3)
    sim.drones.place([[[5, 5], [5, 7], [5, 3]]])
    obs = sim.drones.observe(sim.forest.temperature)[0]
    np.testing.assert_array_equal(obs[0, 3:5], [0, 2])


# ---------------------------------------------------------------- reward components
def test_temperature_reward():
    sim = still_fire_simulator(grid_size=10, n_drones=2)
    sim.forest.cells[0] = HEALTHY
    sim.forest.cells[0, 0, 0] = BURNING  # keeps the episode alive, far away
    temperature = np.zeros((10, 10), dtype=np.float32)
    temperature[5, 6] = 0.5
    sim.forest.temperature[0] = temperature
    sim.drones.place([[[5, 5], [8, 8]]])
    result = sim.step(np.array([[3, 2]]))  # drone 0 onto the warmer (5, 6); drone 1 to (8, 7), equally cold
    np.testing.assert_allclose(result.reward_components[0, :, 1], [1 / 20, 0.0])


@pytest.mark.parametrize("help_feature", [True, False])
def test_help_reward(help_feature):
    sim, _ = constructed(help_feature=help_feature)
    sim.forest.cells[0] = HEALTHY
    sim.forest.cells[0, 0, 9] = BURNING
    sim.drones.observe(sim.forest.temperature)  # drone 2 needs to help drone 1 (at (1, 1))
    result = sim.step(np.array([[0, 3, 0]]))  # drone 2 moves up, towards (1, 1)
    help_reward = result.reward_components[0, :, 2]
    np.testing.assert_allclose(help_reward, [0.0, 0.0, 1 / 3 if help_feature else 0.0])

    sim, _ = constructed(help_feature=help_feature)
    sim.forest.cells[0, 0, 9] = BURNING
    sim.drones.observe(sim.forest.temperature)
    result = sim.step(np.array([[0, 3, 1]]))  # drone 2 moves down, away
    np.testing.assert_allclose(result.reward_components[0, :, 2], [0.0, 0.0, -1 / 3 if help_feature else 0.0])


def test_rewards_sum_to_the_reward_and_infos_report_the_end():
    par = parallel_env(grid_size=12, max_cycles=300)
    par.reset(seed=4)
    rng = np.random.default_rng(0)
    while par.agents:
        _, rewards, _, _, infos = par.step({a: int(rng.integers(8)) for a in par.agents})
        for agent, info in infos.items():
            assert rewards[agent] == info["reward_clean"] + info["reward_temperature"] + info["reward_help"]
    final = infos["drone_0"]
    assert final["score"] == pytest.approx(1 - final["burned_fraction"])
    assert final["score"] == np.count_nonzero(par.cells == HEALTHY) / 144
    assert 1 <= final["episode_length"] <= 300


def test_truncation_counts_burning_cells_as_burned():
    par = parallel_env(grid_size=16, max_cycles=3)
    par.reset(seed=0)
    for _ in range(3):
        _, _, terms, truncs, infos = par.step({a: 0 for a in par.agents})
    assert all(truncs.values()) and not any(terms.values())
    assert infos["drone_0"]["score"] == np.count_nonzero(par.cells == HEALTHY) / 256
    assert infos["drone_0"]["episode_length"] == 3
    assert par.agents == []


def test_termination_when_no_cell_burns():
    sim = still_fire_simulator(grid_size=10, n_drones=1)
    sim.forest.cells[0] = HEALTHY
    sim.forest.cells[0, 4, 4] = BURNING
    sim.forest.temperature[0, 5, 5] = 50.0
    sim.drones.place([[[4, 5]]])
    result = sim.step(np.array([[1]]))
    assert result.terminated[0] and not result.truncated[0]
    assert result.scores[0] == pytest.approx(99 / 100)


def test_simulator_runs_without_drones():
    sim = simulator(n_forests=4, n_drones=0, grid_size=16)
    done = np.zeros(4, dtype=bool)
    for _ in range(500):
        result = sim.step(np.zeros((4, 0), dtype=np.int64))
        done |= result.terminated | result.truncated
        assert result.observations.shape == (4, 0, 15)
        if done.all():
            break
    assert done.all()


def test_read_only_views():
    par = parallel_env(grid_size=8)
    par.reset(seed=0)
    u = par.unwrapped
    assert u.cells.shape == (8, 8) and u.cells.dtype == np.int8
    assert u.temperature.shape == u.density.shape == (8, 8)
    assert u.drone_positions.shape == (5, 2)
    for view in (u.cells, u.temperature, u.density, u.drone_positions):
        with pytest.raises(ValueError):
            view[0] = 1


def test_same_seed_same_episode_bit_for_bit():
    def run(seed):
        par = parallel_env(grid_size=16)
        observations, _ = par.reset(seed=seed)
        frames = [np.stack(list(observations.values()))]
        while par.agents:
            observations, *_ = par.step({a: (i + len(frames)) % 8 for i, a in enumerate(par.agents)})
            frames.append(np.stack(list(observations.values())))
        return np.concatenate(frames), par.cells.copy()

    (obs_a, cells_a), (obs_b, cells_b), (obs_c, _) = run(11), run(11), run(12)
    assert obs_a.tobytes() == obs_b.tobytes() and cells_a.tobytes() == cells_b.tobytes()
    assert obs_a.shape != obs_c.shape or obs_a.tobytes() != obs_c.tobytes()
