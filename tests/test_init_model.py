"""``train(init_model=...)``: a new run started from a saved model's policy (the two-stage curriculum)."""

from __future__ import annotations

import hashlib
import json
import shutil

import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from sb3_wildfire import make_vec_env
from sb3_wildfire.algos import stamp_model
from sb3_wildfire.cli import main
from sb3_wildfire.runs.model_files import load_model
from sb3_wildfire.runs.train import resume, train

torch.set_num_threads(1)
pytestmark = pytest.mark.filterwarnings("ignore:`max_cycles`", "ignore:.*has no checkpoint")

ONE = {"grid_size": 8, "max_cycles": 50}
MIX = {"grid_size": [8, 12], "n_drones": [1, 2], "max_cycles": 50}
# a target network that stays as built in stage 1, so the file's target differs from its online network
SMALL = {
    "learning_starts": 50, "buffer_size": 2_000, "batch_size": 16, "target_update_interval": 10_000,
    "policy_kwargs": {"net_arch": [16]},
}  # fmt: skip
QUIET = {"checkpoint_freq": 0, "eval_freq": 0, "verbose": 0}


def _weights(model):
    return {key: value.clone() for key, value in model.policy.state_dict().items()}


class _WeightsAtStart(BaseCallback):
    """Keep the policy's parameters as ``learn`` starts, before any gradient step."""

    def _on_training_start(self) -> None:
        self.weights = _weights(self.model)

    def _on_step(self) -> bool:
        return True


@pytest.fixture(scope="module")
def stage_one(tmp_path_factory):
    """Train a DQN on one 8x8 forest with the tuned preset's grid-relative scale (2/8)."""
    model, run = train(
        "dqn", n_envs=1, total_timesteps=200, seed=0, env_kwargs=ONE, hyperparams=SMALL,
        output=tmp_path_factory.mktemp("stage1"), **QUIET,
    )  # fmt: skip
    assert model.policy.q_net.features_extractor.grid_size == 8
    return run / "final_model.zip"


def _stage_two(file, output, **kwargs):
    settings = {"n_envs": 2, "total_timesteps": 200, "seed": 1, "env_kwargs": MIX, "hyperparams": SMALL, **QUIET}
    return train("dqn", **{**settings, **kwargs}, init_model=file, output=output)


def test_a_run_starts_from_the_file_s_policy_rescaled_for_its_grid(stage_one, tmp_path):
    start = _WeightsAtStart()
    model, run = _stage_two(stage_one, tmp_path, callbacks=[start])
    saved = load_model(stage_one).policy.state_dict()
    assert not torch.equal(saved["q_net_target.q_net.0.weight"], saved["q_net.q_net.0.weight"])  # the file's differ
    scale = torch.tensor([2 / 12] * 5 + [1.0] * 10)  # the mix's largest grid, the units its observations are in
    for key, value in start.weights.items():
        if key.endswith("features_extractor.scale"):
            assert torch.equal(value, scale), key
        else:  # the online network's parameters, and the target network equal to them
            assert torch.equal(value, saved[key.replace("q_net_target.", "q_net.")]), key
    assert model.policy.q_net.features_extractor.grid_relative and model.policy.q_net.features_extractor.grid_size == 12
    assert model.policy.q_net_target.features_extractor.grid_size == 12
    assert model.replay_buffer.size() * model.n_envs == model.num_timesteps  # its buffer holds its own steps only
    record = json.loads((run / "config.json").read_text())["init_model"]
    assert record == {"path": str(stage_one.resolve()), "sha256": hashlib.sha256(stage_one.read_bytes()).hexdigest()}


def test_a_fixed_scale_is_copied_as_it_is(tmp_path):
    fixed = [0.5] * 15
    params = {**SMALL, "policy_kwargs": {"net_arch": [16], "features_extractor_kwargs": {"scale": fixed}}}
    _, run = train("dqn", n_envs=1, total_timesteps=100, seed=0, env_kwargs=ONE, hyperparams=params, output=tmp_path, **QUIET)
    start = _WeightsAtStart()
    new, _ = _stage_two(run / "final_model.zip", tmp_path, callbacks=[start])
    assert torch.equal(start.weights["q_net.features_extractor.scale"], torch.full((15,), 0.5))
    assert not new.policy.q_net.features_extractor.grid_relative


def test_seeded_runs_from_the_same_file_repeat_and_resume_exactly(stage_one, tmp_path):
    model, run = _stage_two(stage_one, tmp_path / "a", total_timesteps=400, checkpoint_freq=200)
    again, _ = _stage_two(stage_one, tmp_path / "b", total_timesteps=400, checkpoint_freq=200)
    for key, value in _weights(model).items():
        assert torch.equal(again.policy.state_dict()[key], value), key
    # a resume from the first checkpoint goes on from the checkpoint (the file is not applied again)
    cut = tmp_path / "c" / run.name
    shutil.copytree(run, cut)
    steps = sorted(int(file.stem.split("_")[1]) for file in (cut / "checkpoints").glob("model_*_steps.zip"))
    assert len(steps) == 2
    for file in (cut / "checkpoints").glob(f"*_{steps[1]}_steps.*"):
        file.unlink()
    (cut / "final_model.zip").unlink()
    resumed, _ = resume(cut, verbose=0)
    assert json.loads((cut / "config.json").read_text())["resumes"][0]["from_timesteps"] == steps[0]
    for key, value in _weights(model).items():
        assert torch.equal(resumed.policy.state_dict()[key], value), key
    # a run stopped before its first checkpoint starts again from step 0, from the same file, and repeats
    fresh = tmp_path / "d" / run.name
    shutil.copytree(run, fresh)
    shutil.rmtree(fresh / "checkpoints")
    (fresh / "final_model.zip").unlink()
    restarted, _ = resume(fresh, verbose=0)
    for key, value in _weights(model).items():
        assert torch.equal(restarted.policy.state_dict()[key], value), key


def test_a_changed_file_is_refused_when_the_run_starts_again(stage_one, tmp_path):
    file = tmp_path / "init.zip"
    shutil.copyfile(stage_one, file)
    _, run = _stage_two(file, tmp_path / "runs", total_timesteps=100)
    shutil.rmtree(run / "checkpoints")
    (run / "final_model.zip").unlink()
    with file.open("ab") as handle:
        handle.write(b"\0")
    with pytest.raises(ValueError, match=r"`init_model` .* has changed since the run started from it"):
        resume(run, verbose=0)


def _other_files(folder):
    ppo = PPO("MlpPolicy", make_vec_env(n_envs=1, **ONE), n_steps=16, batch_size=16, device="cpu")
    stamp_model(ppo, ONE, "ppo")
    ppo.save(folder / "ppo.zip")
    return {"ppo": folder / "ppo.zip", "missing": folder / "missing.zip"}


@pytest.mark.parametrize(
    "file, kwargs, error, message",
    [
        ("missing", {}, FileNotFoundError, r"`init_model` must be a model file .*missing.zip.*does not exist"),
        ("ppo", {}, ValueError, r"`init_model` must be a model of \['dqn', 'guided-dqn'\] for a run of 'dqn', got a 'ppo'"),
        ("dqn", {"hyperparams": {**SMALL, "policy_kwargs": {"net_arch": [32]}}}, ValueError, "this run's architecture"),
        ("dqn", {"env_kwargs": {**MIX, "moisture": 0.2}}, ValueError, r"must observe and act as .*\(16,\).*\(15,\)"),
    ],
)
def test_train_refuses_a_file_the_run_cannot_start_from(stage_one, tmp_path, file, kwargs, error, message):
    files = {**_other_files(tmp_path), "dqn": stage_one}
    with pytest.raises(error, match=message):
        _stage_two(files[file], tmp_path / "runs", **kwargs)
    assert not list((tmp_path / "runs").glob("*"))  # nothing written


def test_the_command_line_starts_from_a_model(stage_one, tmp_path, capsys):
    common = ["train", "--timesteps", "100", "--n-envs", "2", "--max-cycles", "50", "--checkpoint-freq", "0"]
    common += ["--eval-freq", "0", "--output", str(tmp_path), "--quiet", "--hyperparams", json.dumps(SMALL)]
    assert main([*common, "--grid-size", "8", "12", "--n-drones", "1", "2", "--init-model", str(stage_one)]) == 0
    run = tmp_path / "dqn_1"
    assert json.loads((run / "config.json").read_text())["init_model"]["path"] == str(stage_one.resolve())
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main(["train", "--resume", str(run), "--init-model", str(stage_one)])
    assert "drop --init-model" in capsys.readouterr().err
    assert main([*common, "--init-model", str(tmp_path / "missing.zip"), "--run-name", "bad"]) != 0
    assert "`init_model` must be a model file" in capsys.readouterr().err
    assert sorted(path.name for path in tmp_path.iterdir()) == ["dqn_1"]
