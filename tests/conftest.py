"""Shared test setup: one torch thread, quiet warnings about the deliberately odd settings we test."""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

try:
    import torch
except ImportError:  # the environment tests need no torch
    torch = None
else:
    torch.set_num_threads(1)

settings.register_profile("ci", max_examples=40, deadline=None, derandomize=True)
settings.register_profile("dev", max_examples=25, deadline=None)
settings.register_profile("thorough", max_examples=1000, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(autouse=True)
def _one_torch_thread():
    if torch is not None:
        torch.set_num_threads(1)
    yield


def tiny_run(output, **kwargs):
    """Train a tiny DQN run (grid 8, one forest, an 8-unit network) under ``output``: for tests of run folders."""
    from sb3_wildfire.train import train

    settings = {
        "n_envs": 1,
        "total_timesteps": 200,
        "seed": 0,
        "env_kwargs": {"grid_size": 8, "max_cycles": 40},
        "hyperparams": {"learning_starts": 50, "buffer_size": 1_000, "policy_kwargs": {"net_arch": [8]}},
        "output": output,
        "checkpoint_freq": 100,
        "eval_freq": 0,
        "verbose": 0,
        **kwargs,
    }
    return train(**settings)


def rewritten_model(
    tmp_path: Path, name: str, change_data=None, entries=None, compression=zipfile.ZIP_STORED, source=None
) -> Path:
    """Write the shipped model (or the model zip ``source``) with its ``data`` changed and entries replaced or added.

    Return its path.

    ``change_data(data)`` edits the JSON ``data`` in place; ``entries`` maps entry names to new bytes. The file,
    ``tmp_path/NAME.zip``, is what a stranger's crafted or damaged model looks like.
    """
    import sb3_wildfire

    path = tmp_path / f"{name}.zip"
    entries = dict(entries or {})
    original = sb3_wildfire.pretrained_model_path() if source is None else source
    with zipfile.ZipFile(original) as model, zipfile.ZipFile(path, "w", compression) as target:
        for item in model.infolist():
            content = entries.pop(item.filename, model.read(item.filename))
            if item.filename == "data" and change_data is not None:
                data = json.loads(content)
                change_data(data)
                content = json.dumps(data).encode()
            target.writestr(item.filename, content)
        for filename, content in entries.items():
            target.writestr(filename, content)
    return path


def random_actions(rng: np.random.Generator, env) -> np.ndarray:
    """Return one uniform random move per slot of the SB3 vector env ``env``."""
    return rng.integers(env.action_space.n, size=env.num_envs)


def seeded_rollout(env, seed: int, steps: int) -> np.ndarray:
    """Seed ``env``, reset it, step it ``steps`` times with random moves (``default_rng(0)``); return every observation."""
    env.seed(seed)
    frames = [env.reset()]
    rng = np.random.default_rng(0)
    for _ in range(steps):
        frames.append(env.step(random_actions(rng, env))[0])
    return np.stack(frames)


def assert_vec_env_plays_parallel_env(vec, par, seed: int, steps: int) -> None:
    """Assert a one-forest vector env plays the PettingZoo env's fires from ``seed``.

    Both take the same random moves for up to ``steps`` steps (until the fire ends); every step's observations
    must be equal.
    """
    observations = vec.reset()
    par_obs, _ = par.reset(seed=seed)
    rng = np.random.default_rng(0)
    for _ in range(steps):
        assert np.array_equal(observations, np.stack([par_obs[a] for a in par.possible_agents]))
        actions = rng.integers(8, size=vec.num_envs)
        observations, _, dones, _ = vec.step(actions)
        par_obs, *_ = par.step(dict(zip(par.agents, actions.tolist(), strict=True)))
        if dones[0]:
            break
