"""The marl driver's jobs: a result is reused only for its own settings, one process runs a job, frames are exact."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
pytest.importorskip("benchmarl")
import benchmarl.experiment  # noqa: E402
from conftest import MARL_TINY as TINY  # noqa: E402
from conftest import MARL_TINY_TASK as TINY_TASK  # noqa: E402

from sb3_wildfire.cli import main  # noqa: E402
from sb3_wildfire.common.files import FolderInUseError, held_lock  # noqa: E402
from sb3_wildfire.envs.benchmarl_task import WildfireTask  # noqa: E402
from sb3_wildfire.experiments.marl import (  # noqa: E402
    MEMORY_BYTES,
    frames_per_iteration,
    job_path,
    load_marl,
    marl_table,
    run_marl,
    transition_bytes,
)

SETTINGS = {"task_config": TINY_TASK, "experiment_config": TINY, "model_config": {"num_cells": [8]}}
SHIPPED = Path(__file__).parent.parent / "docs" / "results" / "marl"


def test_a_result_is_reused_only_for_the_settings_it_was_written_for(tmp_path):
    record = run_marl(tmp_path, "iql", seed=1, frames=40, episodes=2, **SETTINGS)
    path = job_path(tmp_path, "iql", 1, 40)
    written = path.read_text()
    assert record["episodes"] == 2 and record["task_config"]["grid_size"] == 8 and record["model_config"] == {"num_cells": [8]}
    assert run_marl(tmp_path, "iql", seed=1, frames=40, episodes=2, **SETTINGS) == record  # the same: read
    others = [
        {"episodes": 3},
        {"task_config": {**TINY_TASK, "grid_size": 10}},
        {"task_config": {**TINY_TASK, "n_drones": 3}},
        {"model_config": {"num_cells": [16]}},
        {"algorithm_config": {"delay_value": False}},
        {"experiment_config": {**TINY, "lr": 1e-3}},
    ]
    for change in others:
        key = next(iter(change))
        with pytest.raises(ValueError, match=rf"holds the result of another job of the same name \({key}: "):
            run_marl(tmp_path, "iql", seed=1, frames=40, **{"episodes": 2, **SETTINGS, **change})
    assert path.read_text() == written  # nothing overwritten


def test_a_result_written_before_the_settings_were_recorded_reads_as_benchmarls_defaults(tmp_path):
    (tmp_path / "marl").mkdir()
    shutil.copy(SHIPPED / "qmix_seed0_frames30000.json", tmp_path / "marl")
    shipped = json.loads((SHIPPED / "qmix_seed0_frames30000.json").read_text())
    assert "experiment_config" not in shipped
    assert run_marl(tmp_path, "qmix", seed=0, frames=30_000, episodes=500) == shipped  # read, not trained
    with pytest.raises(ValueError, match=r"another job of the same name \(episodes: 500 there, 100 here\)"):
        run_marl(tmp_path, "qmix", seed=0, frames=30_000, episodes=100)


def test_a_job_another_process_runs_is_refused(tmp_path):
    path = job_path(tmp_path, "iql", 0, 40)
    path.parent.mkdir(parents=True)
    with held_lock(path.parent / f"{path.stem}.lock", "the test"):
        with pytest.raises(FolderInUseError, match="is in use by"):
            run_marl(tmp_path, "iql", seed=0, frames=40, episodes=2, **SETTINGS)
    assert not path.exists()


def test_frames_are_the_frames_trained_or_refused():
    assert frames_per_iteration("qmix") == 6_000 and frames_per_iteration("ippo", TINY) == 40
    with pytest.raises(ValueError, match=r"`frames` must be a multiple of 6,000 \(BenchMARL trains .*got 600: e\.g\. 6,000$"):
        run_marl("unused", "qmix", frames=600)
    with pytest.raises(ValueError, match=r"got 13,000: e\.g\. 12,000 or 18,000$"):
        run_marl("unused", "ippo", frames=13_000)
    with pytest.raises(ValueError, match="`experiment_config` may not set 'max_n_iters'"):
        run_marl("unused", "qmix", frames=6_000, experiment_config={"max_n_iters": 1})


def test_the_frames_trained_are_those_asked(tmp_path):
    record = run_marl(tmp_path, "ippo", seed=0, frames=80, episodes=2, **SETTINGS)
    assert record["frames"] == record["frames_trained"] == 80


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--frames", "600"], ["--frames must be a multiple of 6,000", "got 600", "6,000"]),
        (["--seeds", "2"], ["--seeds: only the sweeps", "not the marl experiment"]),
        (["--timesteps", "10"], ["--timesteps: only the sweeps"]),
        (["--workers", "2"], ["--workers: only the sweeps"]),
        (["--device", "auto"], ["--device: only the sweeps"]),
        (["--storage", "sqlite:///x.db"], ["--storage: only the sweeps"]),
    ],
)
def test_the_command_refuses_frames_and_sweep_flags_it_would_ignore_in_one_line(tmp_path, capsys, argv, words):
    assert main(["experiment", "marl", "--output", str(tmp_path), *argv]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and all(word in error for word in words), error
    assert not (tmp_path / "marl").exists()  # nothing trained


class _Stop(Exception):
    pass


def test_the_default_replay_memory_is_capped_in_bytes_from_the_tasks_sizes(tmp_path, monkeypatch):
    env = WildfireTask.WILDFIRE.get_from_yaml().get_env_fun(1, False, 0, "cpu")()
    transition = transition_bytes(env)
    assert 25_000 < transition < 27_000  # two flat 3 x 32 x 32 states, the drones' observations, masks, infos
    seen = {}

    def experiment(**kwargs):  # BenchMARL's Experiment, stopped before it allocates anything
        seen["memory"] = kwargs["config"].off_policy_memory_size
        raise _Stop

    monkeypatch.setattr(benchmarl.experiment, "Experiment", experiment)
    with pytest.raises(_Stop):
        run_marl(tmp_path, "qmix")  # BenchMARL's defaults: 3,000,000 frames, 1,000,000 transitions of memory
    assert seen["memory"] == MEMORY_BYTES // transition and seen["memory"] * transition <= 2**31
    with pytest.raises(
        ValueError, match=rf"`experiment_config\['off_policy_memory_size'\]` must be <= {MEMORY_BYTES // transition:,} here"
    ):
        run_marl(tmp_path, "qmix", experiment_config={"off_policy_memory_size": 1_000_000})


def test_crafted_and_partial_records_are_skipped_with_a_warning_naming_them(tmp_path, capsys):
    folder = tmp_path / "marl"
    folder.mkdir()
    shutil.copy(SHIPPED / "qmix_seed0_frames30000.json", folder)
    (folder / "half.json").write_text('{"algorithm": "qmix", "seed": 0, "fra')
    (folder / "list.json").write_text("[1, 2]")
    (folder / "nan.json").write_text(
        json.dumps({**json.loads((SHIPPED / "iql_seed0_frames30000.json").read_text()), "score_mean": "x"})
    )
    (folder / "other.json").write_text(
        json.dumps({**json.loads((SHIPPED / "iql_seed0_frames30000.json").read_text()), "algorithm": "dqn"})
    )
    with pytest.warns(UserWarning, match="is skipped") as caught:
        assert [record["algorithm"] for record in load_marl(tmp_path)] == ["qmix"]
    assert sorted(Path(str(w.message).split(" is skipped")[0]).name for w in caught) == [
        "half.json",
        "list.json",
        "nan.json",
        "other.json",
    ]
    assert "| calm | QMIX | 30,000 | 1 |" in marl_table(tmp_path)
    assert main(["experiment", "marl", "--summary-only", "--output", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    assert "| calm | QMIX |" in captured.out and captured.err.count("sb3-wildfire: warning:") == 4
    assert "'score_mean' must be a number, got 'x'" in captured.err
    assert "`algorithm` must be one of" in captured.err
