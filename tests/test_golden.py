"""Golden trajectories: the default model, the shipped MADQN and a short seeded training, bit for bit.

Every figure in docs/results.md and the shipped model were made with this model. These hashes were taken
before the package was restructured; any change that alters one fire, one observation, one reward, one
action of the shipped model or one weight of a seeded training run fails here. A change meant to alter
the model must say so and update the hashes on purpose.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

import sb3_wildfire


def _digest(*arrays: np.ndarray) -> str:
    hasher = hashlib.sha256()
    for array in arrays:
        array = np.ascontiguousarray(array)
        hasher.update(str(array.dtype).encode() + str(array.shape).encode())
        hasher.update(array.tobytes())
    return hasher.hexdigest()[:16]


def _parallel_env_trace(seed: int, **env_kwargs) -> tuple[str, int]:
    """Play one fire of the PettingZoo env with seeded random actions; return a hash of it and its length.

    The hash covers every step's cells, temperature, positions, observations, rewards and infos.
    """
    env = sb3_wildfire.parallel_env(**env_kwargs)
    actions_rng = np.random.default_rng(10_000 + seed)
    observations, _ = env.reset(seed=seed)
    base = env.unwrapped
    hasher = hashlib.sha256()
    hasher.update(_digest(base.density, base.cells, base.temperature, base.drone_positions).encode())
    hasher.update(_digest(*(observations[agent] for agent in env.possible_agents)).encode())
    steps = 0
    while env.agents:
        actions = dict(zip(env.agents, actions_rng.integers(8, size=len(env.agents)).tolist(), strict=True))
        observations, rewards, terminations, truncations, infos = env.step(actions)
        steps += 1
        agents = env.possible_agents
        hasher.update(
            _digest(
                base.cells,
                base.temperature,
                base.drone_positions,
                *(observations[agent] for agent in agents),
                np.array([rewards[agent] for agent in agents]),
                np.array(
                    [[infos[agent][key] for key in ("reward_clean", "reward_temperature", "reward_help")] for agent in agents]
                ),
                np.array([terminations[agent] for agent in agents] + [truncations[agent] for agent in agents]),
            ).encode()
        )
    hasher.update(repr(sorted(infos["drone_0"].items())).encode())
    return hasher.hexdigest()[:16], steps


#: (env keywords, seed) -> (hash, fire length) of :func:`_parallel_env_trace`
PARALLEL_ENV_GOLDEN = {
    ((), 0): ("31ee89c0ede73620", 154),
    ((), 1): ("e9bcc3acdb594862", 179),
    ((), 2): ("e24a472e0918870f", 140),
    ((("help_feature", False),), 3): ("2ba12becbc24b8c7", 192),
    ((("log_temperature", False),), 4): ("7258cddc0ed9dedb", 130),
    ((("n_drones", 1),), 5): ("694124e971c20660", 125),
    ((("grid_size", 17), ("n_drones", 3), ("max_cycles", 60)), 6): ("e96f235906067a56", 60),
}


@pytest.mark.parametrize(("kwargs", "seed"), list(PARALLEL_ENV_GOLDEN))
def test_parallel_env_fires_are_unchanged(kwargs, seed):
    assert _parallel_env_trace(seed, **dict(kwargs)) == PARALLEL_ENV_GOLDEN[(kwargs, seed)]


def test_vector_env_steps_are_unchanged():
    env = sb3_wildfire.make_vec_env(n_envs=4, seed=3)
    rng = np.random.default_rng(7)
    hasher = hashlib.sha256()
    observations = env.reset()
    hasher.update(_digest(observations).encode())
    finished = 0
    for _ in range(400):
        observations, rewards, dones, infos = env.step(rng.integers(8, size=env.num_envs))
        finished += int(dones[:: env.n_drones].sum())
        terminal = [info["terminal_observation"] for info in infos if "terminal_observation" in info]
        scores = [info["score"] for info in infos if "score" in info]
        hasher.update(_digest(observations, rewards, dones, np.array(scores), *terminal).encode())
    assert finished >= 6  # the trace covers resets of finished forests
    assert (hasher.hexdigest()[:16], finished) == ("057907fd557a1f98", 9)


def test_shipped_model_acts_as_it_did():
    from stable_baselines3 import DQN

    model = DQN.load(sb3_wildfire.pretrained_model_path(), device="cpu")
    env = sb3_wildfire.make_vec_env(n_envs=8, seed=11)
    observations = env.reset()
    actions_seen, scores = [], []
    for _ in range(200):
        actions, _ = model.predict(observations, deterministic=True)
        actions_seen.append(actions)
        observations, _, dones, infos = env.step(actions)
        scores += [info["score"] for info, done in zip(infos[:: env.n_drones], dones[:: env.n_drones], strict=True) if done]
    assert (_digest(np.array(actions_seen)), len(scores), round(float(np.mean(scores)), 6)) == (
        "1a724c13d9eae014",
        80,
        0.948376,
    )


def test_seeded_training_is_unchanged(tmp_path):
    import torch

    from sb3_wildfire.train import train

    model, run_dir = train(
        total_timesteps=4_000, seed=5, output=tmp_path, checkpoint_freq=0, eval_freq=2_000, eval_episodes=8, verbose=0
    )
    weights = [parameter.detach().numpy() for parameter in model.policy.parameters()]
    evaluations = np.load(run_dir / "eval" / "evaluations.npz")
    assert torch.get_num_threads() == 1
    assert (_digest(*weights), evaluations["score_mean"].round(6).tolist()) == ("3584d884cb1bdd4b", [0.353394, 0.492798])
