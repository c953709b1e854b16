"""Progress bars: on a terminal only, never in a log; the same fires with and without."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_wildfire.evaluation.baselines import evaluate_baseline

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def test_evaluate_shows_a_bar_of_the_fires_when_asked_and_scores_the_same_fires(capsys):
    quiet = evaluate_baseline("greedy", 6, grid_size=12)
    assert capsys.readouterr().err == ""
    shown = evaluate_baseline("greedy", 6, grid_size=12, progress_bar=True)
    err = capsys.readouterr().err
    assert "evaluate:" in err and "/6 [" in err  # tqdm's bar of the fires, on stderr
    np.testing.assert_array_equal(quiet.scores, shown.scores)


def test_the_commands_show_no_bar_in_a_log(tmp_path, monkeypatch, capsys):
    from sb3_wildfire import cli
    from sb3_wildfire.cli import common

    assert cli.main(["baseline", "--policy", "greedy", "--episodes", "4", "--grid-size", "12"]) == 0
    assert "evaluate:" not in capsys.readouterr().err  # stderr is not a terminal here
    monkeypatch.setattr(common, "on_terminal", lambda: True)
    assert cli.main(["baseline", "--policy", "greedy", "--episodes", "4", "--grid-size", "12"]) == 0
    assert "evaluate:" in capsys.readouterr().err


def test_a_sweep_shows_a_bar_of_its_jobs(tmp_path, capsys):
    from sb3_wildfire.experiments.runner import run_jobs
    from sb3_wildfire.experiments.sweeps import Job

    jobs = [
        Job(
            experiment="t",
            config=f"b{i}",
            seed=0,
            algo="baseline",
            policy="greedy",
            final_episodes=2,
            env_kwargs={"grid_size": 12},
        )
        for i in range(2)
    ]
    run_jobs(jobs, tmp_path, progress_bar=True)
    assert "2/2" in capsys.readouterr().err
