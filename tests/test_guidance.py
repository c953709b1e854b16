"""Heuristic-guided MADQN (sb3_wildfire.guidance): guided steps, demonstrations, seeds, files, commands."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
import torch
from stable_baselines3 import DQN

from sb3_wildfire import make_vec_env
from sb3_wildfire.algos import ALGOS
from sb3_wildfire.evaluation import evaluate
from sb3_wildfire.evaluation.baselines import GreedyPolicy, OraclePolicy
from sb3_wildfire.guidance import DemoReplayBuffer, GuidedDQN
from sb3_wildfire.runs import load_replay_buffer, save_replay_buffer
from sb3_wildfire.runs.model_files import algo_of_model_file, load_model
from sb3_wildfire.runs.train import resume, train

ENV = {"grid_size": 8, "n_drones": 3, "max_cycles": 50}
#: A small DQN: an 8-unit network, learning from the first steps.
SMALL = {
    "learning_starts": 20,
    "buffer_size": 2_000,
    "batch_size": 16,
    "train_freq": 1,
    "gradient_steps": 1,
    "policy_kwargs": {"net_arch": [8]},
    "device": "cpu",
}
#: Every action exploratory: epsilon stays at 1.
ALWAYS_EXPLORE = {"exploration_initial_eps": 1.0, "exploration_final_eps": 1.0}


def guided(env, **kwargs):
    return GuidedDQN("MlpPolicy", env, seed=0, **{**SMALL, **kwargs})


def weights(model):
    return torch.cat([p.detach().flatten() for p in model.policy.parameters()]).numpy()


def ring(model):
    buffer = model.replay_buffer
    rows = buffer.buffer_size if buffer.full else buffer.pos
    return buffer.observations[:rows], buffer.actions[:rows], buffer.rewards[:rows], buffer.dones[:rows]


@pytest.mark.parametrize("heuristic", ["greedy", "oracle"])
def test_a_guided_step_takes_the_heuristics_action(heuristic):
    env = make_vec_env(n_envs=2, seed=3, **ENV)
    model = guided(env, guide=heuristic, guide_fraction=1.0, **ALWAYS_EXPLORE, learning_starts=0)
    model._setup_learn(100)
    model.exploration_rate = 1.0  # as the schedule sets it at the first step
    for _ in range(5):  # a few steps in, so that the drones have moved
        action, _ = model._sample_action(0, n_envs=env.num_envs)
        model._last_obs, *_ = env.step(action)
    rng = copy.deepcopy(model._guide_rng)
    observations = model._last_obs.copy()
    action, buffer_action = model._sample_action(0, n_envs=env.num_envs)
    assert model._explored
    rng.random(env.num_envs)  # the follow-the-heuristic draws (all below 1.0)
    expected_policy = OraclePolicy(env) if heuristic == "oracle" else GreedyPolicy()
    expected_policy.rng = rng
    expected, _ = expected_policy.predict(observations)
    np.testing.assert_array_equal(action, expected)
    np.testing.assert_array_equal(buffer_action, expected)


def test_the_greedy_guide_reads_the_raw_observation_not_the_scaled_one():
    from sb3_wildfire.algos.presets import tuned_dqn_kwargs

    env = make_vec_env(n_envs=1, seed=1, **ENV)
    params = {**tuned_dqn_kwargs(1_000, ENV["grid_size"]), **ALWAYS_EXPLORE, "learning_starts": 0, "device": "cpu"}
    model = GuidedDQN("MlpPolicy", env, seed=0, guide="greedy", **params)
    model._setup_learn(100)
    model.exploration_rate = 1.0
    raw = env.reset()
    model._last_obs = raw
    rng = copy.deepcopy(model._guide_rng)
    action, _ = model._sample_action(0, n_envs=env.num_envs)
    rng.random(env.num_envs)
    policy = GreedyPolicy()
    policy.rng = rng
    np.testing.assert_array_equal(action, policy.predict(raw)[0])


def test_no_exploration_no_guidance():
    env = make_vec_env(n_envs=1, seed=0, **ENV)
    model = guided(env, guide="oracle", exploration_initial_eps=0.0, exploration_final_eps=0.0, learning_starts=0)
    model._setup_learn(100)
    state = copy.deepcopy(model._guide_rng.bit_generator.state)
    expected, _ = model.policy.predict(model._last_obs, deterministic=True)
    action, _ = model._sample_action(0, n_envs=env.num_envs)
    np.testing.assert_array_equal(action, expected)
    assert model._guide_rng.bit_generator.state == state  # not a draw


def test_guide_fraction_zero_is_dqn_bit_for_bit():
    runs = []
    for cls, extra in ((DQN, {}), (GuidedDQN, {"guide": "greedy", "guide_fraction": 0.0}), (GuidedDQN, {})):
        np.random.seed(123)  # SB3 seeds NumPy's generator itself; guidance must draw nothing from it
        model = cls("MlpPolicy", make_vec_env(n_envs=2, seed=5, **ENV), seed=7, **SMALL, **extra)
        model.learn(400)
        runs.append((weights(model), *ring(model), np.random.random()))
    for run in runs[1:]:
        for a, b in zip(runs[0], run, strict=True):
            np.testing.assert_array_equal(a, b)


def test_the_decay_brings_the_guide_fraction_to_zero():
    model = guided(make_vec_env(n_envs=1, seed=0, **ENV), guide="greedy", guide_fraction=0.8, guide_decay=0.5)
    for remaining, expected in ((1.0, 0.8), (0.75, 0.4), (0.5, 0.0), (0.1, 0.0)):
        model._current_progress_remaining = remaining
        assert model.current_guide_fraction() == pytest.approx(expected)


def test_the_buffer_holds_the_demonstration_fires():
    env = make_vec_env(n_envs=2, seed=0, **ENV)
    model = guided(env, guide="oracle", guide_fraction=0.0, demo_fires=5)
    model.learn(120)
    buffer = model.replay_buffer
    assert isinstance(buffer, DemoReplayBuffer)
    assert len(model.demo_lengths) == 5
    assert buffer.n_demos == sum(model.demo_lengths) * ENV["n_drones"]
    assert model.num_timesteps == 120  # demonstrations are not timesteps
    assert buffer.pos * env.num_envs == 120


def test_demonstrations_are_the_heuristics_fires_with_their_terminal_observations():
    """One fire: rows go step by step, drone by drone; next_obs is the next step's obs, the terminal one last."""
    env = make_vec_env(n_envs=1, seed=0, **ENV)
    model = guided(env, guide="greedy", guide_fraction=0.0, demo_fires=1)
    model._setup_learn(10)
    buffer = model.replay_buffer
    drones, (length,) = ENV["n_drones"], model.demo_lengths
    obs = buffer.demo_observations.reshape(length, drones, -1)
    next_obs = buffer.demo_next_observations.reshape(length, drones, -1)
    np.testing.assert_array_equal(next_obs[:-1], obs[1:])
    dones = buffer.demo_dones.reshape(length, drones)
    assert not dones[:-1].any()
    truncated = length == ENV["max_cycles"]
    assert dones[-1].all() != truncated  # a cut fire is not terminal for the TD target, as in SB3
    # replay the same fire: the same seed, the same heuristic generator, the same transitions
    replay = guided(make_vec_env(n_envs=1, seed=0, **ENV), guide="greedy", guide_fraction=0.0, demo_fires=1)
    replay._setup_learn(10)
    np.testing.assert_array_equal(replay.replay_buffer.demo_actions, buffer.demo_actions)
    np.testing.assert_array_equal(replay.replay_buffer.demo_rewards, buffer.demo_rewards)


@pytest.mark.parametrize("protect", [True, False])
def test_protected_demonstrations_survive_the_ring_wrapping_around(protect):
    env = make_vec_env(n_envs=1, seed=0, **ENV)
    model = guided(env, guide="oracle", guide_fraction=0.0, demo_fires=2, protect_demos=protect, buffer_size=60)
    model.learn(30)
    buffer = model.replay_buffer
    demos = buffer.demo_observations.copy()
    assert buffer.live_demos() == min(buffer.n_demos, 60 - 30) or protect
    model.learn(150, reset_num_timesteps=False)
    assert buffer.full
    np.testing.assert_array_equal(buffer.demo_observations, demos)
    assert buffer.live_demos() == (buffer.n_demos if protect else 0)
    np.random.seed(0)
    buffer.sample(2_000)
    assert buffer.last_demo_mask.any() == protect


def test_seeded_guided_runs_repeat_bit_for_bit():
    runs = []
    for _ in range(2):
        model = guided(
            make_vec_env(n_envs=2, seed=1, **ENV), guide="oracle", guide_fraction=0.7, demo_fires=3, margin_weight=1.0
        )
        model.learn(400)
        runs.append((weights(model), *ring(model), model.replay_buffer.demo_actions, model._guide_rng.random()))
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_margin_loss_is_dqfds():
    model = guided(make_vec_env(n_envs=1, seed=0, **ENV), guide="greedy", demo_fires=1, margin_weight=1.0, margin=0.8)
    model.replay_buffer.last_demo_mask = np.array([True, False])
    q = torch.tensor([[1.0, 2.0, 0.5], [9.0, 0.0, 0.0]])
    actions = torch.tensor([[0], [1]])
    # demo row: max(1 + 0, 2 + 0.8, 0.5 + 0.8) - 1 = 1.8; the other row is not a demonstration
    assert model._margin_loss(q, actions).item() == pytest.approx(1.8)
    model.replay_buffer.last_demo_mask = np.array([False, False])
    assert model._margin_loss(q, actions) is None


def test_save_load_evaluate_round_trip(tmp_path):
    env = make_vec_env(n_envs=1, seed=0, **ENV)
    model = guided(env, guide="oracle", guide_fraction=0.5, guide_decay=0.3, demo_fires=2, protect_demos=True)
    model.learn(100)
    model.save(tmp_path / "guided.zip")
    assert algo_of_model_file(tmp_path / "guided.zip") == "guided-dqn"
    loaded = load_model(tmp_path / "guided.zip", env=make_vec_env(n_envs=1, seed=0, **ENV))
    assert type(loaded) is GuidedDQN
    for name in ("guide", "guide_fraction", "guide_decay", "demo_fires", "protect_demos", "margin_weight", "demo_lengths"):
        assert getattr(loaded, name) == getattr(model, name), name
    assert loaded._guide_rng.bit_generator.state == model._guide_rng.bit_generator.state
    np.testing.assert_array_equal(weights(loaded), weights(model))
    assert loaded.replay_buffer_kwargs["protect_demos"] is True
    save_replay_buffer(model, tmp_path / "buffer.npz")
    load_replay_buffer(loaded, tmp_path / "buffer.npz")
    np.testing.assert_array_equal(loaded.replay_buffer.demo_observations, model.replay_buffer.demo_observations)
    result = evaluate(loaded, 4, **ENV)  # the trained policy acts on its features alone
    assert result.n_episodes == 4


def test_train_checkpoint_resume(tmp_path):
    kwargs = {
        "n_envs": 1,
        "total_timesteps": 300,
        "env_kwargs": ENV,
        "hyperparams": {k: v for k, v in SMALL.items() if k != "device"},
        "output": tmp_path,
        "checkpoint_freq": 150,
        "eval_freq": 150,
        "eval_episodes": 2,
        "verbose": 0,
    }
    model, run_dir = train("dqn", guide="oracle", guide_fraction=0.5, guide_decay=0.5, demo_fires=2, **kwargs)
    assert run_dir.name == "guided-dqn_1" and type(model) is GuidedDQN
    config = json.loads((run_dir / "config.json").read_text())
    assert config["algo"] == "guided-dqn" and config["hyperparams"]["demo_fires"] == 2
    demos = model.replay_buffer.demo_observations.copy()
    resumed, _ = resume(run_dir, total_timesteps=450, verbose=0)
    assert type(resumed) is GuidedDQN and resumed.num_timesteps == 450
    assert resumed.guide == "oracle" and resumed.demo_lengths == model.demo_lengths  # not played again
    assert resumed.guide_decay == pytest.approx(0.5 * 300 / 450)  # decays over the same timesteps as before
    np.testing.assert_array_equal(resumed.replay_buffer.demo_observations, demos)
    assert load_model(run_dir / "final_model.zip").wildfire["algo"] == "guided-dqn"
    unguided, plain_dir = train("dqn", **kwargs)
    assert type(unguided) is DQN and plain_dir.name == "dqn_1"


def test_pretraining_takes_its_gradient_steps_on_demonstrations_alone_before_the_first_step():
    env = make_vec_env(n_envs=2, seed=1, **ENV)
    model = guided(
        env, guide="oracle", guide_fraction=0.0, demo_fires=4, margin_weight=1.0, pretrain_steps=600, learning_starts=10_000
    )
    plain = guided(
        make_vec_env(n_envs=2, seed=1, **ENV),
        guide="oracle",
        guide_fraction=0.0,
        demo_fires=4,
        margin_weight=1.0,
        learning_starts=10_000,
    )
    drawn = []
    sample = DemoReplayBuffer.sample

    def spy(buffer, batch_size, env=None):
        samples = sample(buffer, batch_size, env)
        drawn.append(bool(buffer.last_demo_mask.all()) and buffer.demos_only)
        return samples

    DemoReplayBuffer.sample = spy
    try:
        model.learn(6)
    finally:
        DemoReplayBuffer.sample = sample
    plain.learn(6)
    assert model._n_updates == 600 and len(drawn) == 600 and all(drawn)  # every batch: demonstrations only
    assert not model.replay_buffer.demos_only and model.num_timesteps == 6  # pre-training is not timesteps
    assert not np.array_equal(weights(model), weights(plain))
    for online, target in zip(model.q_net.parameters(), model.q_net_target.parameters(), strict=True):
        assert torch.equal(online, target)  # copied at the end of pre-training
    # imitation of the heuristic's demonstrations: the margin loss makes the demonstrated action the greedy one
    buffer = model.replay_buffer
    with torch.no_grad():
        chosen = model.q_net(torch.as_tensor(buffer.demo_observations)).argmax(dim=1).numpy()
    assert np.mean(chosen == buffer.demo_actions[:, 0]) > 2 / 8  # twice chance, with an 8-unit network
    again = guided(
        make_vec_env(n_envs=2, seed=1, **ENV),
        guide="oracle",
        guide_fraction=0.0,
        demo_fires=4,
        margin_weight=1.0,
        pretrain_steps=600,
        learning_starts=10_000,
    )
    again.learn(6)
    assert np.array_equal(weights(again), weights(model))  # seeded: bit for bit


def test_guided_qrdqn_trains_saves_and_loads(tmp_path):
    pytest.importorskip("sb3_contrib")
    params = {**SMALL, "policy_kwargs": {"net_arch": [8], "n_quantiles": 5}}
    model = ALGOS["guided-qrdqn"](
        "MlpPolicy", make_vec_env(n_envs=1, seed=0, **ENV), seed=0, guide="greedy", demo_fires=1, **params
    )
    model.learn(60)
    assert model.replay_buffer.n_demos == sum(model.demo_lengths) * ENV["n_drones"]
    model.pretrain(20)  # QR-DQN's own loss on the demonstrations
    assert model._n_updates >= 20
    model.save(tmp_path / "q.zip")
    assert type(load_model(tmp_path / "q.zip")).__name__ == "GuidedQRDQN"
    with pytest.raises(ValueError, match="margin_weight"):
        ALGOS["guided-qrdqn"]("MlpPolicy", make_vec_env(**ENV), guide="greedy", demo_fires=1, margin_weight=1.0)


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        (
            {"guide": "teacher"},
            ValueError,
            r"`guide` must be one of \['none', 'greedy', 'oracle', 'coordinated'\], got 'teacher'",
        ),
        ({"guide": "greedy", "guide_fraction": 1.5}, ValueError, r"`guide_fraction` must be a finite float in \[0.0, 1.0\]"),
        ({"guide": "greedy", "guide_decay": -1.0}, ValueError, "`guide_decay` must be a finite float >= 0.0"),
        ({"guide": "greedy", "demo_fires": 2.5}, TypeError, "`demo_fires` must be an int"),
        ({"demo_fires": 3}, ValueError, "`demo_fires` .* needs a heuristic"),
        ({"guide": "greedy", "margin_weight": 1.0}, ValueError, "`margin_weight` .* needs demonstrations"),
        ({"guide": "greedy", "protect_demos": 1}, TypeError, "`protect_demos` must be a bool"),
        ({"guide": "greedy", "pretrain_steps": 10}, ValueError, "`pretrain_steps` .* give `demo_fires` > 0"),
        ({"guide": "greedy", "demo_fires": 1, "pretrain_steps": -1}, ValueError, "`pretrain_steps` must be >= 0, got -1"),
    ],
)
def test_bad_guidance_gets_a_clear_error_and_no_folder(tmp_path, kwargs, error, message):
    with pytest.raises(error, match=message):
        train("dqn", output=tmp_path, total_timesteps=10, env_kwargs=ENV, verbose=0, **kwargs)
    with pytest.raises(ValueError, match=r"`guide` \('greedy'\) works with `algo` \['dqn', 'qrdqn'\], got 'ppo'"):
        train("ppo", output=tmp_path, total_timesteps=10, guide="greedy", verbose=0)
    assert list(tmp_path.iterdir()) == []


def test_the_oracle_needs_the_wildfire_vec_env():
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_wildfire.envs.gymnasium_env import WildfireJointEnv
    from sb3_wildfire.guidance import wildfire_vec_env

    with pytest.raises(TypeError, match="need a WildfireVecEnv"):
        wildfire_vec_env(DummyVecEnv([lambda: WildfireJointEnv(**ENV)]))


def test_the_search_space_samples_guidance():
    optuna = pytest.importorskip("optuna")
    from sb3_wildfire.algos.presets import sample_guided_madqn_params
    from sb3_wildfire.guidance import check_guidance

    seen, pretrained = set(), set()
    for seed in range(60):
        trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=seed)).ask()
        params = sample_guided_madqn_params(trial, 8, 8, {})
        assert "policy_kwargs" not in params and "gradient_steps" in params  # around the tuned preset, merged over it
        keys = ("guide", "guide_fraction", "demo_fires", "margin_weight", "pretrain_steps")
        check_guidance(**{k: params[k] for k in keys if k in params})
        seen.add(params["guide"])
        pretrained.add(params.get("pretrain_steps"))
    assert seen == {"none", "greedy", "oracle", "coordinated"} and {0, 1000, 3000} <= pretrained


def test_guidance_sweep_jobs_and_one_tiny_job(tmp_path):
    from sb3_wildfire.experiments import Job, jobs_for, run_job, summarize
    from sb3_wildfire.experiments.sweeps import GUIDANCE_VARIANTS

    jobs = jobs_for("guidance", seeds=range(5))
    per_seed = 2 * len(GUIDANCE_VARIANTS) + 3
    assert len(GUIDANCE_VARIANTS) == 6 and len(jobs) == 5 * per_seed
    names = [f"{v}_{p}" for p in ("tuned", "paper") for v in GUIDANCE_VARIANTS]
    names += ["spetses-none_tuned", "spetses-both_tuned", "spetses-pretrained_tuned"]
    assert [job.config for job in jobs[:per_seed]] == names
    assert jobs[per_seed - 1].env_kwargs["ignition_rate"] == 0.58 and jobs[0].env_kwargs == {}
    assert Job.normalize_record({"algo": "dqn", "preset": "tuned"})["guidance"] == {}
    job = Job(
        experiment="guidance",
        config="both_tuned",
        seed=0,
        env_kwargs=ENV,
        timesteps=300,
        n_envs=1,
        final_episodes=3,
        eval_freq=150,
        guidance={"guide": "oracle", "guide_fraction": 0.5, "demo_fires": 2},
    )
    result = run_job(job, tmp_path)
    assert result is not None and len(result["evaluations"]) == 2
    assert set(result["to_target"]) == {
        "target", "reached", "fires", "timesteps", "seconds", "learning_seconds", "learning_cpu_seconds"
    }  # fmt: skip
    assert result["final_model"]["episodes"] == 3 and result["demo_fires"] == 2
    assert "both_tuned" in summarize("guidance", tmp_path)
    pytest.importorskip("matplotlib")
    from sb3_wildfire.experiments import plot_guidance

    assert plot_guidance(tmp_path, tmp_path / "guidance.png").read_bytes()[:4] == b"\x89PNG"
    assert plot_guidance(tmp_path, tmp_path / "steps.png", x="timesteps").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ValueError, match="`x` must be one of"):
        plot_guidance(tmp_path, tmp_path / "bad.png", x="seconds")
    with pytest.raises(ValueError, match="`guidance` has keys"):
        Job(experiment="guidance", config="x", seed=0, guidance={"guide_rate": 1})


def _cli(*args, cwd, module="sb3_wildfire.cli", check=True):
    import os
    import subprocess
    import sys

    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}
    result = subprocess.run(
        [sys.executable, "-m", module, *map(str, args)], cwd=cwd, env=env, capture_output=True, text=True, timeout=600
    )
    if check and result.returncode != 0:
        raise AssertionError(f"exit {result.returncode}\n{result.stdout}\n{result.stderr}")
    return result


def test_cli_trains_a_guided_model_that_evaluate_and_render_take(tmp_path):
    flags = ["--grid-size", "8", "--n-drones", "3", "--max-cycles", "50"]
    result = _cli(
        "train",
        "--timesteps",
        "300",
        "--n-envs",
        "1",
        "--eval-freq",
        "150",
        "--eval-episodes",
        "2",
        "--checkpoint-freq",
        "150",
        "--hyperparams",
        '{"learning_starts": 20, "buffer_size": 2000, "policy_kwargs": {"net_arch": [8]}}',
        "--guide",
        "oracle",
        "--guide-fraction",
        "0.5",
        "--demo-fires",
        "2",
        "--protect-demos",
        "--pretrain-steps",
        "30",
        *flags,
        cwd=tmp_path,
    )
    run_dir = tmp_path / result.stdout.strip().splitlines()[-1]
    assert run_dir.name == "guided-dqn_1"
    hyperparams = json.loads((run_dir / "config.json").read_text())["hyperparams"]
    assert (hyperparams["guide"], hyperparams["guide_fraction"], hyperparams["demo_fires"]) == ("oracle", 0.5, 2)
    assert hyperparams["pretrain_steps"] == 30
    assert hyperparams["protect_demos"] is True
    scored = json.loads(_cli("evaluate", run_dir / "final_model.zip", "--episodes", "3", "--json", cwd=tmp_path).stdout)
    assert scored["episodes"] == 3
    _cli("render", run_dir / "final_model.zip", "--output", tmp_path / "fire.gif", cwd=tmp_path)
    assert (tmp_path / "fire.gif").read_bytes()[:3] == b"GIF"
    resumed = _cli("train", "--resume", run_dir, "--timesteps", "450", cwd=tmp_path)
    assert "450 in all" in resumed.stdout
    for bad, message in (
        (["--guide-fraction", "1.5"], "must be a finite float in [0.0, 1.0]"),
        (["--guide", "teacher"], "invalid choice: 'teacher'"),
        (["--demo-fires", "3"], "needs a heuristic"),
        (["--algo", "ppo", "--guide", "greedy"], "works with `algo` ['dqn', 'qrdqn']"),
        (["--resume", run_dir, "--guide", "greedy"], "drop --guide"),
    ):
        failed = _cli("train", "--timesteps", "10", *bad, cwd=tmp_path, check=False)
        assert failed.returncode == 2 and message in failed.stderr.strip().splitlines()[-1], (bad, failed.stderr)


def test_rl_zoo3_trains_guided_dqn_from_its_yaml(tmp_path):
    pytest.importorskip("rl_zoo3")
    from pathlib import Path

    import yaml

    config = Path(__file__).resolve().parents[1] / "zoo_configs" / "guided-dqn.yml"
    block = yaml.safe_load(config.read_text())["sb3_wildfire/Wildfire-v0"]
    assert (block["guide"], block["guide_fraction"], block["demo_fires"]) == ("oracle", 0.5, 50)
    _cli(
        "--algo",
        "guided-dqn",
        "--env",
        "sb3_wildfire/Wildfire-v0",
        "--gym-packages",
        "sb3_wildfire.zoo",
        "--conf-file",
        config,
        "-n",
        "400",
        "--eval-freq",
        "-1",
        "-f",
        "logs",
        "--seed",
        "0",
        "--env-kwargs",
        "grid_size:8",
        "max_cycles:50",
        "--hyperparams",
        "demo_fires:2",
        "n_envs:1",
        cwd=tmp_path,
        module="sb3_wildfire.zoo",
    )
    model = tmp_path / "logs" / "guided-dqn" / "sb3_wildfire-Wildfire-v0_1" / "sb3_wildfire-Wildfire-v0.zip"
    loaded = load_model(model)
    assert type(loaded) is GuidedDQN and loaded.guide == "oracle" and len(loaded.demo_lengths) == 2


def test_guidance_keys_in_hyperparams_turn_guidance_on(tmp_path):
    """A guided search's best trial (`tune --guided --show-best`) trains through --hyperparams as the flags do."""
    params = {k: v for k, v in SMALL.items() if k != "device"}
    model, run_dir = train(
        "dqn",
        n_envs=1,
        total_timesteps=60,
        env_kwargs=ENV,
        hyperparams={**params, "guide": "greedy", "guide_fraction": 0.25},
        output=tmp_path,
        checkpoint_freq=0,
        eval_freq=0,
        verbose=0,
    )
    assert type(model) is GuidedDQN and (model.guide, model.guide_fraction) == ("greedy", 0.25)
    assert run_dir.name == "guided-dqn_1"


@pytest.mark.parametrize(
    "preset, params",
    [
        (
            "tuned",
            {
                "exploration_final_eps": 0.1,
                "learning_rate": 1e-4,
                "gamma": 0.9,
                "batch_size": 32,
                "gradient_steps": 2,
                "target_update_interval": 5000,
            },
        ),
        ("paper", {"exploration_final_eps": 0.2, "learning_rate": 1e-4, "gamma": 0.9, "batch_size": 16}),
    ],
)
def test_a_guided_search_trial_trains_guided_dqn(preset, params):
    optuna = pytest.importorskip("optuna")
    from sb3_wildfire.tune import objective

    guidance = {"guide": "oracle", "guide_fraction": 0.5, "demo_fires": 10, "margin_weight": 1.0, "pretrain_steps": 0}
    trial = optuna.trial.FixedTrial({**params, **guidance})
    # DQN would refuse the guidance keywords: the trial trains guided-dqn
    score = objective(trial, timesteps=120, n_envs=1, eval_episodes=2, env_kwargs=ENV, guided=True, preset=preset)
    assert 0.0 <= score <= 1.0 and trial.user_attrs["timesteps"] == 120


def test_every_signature_with_guidance_keywords_has_the_same_defaults():
    """The keywords are spelled out in each signature (SB3's style); GUIDE_KWARGS is the one list they follow."""
    import inspect

    pytest.importorskip("sb3_contrib")
    from sb3_wildfire import guidance
    from sb3_wildfire.guidance.config import GUIDE_KWARGS, check_guidance
    from sb3_wildfire.runs.train import train

    for function in (check_guidance, GuidedDQN.__init__, guidance.GuidedQRDQN.__init__, train):
        parameters = inspect.signature(function).parameters
        defaults = {name: parameters[name].default for name in GUIDE_KWARGS if name in parameters}
        assert defaults == {name: GUIDE_KWARGS[name] for name in defaults}, function.__qualname__
        assert set(GUIDE_KWARGS) - set(defaults) <= {"margin"}, function.__qualname__  # train keeps margin's default


def test_demonstrations_are_appended_in_place_not_copied_at_every_step():
    from gymnasium import spaces

    from sb3_wildfire.guidance import DemoReplayBuffer

    observation_space = spaces.Box(-1.0, 1.0, (6,), dtype=np.float32)
    buffer = DemoReplayBuffer(100, observation_space, spaces.Discrete(8), device="cpu", n_envs=5)
    rng = np.random.default_rng(0)
    steps, drones, copies = 4000, 5, 0
    previous = buffer.demo_observations
    for step in range(steps):  # one vector step of 5 drones at a time, as play_demonstrations appends them
        obs = rng.random((drones, 6), dtype=np.float32)
        buffer.add_demonstrations(obs, obs + 1, np.full(drones, step % 8), np.ones(drones), np.zeros(drones), np.zeros(drones))
        copies += not np.shares_memory(previous, buffer.demo_observations) if len(previous) else 0
        previous = buffer.demo_observations
    assert buffer.n_demos == steps * drones and len(buffer.demo_actions) == steps * drones
    assert copies <= 10  # the storage doubles: log2(20,000 / 1,024) copies, where np.concatenate made one per step
    assert buffer.demo_observations.dtype == np.float32 and buffer.demo_actions[-1, 0] == (steps - 1) % 8
    np.testing.assert_array_equal(buffer.demo_next_observations[-drones:], obs + 1)
    buffer.demo_rewards = np.zeros(3, dtype=np.float32)  # a checkpoint's array replaces the storage
    assert buffer.n_demos == 3
