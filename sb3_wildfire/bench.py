"""Throughput benchmarks: ``python -m sb3_wildfire.bench`` prints the figures.

Figures are wall-clock rates on whatever machine runs them; compare variants measured in the same run.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from sb3_wildfire.config import WildfireConfig
from sb3_wildfire.simulator import WildfireSimulator

__all__ = ["bench_dqn", "bench_parallel_env", "bench_simulator", "bench_vec_env", "main"]


def bench_parallel_env(grid_size: int = 32, n_drones: int = 5, seconds: float = 3.0, seed: int = 0) -> dict[str, float]:
    """Step the PettingZoo ParallelEnv with uniform random actions for about ``seconds``.

    Returns env steps per second (one step moves every drone), drone-steps per second and episodes.
    """
    from sb3_wildfire.wildfire import parallel_env

    env = parallel_env(grid_size=grid_size, n_drones=n_drones)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    steps = episodes = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        env.step(dict(zip(env.agents, rng.integers(8, size=len(env.agents)).tolist(), strict=True)))
        steps += 1
        if not env.agents:
            episodes += 1
            env.reset()
    elapsed = time.perf_counter() - start
    return {"steps_per_s": steps / elapsed, "drone_steps_per_s": steps * n_drones / elapsed, "episodes": episodes}


def bench_simulator(
    n_forests: int, grid_size: int = 32, n_drones: int = 5, seconds: float = 3.0, seed: int = 0
) -> dict[str, float]:
    """Step the batched simulator over ``n_forests`` forests (finished forests reset), random actions."""
    sim = WildfireSimulator(n_forests, WildfireConfig(grid_size=grid_size, n_drones=n_drones), np.random.default_rng(seed))
    rng = np.random.default_rng(seed + 1)
    sim.reset()
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        result = sim.step(rng.integers(8, size=(n_forests, n_drones)))
        done = np.flatnonzero(result.terminated | result.truncated)
        if done.size:
            sim.reset(done)
        steps += 1
    elapsed = time.perf_counter() - start
    return {"steps_per_s": steps / elapsed, "drone_steps_per_s": steps * n_forests * n_drones / elapsed}


def bench_vec_env(
    n_forests: int, grid_size: int = 32, n_drones: int = 5, seconds: float = 3.0, seed: int = 0
) -> dict[str, float]:
    """Step :class:`~sb3_wildfire.WildfireVecEnv` (infos and auto-reset included) with random actions."""
    from sb3_wildfire.vec_env import WildfireVecEnv

    env = WildfireVecEnv(n_envs=n_forests, seed=seed, grid_size=grid_size, n_drones=n_drones)
    rng = np.random.default_rng(seed + 1)
    env.reset()
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        env.step(rng.integers(8, size=env.num_envs))
        steps += 1
    elapsed = time.perf_counter() - start
    return {"steps_per_s": steps / elapsed, "drone_steps_per_s": steps * env.num_envs / elapsed}


def bench_dqn(total_timesteps: int = 50_000, n_envs: int = 8, seed: int = 0, preset: str = "paper") -> dict[str, float]:
    """Train the MADQN (``preset`` "paper" or "tuned") for ``total_timesteps`` with one torch thread; the
    env's share of the time.

    The env is timed by a pass-through ``VecEnvWrapper`` around it, so the share is measured, not estimated.
    """
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.vec_env import VecEnvWrapper

    from sb3_wildfire.train import default_hyperparams
    from sb3_wildfire.vec_env import WildfireVecEnv

    class _Timed(VecEnvWrapper):
        def __init__(self, venv) -> None:
            super().__init__(venv)
            self.seconds = 0.0

        def reset(self):
            return self.venv.reset()

        def step_wait(self):
            start = time.perf_counter()
            out = self.venv.step_wait()
            self.seconds += time.perf_counter() - start
            return out

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        env = _Timed(WildfireVecEnv(n_envs=n_envs, seed=seed))
        model = DQN("MlpPolicy", env, seed=seed, device="cpu", **default_hyperparams("dqn", preset, total_timesteps))
        start = time.perf_counter()
        model.learn(total_timesteps)
        elapsed = time.perf_counter() - start
    finally:
        torch.set_num_threads(threads)
    return {"timesteps_per_s": model.num_timesteps / elapsed, "env_share": env.seconds / elapsed, "seconds": elapsed}


def bench_train(target: float = 0.90, seed: int = 0, eval_episodes: int = 200, preset: str = "tuned") -> dict[str, Any]:
    """``sb3-wildfire train`` on its defaults in a temporary folder, stopped at the first ``eval_episodes``-fire
    evaluation whose mean score reaches ``target``: wall-clock from the start (model and env construction and
    every evaluation included) and fires trained until then. The folder is deleted afterwards."""
    import tempfile

    from sb3_wildfire.train import train

    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        _, run_dir = train(
            output=folder,
            seed=seed,
            preset=preset,
            stop_score=target,
            eval_episodes=eval_episodes,
            checkpoint_freq=0,
            verbose=0,
        )
        saved = np.load(run_dir / "eval" / "evaluations.npz")
        history = [{key: saved[key][i].item() for key in saved.files} for i in range(len(saved["score_mean"]))]
    hit = next((record for record in history if record["score_mean"] >= target), None)
    best = max(history, key=lambda record: record["score_mean"]) if history else None
    return {
        "preset": preset,
        "target": target,
        "reached": hit is not None,
        "wall_clock_s": round(hit["perf_counter"] - start, 1) if hit else None,
        "fires": hit["fires_trained"] if hit else None,
        "timesteps": hit["timesteps"] if hit else None,
        "score": round(hit["score_mean"], 4) if hit else None,
        "score_ci95": round(hit["score_ci95"], 4) if hit else None,
        "best_score": round(best["score_mean"], 4) if best else None,
        "evaluations": len(history),
        "total_wall_clock_s": round(time.perf_counter() - start, 1),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m sb3_wildfire.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="time per measurement (default: 3)")
    parser.add_argument("--n-drones", type=int, default=5, help="drones per forest (default: 5)")
    args = parser.parse_args(argv)
    if args.seconds <= 0:
        parser.error(f"argument --seconds: must be > 0, got {args.seconds}")

    print(f"PettingZoo ParallelEnv, {args.n_drones} drones, uniform random actions, one process")
    print(f"{'grid':>6} {'env steps/s':>12} {'drone-steps/s':>14} {'episodes':>9}")
    for grid_size in (32, 64):
        r = bench_parallel_env(grid_size, args.n_drones, args.seconds)
        print(f"{grid_size:>6} {r['steps_per_s']:>12,.0f} {r['drone_steps_per_s']:>14,.0f} {r['episodes']:>9}")
    print()
    print(f"Batched simulator, grid 32, {args.n_drones} drones per forest, finished forests reset")
    print(f"{'forests':>8} {'batch steps/s':>14} {'drone-steps/s':>14}")
    for n_forests in (1, 16, 64):
        r = bench_simulator(n_forests, 32, args.n_drones, args.seconds)
        print(f"{n_forests:>8} {r['steps_per_s']:>14,.0f} {r['drone_steps_per_s']:>14,.0f}")


if __name__ == "__main__":
    main()
