"""Heuristic baselines: SB3's predict signature, and their scores ordered as expected."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_wildfire import make_vec_env
from sb3_wildfire.envs.drones import MOVES
from sb3_wildfire.evaluation import evaluate
from sb3_wildfire.evaluation.baselines import (
    GreedyPolicy,
    OraclePolicy,
    RandomPolicy,
    evaluate_baseline,
    evaluate_no_drones,
    make_baseline,
)

SMALL = {"grid_size": 16}


def test_predict_signature_single_and_batched():
    obs = make_vec_env(n_envs=2, seed=0, **SMALL).reset()
    for policy in (RandomPolicy(0), GreedyPolicy(0)):
        actions, state = policy.predict(obs, deterministic=True)
        assert actions.shape == (10,) and state is None and actions.min() >= 0 and actions.max() < 8
        action, _ = policy.predict(obs[0])
        assert np.ndim(action) == 0


def test_greedy_steps_to_the_hottest_neighbour_and_otherwise_to_the_ignition():
    obs = np.zeros((2, 15), dtype=np.float32)
    obs[0, 6:15] = [0, 0, 0, 0, 0, 0, 0, 0, 0.5]  # hottest: down-right
    obs[1, 0:2] = [-4, 3]  # flat map, ignition up and to the right
    actions, _ = GreedyPolicy(0).predict(obs)
    assert MOVES[actions[0]].tolist() == [1, 1] and MOVES[actions[1]].tolist() == [-1, 1]


def test_oracle_heads_for_the_nearest_burning_cell():
    env = make_vec_env(n_envs=1, seed=0, grid_size=16, n_drones=2)
    env.reset()
    env.sim.drones.place([[[0, 0], [15, 8]]])
    env.sim.forest.cells[0] = 0
    env.sim.forest.cells[0, 10, 8] = 1
    env.sim.forest.cells[0, 3, 3] = 1
    actions, _ = OraclePolicy(env).predict(np.zeros((2, 15)))
    assert MOVES[actions[0]].tolist() == [1, 1] and MOVES[actions[1]].tolist() == [-1, 0]
    with pytest.raises(ValueError, match="expects 2 observations"):
        OraclePolicy(env).predict(np.zeros((3, 15)))


def test_sb3_evaluate_policy_takes_a_baseline():
    env = make_vec_env(n_envs=1, seed=0, **SMALL)
    rewards, _ = evaluate_policy(GreedyPolicy(0), env, n_eval_episodes=5, return_episode_rewards=True)
    assert len(rewards) == 5


def test_scores_are_ordered_none_random_greedy_oracle():
    n = 60
    none = evaluate_no_drones(n, seed=1, **SMALL).mean_score
    scores = {}
    for name in ("random", "greedy", "oracle"):
        env = make_vec_env(n_envs=n, **SMALL)
        scores[name] = evaluate(make_baseline(name, env=env, seed=0), n, seed=1, env=env).mean_score
    assert none < scores["random"] < scores["greedy"] < scores["oracle"], (none, scores)


def test_unknown_baseline():
    with pytest.raises(ValueError, match="must be one of"):
        make_baseline("clever")
    with pytest.raises(ValueError, match="pass the `env`"):
        make_baseline("oracle")
    with pytest.raises(
        ValueError, match=r"`name` must be one of \['none', 'random', 'greedy', 'oracle', 'coordinated'\], got 'clever'"
    ):
        evaluate_baseline("clever")
    with pytest.raises(ValueError, match=r"`max_parallel` must be >= 1, got 0"):
        evaluate_baseline("greedy", max_parallel=0)


def test_baseline_command(tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "sb3_wildfire.cli",
            "baseline",
            "--policy",
            "none",
            "--episodes",
            "20",
            "--json",
            "--grid-size",
            "12",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["episodes"] == 20 and 0 < summary["score_mean"] < 1 and summary["score_ci95"] > 0


def test_fires_are_played_in_batches_whose_size_is_bounded_by_the_grid(monkeypatch):
    """Memory does not grow with the number of fires: no simulator holds more than MAX_CELLS cells."""
    import sb3_wildfire.evaluation.baselines as baselines
    import sb3_wildfire.evaluation.scoring as evaluation
    from sb3_wildfire.envs.simulator import WildfireSimulator

    sizes = []

    class Spy(WildfireSimulator):
        def __init__(self, n_forests, config, rng=None):
            sizes.append(n_forests * config.grid_size**2)
            super().__init__(n_forests, config, rng)

    monkeypatch.setattr(baselines, "WildfireSimulator", Spy)
    monkeypatch.setattr(evaluation, "MAX_CELLS", 3 * 16 * 16)  # three forests of 16 x 16 at a time
    result = baselines.evaluate_no_drones(10, seed=0, grid_size=16, max_cycles=60)
    assert result.n_episodes == 10 and len(sizes) == 4 and max(sizes) <= 3 * 16 * 16
    assert evaluation.batch_forests(10, 16) == 3 and evaluation.batch_forests(10, 1024) == 1
    # the vector env of an evaluation is sized the same way
    monkeypatch.setattr(evaluation, "MAX_CELLS", 2 * 8 * 8)
    env_sizes = []
    real = evaluation.evaluate

    def spy_evaluate(model, n_episodes, **kwargs):
        env = kwargs.get("env")
        env_sizes.append(None if env is None else env.n_forests)
        return real(model, n_episodes, **kwargs)

    monkeypatch.setattr(baselines, "evaluate", spy_evaluate)
    assert baselines.evaluate_baseline("random", 5, grid_size=8, max_cycles=60).n_episodes == 5
    assert env_sizes == [2]


def test_the_documented_no_drone_figure_is_unchanged_by_batching():
    """500 fires at grid 32 fit in one batch: the same draws as before batching, so the same figure."""
    result = evaluate_no_drones(500)
    assert (result.mean_score, int(result.lengths.sum())) == (0.24475, 82700)
