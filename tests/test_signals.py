"""SIGINT and SIGTERM stop every algorithm within seconds, mid-rollout and mid-update, and the run resumes exactly."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from sb3_wildfire.runs.model_files import load_model
from sb3_wildfire.runs.train import resume, train

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

ENV = {"grid_size": 8, "max_cycles": 30}
#: Small settings per algorithm: a few thousand timesteps of one forest of 5 drones, an 8-unit network.
HYPERPARAMS = {
    "dqn": {"learning_starts": 100, "buffer_size": 2_000, "batch_size": 64, "policy_kwargs": {"net_arch": [8]}},
    "ppo": {"n_steps": 40, "batch_size": 50, "n_epochs": 2, "policy_kwargs": {"net_arch": [8]}},
    "a2c": {"n_steps": 8, "policy_kwargs": {"net_arch": [8]}},
}
TOTAL = 3_000

#: Runs ``train`` in a child process that sends itself SIGTERM mid-rollout (at a timestep) or mid-update
#: (from a thread, while a long gradient update goes on), as a scheduler would from outside.
SCRIPT = """
import json, os, signal, sys, threading, time
from stable_baselines3.common.callbacks import BaseCallback
from sb3_wildfire.runs.train import TrainingInterrupted, train

settings = json.loads(sys.argv[1])
at, during_update = settings.pop("kill_at"), settings.pop("during_update")


class Kill(BaseCallback):
    sent = False

    def _on_step(self):
        if not during_update and not self.sent and self.num_timesteps >= at:
            self.sent = True
            os.kill(os.getpid(), signal.SIGTERM)
        return True

    def _on_rollout_end(self):
        if during_update and not self.sent and self.num_timesteps >= at:
            self.sent = True
            threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGTERM)).start()


try:
    train(**settings, callbacks=[Kill()])
except TrainingInterrupted as stop:
    print("interrupted", stop.checkpoint)
    sys.exit(128 + stop.signum)
print("finished")
"""


def settings(algo: str, output: Path, total: int = TOTAL, **hyperparams: object) -> dict:
    return {
        "algo": algo,
        "n_envs": 1,
        "total_timesteps": total,
        "seed": 3,
        "env_kwargs": ENV,
        "hyperparams": {**HYPERPARAMS[algo], **hyperparams},
        "output": str(output),
        "run_name": "run",
        "checkpoint_freq": 1_000,
        "eval_freq": 0,
        "verbose": 0,
    }


def interrupted_run(tmp_path: Path, run: dict, kill_at: int, during_update: bool = False) -> Path:
    """Run ``run`` in a child that gets SIGTERM; check it exits at once with a checkpoint; return the checkpoint."""
    script = tmp_path / "kill.py"
    script.write_text(SCRIPT)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    arguments = json.dumps({**run, "kill_at": kill_at, "during_update": during_update})
    process = subprocess.run([sys.executable, str(script), arguments], env=env, capture_output=True, text=True, timeout=300)
    assert process.returncode == 128 + signal.SIGTERM, process.stdout + process.stderr
    checkpoint = Path(re.search(r"interrupted (\S+)", process.stdout).group(1))
    state = checkpoint.with_name(checkpoint.name.replace("model_", "state_")).with_suffix(".npz")
    assert checkpoint.is_file() and state.is_file()
    return checkpoint


def weights(model) -> list[torch.Tensor]:
    return [p.detach().clone() for p in model.policy.state_dict().values()]


@pytest.mark.parametrize(
    ("algo", "kill_at", "during_update", "normalize_reward"),
    [
        ("dqn", 1_234, False, False),
        ("ppo", 1_234, False, False),
        ("ppo", 434, True, False),
        ("ppo", 1_234, False, True),  # the reward normalization's statistics roll back and resume too
        ("a2c", 1_234, False, False),
    ],
)
def test_a_signal_checkpoints_a_state_that_resumes_to_the_uninterrupted_run(
    tmp_path, algo, kill_at, during_update, normalize_reward
):
    # mid-update: an update long enough for the signal (0.05 s after the rollout) to land in it, over a shorter run;
    # 50 epochs of 4 minibatches take about half a second on a quiet core (a signal landing later, in the next rollout,
    # would still pass the checks below)
    extra: dict = {"n_epochs": 50, "total": 1_000} if during_update else {}
    if normalize_reward:
        extra["normalize_reward"] = True
    uninterrupted, _ = train(**settings(algo, tmp_path / "straight", **extra))
    checkpoint = interrupted_run(tmp_path, settings(algo, tmp_path / "killed", **extra), kill_at, during_update)
    steps = int(re.search(r"model_(\d+)_steps", checkpoint.name).group(1))
    assert 0 < steps <= kill_at + 200  # not past the signal's rollout
    if algo != "dqn":  # on-policy: the state at the end of the last whole update, a rollout's start
        rollout = HYPERPARAMS[algo]["n_steps"] * 5
        assert steps % rollout == 0 and steps <= kill_at + (rollout if during_update else 0)
    assert load_model(checkpoint).num_timesteps == steps
    resumed, _ = resume(tmp_path / "killed" / "run", verbose=0)
    assert resumed.num_timesteps == uninterrupted.num_timesteps
    assert all(torch.equal(a, b) for a, b in zip(weights(resumed), weights(uninterrupted), strict=True))


def test_sigterm_in_a_long_ppo_update_exits_within_seconds_with_a_checkpoint(tmp_path):
    """SB3's PPO would finish all its epochs first; here n_epochs is so large that only an interrupted update ends."""
    hyperparams = {**HYPERPARAMS["ppo"], "n_epochs": 1_000_000}
    command = [sys.executable, "-m", "sb3_wildfire.cli", "train", "--algo", "ppo", "--n-envs", "1", "--timesteps", "100000"]
    command += ["--grid-size", "8", "--checkpoint-freq", "0", "--eval-freq", "0", "--output", str(tmp_path)]
    command += ["--run-name", "run", "--hyperparams", json.dumps(hyperparams), "--quiet"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    run_dir = tmp_path / "run"
    deadline = time.time() + 120
    while time.time() < deadline and not list((run_dir / "tb").glob("*/events.*")):
        time.sleep(0.2)
    time.sleep(3.0)  # the first rollout (200 timesteps) is collected well within this: the update goes on
    process.send_signal(signal.SIGTERM)
    try:
        _, stderr = process.communicate(timeout=60)  # without the fix it trains its epochs on and on
    except subprocess.TimeoutExpired:
        process.kill()
        process.communicate()
        raise
    assert process.returncode == 128 + signal.SIGTERM, stderr
    assert "checkpoint written" in stderr
    (checkpoint,) = (run_dir / "checkpoints").glob("model_*_steps.zip")
    assert load_model(checkpoint).num_timesteps == 0  # the interrupted update's rollout is discarded
