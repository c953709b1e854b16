"""The mixed vector env: forests of several grid and team sizes as one SB3 VecEnv, scaled to its largest grid."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import random_actions, seeded_rollout
from stable_baselines3 import DQN
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecEnv

from sb3_wildfire import make_vec_env
from sb3_wildfire.algos.torch_layers import ScaledObservation, rescaled
from sb3_wildfire.envs.mixed import MixedWildfireVecEnv, env_configs, split_counts, split_env_kwargs
from sb3_wildfire.envs.vec_env import WildfireVecEnv

torch.set_num_threads(1)

MIX = {"grid_size": [8, 12], "n_drones": [1, 2], "max_cycles": 60}


def test_configs_are_zipped_and_forests_split_evenly():
    assert split_env_kwargs({"grid_size": [8, 12], "n_drones": 3, "max_cycles": 9}) == [
        {"grid_size": 8, "n_drones": 3, "max_cycles": 9},
        {"grid_size": 12, "n_drones": 3, "max_cycles": 9},
    ]
    assert split_env_kwargs({"grid_size": 8}) == [{"grid_size": 8}]
    assert split_counts(5, 2) == [3, 2] and split_counts(8, 4) == [2, 2, 2, 2]
    env = make_vec_env(n_envs=5, seed=0, **MIX)
    assert isinstance(env, MixedWildfireVecEnv) and isinstance(env, VecEnv)
    assert [sub.n_forests for sub in env.envs] == [3, 2]
    assert [(c.grid_size, c.n_drones) for c in env.configs] == [(8, 1), (12, 2)]
    assert env.num_envs == 3 * 1 + 2 * 2 and env.n_forests == 5
    assert env.forest_starts.tolist() == [0, 1, 2, 3, 5]
    assert env.reference_config.grid_size == 12
    assert env.observation_space == env.envs[1].observation_space  # the largest grid's space
    assert env.get_attr("n_drones") == [1, 1, 1, 2, 2, 2, 2]
    # a plain env keeps its one forest per n_drones slots
    assert make_vec_env(n_envs=2, grid_size=8, n_drones=3).forest_starts.tolist() == [0, 3]


def test_observations_are_the_sub_envs_in_units_of_the_largest_grid():
    env = make_vec_env(n_envs=3, seed=1, **MIX)
    obs = env.reset()
    assert obs.shape == (4, 15) and obs.dtype == np.float32  # two 8x8 forests of 1 drone, one 12x12 of 2
    raw_small = env.envs[0].sim.observations.reshape(-1, 15)
    raw_large = env.envs[1].sim.observations.reshape(-1, 15)
    np.testing.assert_array_equal(obs[:2, :5], raw_small[:, :5] * np.float32(12 / 8))
    np.testing.assert_array_equal(obs[:2, 5:], raw_small[:, 5:])
    np.testing.assert_array_equal(obs[2:], raw_large)
    rng = np.random.default_rng(0)
    space, fires = env.observation_space, 0
    for _ in range(120):
        obs, rewards, dones, infos = env.step(random_actions(rng, env))
        assert obs.shape == (4, 15) and rewards.dtype == np.float32 and dones.dtype == np.bool_ and len(infos) == 4
        assert all(space.contains(row) for row in obs)
        assert dones[2] == dones[3]  # the two drones of the 12x12 forest finish together
        for slot, info in enumerate(infos):
            assert rewards[slot] == pytest.approx(info["reward_clean"] + info["reward_temperature"] + info["reward_help"])
            if dones[slot]:
                assert set(info) >= {"terminal_observation", "score", "episode", "episode_components"}
                assert space.contains(info["terminal_observation"])
                assert info["episode"]["l"] == info["episode_length"]
            else:
                assert "terminal_observation" not in info
        fires += int(dones[env.forest_starts].sum())
    assert fires >= 3


@pytest.mark.filterwarnings("ignore:`max_cycles`")
def test_terminal_observation_is_scaled_like_the_observations():
    env = make_vec_env(n_envs=2, seed=2, grid_size=[8, 12], n_drones=1, max_cycles=3)
    plain = WildfireVecEnv(n_envs=1, seed=env.envs[0]._seeds[0], grid_size=8, n_drones=1, max_cycles=3)
    np.testing.assert_array_equal(env.reset()[0, 5:], plain.reset()[0, 5:])
    for _ in range(3):
        _, _, dones, infos = env.step(np.zeros(2, dtype=np.int64))
        _, _, _, plain_infos = plain.step(np.zeros(1, dtype=np.int64))
    assert dones.all() and all(info["TimeLimit.truncated"] for info in infos)
    terminal, plain_terminal = infos[0]["terminal_observation"], plain_infos[0]["terminal_observation"]
    np.testing.assert_array_equal(terminal[:5], plain_terminal[:5] * np.float32(12 / 8))
    np.testing.assert_array_equal(terminal[5:], plain_terminal[5:])
    assert env.observation_space.contains(terminal)


def test_seeded_runs_repeat_bit_for_bit():
    env = make_vec_env(n_envs=3, **MIX)
    first, second = seeded_rollout(env, 7, 100), seeded_rollout(env, 7, 100)
    assert first.tobytes() == second.tobytes()
    assert make_vec_env(n_envs=3, seed=7, **MIX).reset().tobytes() == first[0].tobytes()
    assert seeded_rollout(env, 8, 100)[0].tobytes() != first[0].tobytes()
    assert env.seed(7) == [7 + i for i in range(env.num_envs)]
    # each config draws from its own seed, derived from the mix's
    seeds = [sub._seeds[0] for sub in env.envs]
    assert len(set(seeds)) == 2 and seeds == [sub._seeds[0] for sub in make_vec_env(n_envs=3, seed=7, **MIX).envs]


def test_attributes_methods_and_masks_per_slot():
    env = make_vec_env(n_envs=3, seed=0, **MIX)  # slots 0, 1: two 8x8 forests; slots 2, 3: one 12x12 forest
    env.reset()
    assert env.reset_infos == [{} for _ in range(4)]
    assert env.get_attr("max_cycles", [0, 3]) == [60, 60]
    assert env.get_attr("render_mode", [1]) == [None]
    configs = env.get_attr("config", [0, 2])
    assert (configs[0].grid_size, configs[1].grid_size) == (8, 12)
    env.set_attr("max_cycles", 70, indices=[2, 3])  # the 12x12 config, whole
    assert env.get_attr("max_cycles") == [60, 60, 70, 70]
    with pytest.raises(ValueError, match="every slot of a config"):
        env.set_attr("max_cycles", 80, indices=[0])
    env.set_attr("max_cycles", 90)
    assert env.get_attr("max_cycles") == [90] * 4
    assert env.env_is_wrapped(gym.Wrapper) == [False] * 4
    assert env.env_is_wrapped(Monitor, indices=[1, 3]) == [True, True]
    masks = env.action_masks()
    assert masks.shape == (4, 8) and masks.dtype == np.bool_
    np.testing.assert_array_equal(masks[2:], env.envs[1].action_masks())
    rows = env.env_method("action_masks", indices=[3, 0])
    np.testing.assert_array_equal(np.stack(rows), masks[[3, 0]])
    assert env.env_method("get_attr", "n_drones", indices=[0, 2]) == [[1, 1], [2, 2]]
    with pytest.raises(IndexError):
        env.get_attr("n_drones", indices=[4])


def test_render_rgb_array():
    env = make_vec_env(n_envs=2, seed=0, grid_size=[8, 10], n_drones=1, render_mode="rgb_array")
    env.reset()
    images = env.get_images()
    assert len(images) == 2 and all(image.ndim == 3 for image in images)
    assert env.render().dtype == np.uint8
    env.close()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"grid_size": [8, 12, 16], "n_drones": [1, 2]}, "one length"),
        ({"grid_size": [], "n_drones": 1}, "non-empty list"),
        ({"grid_size": [8, 8], "n_drones": 1}, "must differ"),
        ({"grid_size": [8, 3], "n_drones": 1}, "grid_size"),
        ({"grid_size": [8, 12], "n_drones": [1, 0]}, "n_drones"),
        ({"n_envs": 1, "grid_size": [8, 12], "n_drones": 1}, "at least the number of configs"),
    ],
)
def test_bad_mixes_are_refused(kwargs, message):
    kwargs = {"n_envs": 2, **kwargs}
    with pytest.raises(ValueError, match=message):
        make_vec_env(**kwargs)


def test_configs_of_other_features_are_refused():
    with pytest.raises(ValueError, match="same features"):
        MixedWildfireVecEnv(2, [{"grid_size": 8, "n_drones": 1}, {"grid_size": 12, "n_drones": 1, "wind_speed": 5.0}])
    assert [c.grid_size for c in env_configs({"grid_size": [8, 12], "n_drones": 1})] == [8, 12]
    with pytest.raises(ValueError, match="bound their features alike"):
        MixedWildfireVecEnv(2, [{"grid_size": 8, "n_drones": 1}, {"grid_size": 12, "n_drones": 1, "max_temperature": 50.0}])
    with pytest.raises(ValueError, match="wrappers"):
        make_vec_env(n_envs=2, wrappers=[], grid_size=[8, 12])
    with pytest.raises(ValueError, match="configs"):
        MixedWildfireVecEnv(2, [])


def test_stepping_before_reset_and_bad_actions_are_refused():
    env = make_vec_env(n_envs=2, grid_size=[8, 12], n_drones=1)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, dtype=np.int64))
    env.reset()
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        env.step(np.zeros(3, dtype=np.int64))
    with pytest.raises(ValueError, match="integers"):
        env.step(np.full(2, 8))


def test_a_grid_relative_model_sees_each_slot_as_on_its_own_grid():
    """Actions on the mix's slots of grid g are the model's actions, rescaled for g, on the plain env's observations."""
    env = make_vec_env(n_envs=4, seed=3, grid_size=[8, 12], n_drones=[2, 1])
    policy_kwargs = {"features_extractor_class": ScaledObservation, "features_extractor_kwargs": {"scale": "grid"}}
    model = DQN("MlpPolicy", env, policy_kwargs=policy_kwargs, learning_starts=0, seed=0, device="cpu")
    assert model.policy.q_net.features_extractor.grid_size == 12
    obs = env.reset()
    rng = np.random.default_rng(1)
    for _ in range(30):
        mixed_actions, _ = model.predict(obs, deterministic=True)
        plain = env.envs[0].sim.observations.reshape(-1, 15)  # the 8x8 forests as a plain env gives them
        with torch.no_grad():
            mixed_q = model.q_net(torch.as_tensor(obs[:4]))
        with pytest.warns(UserWarning, match="grid 12 to grid 8"), rescaled(model, 8):
            plain_actions, _ = model.predict(plain, deterministic=True)
            with torch.no_grad():
                plain_q = model.q_net(torch.as_tensor(plain))
        np.testing.assert_allclose(mixed_q.numpy(), plain_q.numpy(), rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(mixed_actions[:4], plain_actions)
        # the 12x12 slots are the plain env's own observations
        np.testing.assert_array_equal(obs[4:], env.envs[1].sim.observations.reshape(-1, 15))
        actions = rng.integers(8, size=env.num_envs)
        obs = env.step(actions)[0]


def test_dqn_learns_on_a_mix():
    env = make_vec_env(n_envs=2, seed=0, grid_size=[8, 12], n_drones=[1, 2], max_cycles=30)
    model = DQN("MlpPolicy", env, learning_starts=50, buffer_size=500, batch_size=16, seed=0, device="cpu")
    model.learn(300)
    assert model.num_timesteps >= 300
    assert isinstance(env.envs[0], WildfireVecEnv)
