"""MAPPO: the global-state observation, the central critic, and the ``mappo`` algorithm on every road."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_wildfire.algos import algo_name
from sb3_wildfire.algos.mappo import CentralCriticPolicy, StateCNN, StateFlatten
from sb3_wildfire.cli import main
from sb3_wildfire.envs.global_state import STATE_PLANES, GlobalStateVecEnv, wrap_for
from sb3_wildfire.envs.vec_env import WildfireVecEnv
from sb3_wildfire.evaluation import evaluate
from sb3_wildfire.evaluation.episodes import record_episode
from sb3_wildfire.runs.model_files import algo_of_model_file, load_model
from sb3_wildfire.runs.train import resume, train

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

ENV = {"grid_size": 8, "max_cycles": 12}
#: The env MAPPO trains on: the paper's features beside the forest's state.
GLOBAL = {**ENV, "observation": "global_state"}
#: A rollout of 32 steps of 5 slots, two minibatches, two epochs.
HYPERPARAMS = {"n_steps": 32, "batch_size": 80, "n_epochs": 2}


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def scaled(state: np.ndarray, env: WildfireVecEnv) -> np.ndarray:
    """Return the first three planes of each slot's ``"state"``: the simulator's state in units of order 1."""
    factors = np.array([1.0, 1.0 / env.config.max_temperature, 1.0 / env.n_drones], dtype=np.float32)
    return state * factors[:, None, None]


def check_state(state: np.ndarray, sim_state: np.ndarray, cells: np.ndarray, env: WildfireVecEnv) -> None:
    """Check ``state`` (one forest's slots) against that forest's simulator state and drone cells."""
    size = env.config.grid_size
    for drone, slot_state in enumerate(state):
        np.testing.assert_allclose(slot_state[:3], scaled(sim_state, env), rtol=1e-6)
        own = np.zeros(size * size, dtype=np.float32)
        own[cells[drone]] = 1.0
        assert np.array_equal(slot_state[3].reshape(-1), own)


def test_each_slot_observes_its_drone_and_its_forests_scaled_state():
    env = WildfireVecEnv(n_envs=2, seed=4, **GLOBAL)
    plain = WildfireVecEnv(n_envs=2, seed=4, **ENV)
    twin = WildfireVecEnv(n_envs=2, seed=4, **ENV)  # stepped without resets: its state at a fire's end stays
    n_drones, size = env.n_drones, ENV["grid_size"]
    assert env.observation_space["state"].shape == (len(STATE_PLANES), size, size)
    assert env.observation_space["obs"] == plain.observation_space
    observations = env.reset()
    twin.reset()
    assert np.array_equal(observations["obs"], plain.reset())
    rng = np.random.default_rng(0)
    for _ in range(ENV["max_cycles"]):
        for forest in range(2):
            slots = slice(forest * n_drones, (forest + 1) * n_drones)
            check_state(observations["state"][slots], env.sim.state()[forest], env.sim.drones.cell[forest], env)
        assert env.observation_space.contains({key: value[0] for key, value in observations.items()})
        actions = rng.integers(0, 8, size=env.num_envs)
        observations, rewards, dones, infos = env.step(actions)
        plain_observations, plain_rewards, plain_dones, _ = plain.step(actions)
        assert np.array_equal(observations["obs"], plain_observations) and np.array_equal(rewards, plain_rewards)
        assert np.array_equal(dones, plain_dones)
        twin.sim.step(actions.reshape(2, n_drones))
        if dones.any():
            break
    assert dones.any(), "no fire ended within max_cycles"
    for slot in np.flatnonzero(dones).tolist():
        terminal = infos[slot]["terminal_observation"]
        assert isinstance(terminal, dict) and set(terminal) == {"obs", "state"}
        forest, drone = divmod(slot, n_drones)
        assert np.array_equal(terminal["obs"], twin.sim.observations[forest, drone])
        check_state(terminal["state"][None], twin.sim.state()[forest], twin.sim.drones.cell[forest, drone : drone + 1], env)
    assert all("terminal_observation" not in infos[slot] for slot in np.flatnonzero(~dones).tolist())


def wrapped(**kwargs) -> GlobalStateVecEnv:
    with pytest.warns(DeprecationWarning, match="observation='global_state'"):
        return GlobalStateVecEnv(WildfireVecEnv(**kwargs))


def test_the_deprecated_wrapper_observes_the_registry_s_global_state_bit_for_bit():
    """The wrapper that made the published MAPPO figures, against the observation that replaces it."""
    old, new = wrapped(n_envs=3, seed=7, **ENV), WildfireVecEnv(n_envs=3, seed=7, **GLOBAL)
    assert old.observation_space == new.observation_space
    pairs = [(old.reset(), new.reset())]
    rng = np.random.default_rng(1)
    ended = 0
    for _ in range(4 * ENV["max_cycles"]):
        actions = rng.integers(0, 8, size=old.num_envs)
        (a, old_rewards, old_dones, old_infos), (b, rewards, dones, infos) = old.step(actions), new.step(actions)
        pairs.append((a, b))
        assert np.array_equal(old_rewards, rewards) and np.array_equal(old_dones, dones)
        for slot in np.flatnonzero(dones).tolist():
            pairs.append((old_infos[slot]["terminal_observation"], infos[slot]["terminal_observation"]))
            ended += 1
    assert ended > 0
    for a, b in pairs:
        assert set(a) == set(b) == {"obs", "state"}
        assert all(np.array_equal(a[key], b[key]) and a[key].dtype == b[key].dtype for key in a)
    settings = {"n_steps": 16, "batch_size": 40, "n_epochs": 1, "seed": 0, "device": "cpu"}
    models = [
        PPO(CentralCriticPolicy, env, **settings).learn(64) for env in (wrapped(n_envs=1, **ENV), WildfireVecEnv(**GLOBAL))
    ]
    assert all(torch.equal(a, b) for a, b in zip(weights(models[0]), weights(models[1]), strict=True))


def test_the_wrapper_refuses_another_env():
    with pytest.raises(TypeError, match="WildfireVecEnv of the paper's features"), pytest.warns(DeprecationWarning):
        GlobalStateVecEnv(WildfireVecEnv(**GLOBAL))


@pytest.mark.parametrize("critic", [StateCNN, StateFlatten])
def test_the_critic_reads_the_state_and_the_actor_only_the_observation(critic):
    env = WildfireVecEnv(n_envs=1, seed=0, **GLOBAL)
    model = PPO(CentralCriticPolicy, env, seed=0, device="cpu", policy_kwargs={"critic_extractor_class": critic})
    policy = model.policy
    observations = env.reset()
    changed_state = {"obs": observations["obs"], "state": observations["state"][::-1].copy()}  # another slot's state
    changed_state["state"][:, 1] += 0.5
    changed_obs = {"obs": observations["obs"] + 1.0, "state": observations["state"]}

    def run(obs):
        tensor = policy.obs_to_tensor(obs)[0]
        with torch.no_grad():
            return policy.get_distribution(tensor).distribution.logits, policy.predict_values(tensor)

    logits, values = run(observations)
    state_logits, state_values = run(changed_state)
    obs_logits, obs_values = run(changed_obs)
    assert torch.equal(logits, state_logits) and not torch.allclose(values, state_values)
    assert not torch.allclose(logits, obs_logits) and torch.equal(values, obs_values)
    actions, _ = model.predict(observations, deterministic=True)  # the actor alone acts
    assert actions.shape == (env.num_envs,)
    assert np.array_equal(actions, policy.predict(changed_state, deterministic=True)[0])
    mean, _ = evaluate_policy(model, env, n_eval_episodes=2)  # SB3's own evaluation takes the Dict observations
    assert np.isfinite(mean)


def test_the_policy_refuses_a_box_observation_space():
    with pytest.raises(ValueError, match="Dict observation space"):
        PPO(CentralCriticPolicy, WildfireVecEnv(**ENV), device="cpu")
    with pytest.raises(ValueError, match="share_features_extractor"):
        PPO(
            CentralCriticPolicy,
            WildfireVecEnv(**GLOBAL),
            device="cpu",
            policy_kwargs={"share_features_extractor": True},
        )


def weights(model) -> list[torch.Tensor]:
    return [p.detach().clone() for p in model.policy.state_dict().values()]


def test_mappo_trains_saves_loads_evaluates_and_resumes_bit_for_bit(tmp_path):
    settings = {"n_envs": 1, "env_kwargs": ENV, "hyperparams": HYPERPARAMS, "eval_freq": 0, "verbose": 0, "seed": 3}
    model, run_dir = train("mappo", total_timesteps=640, output=tmp_path / "straight", checkpoint_freq=320, **settings)
    assert isinstance(model.policy, CentralCriticPolicy) and model.get_env().config.observation == "global_state"
    assert json.loads((run_dir / "config.json").read_text())["env_kwargs"] == GLOBAL  # every later road reads it
    assert model.wildfire["algo"] == "mappo" and algo_name(model) == "mappo"
    assert isinstance(model.observation_space, spaces.Dict)

    loaded = load_model(run_dir / "final_model.zip")
    assert algo_of_model_file(run_dir / "final_model.zip") == "mappo"
    assert type(loaded) is PPO and isinstance(loaded.policy, CentralCriticPolicy)
    assert all(torch.equal(a, b) for a, b in zip(weights(loaded), weights(model), strict=True))
    result = evaluate(loaded, 4, **ENV)
    assert result.n_episodes == 4
    assert np.array_equal(result.scores, evaluate(model, 4, **ENV).scores)
    assert wrap_for(PPO("MlpPolicy", WildfireVecEnv(**ENV), device="cpu"), WildfireVecEnv(**ENV)).__class__ is WildfireVecEnv
    with pytest.raises(ValueError, match="observation='global_state'"):
        evaluate(loaded, 4, **{**ENV, "observation": "features"})  # another observation than its record's
    with pytest.raises(ValueError, match="needs observation='global_state'"):
        train(
            "mappo",
            total_timesteps=64,
            output=tmp_path / "no",
            **{**settings, "env_kwargs": {**ENV, "observation": "features"}},
        )
    assert not (tmp_path / "no").exists()

    frames, info = record_episode(loaded, seed=0, **ENV)  # the PettingZoo env's fire, the actor acting
    assert len(frames) == info["episode_length"] + 1
    assert main(["evaluate", str(run_dir / "final_model.zip"), "--episodes", "2"]) == 0
    assert main(["render", str(run_dir / "final_model.zip"), "--output", str(tmp_path / "fire.gif")]) == 0

    del loaded.wildfire  # a file without our record is told by its policy class
    loaded.save(tmp_path / "bare.zip")
    assert algo_of_model_file(tmp_path / "bare.zip") == "mappo"

    _, half_dir = train("mappo", total_timesteps=320, output=tmp_path / "halves", checkpoint_freq=320, **settings)
    resumed, _ = resume(half_dir, total_timesteps=640, verbose=0)
    assert resumed.num_timesteps == model.num_timesteps == 640
    assert all(torch.equal(a, b) for a, b in zip(weights(resumed), weights(model), strict=True))
