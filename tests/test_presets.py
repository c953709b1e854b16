"""The presets and their search spaces: each preset is a point of its space, from which its first trial is read."""

from __future__ import annotations

import optuna
import pytest

from sb3_wildfire.algos import ALGORITHMS, presets
from sb3_wildfire.algos.presets import (
    DEFAULT_SLOTS,
    SEARCH_SPACES,
    Choice,
    Uniform,
    default_hyperparams,
    merge_hyperparams,
    preset_trial,
    trial_kwargs,
)


def test_every_algorithm_with_a_sampler_but_the_guided_ones_has_a_space():
    tunable = {name for name, entry in ALGORITHMS.items() if entry.sampler is not None and entry.guides is None}
    assert set(SEARCH_SPACES) == tunable


@pytest.mark.parametrize("algo", sorted(SEARCH_SPACES))
def test_each_preset_is_a_point_of_its_space(algo):
    point = preset_trial(algo)
    assert list(point) == list(SEARCH_SPACES[algo])  # every dimension, in the order the sampler draws
    assert all(value in SEARCH_SPACES[algo][name] for name, value in point.items())
    preset = default_hyperparams(algo, "tuned", 400_000)
    sampled = trial_kwargs(point, DEFAULT_SLOTS)
    sampled.pop("normalize_reward", None)  # False: the env as it is, which the preset trains on
    assert merge_hyperparams(preset, sampled).items() >= preset.items()


def test_the_samplers_draw_from_the_table(monkeypatch):
    narrow = {**SEARCH_SPACES["a2c"], "n_steps": Choice((16,)), "learning_rate": Uniform(1e-4, 1e-4)}
    monkeypatch.setitem(SEARCH_SPACES, "a2c", narrow)
    trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
    params = presets.sample_a2c_params(trial, 8, DEFAULT_SLOTS, {})
    assert (params["n_steps"], params["learning_rate"]) == (16, 1e-4)
    assert set(trial.params) == set(narrow)


def test_a_preset_outside_its_space_is_refused(monkeypatch):
    ppo = presets.ppo_defaults
    monkeypatch.setattr(presets, "ppo_defaults", lambda preset, *args: {**ppo(preset, *args), "gamma": 0.5})
    with pytest.raises(ValueError, match=r"the tuned preset of 'ppo' is outside its search space: \{'gamma': 0.5\}"):
        preset_trial("ppo")
    monkeypatch.setattr(presets, "ppo_defaults", lambda preset, *args: {**ppo(preset, *args), "batch_size": 600})
    with pytest.raises(ValueError, match=r"'ppo' is not a point of its search space: \['batch_size'\] differ"):
        preset_trial("ppo")
    with pytest.raises(ValueError, match="`algo` must be one of"):
        preset_trial("mappo")


def test_version_03s_table_of_preset_trials_is_derived():
    assert presets.PRESET_TRIALS == {algo: preset_trial(algo) for algo in SEARCH_SPACES}
    assert presets.PRESET_TRIALS["ars"] == {
        "n_delta": 2, "keep_all_directions": True, "net_arch": "64", "delta_std": 0.05, "learning_rate": 0.009,
    }  # fmt: skip
