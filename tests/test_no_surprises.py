"""Small surprises of the third attack round: registry names that read as flags, a render killed mid-write."""

from __future__ import annotations

import os
import signal

import pytest

from sb3_wildfire.cli import main
from sb3_wildfire.common.files import is_temporary
from sb3_wildfire.common.validation import check_registry_name
from sb3_wildfire.envs.scenarios import register_scenario


@pytest.mark.parametrize("name", ["-h", "--", "-calm", "café", "Calm", "", "a" * 65, "a_b", "a b"])
def test_a_registry_name_is_ascii_lower_case_letters_digits_and_dashes_not_leading(name):
    with pytest.raises(ValueError, match=r"`name` must be ASCII lower-case letters, digits and '-', starting with"):
        check_registry_name(name)
    with pytest.raises(ValueError, match="`name` must be ASCII"):
        register_scenario(name, {"wind_speed": 1.0})


@pytest.mark.parametrize("name", ["dqn", "ppo-lstm", "dry-windy-hills", "2x", "a" * 64])
def test_good_registry_names_pass(name):
    assert check_registry_name(name) == name


def _temporaries(folder):
    return sorted(entry.name for entry in folder.iterdir() if is_temporary(entry.name))


def test_a_render_removes_what_a_killed_render_of_its_file_left(tmp_path, capsys):
    left = tmp_path / ".fire.k1ll3d.tmp.gif"  # what `kill -9` in the middle of a render leaves
    left.write_bytes(b"")
    other = tmp_path / ".other.k1ll3d.tmp.gif"  # another file's: not this render's to remove
    other.write_bytes(b"")
    output = tmp_path / "fire.gif"
    assert main(["render", "--pretrained", "--output", str(output), "--grid-size", "8", "--max-cycles", "3"]) == 0
    assert output.stat().st_size > 0
    assert _temporaries(tmp_path) == [other.name]


def test_sigterm_in_a_render_leaves_no_temporary_and_one_line(tmp_path, monkeypatch, capsys):
    from sb3_wildfire.cli import models

    original = models.play_episode

    def play_then_terminate(*args, **kwargs):
        for index, item in enumerate(original(*args, **kwargs)):
            if index == 2:
                os.kill(os.getpid(), signal.SIGTERM)  # raised as Terminated right here, in the main thread
            yield item

    monkeypatch.setattr(models, "play_episode", play_then_terminate)  # where the command reads it
    before = signal.getsignal(signal.SIGTERM)
    output = tmp_path / "fire.gif"
    status = main(["render", "--pretrained", "--output", str(output), "--grid-size", "8", "--max-cycles", "20"])
    assert status == 128 + signal.SIGTERM
    assert capsys.readouterr().err == "sb3-wildfire render: interrupted by SIGTERM\n"
    assert not output.exists() and _temporaries(tmp_path) == []
    assert signal.getsignal(signal.SIGTERM) is before  # the command's handler is gone with the command


def test_an_interrupted_experiment_job_goes_on_from_its_checkpoint_on_the_rerun(tmp_path, monkeypatch, capsys):
    import dataclasses
    import functools

    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_wildfire.experiments import jobs_for, run_job, runner
    from sb3_wildfire.runs import read_run_config
    from sb3_wildfire.runs.train import TrainingInterrupted

    job = next(job for job in jobs_for("ablation", seeds=[0]))
    job = dataclasses.replace(
        job,
        timesteps=600,
        n_envs=1,
        final_episodes=2,
        eval_freq=300,
        env_kwargs={**job.env_kwargs, "grid_size": 8, "max_cycles": 40},
    )

    class Interrupt(BaseCallback):  # Ctrl-C at timestep 300 (the handler train installs takes it)
        def _on_step(self) -> bool:
            if self.num_timesteps >= 300 and not getattr(self, "sent", False):
                self.sent = True
                os.kill(os.getpid(), signal.SIGINT)
            return True

    train = runner.train  # the runner's train
    monkeypatch.setattr(runner, "train", functools.partial(train, callbacks=[Interrupt()]))
    with pytest.raises(TrainingInterrupted):
        run_job(job, tmp_path)
    monkeypatch.setattr(runner, "train", train)
    (run_dir,) = (tmp_path / job.experiment / "runs" / job.name).iterdir()
    assert not (run_dir / "final_model.zip").exists()
    result = run_job(job, tmp_path)  # the rerun: the same folder goes on, nothing trained twice
    assert [path.name for path in (tmp_path / job.experiment / "runs" / job.name).iterdir()] == [run_dir.name]
    resumes = read_run_config(run_dir).resumes
    assert len(resumes) == 1 and 300 <= resumes[0]["from_timesteps"] < 600
    assert (run_dir / "final_model.zip").is_file() and result["episodes"] == 2


def test_a_training_state_written_before_the_key_by_key_reader_resumes_exactly(tmp_path):
    """A run whose state file holds every attribute of the env's objects resumes to the uninterrupted run's weights.

    ``tests/data/run_dqn_full_state``: a tiny DQN run whose checkpoint at 200 steps holds a training state written
    by the code before the state reader checked it key by key, and the uninterrupted run's final model at 400 steps
    (``uninterrupted.zip``), both written by that code on this seed.
    """
    import shutil
    import warnings
    from pathlib import Path

    import numpy as np

    from sb3_wildfire.runs.model_files import load_model
    from sb3_wildfire.runs.train import resume

    run = tmp_path / "run"
    shutil.copytree(Path(__file__).parent / "data" / "run_dqn_full_state", run)
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*(set aside|damaged|fresh fires|not this run).*")
        warnings.filterwarnings("ignore", message=".*max_cycles.*")
        resume(run, verbose=0, threads=1)
    resumed, uninterrupted = load_model(run / "final_model.zip"), load_model(run / "uninterrupted.zip")
    assert resumed.num_timesteps == uninterrupted.num_timesteps == 400
    for key, value in uninterrupted.policy.state_dict().items():
        np.testing.assert_allclose(resumed.policy.state_dict()[key].numpy(), value.numpy(), rtol=1e-5, atol=1e-7, err_msg=key)
