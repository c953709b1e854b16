"""The BenchMARL task's views of the fire: the state in [0, 1], pooled, images channels-last, and map observations."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.filterwarnings("ignore")
pytest.importorskip("benchmarl")
import torch  # noqa: E402
from conftest import MARL_TINY as TINY  # noqa: E402
from tensordict.nn import TensorDictModule  # noqa: E402

from sb3_wildfire.envs.benchmarl_task import (  # noqa: E402
    PooledState,
    WildfireTask,
    observation_transforms,
    state_transforms,
)
from sb3_wildfire.envs.map_observations import EGOCENTRIC_PLANES, SCALES, TARGET_PLANES, WINDOW  # noqa: E402
from sb3_wildfire.evaluation import evaluate  # noqa: E402
from sb3_wildfire.experiments.marl import CONFIGS, job_path, run_marl, score_policy, shipped_config  # noqa: E402

TASK = {"grid_size": 8, "n_drones": 2, "max_cycles": 20}
#: A grid on which the shipped configurations' convolutions and pooling act (qmix_pooled_state pools to 8 x 8)
SHIPPED_TASK = {"grid_size": 16, "n_drones": 2, "max_cycles": 20}
SHIPPED = Path(__file__).parent.parent / "docs" / "results" / "marl"


def _env_and_transforms(config):
    task = WildfireTask.WILDFIRE.get_task(config)
    env = task.get_env_fun(num_envs=2, continuous_actions=False, seed=0, device="cpu")()
    return task, env, task.get_env_transforms(env)


def _apply(transforms, tensordict):
    for transform in transforms:
        tensordict = transform._call(tensordict)
    return tensordict


def test_the_state_in_unit_planes_is_each_plane_over_its_largest_value():
    config = {**TASK, "n_drones": 3, "state_format": "grid", "max_temperature": 50.0}
    _, env, transforms = _env_and_transforms({**config, "state_scale": "unit"})
    observed = env.rand_step(env.reset())["next"]  # a fire with drones on it, after one step
    scaled = _apply(transforms, observed.clone())["state"]
    factors = torch.tensor([1 / 2, 1 / 50, 1 / 3], dtype=torch.float32)[:, None, None]  # cell state, temperature, drones
    assert torch.equal(scaled, observed["state"] * factors)
    assert scaled.max() <= 1.0 and scaled.min() >= 0.0 and (scaled[:, 1] > 0).any()
    assert state_transforms(config) == [] and observation_transforms(config) == []  # the env as it is by default
    _, flat, (norm,) = _env_and_transforms({**TASK, "n_drones": 3, "state_format": "flat", "state_scale": "unit"})
    observed = flat.reset()
    factors = torch.tensor([1 / 2, 1 / 100, 1 / 3], dtype=torch.float32).repeat_interleave(64)
    assert torch.equal(norm._call(observed.clone())["state"], observed["state"] * factors)


def test_a_pooled_state_is_the_mean_of_each_square_of_cells_by_hand():
    state = torch.arange(2 * 3 * 4 * 4, dtype=torch.float32).reshape(2, 3, 4, 4)
    pooled = PooledState(2)._apply_transform(state)
    assert pooled.shape == (2, 3, 2, 2)
    for forest, plane, row, col in np.ndindex(2, 3, 2, 2):
        square = state[forest, plane, 2 * row : 2 * row + 2, 2 * col : 2 * col + 2]
        assert pooled[forest, plane, row, col] == square.mean()

    task, env, transforms = _env_and_transforms({**TASK, "state_format": "grid", "state_scale": "unit", "state_size": 4})
    assert task.state_spec(_transformed(env, transforms))["state"].shape == (3, 4, 4)
    observed = env.reset()
    out = _apply(transforms, observed.clone())["state"]
    unit = observed["state"] * torch.tensor([1 / 2, 1 / 100, 1 / 2], dtype=torch.float32)[:, None, None]
    assert torch.allclose(out, unit.reshape(2, 3, 4, 2, 4, 2).mean(dim=(3, 5)))


def _transformed(env, transforms):
    from torchrl.envs import Compose, TransformedEnv

    return TransformedEnv(env, Compose(*[transform.clone() for transform in transforms]))


def test_channels_last_lays_the_map_and_the_grid_state_out_as_benchmarls_cnn_reads_them():
    config = {**TASK, "observation": "egocentric_targets", "state_format": "grid", "channels_last": True}
    task, env, transforms = _env_and_transforms(config)
    observed = env.reset()
    out = _apply(transforms, observed.clone())
    planes = len(SCALES) * (len(EGOCENTRIC_PLANES) + len(TARGET_PLANES))
    assert observed["drone", "observation", "map"].shape == (2, 2, planes, WINDOW, WINDOW)
    assert torch.equal(out["drone", "observation", "map"], observed["drone", "observation", "map"].permute(0, 1, 3, 4, 2))
    assert torch.equal(out["state"], observed["state"].permute(0, 2, 3, 1)) and out["state"].is_contiguous()
    assert torch.equal(out["drone", "observation", "features"], observed["drone", "observation", "features"])
    wrapped = _transformed(env, transforms)
    assert task.observation_spec(wrapped)["drone", "observation", "map"].shape == (2, WINDOW, WINDOW, planes)
    assert task.state_spec(wrapped)["state"].shape == (8, 8, 3)
    # the features of a map observation are scaled as the paper's are
    _, _, (norm, _, _) = _env_and_transforms({**config, "observation_scale": "grid"})
    assert norm.in_keys == [("drone", "observation", "features")]


@pytest.mark.parametrize(
    ("option", "value", "words"),
    [
        ("state_scale", "max", "`state_scale` must be null or 'unit', got 'max'"),
        ("state_size", 9, "`state_size` must be null or a divisor of the grid size 8 ([1, 2, 4, 8]), got 9"),
        ("state_size", 3, "`state_size` must be null or a divisor of the grid size 8 ([1, 2, 4, 8]), got 3"),
        ("state_size", True, "`state_size` must be null or a divisor of the grid size 8 ([1, 2, 4, 8]), got True"),
        ("channels_last", "yes", "`channels_last` must be true or false, got 'yes'"),
    ],
)
def test_bad_state_and_image_options_are_refused_naming_them(option, value, words):
    with pytest.raises(ValueError, match=re.escape(words)):
        WildfireTask.WILDFIRE.get_task({**TASK, "state_format": "grid", option: value})


def test_a_pooled_state_needs_the_grid_layout_and_a_scale_needs_the_features():
    from gymnasium import spaces

    from sb3_wildfire.envs.observations import OBSERVATIONS, register_observation

    with pytest.raises(ValueError, match="pools the state's planes, so `state_format` must be 'grid', got 'flat'"):
        WildfireTask.WILDFIRE.get_task({**TASK, "state_format": "flat", "state_size": 4})

    def observe(sim, forests, features):
        n = sim.n_forests if forests is None else len(forests)
        return np.zeros((n, sim.config.n_drones, 1, 2, 2), dtype=np.float32)

    register_observation("toy_image", lambda config: spaces.Box(0, 1, (1, 2, 2), np.float32), observe, check=False)
    try:
        words = "the observation 'toy_image' has none (its entries: ['a (1, 2, 2) Box']): it must be null there, got 'grid'"
        with pytest.raises(ValueError, match=re.escape(words)):
            WildfireTask.WILDFIRE.get_task({**TASK, "observation": "toy_image", "observation_scale": "grid"})
        (permute,) = observation_transforms({**TASK, "observation": "toy_image", "channels_last": True})
        assert permute.in_keys == [("drone", "observation")]  # a (planes, H, W) Box is an image too
    finally:
        OBSERVATIONS.pop("toy_image", None)
    with pytest.warns(UserWarning, match="`channels_last` is true, but the observation 'features' has no"):
        WildfireTask.WILDFIRE.get_task({**TASK, "state_format": "flat", "channels_last": True})


def test_the_defaults_leave_the_env_and_the_critic_as_they_were(tmp_path, monkeypatch):
    import benchmarl.experiment

    task = WildfireTask.WILDFIRE.get_from_yaml()
    env = task.get_env_fun(num_envs=2, continuous_actions=False, seed=0, device="cpu")()
    assert task.get_env_transforms(env) == []
    built = {}
    monkeypatch.setattr(benchmarl.experiment, "Experiment", lambda **kwargs: built.update(kwargs) or 1 / 0)
    with pytest.raises(ZeroDivisionError):
        run_marl(tmp_path, "iql", frames=6_000, episodes=1, task_config=TASK)
    assert built["critic_model_config"] is built["model_config"]
    made = {}
    monkeypatch.setattr("sb3_wildfire.envs.benchmarl_task.WildfireTorchRLEnv", lambda **kwargs: made.update(kwargs))
    WildfireTask.WILDFIRE.get_task({**TASK, "state_scale": "unit", "channels_last": True}).get_env_fun(2, False, 0, "cpu")()
    assert sorted(made) == ["device", "grid_size", "max_cycles", "n_drones", "n_forests", "seed"]  # no task option


def test_a_policy_over_the_map_is_scored_on_the_project_fires_as_it_was_trained():
    """A rule on the channels-last map and the scaled features plays the fires of the same rule on the env's own."""
    config = {**TASK, "observation": "egocentric", "observation_scale": "grid", "channels_last": True}

    weights = torch.arange(WINDOW * WINDOW).reshape(WINDOW, WINDOW)

    def rule(features, burning):  # a code of the burning pixels at scale 1, else where the ignition point lies
        code = ((burning > 0).long() * weights).sum(dim=(-2, -1))
        return torch.where(code > 0, code % 8, (features[..., 0] > 2.5).long() * 2)

    policy = TensorDictModule(
        lambda features, window: rule(features * 4.0, window[..., 0]),  # features in units of half the grid (8)
        in_keys=[("drone", "observation", "features"), ("drone", "observation", "map")],
        out_keys=[("drone", "action")],
    )

    class Raw:  # the same rule on the vector env's own observation
        def predict(self, observation, state=None, episode_start=None, deterministic=False):
            burning = torch.from_numpy(observation["map"][:, 0])
            return rule(torch.from_numpy(observation["features"]), burning).numpy().astype(np.int64), None

    scores = score_policy(policy, 6, seed=11, **config)
    raw = {key: value for key, value in config.items() if key not in ("observation_scale", "channels_last")}
    expected = evaluate(Raw(), 6, seed=11, **raw).scores
    np.testing.assert_array_equal(scores, expected)


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_each_shipped_configuration_loads_and_one_tiny_iteration_of_it_runs(name, tmp_path):
    config = shipped_config(name)
    on_policy = config["algorithm"] in ("ippo", "mappo")
    tiny = {key: value for key, value in TINY.items() if key.startswith("on_policy" if on_policy else "off_policy")}
    record = run_marl(tmp_path, name, seed=0, frames=40, episodes=2, task_config=SHIPPED_TASK, experiment_config=tiny)
    assert record["frames_trained"] == 40 and len(record["scores"]) == 2
    assert record["task_config"] == {**WildfireTask.WILDFIRE.get_from_yaml().config, **config["task_config"], **SHIPPED_TASK}
    assert record["critic_model_config"] == config["critic_model_config"]


def test_the_model_configs_name_picks_benchmarls_model_and_the_critic_may_differ(tmp_path, monkeypatch):
    import benchmarl.experiment
    from benchmarl.models import CnnConfig, MlpConfig

    built = {}
    original = benchmarl.experiment.Experiment.__init__

    def spy(self, *args, **kwargs):
        built.update(model=kwargs["model_config"], critic=kwargs["critic_model_config"])
        original(self, *args, **kwargs)

    monkeypatch.setattr(benchmarl.experiment.Experiment, "__init__", spy)
    tiny = {key: value for key, value in TINY.items() if key.startswith("on_policy")}
    critic = {"name": "cnn", "cnn_num_cells": [4], "cnn_kernel_sizes": 2, "cnn_strides": 2, "cnn_paddings": 0,
              "cnn_activation_class": "torch.nn.ReLU", "mlp_num_cells": [8]}  # fmt: skip
    task = {**TASK, "state_format": "grid", "channels_last": True}
    run_marl(tmp_path, "mappo", frames=40, episodes=1, task_config=task, experiment_config=tiny,
             model_config={"num_cells": [8]}, critic_model_config=critic)  # fmt: skip
    assert isinstance(built["model"], MlpConfig) and built["model"].num_cells == [8]
    assert isinstance(built["critic"], CnnConfig) and built["critic"].cnn_num_cells == [4]
    assert built["critic"].cnn_activation_class is torch.nn.ReLU
    words = "BenchMARL's Cnn (`critic_model_config`) reads images as (H, W, planes), the env's are (planes, H, W)"
    with pytest.raises(ValueError, match=re.escape(words)):
        run_marl(tmp_path / "planes", "mappo", frames=40, episodes=1, task_config={**task, "channels_last": False},
                 experiment_config=tiny, critic_model_config=critic)  # fmt: skip
    assert not (tmp_path / "planes").exists()
    with pytest.raises(ValueError, match=r"`model_config\['name'\]` must be one of \[.*'cnn'.*\], got 'resnet'"):
        run_marl(tmp_path / "bad", "iql", frames=40, episodes=1, task_config=TASK, model_config={"name": "resnet"})
    assert not (tmp_path / "bad").exists()


def test_a_record_written_before_critic_model_config_existed_is_still_read(tmp_path):
    name = "vdn_tuned_seed0_frames30000.json"
    (tmp_path / "marl").mkdir()
    shutil.copy(SHIPPED / name, tmp_path / "marl")
    shipped = json.loads((SHIPPED / name).read_text())
    assert "critic_model_config" not in shipped and shipped["model_config"]
    assert run_marl(tmp_path, "vdn_tuned", seed=0, frames=30_000, episodes=500) == shipped  # read, not trained
    assert job_path(tmp_path, "vdn_tuned", 0, 30_000).read_text() == (SHIPPED / name).read_text()


def test_the_trained_policy_is_paired_with_a_heuristic_on_the_same_fires():
    from sb3_wildfire.evaluation.paired import evaluate_on_same_fires
    from sb3_wildfire.experiments.marl import paired_with

    config = {**TASK, "observation_scale": "grid"}
    policy = TensorDictModule(lambda observation: (observation[..., 0] * 4.0 > 2.5).long() * 2,
                              in_keys=[("drone", "observation")], out_keys=[("drone", "action")])  # fmt: skip

    class Raw:
        def predict(self, observation, state=None, episode_start=None, deterministic=False):
            return (observation[:, 0] > 2.5).astype(np.int64) * 2, None

    paired = paired_with(policy, "greedy", 6, seed=5, **config)
    expected = evaluate_on_same_fires({"raw": Raw(), "greedy": "greedy"}, 6, seed=5, **TASK)
    np.testing.assert_array_equal(paired["scores"], expected.scores["raw"])
    np.testing.assert_array_equal(paired["reference_scores"], expected.scores["greedy"])
    assert (paired["difference_mean"], paired["difference_ci95"]) == expected.difference("raw", "greedy")
    assert paired["reference"] == "greedy"
    with pytest.raises(ValueError, match=r"`reference` must be one of \['random', 'greedy', 'oracle', 'coordinated'\]"):
        paired_with(policy, "planner", 6, **config)


def test_each_job_records_its_paired_difference_and_the_table_shows_it(tmp_path):
    from sb3_wildfire.experiments.marl import marl_summary, marl_table

    tiny = {key: value for key, value in TINY.items() if key.startswith("off_policy")}
    record = run_marl(tmp_path, "iql", seed=0, frames=40, episodes=3, task_config=TASK, experiment_config=tiny)
    paired = record["paired"]
    assert paired["reference"] == "coordinated" and len(paired["scores"]) == len(paired["reference_scores"]) == 3
    assert paired["difference_mean"] == pytest.approx(np.mean(np.subtract(paired["scores"], paired["reference_scores"])))
    with pytest.raises(ValueError, match=r"`paired` must be one of \[.*'coordinated'\], got 'planner'"):
        run_marl(tmp_path / "bad", "iql", seed=0, frames=40, episodes=3, task_config=TASK, paired="planner")
    assert not (tmp_path / "bad").exists()  # refused before training

    for seed, difference in ((1, 0.01), (2, 0.03)):
        crafted = {**record, "seed": seed, "paired": {**paired, "difference_mean": difference}}
        job_path(tmp_path, "iql", seed, 40).write_text(json.dumps(crafted))
    job_path(tmp_path, "iql", 0, 40).unlink()
    (row,) = marl_summary(tmp_path)
    assert row["paired_reference"] == "coordinated" and row["paired_mean"] == pytest.approx(0.02)
    assert row["paired_ci95"] == pytest.approx(12.706 * 0.01 / 1.0, rel=1e-3)  # Student t over the 2 seeds
    assert "| +0.0200 ± 0.1271 (coordinated) |" in marl_table(tmp_path)
    unpaired = {key: value for key, value in record.items() if key != "paired"}
    job_path(tmp_path, "iql", 3, 40).write_text(json.dumps({**unpaired, "seed": 3}))
    (row,) = marl_summary(tmp_path)
    assert row["paired_mean"] is None and row["seeds"] == 3  # a seed without it: no paired figure for the row
