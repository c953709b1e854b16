"""MADQN and the other algorithms on the vector env: seeding, save/load, smoke runs, resumption."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch
from stable_baselines3 import DQN, PPO

from sb3_wildfire import make_vec_env
from sb3_wildfire.algos import algorithm_class, stamp_model
from sb3_wildfire.algos.presets import MADQN_POLICY_KWARGS, PAPER_DQN_KWARGS
from sb3_wildfire.runs.model_files import ModelFileError, load_model
from sb3_wildfire.runs.train import resume, train

TINY = {"grid_size": 8, "max_cycles": 100}
#: Over the tuned preset, for runs whose files are tested, not their learning (its 512-256 network on batches of
#: 512 is most of a short run's time)
SMALL_LEARNER = {"batch_size": 64, "policy_kwargs": {"net_arch": [64]}}
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def tiny_dqn(seed=0, **kwargs):
    params = {**PAPER_DQN_KWARGS, "learning_starts": 100, "buffer_size": 5_000, "train_freq": 1, **kwargs}
    return DQN("MlpPolicy", make_vec_env(n_envs=2, **TINY), seed=seed, device="cpu", **params)


def weights(model):
    return torch.cat([p.detach().flatten() for p in model.policy.parameters()])


def test_paper_network_and_hyperparameters():
    model = tiny_dqn()
    layers = [m for m in model.q_net.q_net if isinstance(m, torch.nn.Linear)]
    assert [(layer.in_features, layer.out_features) for layer in layers] == [(15, 512), (512, 256), (256, 8)]
    assert all(isinstance(m, torch.nn.ReLU) for m in model.q_net.q_net if not isinstance(m, torch.nn.Linear))
    assert model.learning_rate == 1e-4 and model.gamma == 0.98 and model.batch_size == 32
    assert model.exploration_initial_eps == model.exploration_final_eps == 0.15
    assert MADQN_POLICY_KWARGS["net_arch"] == [512, 256]
    # one Q-network and one target network shared by all drones, one buffer fed by all of them
    assert model.q_net is not model.q_net_target
    model.learn(400)
    assert model.replay_buffer.n_envs == 10


def test_same_seed_same_weights():
    # SB3 seeds the global numpy and torch generators when a model is built: build and train one at a time
    def trained(seed):
        model = tiny_dqn(seed=seed)
        model.learn(1_000)
        return model

    first, second, other = trained(3), trained(3), trained(4)
    assert torch.equal(weights(first), weights(second))
    assert not torch.equal(weights(first), weights(other))


def test_save_load_round_trip(tmp_path):
    model = tiny_dqn()
    model.learn(500)
    model.save(tmp_path / "model.zip")
    loaded = load_model(tmp_path / "model.zip")
    assert isinstance(loaded, DQN)
    obs = make_vec_env(n_envs=3, seed=1, **TINY).reset()
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    assert torch.equal(weights(model), weights(loaded))


@pytest.mark.parametrize("algo", ["ppo", "a2c", "qrdqn"])
def test_other_algorithms_train_on_the_same_env(algo, tmp_path):
    cls = algorithm_class(algo)
    env = make_vec_env(n_envs=2, **TINY)
    extra = {"n_steps": 16} if algo in ("ppo", "a2c") else {"learning_starts": 50, "buffer_size": 2_000}
    if algo == "ppo":
        extra["batch_size"] = 40
    # SB3 may add keys to policy_kwargs (A2C adds its optimizer): pass a copy of the shared constant
    model = cls("MlpPolicy", env, seed=0, device="cpu", policy_kwargs=dict(MADQN_POLICY_KWARGS), **extra)
    model.learn(400)
    model.save(tmp_path / "model.zip")
    # DQN and QR-DQN have a policy class of their own, which names them; PPO and A2C share theirs, and are told
    # by the entries only one of them writes (PPO's clip_range and n_epochs)
    assert type(load_model(tmp_path / "model.zip")) is cls
    assert type(load_model(tmp_path / "model.zip", algo=algo)) is cls
    stamp_model(model, TINY)  # what train() and WildfireMetricsCallback do: the file records its algorithm
    model.save(tmp_path / "model.zip")
    loaded = load_model(tmp_path / "model.zip")
    assert type(loaded) is cls and loaded.wildfire["algo"] == algo and loaded.wildfire["env_kwargs"] == TINY


@pytest.mark.parametrize("preset", ["tuned", "paper"])
def test_qrdqn_presets_use_25_quantiles(preset):
    from sb3_wildfire.algos.presets import QRDQN_N_QUANTILES, default_hyperparams

    kwargs = default_hyperparams("qrdqn", preset, 300_000)
    assert kwargs["policy_kwargs"]["n_quantiles"] == QRDQN_N_QUANTILES == 25
    assert "n_quantiles" not in default_hyperparams("dqn", preset, 300_000)["policy_kwargs"]  # DQN untouched
    kwargs["buffer_size"] = 1_000
    model = algorithm_class("qrdqn")("MlpPolicy", make_vec_env(n_envs=1, **TINY), device="cpu", **kwargs)
    assert model.policy.quantile_net.n_quantiles == 25


def test_bad_model_files_get_clear_errors(tmp_path):
    with pytest.raises(ModelFileError, match="does not exist"):
        load_model(tmp_path / "missing.zip")
    (tmp_path / "text.zip").write_text("not a model")
    with pytest.raises(ModelFileError, match="not a Stable-Baselines3 model"):
        load_model(tmp_path / "text.zip")
    model = tiny_dqn()
    model.save(tmp_path / "good.zip")
    data = (tmp_path / "good.zip").read_bytes()
    (tmp_path / "truncated.zip").write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelFileError):
        load_model(tmp_path / "truncated.zip")
    import zipfile

    with zipfile.ZipFile(tmp_path / "foreign.zip", "w") as archive:
        archive.writestr("hello.txt", "hi")
    with pytest.raises(ModelFileError, match=r"no data/policy\.pth"):
        load_model(tmp_path / "foreign.zip")


def test_train_writes_a_new_run_folder_and_never_overwrites(tmp_path):
    kwargs = {
        "n_envs": 2,
        "total_timesteps": 1_000,
        "env_kwargs": TINY,
        "hyperparams": {"learning_starts": 100, "buffer_size": 2_000, **SMALL_LEARNER},
        "output": tmp_path,
        "checkpoint_freq": 500,
        "eval_freq": 500,
        "eval_episodes": 4,
        "verbose": 0,
    }
    _, first = train("dqn", **kwargs)
    _, second = train("dqn", **kwargs)
    assert first.name == "dqn_1" and second.name == "dqn_2"
    for name in ("config.json", "final_model.zip", "eval/best_model.zip", "eval/evaluations.npz"):
        assert (first / name).is_file(), name
    checkpoints = sorted(p.name for p in (first / "checkpoints").iterdir())
    assert "model_1000_steps.zip" in checkpoints and "replay_buffer_1000_steps.npz" in checkpoints
    assert json.loads((first / "config.json").read_text())["env_kwargs"] == TINY
    with pytest.raises(FileExistsError, match="already exists"):
        train("dqn", run_name="dqn_1", **kwargs)
    with pytest.raises(ValueError, match="grid_size"):
        train("dqn", **{**kwargs, "env_kwargs": {"grid_size": 1}})
    with pytest.raises(ValueError, match="checkpoint_freq"):
        train("dqn", **{**kwargs, "checkpoint_freq": -5})
    with pytest.raises(ValueError, match="learnig_rate"):
        train("dqn", **{**kwargs, "hyperparams": {"learnig_rate": 1e-3}})
    with pytest.raises(ValueError, match="must not set"):
        train("dqn", **{**kwargs, "hyperparams": {"seed": 3}})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dqn_1", "dqn_2"]


def test_resume_keeps_step_count_and_buffer(tmp_path):
    params = {"learning_starts": 100, "buffer_size": 10_000, **SMALL_LEARNER}
    model, run_dir = train(
        "dqn",
        n_envs=2,
        total_timesteps=1_000,
        env_kwargs=TINY,
        hyperparams=params,
        output=tmp_path,
        checkpoint_freq=0,
        eval_freq=500,
        eval_episodes=4,
        verbose=0,
    )
    buffer_size = model.replay_buffer.size()
    assert len(np.load(run_dir / "eval" / "evaluations.npz")["score_mean"]) == 2
    resumed, same_dir = resume(run_dir, total_timesteps=2_000, verbose=0)
    assert same_dir == run_dir
    assert resumed.num_timesteps == 2_000
    assert resumed.replay_buffer.size() == buffer_size + 1_000 // 10
    assert json.loads((run_dir / "config.json").read_text())["total_timesteps"] == 2_000
    evaluations = np.load(run_dir / "eval" / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [500, 1000, 1500, 2000]  # appended, not overwritten


def test_sigint_writes_a_checkpoint_and_resume_continues(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    command = [
        sys.executable,
        "-m",
        "sb3_wildfire.cli",
        "train",
        "--timesteps",
        "10000000",
        "--n-envs",
        "2",
        "--grid-size",
        "8",
        "--checkpoint-freq",
        "0",
        "--eval-freq",
        "0",
        "--output",
        str(tmp_path),
        "--run-name",
        "run",
        "--hyperparams",
        '{"learning_starts": 100, "buffer_size": 50000}',
        "--quiet",
    ]
    process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    run_dir = tmp_path / "run"
    deadline = time.time() + 120
    while time.time() < deadline and not list((run_dir / "tb").glob("*/events.*")):
        time.sleep(0.2)
    time.sleep(2.0)  # let it train a little
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 128 + signal.SIGINT, stderr
    assert "checkpoint written" in stderr and "--resume" in stderr
    (checkpoint,) = (run_dir / "checkpoints").glob("model_*_steps.zip")
    steps = int(re.search(r"model_(\d+)_steps", checkpoint.name).group(1))
    assert steps > 0 and steps % 10 == 0
    interrupted = load_model(checkpoint)
    assert interrupted.num_timesteps == steps
    resumed, _ = resume(run_dir, total_timesteps=steps + 500, verbose=0)
    # DQN collects train_freq=4 vector steps (40 timesteps) at a time, so it may run past the target
    assert steps + 500 <= resumed.num_timesteps < steps + 540
    assert resumed.replay_buffer.size() == min(50_000 // 10, resumed.num_timesteps // 10)


def test_evaluate_names_the_algorithm_of_a_plain_sb3_file(tmp_path):
    """A PPO file saved by SB3 alone records no algorithm: its entries tell it (or --algo names it); stamped, its env."""
    from sb3_wildfire.cli import main

    model = PPO("MlpPolicy", make_vec_env(n_envs=1, **TINY), n_steps=16, batch_size=40, device="cpu", seed=0)
    model.save(tmp_path / "ppo.zip")
    assert main(["evaluate", str(tmp_path / "ppo.zip"), "--episodes", "2", "--grid-size", "8"]) == 0
    assert main(["evaluate", str(tmp_path / "ppo.zip"), "--episodes", "2", "--algo", "ppo", "--grid-size", "8"]) == 0
    stamp_model(model, TINY)
    model.save(tmp_path / "stamped.zip")
    assert main(["evaluate", str(tmp_path / "stamped.zip"), "--episodes", "2", "--json"]) == 0  # env from the record


def test_the_device_is_the_learners_and_auto_is_the_cpu_here_bit_for_bit(tmp_path):
    import torch

    from sb3_wildfire.runs.model_files import load_model
    from tests.conftest import tiny_run

    cpu, cpu_dir = tiny_run(tmp_path, run_name="cpu")
    auto, _ = tiny_run(tmp_path, run_name="auto", device="auto")
    if not torch.cuda.is_available():
        for a, b in zip(cpu.policy.parameters(), auto.policy.parameters(), strict=True):
            assert torch.equal(a, b)
    loaded = load_model(cpu_dir / "final_model.zip", device="auto")
    assert all(torch.equal(a.cpu(), b) for a, b in zip(loaded.policy.parameters(), cpu.policy.parameters(), strict=True))
    with pytest.raises(ValueError, match="`device` must be one of"):
        tiny_run(tmp_path, run_name="bad", device="tpu")
    with pytest.raises(ValueError, match="`device` must be one of"):
        load_model(cpu_dir / "final_model.zip", device="tpu")
    assert not (tmp_path / "bad").exists()
