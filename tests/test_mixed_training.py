"""``train`` on a mix of grid and team sizes: the run's files, exact resumption, evaluation and the command line."""

from __future__ import annotations

import copy
import json
import shutil
import warnings

import numpy as np
import pytest
import torch
from stable_baselines3.common.callbacks import BaseCallback

from sb3_wildfire import make_vec_env
from sb3_wildfire.cli import main
from sb3_wildfire.evaluation import evaluate
from sb3_wildfire.runs import RunConfig, RunFileError
from sb3_wildfire.runs.model_files import load_model
from sb3_wildfire.runs.train import resume, train

torch.set_num_threads(1)
pytestmark = pytest.mark.filterwarnings("ignore:`max_cycles`")

MIX = {"grid_size": [8, 12], "n_drones": [1, 2], "max_cycles": 50}
SMALL = {"learning_starts": 50, "buffer_size": 2_000, "batch_size": 16, "policy_kwargs": {"net_arch": [16]}}


def _weights(model):
    return {key: value.clone() for key, value in model.policy.state_dict().items()}


class _FiresSeen(BaseCallback):
    """Count the fires ended in training from the infos alone: a fire's last step gives each of its drones a ``score``."""

    def __init__(self) -> None:
        super().__init__()
        self.fires = 0.0

    def _on_step(self) -> bool:
        teams = self.training_env.get_attr("n_drones")
        self.fires += sum(1 / teams[slot] for slot, info in enumerate(self.locals["infos"]) if "score" in info)
        return True


@pytest.mark.filterwarnings("ignore:the model was trained on another env", "ignore:best_model.zip came from")
def test_train_on_a_mix_records_resumes_exactly_and_evaluates(tmp_path):
    seen = _FiresSeen()
    model, run = train(
        "dqn", n_envs=2, total_timesteps=600, seed=3, env_kwargs=MIX, hyperparams=SMALL, output=tmp_path / "a",
        checkpoint_freq=300, eval_freq=300, eval_episodes=4, verbose=0, callbacks=[seen],
    )  # fmt: skip
    assert model.get_env().num_envs == 3  # one 8x8 forest of 1 drone, one 12x12 of 2
    config = json.loads((run / "config.json").read_text())
    assert config["env_kwargs"] == MIX  # the mix as given
    # the model records the largest grid's config: its observations' units and space
    assert model.wildfire["env_kwargs"]["grid_size"] == 12 and model.wildfire["env_kwargs"]["n_drones"] == 2
    assert model.policy.q_net.features_extractor.grid_size == 12
    # evaluations: the mean over the fires of both configs, and each config's mean beside it
    evaluations = np.load(run / "eval" / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [300, 600] and evaluations["results"].shape == (2, 4)
    for row in range(2):
        small, large = evaluations["score_mean_grid8_drones1"][row], evaluations["score_mean_grid12_drones2"][row]
        assert evaluations["score_mean"][row] == pytest.approx((small + large) / 2)
    # fires are counted by forests, whatever their team size
    assert seen.fires >= 1 and evaluations["fires_trained"][-1] == round(seen.fires)
    # the final model loads and evaluates on each grid of the mix
    loaded = load_model(run / "final_model.zip")
    for key, value in _weights(model).items():
        assert torch.equal(loaded.policy.state_dict()[key], value), key
    assert loaded.wildfire["trained_on"] == [{"grid_size": 8, "n_drones": 1}, {"grid_size": 12, "n_drones": 2}]
    with warnings.catch_warnings():  # a grid and team of its own mix: rescaled to grid 8, as it trained, no warning
        warnings.simplefilter("error")
        assert evaluate(loaded, 2, grid_size=8, n_drones=1, max_cycles=50).n_episodes == 2
    with pytest.warns(UserWarning, match="from grid 12 to grid 10"):  # outside its mix: transfer, said once
        assert evaluate(loaded, 2, grid_size=10, n_drones=1, max_cycles=50).n_episodes == 2
    with pytest.raises(ValueError, match="`evaluate` plays one config"):
        evaluate(loaded, 2, **MIX)
    # a resume from the first checkpoint repeats the uninterrupted run bit for bit
    again = tmp_path / "b" / run.name
    shutil.copytree(run, again)
    checkpoints = sorted((again / "checkpoints").glob("model_*_steps.zip"), key=lambda p: int(p.stem.split("_")[1]))
    first = int(checkpoints[0].stem.split("_")[1])
    assert len(checkpoints) >= 2 and (again / "checkpoints" / f"state_{first}_steps.npz").is_file()
    for file in (again / "checkpoints").iterdir():
        steps = file.stem.split("_")[-2] if file.stem.endswith("_steps") else None
        if steps is not None and int(steps) > first:
            file.unlink()
    (again / "final_model.zip").unlink()
    resumed, _ = resume(again, verbose=0)
    assert resumed.num_timesteps == model.num_timesteps
    for key, value in _weights(model).items():
        assert torch.equal(resumed.policy.state_dict()[key], value), key
    assert json.loads((again / "config.json").read_text())["resumes"][0]["from_timesteps"] == first


def test_the_command_line_trains_on_a_mix(tmp_path, capsys):
    common = ["train", "--timesteps", "150", "--n-envs", "2", "--max-cycles", "50", "--checkpoint-freq", "0"]
    common += ["--eval-freq", "0", "--output", str(tmp_path), "--quiet", "--hyperparams", json.dumps(SMALL)]
    assert main([*common, "--grid-size", "8", "12", "--n-drones", "1", "2", "--run-name", "mix"]) == 0
    assert json.loads((tmp_path / "mix" / "config.json").read_text())["env_kwargs"] == MIX
    assert main([*common, "--grid-size", "8", "--run-name", "one"]) == 0  # one value: a plain run
    assert json.loads((tmp_path / "one" / "config.json").read_text())["env_kwargs"] == {"grid_size": 8, "max_cycles": 50}
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main([*common, "--grid-size", "8", "12", "16", "--n-drones", "1", "2", "--run-name", "bad"])
    assert "one length" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"algo": "mappo"}, "must observe the same features"),  # its global state: one plane per cell
        ({"guide": "greedy"}, "wraps its env"),
        ({"n_envs": 1}, "`n_envs` must be at least the number of configs"),
        ({"eval_episodes": 1, "eval_freq": 100}, "`eval_episodes` must be at least the number of configs"),
        ({"env_kwargs": {"grid_size": [8, 12], "n_drones": [1, 2, 3]}}, "one length"),
    ],
)
def test_train_refuses_what_a_mix_cannot_do(tmp_path, kwargs, message):
    settings = {"n_envs": 2, "total_timesteps": 100, "env_kwargs": MIX, "output": tmp_path, "eval_freq": 0, "verbose": 0}
    with pytest.raises(ValueError, match=message):
        train(**{**settings, **kwargs})
    assert not any(tmp_path.iterdir())  # nothing written


def test_a_run_config_of_a_mix_is_checked(tmp_path):
    record = {"algo": "dqn", "n_envs": 2, "total_timesteps": 10, "seed": 0, "env_kwargs": MIX, "hyperparams": {}}
    assert RunConfig.from_json(record, tmp_path).env_kwargs == MIX
    with pytest.raises(RunFileError, match="n_envs"):
        RunConfig.from_json({**record, "n_envs": 1}, tmp_path)
    with pytest.raises(RunFileError, match="grid_size"):
        RunConfig.from_json({**record, "env_kwargs": {"grid_size": [8, 2]}}, tmp_path)


def test_the_signal_snapshot_restores_every_config_of_a_mix():
    from sb3_wildfire.callbacks.checkpoint import _env_state, _set_env_state

    env = make_vec_env(n_envs=3, seed=4, **MIX)
    env.reset()
    rng = np.random.default_rng(0)
    actions = [rng.integers(8, size=env.num_envs) for _ in range(60)]
    snapshot = copy.deepcopy(_env_state(env))
    assert len(snapshot["envs"]) == 2
    first = [env.step(a)[0] for a in actions]
    _set_env_state(env, snapshot)
    second = [env.step(a)[0] for a in actions]
    assert np.stack(first).tobytes() == np.stack(second).tobytes()


@pytest.mark.parametrize("algo", ["ppo", "ppo-mask"])
def test_on_policy_algorithms_train_and_resume_exactly_on_a_mix(tmp_path, algo):
    """MaskablePPO reads the mix's action masks through env_method; the resume from a checkpoint is exact."""
    params = {"n_steps": 32, "batch_size": 48, "n_epochs": 2, "policy_kwargs": {"net_arch": [16]}}
    settings = {"n_envs": 2, "total_timesteps": 192, "seed": 1, "env_kwargs": MIX, "hyperparams": params, "verbose": 0}
    model, run = train(algo, **settings, output=tmp_path / "a", checkpoint_freq=96, eval_freq=0)
    again = tmp_path / "b" / run.name
    shutil.copytree(run, again)
    for file in (again / "checkpoints").iterdir():
        if "_192_" in file.name:
            file.unlink()
    (again / "final_model.zip").unlink()
    resumed, _ = resume(again, verbose=0)
    assert resumed.num_timesteps == model.num_timesteps == 192
    assert json.loads((again / "config.json").read_text())["resumes"][0]["from_timesteps"] == 96
    for key, value in _weights(model).items():
        assert torch.equal(resumed.policy.state_dict()[key], value), key
