"""make_vec_env's second backend: SuperSuit's wrappers on the PettingZoo env, flattened by SuperSuit."""

from __future__ import annotations

import numpy as np
import pytest
import supersuit as ss
from stable_baselines3 import DQN
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_wildfire import make_vec_env, parallel_env
from sb3_wildfire.callbacks import WildfireMetricsCallback
from sb3_wildfire.envs.supersuit_vec_env import SuperSuitVecEnv
from sb3_wildfire.envs.vec_env import WildfireVecEnv

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")
SMALL = {"grid_size": 10, "max_cycles": 40}


def _pettingzoo_fires(seed, actions, **kwargs):
    """Play the PettingZoo env with ``actions``, resetting with ``seed`` once: observations, rewards, final infos."""
    env = parallel_env(**kwargs)
    observations, _ = env.reset(seed=seed)
    obs, rewards, finals = [np.stack(list(observations.values()))], [], []
    for step_actions in actions:
        observations, reward, _, _, infos = env.step(dict(zip(env.agents, step_actions.tolist(), strict=True)))
        rewards.append([reward[a] for a in env.possible_agents])
        if not env.agents:
            finals.append(infos["drone_0"])
            observations, _ = env.reset()
        obs.append(np.stack([observations[a] for a in env.possible_agents]))
    return np.stack(obs), np.array(rewards, dtype=np.float32), finals


def test_without_wrappers_each_forest_is_the_pettingzoo_env_and_keeps_its_last_info():
    actions = np.random.default_rng(0).integers(8, size=(300, 2, 5))
    venv = make_vec_env(n_envs=2, seed=7, wrappers=[], **SMALL)
    assert isinstance(venv, SuperSuitVecEnv) and venv.num_envs == 10
    obs = [venv.reset()]
    rewards, finals = [], {0: [], 1: []}
    for step_actions in actions:
        observation, reward, dones, infos = venv.step(step_actions.reshape(-1))
        obs.append(observation)
        rewards.append(reward)
        for forest in (0, 1):
            if dones[5 * forest]:
                info = infos[5 * forest]
                assert set(info) >= {"terminal_observation", "episode", "episode_components", "TimeLimit.truncated"}
                finals[forest].append(info)
    obs, rewards = np.stack(obs), np.stack(rewards)
    for forest in (0, 1):  # forest k is the PettingZoo env reset with seed + k, SuperSuit's rule
        pz_obs, pz_rewards, pz_finals = _pettingzoo_fires(7 + forest, actions[:, forest], **SMALL)
        slots = slice(5 * forest, 5 * forest + 5)
        np.testing.assert_array_equal(obs[:, slots], pz_obs)
        np.testing.assert_array_equal(rewards[:, slots], pz_rewards)
        assert len(pz_finals) >= 5
        # the last step's score, not the next fire's first (SuperSuit alone would merge the reset info over it)
        assert [f["score"] for f in finals[forest]] == [f["score"] for f in pz_finals]
        assert [f["episode"]["l"] for f in finals[forest]] == [f["episode_length"] for f in pz_finals]


def test_dqn_trains_on_stacked_frames_with_the_metrics_and_sb3_evaluates_it(tmp_path):
    wrappers = [lambda env: ss.frame_stack_v1(env, 3), ss.pad_observations_v0]
    venv = make_vec_env(n_envs=2, seed=0, wrappers=wrappers, **SMALL)
    assert venv.observation_space.shape == (45,)
    model = DQN("MlpPolicy", venv, seed=0, learning_starts=100, buffer_size=2_000, device="cpu", tensorboard_log=str(tmp_path))
    metrics = WildfireMetricsCallback()
    model.learn(2_000, callback=metrics)
    assert model.num_timesteps >= 2_000 and metrics.n_fires >= 10 and len(model.ep_info_buffer) >= 10
    assert all(0.0 <= score <= 1.0 for score in metrics.recent_scores)
    rewards, lengths = evaluate_policy(model, venv, n_eval_episodes=10, return_episode_rewards=True)
    assert len(rewards) == 10 and all(1 <= length <= 40 for length in lengths)

    # seeded: the same run again is the same
    def seeded_run():
        env = make_vec_env(n_envs=2, seed=0, wrappers=wrappers, **SMALL)
        run = DQN("MlpPolicy", env, seed=0, learning_starts=100, buffer_size=2_000, device="cpu")
        return run.learn(2_000)

    again, first = seeded_run(), seeded_run()
    for a, b in zip(again.policy.parameters(), first.policy.parameters(), strict=True):
        assert np.array_equal(a.detach().numpy(), b.detach().numpy())


def test_the_backend_is_chosen_by_wrappers_and_checks_them():
    assert isinstance(make_vec_env(n_envs=1, **SMALL), WildfireVecEnv)
    with pytest.raises(TypeError, match=r"`wrappers\[0\]` must be a function"):
        make_vec_env(n_envs=1, wrappers=["frame_stack"], **SMALL)
    with pytest.raises(TypeError, match="`wrappers` must be a list"):
        make_vec_env(n_envs=1, wrappers="frame_stack", **SMALL)
    with pytest.raises(ValueError, match="n_envs"):
        make_vec_env(n_envs=0, wrappers=[], **SMALL)
