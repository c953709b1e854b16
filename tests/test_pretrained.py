"""The MADQN shipped inside the package works right after install, with no training."""

from __future__ import annotations

import json
import subprocess
import sys

from stable_baselines3 import DQN

from sb3_wildfire import pretrained_model_path
from sb3_wildfire.evaluation import evaluate
from sb3_wildfire.pretrained import pretrained_info


def test_the_pretrained_model_loads_and_puts_out_fires():
    path = pretrained_model_path()
    assert path.is_file() and path.stat().st_size < 5_000_000
    model = DQN.load(path, device="cpu")
    assert model.observation_space.shape == (15,)
    result = evaluate(model, 40, seed=123)
    assert result.mean_score > 0.85  # the greedy heuristic scores about 0.78, no drones 0.25
    info = pretrained_info()
    assert all(entry["episodes"] >= 500 and entry["score_mean"] >= 0.90 for entry in info["scores"])


def test_cli_evaluate_and_render_pretrained(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "sb3_wildfire.cli", "evaluate", "--pretrained", "--episodes", "20", "--json"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["episodes"] == 20
    gif = tmp_path / "fire.gif"
    result = subprocess.run(
        [sys.executable, "-m", "sb3_wildfire.cli", "render", "--pretrained", "--output", gif],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert gif.read_bytes()[:3] == b"GIF"
    both = subprocess.run(
        [sys.executable, "-m", "sb3_wildfire.cli", "evaluate", "--pretrained", str(gif)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert both.returncode == 2 and "either MODEL or --pretrained" in both.stderr
