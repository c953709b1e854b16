"""The parameter-sharing vector env: SB3's VecEnv contract, and equivalence with the PettingZoo env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import supersuit as ss
from conftest import random_actions, seeded_rollout
from stable_baselines3 import DQN
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecEnv

from sb3_wildfire import make_vec_env, parallel_env
from sb3_wildfire.envs.vec_env import WildfireVecEnv

SMALL = {"grid_size": 10, "max_cycles": 200}


def test_slots_and_spaces():
    env = make_vec_env(n_envs=3, seed=0, n_drones=4, grid_size=10)
    assert isinstance(env, VecEnv)
    assert env.num_envs == 12 and env.n_forests == 3 and env.n_drones == 4
    assert env.observation_space.shape == (15,) and env.action_space.n == 8
    obs = env.reset()
    assert obs.shape == (12, 15) and obs.dtype == np.float32
    # slot i is drone i % 4 of forest i // 4
    positions = env.sim.drones.positions
    for slot in range(12):
        forest, drone = divmod(slot, 4)
        np.testing.assert_array_equal(obs[slot, 0:2], np.array([5, 5]) - positions[forest, drone])


def test_step_contract():
    env = make_vec_env(n_envs=4, seed=1, **SMALL)
    env.reset()
    rng = np.random.default_rng(0)
    finished = 0
    for _ in range(400):
        obs, rewards, dones, infos = env.step(random_actions(rng, env))
        assert obs.shape == (20, 15) and rewards.dtype == np.float32
        assert dones.dtype == np.bool_ and isinstance(infos, list) and len(infos) == 20
        for slot, info in enumerate(infos):
            assert rewards[slot] == pytest.approx(info["reward_clean"] + info["reward_temperature"] + info["reward_help"])
            assert info["TimeLimit.truncated"] in (False, True)
            if dones[slot]:
                assert set(info) >= {"terminal_observation", "score", "burned_fraction", "episode_length", "episode"}
                assert info["terminal_observation"].shape == (15,)
                assert env.observation_space.contains(info["terminal_observation"])
                assert info["episode"]["l"] == info["episode_length"]
            else:
                assert "terminal_observation" not in info and "score" not in info
        # the five slots of a forest finish together
        assert np.all(dones.reshape(4, 5) == dones.reshape(4, 5)[:, :1])
        finished += int(dones[::5].sum())
    assert finished > 4


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_only_the_finished_forest_resets():
    env = make_vec_env(n_envs=2, seed=3, grid_size=10, max_cycles=5)
    env.reset()
    for _ in range(3):
        env.step(np.zeros(10, dtype=np.int64))
    env.sim.lengths[0] = 0  # forest 0 is now two steps younger than forest 1
    density = env.sim.forest.density.copy()
    for _ in range(2):
        obs, _, dones, infos = env.step(np.zeros(10, dtype=np.int64))
    assert not dones[:5].any() and dones[5:].all()
    assert all(info["TimeLimit.truncated"] for info in infos[5:])
    assert env.sim.lengths.tolist() == [2, 0]
    np.testing.assert_array_equal(env.sim.forest.density[0], density[0])  # forest 0 untouched
    assert not np.array_equal(env.sim.forest.density[1], density[1])  # forest 1 has a new map
    assert np.count_nonzero(env.sim.forest.cells[1] == 1) == 9  # and a fresh 3x3 fire
    np.testing.assert_array_equal(obs[5:], env.sim.drones.observe(env.sim.forest.temperature)[1])
    assert not np.array_equal(infos[5]["terminal_observation"], obs[5])


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_truncation_flag_only_on_time_limit():
    env = make_vec_env(n_envs=1, seed=0, grid_size=10, max_cycles=3)
    env.reset()
    for _ in range(3):
        _, _, dones, infos = env.step(np.zeros(5, dtype=np.int64))
    assert dones.all() and all(info["TimeLimit.truncated"] for info in infos)


def test_seed_then_reset_repeats():
    env = make_vec_env(n_envs=2, **SMALL)
    first, second = seeded_rollout(env, 7, 150), seeded_rollout(env, 7, 150)
    assert first.tobytes() == second.tobytes()
    assert env.seed(7) == [7 + i for i in range(10)]
    other = make_vec_env(n_envs=2, seed=8, **SMALL)
    assert other.reset().tobytes() != first[0].tobytes()


def test_reset_infos_and_attributes():
    env = make_vec_env(n_envs=2, seed=0, grid_size=8)
    env.reset()
    assert env.reset_infos == [{} for _ in range(10)]
    assert env.get_attr("n_drones") == [5] * 10
    assert env.get_attr("max_cycles", [0, 3]) == [500, 500]
    env.set_attr("max_cycles", 50)
    assert env.max_cycles == 50 and env.sim.max_cycles == 50
    with pytest.raises(ValueError, match="must target every slot"):
        env.set_attr("max_cycles", 60, indices=[0])
    with pytest.raises(ValueError, match="max_cycles"):
        env.set_attr("max_cycles", 0)
    assert env.env_is_wrapped(gym.Wrapper) == [False] * 10
    assert env.env_is_wrapped(Monitor) == [True] * 10  # the episode statistics are Monitor's
    assert env.env_method("get_attr", "n_drones", indices=[1, 2]) == [[5] * 10, [5] * 10]
    with pytest.raises(IndexError):
        env.get_attr("n_drones", indices=[10])


def test_render_rgb_array():
    env = make_vec_env(n_envs=2, seed=0, grid_size=8, render_mode="rgb_array")
    env.reset()
    images = env.get_images()
    assert len(images) == 10 and images[0].ndim == 3
    assert env.render().dtype == np.uint8
    with pytest.raises(ValueError, match="render_mode"):
        make_vec_env(render_mode="ansi")


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"n_envs": 0}, "n_envs"),
        ({"n_envs": 2.5}, "n_envs"),
        ({"seed": -1}, "seed"),
        ({"n_drones": 0}, "n_drones"),
        ({"grid_size": 3}, "grid_size"),
    ],
)
def test_bad_arguments(kwargs, message):
    with pytest.raises((ValueError, TypeError), match=message):
        make_vec_env(**kwargs)


def test_bad_actions():
    env = make_vec_env(n_envs=1, seed=0)
    env.reset()
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3, dtype=np.int64))
    with pytest.raises(ValueError, match=r"integers in \[0, 7\]"):
        env.step(np.full(5, -1))
    with pytest.raises(ValueError, match=r"integers in \[0, 7\]"):
        env.step(np.full(5, 1.5))


# ------------------------------------------------------------------ equivalences
def pettingzoo_rollout(kwargs, seed, actions):
    par = parallel_env(**kwargs)
    observations, _ = par.reset(seed=seed)
    out = [np.stack([observations[a] for a in par.possible_agents])]
    rewards, dones = [], []
    for step_actions in actions:
        if not par.agents:
            observations, _ = par.reset()
            out[-1] = np.stack([observations[a] for a in par.possible_agents])  # auto-reset, as a VecEnv does
        obs, rew, term, trunc, _ = par.step(dict(zip(par.possible_agents, step_actions.tolist(), strict=True)))
        done = all(term.values()) or all(trunc.values())
        rewards.append([rew[a] for a in par.possible_agents])
        dones.append([done] * len(par.possible_agents))
        out.append(np.stack([obs[a] for a in par.possible_agents]))
        if done:
            observations, _ = par.reset()
            out[-1] = np.stack([observations[a] for a in par.possible_agents])
    return np.stack(out), np.array(rewards), np.array(dones)


def vec_rollout(env, actions):
    out = [env.reset()]
    rewards, dones = [], []
    for step_actions in actions:
        obs, rew, done, _ = env.step(step_actions)
        out.append(obs)
        rewards.append(rew)
        dones.append(done)
    return np.stack(out), np.array(rewards), np.array(dones)


def test_equivalent_to_the_pettingzoo_env():
    kwargs = {"grid_size": 12}
    actions = np.random.default_rng(0).integers(8, size=(600, 5))
    pz_obs, pz_rewards, pz_dones = pettingzoo_rollout(kwargs, 5, actions)
    obs, rewards, dones = vec_rollout(make_vec_env(n_envs=1, seed=5, **kwargs), actions)
    assert pz_dones.sum() >= 10  # several fires, so resets are compared too
    np.testing.assert_array_equal(obs, pz_obs)
    np.testing.assert_array_equal(rewards, pz_rewards.astype(np.float32))
    np.testing.assert_array_equal(dones, pz_dones)


def test_equivalent_to_supersuit_pipeline():
    kwargs = {"grid_size": 12}
    actions = np.random.default_rng(1).integers(8, size=(600, 5))
    vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(parallel_env(**kwargs)), 1, num_cpus=0, base_class="gymnasium")
    observation, _ = vec.reset(seed=9)
    ss_obs, ss_rewards, ss_dones = [observation], [], []
    for step_actions in actions:
        observation, reward, terminated, truncated, _ = vec.step(step_actions)
        ss_obs.append(observation)
        ss_rewards.append(reward)
        ss_dones.append(terminated | truncated)
    obs, rewards, dones = vec_rollout(make_vec_env(n_envs=1, seed=9, **kwargs), actions)
    assert np.sum(ss_dones) >= 10
    np.testing.assert_array_equal(obs, np.stack(ss_obs))
    np.testing.assert_allclose(rewards, np.stack(ss_rewards), rtol=1e-6)
    np.testing.assert_array_equal(dones, np.stack(ss_dones))


def test_pettingzoo_env_works_through_supersuit_for_sb3():
    vec = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(parallel_env(grid_size=10)), 2, num_cpus=0, base_class="gymnasium"
    )
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (10, 15)


def test_dqn_builds_and_learns_with_a_seed():
    env = make_vec_env(n_envs=2, **SMALL)
    model = DQN("MlpPolicy", env, seed=0, learning_starts=50, buffer_size=2_000, train_freq=1, device="cpu")
    model.learn(600)
    assert model.num_timesteps >= 600
    assert len(model.ep_info_buffer) > 0 or model.replay_buffer.size() > 0


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_episode_statistics_reach_sb3():
    env = make_vec_env(n_envs=2, seed=0, grid_size=8, max_cycles=20)
    model = DQN("MlpPolicy", env, seed=0, learning_starts=10_000, buffer_size=2_000, device="cpu")
    model.learn(1_000)
    assert len(model.ep_info_buffer) >= 10
    info = model.ep_info_buffer[0]
    assert set(info) >= {"r", "l", "t"} and 1 <= info["l"] <= 20


def test_vec_env_class_is_exported():
    assert isinstance(make_vec_env(), WildfireVecEnv)


def test_sb3_evaluate_policy_counts_drone_episodes():
    env = make_vec_env(n_envs=2, seed=0, grid_size=8)
    model = DQN("MlpPolicy", env, seed=0, device="cpu")
    rewards, lengths = evaluate_policy(model, env, n_eval_episodes=20, return_episode_rewards=True, warn=True)
    assert len(rewards) == len(lengths) == 20  # ten drones' episodes = two fires per forest
    assert all(length >= 1 for length in lengths)


def test_stepping_before_reset_is_refused():
    env = WildfireVecEnv(n_envs=2, grid_size=8)
    with pytest.raises(RuntimeError, match=r"step\(\) called before reset\(\)"):
        env.step(np.zeros(env.num_envs, dtype=np.int64))
    env.reset()
    env.step(np.zeros(env.num_envs, dtype=np.int64))


@pytest.mark.parametrize("seed, error", [(-1, ValueError), (2**32, ValueError), (1.5, TypeError), ("0", TypeError)])
def test_a_bad_seed_is_refused_when_given(seed, error):
    env = WildfireVecEnv(n_envs=1, grid_size=8)
    with pytest.raises(error, match="`seed` must be"):
        env.seed(seed)


def test_seed_none_draws_nothing_from_the_global_generator():
    state = np.random.get_state()[1].copy()
    env = WildfireVecEnv(n_envs=2, grid_size=8)
    assert env.seed(None) == [None] * env.num_envs
    env.reset()
    assert np.array_equal(np.random.get_state()[1], state)


def test_step_infos_are_fresh_dicts_of_the_reward_components():
    """Each slot's info is its own dict (built from the reward code's row): changing one changes no other."""
    env = make_vec_env(n_envs=3, seed=0, grid_size=10)
    env.reset()
    rng = np.random.default_rng(0)
    table = env.sim.drones.reward_table
    assert table.shape == (60, 3) and len({tuple(row) for row in table.tolist()}) == 60
    for _ in range(40):
        _, rewards, _, infos = env.step(rng.integers(8, size=env.num_envs))
        assert len({id(info) for info in infos}) == env.num_envs
        components = np.array([[info[key] for key in ("reward_clean", "reward_temperature", "reward_help")] for info in infos])
        np.testing.assert_array_equal(components.sum(axis=1).astype(np.float32), rewards)
        for info in infos:
            info["reward_clean"] = 123.0  # a user's change stays in that dict
    _, _, _, infos = env.step(rng.integers(8, size=env.num_envs))
    assert all(info["reward_clean"] != 123.0 for info in infos)
