"""The coordinated heuristic, exact copies of the simulator's state, and the look-ahead planner built on them."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from sb3_wildfire import make_vec_env
from sb3_wildfire.cli import main
from sb3_wildfire.envs.drones import MOVES
from sb3_wildfire.envs.heuristics import CoordinatedPolicy, coordinated_offsets
from sb3_wildfire.envs.simulator import WildfireSimulator
from sb3_wildfire.envs.vec_env import WildfireVecEnv
from sb3_wildfire.evaluation.baselines import OraclePolicy, evaluate_baseline
from sb3_wildfire.evaluation.planner import LookaheadPlanner, candidate_moves, evaluate_planner

torch.set_num_threads(1)


def _fire_at(env: WildfireVecEnv, cells: list[tuple[int, int]], drones: list[list[int]]) -> None:
    env.sim.forest.cells[0] = 0
    for row, col in cells:
        env.sim.forest.cells[0, row, col] = 1
    env.sim.drones.place([drones])


def test_coordinated_drones_share_out_the_fire():
    env = make_vec_env(n_envs=1, seed=0, grid_size=16, n_drones=3)
    env.reset()
    # a front of two cells side by side at (8, 8) and (8, 9), a lone cell at (2, 14); all drones at (0, 8)
    _fire_at(env, [(8, 8), (8, 9), (2, 14)], [[0, 8], [0, 8], [0, 8]])
    offsets = coordinated_offsets(env.sim.forest.cells, env.sim.drones.positions)[0]
    # drone 0: the nearest cell (2, 14), at distance 6; (8, 8) and (8, 9) are 8 away
    # drone 1: (8, 8), the first in row-major order of the two free ones; drone 2: none is free, the nearest
    assert offsets.tolist() == [[2, 6], [8, 0], [2, 6]]
    actions, _ = CoordinatedPolicy(env, seed=0).predict(np.zeros((3, 15)))
    assert [MOVES[a].tolist() for a in actions] == [[1, 1], [1, 0], [1, 1]]
    with pytest.raises(ValueError, match="expects 3 observations"):
        CoordinatedPolicy(env).predict(np.zeros((2, 15)))


def test_coordinated_is_the_oracle_for_one_drone():
    env = make_vec_env(n_envs=4, seed=3, grid_size=16, n_drones=1)
    env.reset()
    oracle, coordinated = OraclePolicy(env, seed=5), CoordinatedPolicy(env, seed=5)
    for _ in range(30):
        actions, _ = oracle.predict(np.zeros((4, 15)))
        assert np.array_equal(actions, coordinated.predict(np.zeros((4, 15)))[0])
        env.step(actions)


def test_coordinated_beats_the_oracle_with_five_drones():
    scores = {name: evaluate_baseline(name, 50, seed=1, grid_size=32).mean_score for name in ("oracle", "coordinated")}
    assert scores["coordinated"] > scores["oracle"], scores


def _arrays(sim: WildfireSimulator) -> dict[str, np.ndarray]:
    found = {}
    for owner, obj in (("sim", sim), ("forest", sim.forest), ("drones", sim.drones)):
        for name, value in vars(obj).items():
            if isinstance(value, np.ndarray):
                found[f"{owner}.{name}"] = value
    return found


@pytest.mark.parametrize("scenario", [None, "spetses"])
def test_a_copied_state_steps_exactly_as_the_original(scenario):
    env = WildfireVecEnv(n_envs=3, seed=4, grid_size=16, n_drones=3, scenario=scenario)
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(5):  # into the fire, where the drones' help and nearest state is set
        env.sim.step(rng.integers(8, size=(3, 3)))
    copy = env.sim.take()
    assert copy.forest.cells is not env.sim.forest.cells and copy.rng is not env.sim.rng
    for _ in range(40):
        actions = rng.integers(8, size=(3, 3))
        original, copied = env.sim.step(actions), copy.step(actions)
        for name in ("observations", "rewards", "terminated", "truncated", "lengths"):
            assert np.array_equal(getattr(original, name), getattr(copied, name)), name
        assert np.array_equal(original.scores, copied.scores, equal_nan=True)
        mine, theirs = _arrays(env.sim), _arrays(copy)
        assert mine.keys() == theirs.keys()
        for name, array in mine.items():
            assert np.array_equal(array, theirs[name], equal_nan=True), name
    assert env.sim.rng.bit_generator.state == copy.rng.bit_generator.state


def test_take_copies_chosen_forests_repeated():
    env = WildfireVecEnv(n_envs=3, seed=2, grid_size=16, n_drones=2, scenario="spetses")
    env.reset()
    copies = env.sim.take([2, 2, 0], rng=np.random.default_rng(1))
    assert copies.n_forests == 3
    for i, b in enumerate([2, 2, 0]):
        assert np.array_equal(copies.forest.cells[i], env.sim.forest.cells[b])
        assert np.array_equal(copies.forest._slope[:, i], env.sim.forest._slope[:, b])
        assert np.array_equal(copies.drones.positions[i], env.sim.drones.positions[b])
        assert np.array_equal(copies.observations[i], env.sim.observations[b])
    before = env.sim.forest.cells.copy()
    copies.forest.cells[:] = 2  # a copy shares no array with the original
    assert np.array_equal(env.sim.forest.cells, before)
    with pytest.raises(ValueError, match=r"`forests` must be indices in \[0, 2\], got"):
        env.sim.take([3])


def test_candidate_moves_change_one_drone_at_a_time():
    base = np.array([[0, 5]])
    candidates = candidate_moves(base)
    assert candidates.shape == (1, 15, 2) and candidates[0, 0].tolist() == [0, 5]
    assert candidates[0, 1:8, 0].tolist() == [1, 2, 3, 4, 5, 6, 7] and set(candidates[0, 1:8, 1]) == {5}
    assert candidates[0, 8:, 1].tolist() == [0, 1, 2, 3, 4, 6, 7] and set(candidates[0, 8:, 0]) == {0}


def test_the_seeded_planner_repeats_its_fires_exactly():
    small = {"grid_size": 12, "n_drones": 2, "horizon": 3, "n_rollouts": 2}
    first, planner = evaluate_planner(3, seed=5, **small)
    again, _ = evaluate_planner(3, seed=5, **small)
    assert np.array_equal(first.scores, again.scores) and np.array_equal(first.lengths, again.lengths)
    assert np.array_equal(first.team_returns, again.team_returns)
    assert planner.decisions >= first.lengths.sum() and planner.decisions_per_second > 0
    with pytest.raises(ValueError, match="`horizon` must be"):
        LookaheadPlanner(make_vec_env(grid_size=8), horizon=0)
    with pytest.raises(ValueError, match="`n_rollouts` must be"):
        LookaheadPlanner(make_vec_env(grid_size=8), n_rollouts=0)


def test_ceiling_command_prints_the_planner_and_its_speed(capsys):
    assert main(["ceiling", "--episodes", "2", "--grid-size", "8", "--n-drones", "2", "--horizon", "2", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["policy"] == "planner" and summary["episodes"] == 2 and summary["horizon"] == 2
    assert summary["decisions_per_second"] > 0
