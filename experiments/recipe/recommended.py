"""The recommended configuration as plain SB3 code: fixed budget, no early stopping, then a 500-fire evaluation.

    cd experiments/recipe && OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 /work/main/.venv/bin/python recommended.py [seed]

Prints wall-clock (from the top of this script), finished fires, and the final 500-fire score with a 95% CI.
"""

from __future__ import annotations

import time

T0 = time.perf_counter()

import json
import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.torch_layers import FlattenExtractor

from sb3_wildfire import make_vec_env
from sb3_wildfire.config import WildfireConfig
from sb3_wildfire.simulator import WildfireSimulator

torch.set_num_threads(1)


class ScaledFlattenExtractor(FlattenExtractor):
    """FlattenExtractor times a fixed per-feature scale (a buffer, so it is saved with the model)."""

    def __init__(self, observation_space: gym.Space, scale: list[float]) -> None:
        super().__init__(observation_space)
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.flatten(observations) * self.scale


# u (2), v (1), u_c (2) in units of 16 cells; h (1) and the 9 log-temperature differences unchanged
OBS_SCALE = [1 / 16] * 5 + [1.0] * 10
N_ENVS = 8  # forests; 40 slots with 5 drones
TOTAL_TIMESTEPS = 350_000  # slot-steps (drone transitions); about 2,500-2,800 fires with this recipe
DQN_KWARGS = dict(
    learning_rate=1e-4,
    gamma=0.90,
    batch_size=128,
    buffer_size=1_000_000,
    learning_starts=100,
    train_freq=1,
    gradient_steps=4,
    target_update_interval=20_000,  # slot-steps: every 500 vector-env calls = 2,000 gradient steps
    exploration_initial_eps=1.0,
    exploration_final_eps=0.05,
    exploration_fraction=50_000 / TOTAL_TIMESTEPS,  # linear decay over the first 50k slot-steps
    max_grad_norm=10,
    policy_kwargs=dict(
        net_arch=[512, 256],
        features_extractor_class=ScaledFlattenExtractor,
        features_extractor_kwargs=dict(scale=OBS_SCALE),
    ),
)


class CountFires(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.fires = 0

    def _on_step(self) -> bool:
        self.fires += int(self.locals["dones"].reshape(-1, 5)[:, 0].sum())
        return True


def evaluate(model: DQN, n_fires: int = 500, seed: int = 777) -> np.ndarray:
    sim = WildfireSimulator(n_fires, WildfireConfig(), np.random.default_rng(seed))
    obs, scores, open_ = sim.reset(), np.full(n_fires, np.nan), np.ones(n_fires, dtype=bool)
    with torch.no_grad():
        while open_.any():
            actions = model.q_net(torch.as_tensor(obs.reshape(-1, 15))).argmax(1).numpy().reshape(n_fires, -1)
            r = sim.step(actions)
            done = (r.terminated | r.truncated) & open_
            scores[done], open_, obs = r.scores[done], open_ & ~done, r.observations
    return scores


if __name__ == "__main__":
    seed = int(sys.argv[1]) if len(sys.argv) > 1 else 0
    model = DQN("MlpPolicy", make_vec_env(n_envs=N_ENVS, seed=seed), seed=seed, device="cpu", **DQN_KWARGS)
    cb = CountFires()
    model.learn(TOTAL_TIMESTEPS, callback=cb)
    wall = time.perf_counter() - T0
    s = evaluate(model)
    out = dict(seed=seed, train_wall_s=round(wall, 1), fires=cb.fires, slot_steps=model.num_timesteps,
               score500=round(float(s.mean()), 4), ci95=round(float(1.96 * s.std(ddof=1) / np.sqrt(len(s))), 4),
               eval200_seed12345=round(float(evaluate(model, 200, 12345).mean()), 4))
    print(json.dumps(out))
