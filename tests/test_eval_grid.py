"""Evaluations stay on the grid of multiples of the frequency across resumes, and records past a checkpoint are set aside."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import tiny_run

from sb3_wildfire.runs import load_evaluations
from sb3_wildfire.runs.train import resume

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def kill_after(run_dir, steps):
    """Leave the run as a kill would have, with its evaluations but no checkpoint past ``steps``."""
    for file in (run_dir / "checkpoints").glob("*_steps.*"):
        if int(file.name.split("_")[-2]) > steps:
            file.unlink()
    (run_dir / "final_model.zip").unlink(missing_ok=True)


def test_resumes_keep_evaluations_on_the_grid_and_set_aside_later_records(tmp_path):
    # checkpoints every 300 timesteps, evaluations every 200: every resume starts off the evaluation grid
    _, run_dir = tiny_run(
        tmp_path, total_timesteps=1_200, checkpoint_freq=300, keep_checkpoints=10, eval_freq=200, eval_episodes=2
    )
    eval_dir = run_dir / "eval"
    grid = [200, 400, 600, 800, 1_000, 1_200]
    assert np.load(eval_dir / "evaluations.npz")["timesteps"].tolist() == grid
    set_aside = 0
    for killed_at in (300, 900, 600):  # three kills, the last one further back than the one before
        kill_after(run_dir, killed_at)
        set_aside += sum(1 for step in grid if step > killed_at)
        resume(run_dir, verbose=0)
        history = load_evaluations(eval_dir / "evaluations.npz")
        timesteps = [record["timesteps"] for record in history]
        assert timesteps == grid  # on the grid, none duplicated, none missing
        aside = load_evaluations(eval_dir / "set_aside" / "evaluations.npz")
        assert len(aside) == set_aside  # kept, not deleted
        assert all(record["timesteps"] > record["set_aside_at"] for record in aside)
        best = json.loads((eval_dir / "best_model.json").read_text())
        assert best["timesteps"] in timesteps  # best_model.zip comes from the surviving timeline
        assert (eval_dir / "best_model.zip").is_file()
        scores = {record["timesteps"]: record["score_mean"] for record in history}
        assert best["score_mean"] == scores[best["timesteps"]]
