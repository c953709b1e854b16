"""Memory bounded whatever the flags: the planner's rollouts, and the cells of the vector envs."""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch

from sb3_wildfire import make_vec_env
from sb3_wildfire.cli import main
from sb3_wildfire.common.validation import MAX_ENV_CELLS
from sb3_wildfire.envs.simulator import WildfireSimulator
from sb3_wildfire.envs.vec_env import WildfireVecEnv
from sb3_wildfire.evaluation.planner import MAX_HORIZON, MAX_ROLLOUTS, LookaheadPlanner, rollout_batch

torch.set_num_threads(1)

#: The cells a batch of the planner's rollouts may hold (4,096 copies of 32 x 32).
ROLLOUT_CELLS = 2**22


def _copies_taken(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Record the cells of every copy the planner takes of the simulator."""
    cells: list[int] = []
    take = WildfireSimulator.take

    def recording(self: WildfireSimulator, forests=None, rng=None) -> WildfireSimulator:
        twin = take(self, forests, rng)
        cells.append(twin.forest.cells.size)
        return twin

    monkeypatch.setattr(WildfireSimulator, "take", recording)
    return cells


def test_rollout_batches_hold_a_bounded_number_of_cells():
    assert rollout_batch(32) == 4096 and rollout_batch(512) == 16 and rollout_batch(1024) == 4
    for grid_size in (5, 32, 100, 512, 1024):
        assert 1 <= rollout_batch(grid_size) * grid_size**2 <= ROLLOUT_CELLS


def test_one_forests_candidates_are_split_over_batches(monkeypatch):
    # 30 drones, 211 candidates, 2 rollouts each: 422 copies of 128 x 128, 6.9M cells, above the bound
    env = WildfireVecEnv(n_envs=1, seed=0, grid_size=128, n_drones=30)
    observations = env.reset()
    planner = LookaheadPlanner(env, horizon=1, n_rollouts=2, seed=0)
    cells = _copies_taken(monkeypatch)
    actions, _ = planner.predict(observations)
    assert actions.shape == (30,) and ((0 <= actions) & (actions < 8)).all()
    assert max(cells) <= ROLLOUT_CELLS and sum(cells) == (422 + 4) * 128 * 128, cells


def test_split_rollouts_repeat_exactly(monkeypatch):
    def moves(batch: int | None) -> list[np.ndarray]:
        env = WildfireVecEnv(n_envs=2, seed=3, grid_size=12, n_drones=2)
        observations = env.reset()
        planner = LookaheadPlanner(env, horizon=3, n_rollouts=3, seed=1)
        if batch is not None:
            planner.batch = batch
        played = []
        for _ in range(6):
            actions, _ = planner.predict(observations)
            played.append(actions)
            observations = env.step(actions)[0]
        return played

    whole, default = moves(None), moves(4096)  # one batch for both forests: what the default plays
    assert all(np.array_equal(a, b) for a, b in zip(whole, default, strict=True))
    split = moves(7)  # 45 copies a forest, in batches of 7 (draws of their own: the moves may differ)
    assert all(np.array_equal(a, b) for a, b in zip(split, moves(7), strict=True))


def test_the_planner_refuses_rollouts_and_horizons_above_their_caps():
    env = WildfireVecEnv(n_envs=1, grid_size=8, n_drones=1)
    with pytest.raises(ValueError, match=rf"`n_rollouts` must be in \[1, {MAX_ROLLOUTS}\], got 1000000000"):
        LookaheadPlanner(env, n_rollouts=10**9)
    with pytest.raises(ValueError, match=rf"`horizon` must be in \[1, {MAX_HORIZON}\], got {MAX_HORIZON + 1}"):
        LookaheadPlanner(env, horizon=MAX_HORIZON + 1)


@pytest.mark.parametrize(
    ("flag", "value", "allowed"),
    [("--rollouts", "1000000000", f"[1, {MAX_ROLLOUTS}]"), ("--horizon", str(MAX_HORIZON + 1), f"[1, {MAX_HORIZON}]")],
)
def test_ceiling_refuses_rollouts_and_horizons_above_their_caps_in_one_line(capsys, flag, value, allowed):
    assert main(["ceiling", flag, value]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and flag in error and value in error and allowed in error, error


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (lambda: WildfireVecEnv(n_envs=65, grid_size=1024), "got 65 * 1024**2 = 68,157,440"),
        (lambda: make_vec_env(n_envs=65, grid_size=1024), "got 65 * 1024**2"),
        (lambda: make_vec_env(n_envs=130, grid_size=[1024, 16]), "got 65 * 1024**2 + 65 * 16**2"),
        (lambda: make_vec_env(n_envs=65, grid_size=1024, wrappers=[]), "got 65 * 1024**2"),
    ],
)
def test_a_vector_env_above_the_cell_bound_is_refused_before_it_is_allocated(make, words):
    with pytest.raises(
        ValueError, match=rf"`n_envs` \* `grid_size`\*\*2 must be <= {MAX_ENV_CELLS:,} cells .*{re.escape(words)}"
    ):
        make()


def test_the_torchrl_env_above_the_cell_bound_is_refused_before_it_is_allocated():
    pytest.importorskip("torchrl")
    from sb3_wildfire.envs.torchrl_env import WildfireTorchRLEnv

    with pytest.raises(
        ValueError, match=r"`n_forests` \* `grid_size`\*\*2 must be <= 67,108,864 cells .*got 4097 \* 128\*\*2"
    ):
        WildfireTorchRLEnv(n_forests=4097, grid_size=128)
    assert WildfireTorchRLEnv(n_forests=2, grid_size=8).batch_size == (2,)


def test_train_refuses_too_many_cells_in_one_line(tmp_path, capsys):
    assert main(["train", "--n-envs", "128", "--grid-size", "1024", "--timesteps", "10", "--output", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "`n_envs` * `grid_size`**2 must be <= 67,108,864 cells" in error, error
    assert not any(tmp_path.iterdir())  # no run folder
