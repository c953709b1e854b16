"""The robustness sweep: the shipped model, a weather-trained model and the baselines as one factor changes."""

from __future__ import annotations

import json

import pytest
from stable_baselines3 import DQN

from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.scenarios import SCENARIOS
from sb3_wildfire.envs.vec_env import WildfireVecEnv
from sb3_wildfire.experiments import robustness
from sb3_wildfire.experiments.robustness import FAINT, POLICIES, plot_robustness, robustness_env, run_robustness

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def test_a_point_turns_on_one_factor_and_a_sensing_model_gets_its_feature():
    calm = WildfireConfig(**robustness_env("wind_speed", 0.0, senses_weather=False))
    assert not calm.weather_on and calm.n_weather_features == 0  # the paper's forest, the paper's 15 features
    faint = WildfireConfig(**robustness_env("wind_speed", 0.0, senses_weather=True))
    assert faint.wind_speed == FAINT and faint.wind_direction is None and faint.n_weather_features == 2
    damp = WildfireConfig(**robustness_env("moisture", 0.4, senses_weather=False))
    assert damp.moisture == 0.4 and not damp.wind_on and damp.n_weather_features == 0
    assert WildfireConfig(**robustness_env("moisture", 0.0, senses_weather=True)).n_weather_features == 1


def _weather_sweep_stub(output):
    """Write the two result files of the weather sweep the robustness sweep reads, with tiny untrained models."""
    folder = output / "weather"
    for scenario in ("windy", "humid"):
        env = WildfireVecEnv(n_envs=1, seed=0, scenario=scenario)
        model = DQN("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, learning_starts=0, device="cpu", seed=0)
        path = folder / "runs" / f"{scenario}_dqn_seed0" / "best_model.zip"
        path.parent.mkdir(parents=True)
        model.save(path)
        job = {"config": f"{scenario}_dqn", "env_kwargs": SCENARIOS[scenario]}
        (folder / f"{scenario}_dqn_seed0.json").write_text(json.dumps({"job": job, "model": str(path.relative_to(folder))}))


def test_the_sweep_scores_every_point_resumes_and_draws(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    with pytest.raises(FileNotFoundError, match="experiment weather"):
        run_robustness(tmp_path, episodes=2)
    assert not (tmp_path / "robustness").exists()  # nothing written before every input is found
    _weather_sweep_stub(tmp_path)
    monkeypatch.setattr(robustness, "AXES", {"wind_speed": ((0.0, 10.0), "wind"), "moisture": ((0.5,), "moisture")})
    results = run_robustness(tmp_path, episodes=2, verbose=0)
    assert len(results["points"]) == 3 * len(POLICIES)
    assert all(0.0 <= p["score_mean"] <= 1.0 for p in results["points"])
    saved = json.loads((tmp_path / "robustness" / "results.json").read_text())
    assert saved["points"] == results["points"]
    # the shipped calm model at 0 m/s is scored on the paper's forest itself
    calm = next(p for p in saved["points"] if (p["value"], p["policy"]) == (0.0, "shipped calm model"))
    assert calm["env_kwargs"] == {"wind_speed": 0.0, "weather_features": False, "wind_direction": None}

    # a second run scores nothing again
    def refuse(*args, **kwargs):
        raise AssertionError("a point already scored was scored again")

    monkeypatch.setattr("sb3_wildfire.experiments.robustness.evaluate", refuse)
    monkeypatch.setattr("sb3_wildfire.experiments.robustness.evaluate_baseline", refuse)
    again = run_robustness(tmp_path, episodes=2, verbose=0)
    assert again["points"] == results["points"]
    figure = plot_robustness(tmp_path / "robustness" / "results.json", tmp_path / "robustness.png")
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
