"""Train SB3 DQN (shared MADQN) on the wildfire vector env and time it to a 200-fire score >= 0.90.

Everything (model construction, training, periodic evaluations) counts in the wall-clock, which starts at the
top of this script. Fires are counted per forest (one forest finishing = one fire), not per drone.

Example:
    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python recipe.py --name r1 --scale default --lr 3e-4 ...

Outputs (under --out, default ./logs): <name>.jsonl (one line per evaluation, then a summary line),
<name>_hit.zip (model at the first evaluation >= --target), <name>_last.zip.
"""

from __future__ import annotations

import time

T0 = time.perf_counter()  # the clock starts before the heavy imports

import argparse
import json
import math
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

# Order of the 15 features: u (2), v (1), u_c (2), h (1), t (9).
SCALES = {
    "none": [1.0] * 15,
    # positions/distances in units of half the grid (u in [-15, 16], v up to ~44), h and t unchanged
    "default": [1 / 16] * 5 + [1.0] + [1.0] * 9,
    # same, temperature map doubled
    "t2": [1 / 16] * 5 + [1.0] + [2.0] * 9,
}


class ScaledFlattenExtractor(FlattenExtractor):
    """FlattenExtractor that multiplies the observation by a fixed per-feature scale (saved with the model)."""

    def __init__(self, observation_space: gym.Space, scale: list[float] | None = None) -> None:
        super().__init__(observation_space)
        scale = [1.0] * int(np.prod(observation_space.shape)) if scale is None else scale
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.flatten(observations) * self.scale


def evaluate(model: DQN, n_fires: int, seed: int, config: WildfireConfig | None = None) -> np.ndarray:
    """Greedy scores of ``n_fires`` forests, each run until its first fire ends."""
    config = config or WildfireConfig()
    sim = WildfireSimulator(n_fires, config, np.random.default_rng(seed))
    obs = sim.reset()
    n_drones = obs.shape[1]
    scores = np.full(n_fires, np.nan)
    open_ = np.ones(n_fires, dtype=bool)
    q_net = model.q_net
    was_training = q_net.training
    q_net.eval()
    with torch.no_grad():
        while open_.any():
            actions = q_net(torch.as_tensor(obs.reshape(-1, obs.shape[-1]))).argmax(1).numpy()
            r = sim.step(actions.reshape(n_fires, n_drones))
            done = (r.terminated | r.truncated) & open_
            scores[done] = r.scores[done]
            open_ &= ~done
            obs = r.observations
    q_net.train(was_training)
    return scores


def ci95(x: np.ndarray) -> tuple[float, float]:
    return float(np.mean(x)), float(1.96 * np.std(x, ddof=1) / math.sqrt(len(x)))


class Probe(BaseCallback):
    def __init__(self, args: argparse.Namespace, log) -> None:
        super().__init__()
        self.a = args
        self.log = log
        self.fires = 0
        self.next_eval = args.eval_every_fires
        self.hit: dict | None = None
        self.evals_after_hit = 0
        self.best = (-1.0, None)
        self.eval_seconds = 0.0
        self.history: list[dict] = []

    def _on_step(self) -> bool:
        dones = self.locals["dones"]
        self.fires += int(dones.reshape(-1, self.a.n_drones)[:, 0].sum())
        now = time.perf_counter() - T0
        if self.fires >= self.next_eval:
            self.next_eval += self.a.eval_every_fires
            t = time.perf_counter()
            scores = evaluate(self.model, self.a.eval_fires, self.a.eval_seed)
            self.eval_seconds += time.perf_counter() - t
            now = time.perf_counter() - T0
            mean = float(scores.mean())
            rec = dict(
                kind="eval",
                wall_s=round(now, 1),
                fires=self.fires,
                slot_steps=int(self.num_timesteps),
                grad_steps=int(self.model._n_updates),
                eps=round(float(self.model.exploration_rate), 4),
                score=round(mean, 4),
                eval_s=round(self.eval_seconds, 1),
            )
            self.history.append(rec)
            self.log(rec)
            if mean > self.best[0]:
                self.best = (mean, rec)
            if self.hit is None and mean >= self.a.target:
                self.hit = rec
                self.model.save(os.path.join(self.a.out, f"{self.a.name}_hit"))
            elif self.hit is not None:
                self.evals_after_hit += 1
                if self.evals_after_hit >= self.a.evals_after_hit:
                    return False
        if now >= self.a.max_seconds or self.fires >= self.a.max_fires:
            return False
        return True


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--name", required=True)
    p.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "logs"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-envs", type=int, default=8, help="forests")
    p.add_argument("--n-drones", type=int, default=5)
    p.add_argument("--scale", default="default", choices=sorted(SCALES))
    p.add_argument("--lr", type=float, default=1e-4)
    p.add_argument("--gamma", type=float, default=0.98)
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--buffer", type=int, default=1_000_000)
    p.add_argument("--learning-starts", type=int, default=100, help="slot-steps")
    p.add_argument("--train-freq", type=int, default=1, help="vector-env calls")
    p.add_argument("--gradient-steps", type=int, default=1)
    p.add_argument("--target-update", type=int, default=10000, help="slot-steps (SB3 divides by n_slots)")
    p.add_argument("--tau", type=float, default=1.0)
    p.add_argument("--eps-start", type=float, default=0.15)
    p.add_argument("--eps-end", type=float, default=0.15)
    p.add_argument("--eps-decay-steps", type=int, default=150_000, help="slot-steps of linear decay start->end")
    p.add_argument("--schedule-steps", type=int, default=20_000_000, help="total_timesteps given to learn()")
    p.add_argument("--max-grad-norm", type=float, default=10.0)
    p.add_argument("--eval-every-fires", type=int, default=100)
    p.add_argument("--eval-fires", type=int, default=200)
    p.add_argument("--eval-seed", type=int, default=12345)
    p.add_argument("--final-fires", type=int, default=500)
    p.add_argument("--final-seed", type=int, default=777)
    p.add_argument("--target", type=float, default=0.90)
    p.add_argument("--evals-after-hit", type=int, default=4, help="keep training this many evals after the hit")
    p.add_argument("--max-seconds", type=float, default=660)
    p.add_argument("--max-fires", type=int, default=3600)
    a = p.parse_args()
    os.makedirs(a.out, exist_ok=True)
    path = os.path.join(a.out, f"{a.name}.jsonl")
    fh = open(path, "w")

    def log(rec: dict) -> None:
        fh.write(json.dumps(rec) + "\n")
        fh.flush()
        print(json.dumps(rec), flush=True)

    log(dict(kind="args", argv=sys.argv, **vars(a)))
    venv = make_vec_env(n_envs=a.n_envs, seed=a.seed, n_drones=a.n_drones)
    model = DQN(
        "MlpPolicy",
        venv,
        learning_rate=a.lr,
        gamma=a.gamma,
        batch_size=a.batch,
        buffer_size=a.buffer,
        learning_starts=a.learning_starts,
        train_freq=a.train_freq,
        gradient_steps=a.gradient_steps,
        target_update_interval=a.target_update,
        tau=a.tau,
        exploration_initial_eps=a.eps_start,
        exploration_final_eps=a.eps_end,
        exploration_fraction=a.eps_decay_steps / a.schedule_steps,
        max_grad_norm=a.max_grad_norm,
        policy_kwargs=dict(
            net_arch=[512, 256],
            features_extractor_class=ScaledFlattenExtractor,
            features_extractor_kwargs=dict(scale=SCALES[a.scale]),
        ),
        seed=a.seed,
        device="cpu",
        verbose=0,
    )
    cb = Probe(a, log)
    model.learn(total_timesteps=a.schedule_steps, callback=cb)
    train_wall = time.perf_counter() - T0
    model.save(os.path.join(a.out, f"{a.name}_last"))
    summary = dict(
        kind="summary",
        name=a.name,
        train_wall_s=round(train_wall, 1),
        fires=cb.fires,
        slot_steps=int(model.num_timesteps),
        grad_steps=int(model._n_updates),
        eval_s=round(cb.eval_seconds, 1),
        hit=cb.hit,
        best=cb.best[1],
    )
    last = evaluate(model, a.final_fires, a.final_seed)
    summary["last_final"] = [round(v, 4) for v in ci95(last)]
    if cb.hit is not None:
        hit_model = DQN.load(os.path.join(a.out, f"{a.name}_hit"), device="cpu")
        hs = evaluate(hit_model, a.final_fires, a.final_seed)
        summary["hit_final"] = [round(v, 4) for v in ci95(hs)]
    log(summary)


if __name__ == "__main__":
    main()
