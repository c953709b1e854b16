"""rl-zoo3: the configs, its own CLI on the parameter-sharing env, and --optimize with our sampler."""

from __future__ import annotations

import csv
import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_wildfire
from sb3_wildfire.envs.gymnasium_env import WildfireJointEnv
from sb3_wildfire.envs.vec_env import WildfireVecEnv
from sb3_wildfire.hyperparams import sample_madqn_params
from sb3_wildfire.zoo import parameter_sharing

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "zoo_configs").glob("*.yml"))
ENV_ID = "sb3_wildfire/Wildfire-v0"
SMALL = ["--env-kwargs", "grid_size:8", "max_cycles:60"]


def zoo(*args, cwd, timeout=600):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}
    result = subprocess.run(
        [sys.executable, "-m", "rl_zoo3.train", *map(str, args)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result


def test_configs_parse_and_their_paths_import():
    assert [c.stem for c in CONFIGS] == ["a2c", "dqn", "guided-dqn", "ppo", "qrdqn"]
    for config in CONFIGS:
        text = config.read_text()
        assert "How this block was tuned" in text
        block = yaml.safe_load(text)[ENV_ID]
        for key in ("vec_env_wrapper", "callback"):
            module, _, name = block[key].rpartition(".")
            assert callable(getattr(importlib.import_module(module), name)), block[key]
        import torch.nn as nn

        policy_kwargs = eval(block["policy_kwargs"], {"nn": nn})  # as rl-zoo3 reads it
        assert policy_kwargs["net_arch"] == [512, 256] and policy_kwargs["activation_fn"] is nn.ReLU
        assert block["env_kwargs"] == {"grid_size": 32, "n_drones": 5}


def test_gymnasium_id_is_the_joint_env():
    env = gym.make(ENV_ID, grid_size=10, n_drones=3)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3, 15) and env.action_space.nvec.tolist() == [8, 8, 8]
    assert env.observation_space.contains(obs)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        total += reward
        done = terminated or truncated
    assert 0 <= info["score"] <= 1 and info["episode_length"] >= 1


def test_joint_env_matches_the_parallel_env():
    joint = WildfireJointEnv(grid_size=10)
    par = sb3_wildfire.parallel_env(grid_size=10)
    obs_joint, _ = joint.reset(seed=4)
    obs_par, _ = par.reset(seed=4)
    actions = np.random.default_rng(0).integers(8, size=(30, 5))
    for step in actions:
        np.testing.assert_array_equal(obs_joint, np.stack([obs_par[a] for a in par.possible_agents]))
        obs_joint, reward, *_ = joint.step(step)
        obs_par, rewards, *_ = par.step(dict(zip(par.possible_agents, step.tolist(), strict=True)))
        assert reward == pytest.approx(sum(rewards.values()))
        if not par.agents:
            break


def test_parameter_sharing_wrapper():
    venv = DummyVecEnv([lambda: WildfireJointEnv(grid_size=9, n_drones=4)] * 3)
    shared = parameter_sharing(venv)
    assert isinstance(shared, WildfireVecEnv)
    assert shared.n_forests == 3 and shared.num_envs == 12 and shared.config.grid_size == 9
    with pytest.raises(TypeError, match="Wildfire-v0"):
        parameter_sharing(DummyVecEnv([lambda: gym.make("CartPole-v1")]))


def test_sampler_keeps_the_network():
    import optuna

    trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
    params = sample_madqn_params(trial, 8, 8, {})
    assert params["policy_kwargs"]["net_arch"] == [512, 256]
    assert params["exploration_initial_eps"] == params["exploration_final_eps"]
    assert 1e-5 <= params["learning_rate"] <= 1e-3 and 0.9 <= params["gamma"] <= 0.999
    assert params["batch_size"] in (16, 32, 64, 128, 256)


@pytest.mark.parametrize("algo", ["dqn", "ppo", "a2c", "qrdqn"])
def test_rl_zoo3_trains_each_config_and_evaluate_accepts_the_model(algo, tmp_path):
    extra = ["--hyperparams", "n_steps:16", "batch_size:40"] if algo == "ppo" else []
    zoo(
        "--algo",
        algo,
        "--env",
        ENV_ID,
        "--gym-packages",
        "sb3_wildfire.zoo",
        "--conf-file",
        ROOT / "zoo_configs" / f"{algo}.yml",
        "-n",
        "2000",
        "--eval-freq",
        "25",
        "--eval-episodes",
        "5",
        "--save-freq",
        "25",
        "-f",
        "logs",
        "-tb",
        "tb",
        "--seed",
        "0",
        *SMALL,
        *extra,
        cwd=tmp_path,
    )
    run = tmp_path / "logs" / algo / "sb3_wildfire-Wildfire-v0_1"
    model = run / "sb3_wildfire-Wildfire-v0.zip"
    assert model.is_file() and (run / "best_model.zip").is_file() and (run / "evaluations.npz").is_file()
    assert list(run.glob("rl_model_*_steps.zip"))  # rl-zoo3's checkpoints
    assert list((tmp_path / "tb").rglob("events.out.tfevents.*"))
    evaluations = np.load(run / "evaluations.npz")
    assert evaluations["results"].shape[1] == 5  # 5 drones' episodes = one fire of the evaluation forest
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "sb3_wildfire.cli",
            "evaluate",
            model,
            "--episodes",
            "6",
            "--json",
            "--grid-size",
            "8",
            "--max-cycles",
            "60",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["episodes"] == 6


def test_rl_zoo3_optimize_uses_our_sampler(tmp_path):
    zoo(
        "--algo",
        "dqn",
        "--env",
        ENV_ID,
        "--gym-packages",
        "sb3_wildfire.zoo",
        "--conf-file",
        ROOT / "zoo_configs" / "dqn.yml",
        "-n",
        "2000",
        "--optimize",
        "--n-trials",
        "2",
        "--sampler",
        "random",
        "--pruner",
        "none",
        "--n-evaluations",
        "5",
        "--eval-episodes",
        "5",
        "-f",
        "logs",
        "--seed",
        "0",
        *SMALL,
        cwd=tmp_path,
    )
    (report,) = (tmp_path / "logs" / "dqn").glob("report_*.csv")
    rows = list(csv.DictReader(report.open()))
    assert len(rows) == 2 and all(row["state"] == "COMPLETE" for row in rows)
    assert {"params_learning_rate", "params_gamma", "params_exploration_final_eps", "params_batch_size"} <= set(rows[0])
    assert not any(key.startswith("params_net_arch") for key in rows[0])
    assert all(float(row["value"]) > float("-inf") for row in rows)  # each trial was evaluated
