"""Every discrete-action algorithm of SB3 and sb3-contrib on every road: train, save, load, resume, evaluate, render."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from sb3_wildfire.algos import ALGORITHMS, ALGOS, algo_names
from sb3_wildfire.evaluation import evaluate
from sb3_wildfire.evaluation.episodes import record_episode
from sb3_wildfire.runs.model_files import algo_of_model_file, load_model
from sb3_wildfire.runs.train import resume, train

torch.set_num_threads(1)

ENV = {"grid_size": 8, "max_cycles": 60}
#: Small settings per algorithm, so that a test run makes a few updates in a second or two.
SMALL = {
    "dqn": {"learning_starts": 50, "buffer_size": 5_000, "batch_size": 32, "target_update_interval": 200},
    "qrdqn": {"learning_starts": 50, "buffer_size": 5_000, "batch_size": 32, "target_update_interval": 200},
    "ppo": {"n_steps": 64, "batch_size": 160, "n_epochs": 2},
    "ppo-mask": {"n_steps": 64, "batch_size": 160, "n_epochs": 2},
    "ppo-lstm": {"n_steps": 64, "batch_size": 160, "n_epochs": 2},
    "a2c": {"n_steps": 8},
    "trpo": {"n_steps": 64, "batch_size": 160, "n_critic_updates": 2},
    "ars": {"n_delta": 2, "n_top": 1, "n_eval_episodes": 5},
}
STEPS = 640  # a multiple of every rollout above (64 steps x 5 slots; ARS's updates are longer: it runs them whole)


def test_every_plain_algorithm_has_a_preset_a_search_space_and_a_test():
    assert set(algo_names()) - {"mappo"} == set(SMALL)
    for name in SMALL:
        assert ALGORITHMS[name].sampler is not None
    assert ALGORITHMS["ppo-lstm"].recurrent and ALGORITHMS["ppo-mask"].masked


def _train(algo, folder, total, **kwargs):
    return train(
        algo, n_envs=1, total_timesteps=total, seed=3, env_kwargs=ENV, hyperparams=SMALL[algo], output=folder,
        eval_freq=0, verbose=0, **kwargs,
    )  # fmt: skip


def _weights(model):
    return {key: value.clone() for key, value in model.policy.state_dict().items()}


@pytest.mark.parametrize("algo", sorted(SMALL))
def test_train_save_load_resume_evaluate_and_render(tmp_path, algo):
    model, run = _train(algo, tmp_path / "a", 2 * STEPS, checkpoint_freq=STEPS)
    assert type(model) is ALGOS[algo]
    # the saved model names its algorithm and loads through the safe loader, weights and all
    final = run / "final_model.zip"
    assert algo_of_model_file(final) == algo
    loaded = load_model(final)
    assert type(loaded) is ALGOS[algo] and loaded.wildfire["algo"] == algo
    for key, value in _weights(model).items():
        assert torch.equal(loaded.policy.state_dict()[key], value), key
    # it evaluates and renders (a recurrent policy with its state, a maskable one with its masks)
    result = evaluate(loaded, 3, seed=5, **ENV)
    assert result.n_episodes == 3 and np.all((result.scores >= 0) & (result.scores <= 1))
    frames, info = record_episode(loaded, seed=5, **ENV)
    assert len(frames) == info["episode_length"] + 1
    # a resume from the first checkpoint repeats the uninterrupted run bit for bit
    copy = tmp_path / "b" / run.name
    shutil.copytree(run, copy)
    checkpoints = sorted((copy / "checkpoints").glob("model_*_steps.zip"), key=lambda p: int(p.stem.split("_")[1]))
    assert len(checkpoints) >= 2
    first = int(checkpoints[0].stem.split("_")[1])
    for file in (copy / "checkpoints").iterdir():
        steps = file.stem.split("_")[-2] if file.stem.endswith("_steps") else None
        if steps is not None and int(steps) > first:
            file.unlink()
    (copy / "final_model.zip").unlink()
    resumed, _ = resume(copy, verbose=0)
    assert resumed.num_timesteps == model.num_timesteps
    for key, value in _weights(model).items():
        assert torch.equal(resumed.policy.state_dict()[key], value), key
    config = json.loads((copy / "config.json").read_text())
    assert config["algo"] == algo and config["resumes"][0]["from_timesteps"] == first


def test_reward_normalization_trains_on_scaled_rewards_and_resumes_exactly(tmp_path):
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_wildfire.runs import reward_normalizer_of

    hyperparams = {**SMALL["ppo"], "normalize_reward": True, "gamma": 0.9}
    model, run = train(
        "ppo", n_envs=1, total_timesteps=2 * STEPS, seed=3, env_kwargs=ENV, hyperparams=hyperparams,
        output=tmp_path / "a", checkpoint_freq=STEPS, eval_freq=0, verbose=0,
    )  # fmt: skip
    normalizer = reward_normalizer_of(model)
    assert isinstance(normalizer, VecNormalize) and not normalizer.norm_obs and normalizer.norm_reward
    assert normalizer.gamma == 0.9 and normalizer.ret_rms.count == pytest.approx(2 * STEPS, abs=1)  # one per slot-step
    assert json.loads((run / "config.json").read_text())["hyperparams"]["normalize_reward"] is True
    # a resume from the first checkpoint wraps the env again, with the statistics of then, and repeats the run
    copy = tmp_path / "b" / run.name
    shutil.copytree(run, copy)
    for file in (copy / "checkpoints").iterdir():
        if f"_{2 * STEPS}_steps" in file.name:
            file.unlink()
    (copy / "final_model.zip").unlink()
    resumed, _ = resume(copy, verbose=0)
    for key, value in _weights(model).items():
        assert torch.equal(resumed.policy.state_dict()[key], value), key
    again = reward_normalizer_of(resumed)
    assert again.ret_rms.count == normalizer.ret_rms.count
    assert np.array_equal(again.ret_rms.var, normalizer.ret_rms.var)
    assert np.array_equal(again.returns, normalizer.returns)


def test_reward_normalization_is_refused_where_it_has_no_meaning(tmp_path):
    with pytest.raises(ValueError, match=r"normalize_reward.*True or False, got 1"):
        train("ppo", total_timesteps=64, hyperparams={"normalize_reward": 1}, output=tmp_path, verbose=0)
    with pytest.raises(ValueError, match=r"normalize_reward.*ARS has no discount"):
        train("ars", total_timesteps=64, hyperparams={"normalize_reward": True}, output=tmp_path, verbose=0)
    assert not any(tmp_path.iterdir())


def test_ars_counts_one_timestep_per_slot_step(tmp_path):
    # sb3-contrib's ARS adds the number of slots at every per-slot callback of evaluate_policy (5 x too many here)
    model, run = _train("ars", tmp_path, 1)
    fires = json.loads((run / "checkpoints" / f"model_{model.num_timesteps}_steps.json").read_text())["fires"]
    per_candidate = SMALL["ars"]["n_eval_episodes"]  # one drone episode per slot: one fire for the 5 drones
    candidates = 2 * SMALL["ars"]["n_delta"]
    assert fires == candidates * per_candidate // 5  # every candidate's fire was counted once
    # the timesteps are the drone-steps played: the candidates' episodes' lengths (ARS keeps its last update's)
    assert len(model.ep_info_buffer) == candidates * per_candidate
    assert model.num_timesteps == sum(info["l"] for info in model.ep_info_buffer)
    # a loaded model goes on from its own weights (sb3-contrib's load would search around a fresh policy)
    loaded = load_model(run / "final_model.zip")
    vector = torch.nn.utils.parameters_to_vector(loaded.policy.parameters()).detach()
    assert torch.equal(loaded.weights, vector)


def test_a_recurrent_policy_is_evaluated_with_its_state_as_a_hand_loop_carrying_it(tmp_path):
    from sb3_wildfire.envs.vec_env import WildfireVecEnv

    model, _ = _train("ppo-lstm", tmp_path, STEPS)
    forests = 4
    result = evaluate(model, forests, seed=11, env=WildfireVecEnv(n_envs=forests, **ENV))

    def hand_loop(carry_state):
        env = WildfireVecEnv(n_envs=forests, **ENV)
        env.seed(11)
        observations = env.reset()
        state, starts, scores, played = None, np.ones(env.num_envs, dtype=bool), {}, []
        while len(scores) < forests:
            actions, new_state = model.predict(observations, state=state, episode_start=starts, deterministic=True)
            state = new_state if carry_state else None
            played.append(actions.copy())
            observations, _, starts, infos = env.step(actions)
            for forest in np.flatnonzero(starts[::5]).tolist():
                scores.setdefault(forest, infos[forest * 5]["score"])
        return sorted(scores.values()), played

    carried, actions = hand_loop(carry_state=True)
    assert sorted(result.scores.tolist()) == carried
    forgetful = hand_loop(carry_state=False)[1]
    assert any(not np.array_equal(a, b) for a, b in zip(actions, forgetful, strict=False))  # the memory acts


def test_a_maskable_policy_gets_the_masks_and_never_leaves_the_grid(tmp_path, monkeypatch):
    from sb3_wildfire.envs.drones import MOVES
    from sb3_wildfire.envs.vec_env import WildfireVecEnv

    model, _ = _train("ppo-mask", tmp_path, STEPS)
    seen, given = [], []
    predict, env_masks = model.predict, WildfireVecEnv.action_masks

    def recorded_masks(self):
        given.append(env_masks(self))
        return given[-1]

    monkeypatch.setattr(WildfireVecEnv, "action_masks", recorded_masks)

    def spy(observation, state=None, episode_start=None, deterministic=False, action_masks=None):
        actions, state = predict(observation, state, episode_start, deterministic, action_masks=action_masks)
        seen.append((actions, action_masks))
        return actions, state

    monkeypatch.setattr(model, "predict", spy)
    evaluate(model, 2, seed=1, **ENV)
    assert len(given) == len(seen) and all(g is m for g, (_, m) in zip(given, seen, strict=True))  # fresh masks
    assert not np.concatenate(given).all()  # drones on the border had moves masked
    record_episode(model, seed=2, **ENV)  # the PettingZoo env's masks, from each drone's info
    assert seen and all(masks is not None for _, masks in seen)
    for actions, masks in seen:
        assert masks.shape == (len(actions), len(MOVES)) and masks[np.arange(len(actions)), actions].all()


class _Plant:
    """A pickle that would write a file when unpickled: what a crafted model file would hide."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


@pytest.mark.parametrize("algo", ["ars", "ppo-lstm", "ppo-mask", "trpo"])
def test_a_crafted_file_of_a_new_algorithm_runs_no_code(tmp_path, algo):
    import base64
    import pickle

    from conftest import rewritten_model

    from sb3_wildfire.runs.model_files import ModelFileError

    _, run = _train(algo, tmp_path, STEPS if algo != "ars" else 1)
    planted = tmp_path / "planted"
    entry = "weights" if algo == "ars" else "policy_class"

    def plant(data):
        data[entry] = {":type:": "x", ":serialized:": base64.b64encode(pickle.dumps(_Plant(planted))).decode()}

    crafted = rewritten_model(tmp_path, "crafted", plant, source=run / "final_model.zip")
    if algo == "ars":  # ARS's weights are rebuilt from the policy's, never unpickled: the file loads
        loaded = load_model(crafted)
        assert torch.equal(loaded.weights, torch.nn.utils.parameters_to_vector(loaded.policy.parameters()).detach())
    else:
        with pytest.raises(ModelFileError, match=f"its '{entry}' entry cannot be loaded safely"):
            load_model(crafted)
    assert not planted.exists()
