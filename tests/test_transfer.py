"""Size-agnostic models (a grid-relative observation scale follows the grid) and the transfer experiment."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import torch
from stable_baselines3 import DQN

import sb3_wildfire
from sb3_wildfire.algos.torch_layers import ScaledObservation, observation_scale, rescale_for, rescaled
from sb3_wildfire.cli import main
from sb3_wildfire.envs.vec_env import WildfireVecEnv
from sb3_wildfire.evaluation import evaluate
from sb3_wildfire.experiments.figures import plot_transfer
from sb3_wildfire.experiments.transfer import BASELINES, run_transfer, transfer_csv, transfer_table

torch.set_num_threads(1)
#: the shipped model scored on other grids and teams: the transfer measured here
pytestmark = pytest.mark.filterwarnings("ignore:the model was trained on:UserWarning")


@pytest.fixture(scope="module")
def shipped():
    """Return the shipped calm model, saved before grid-relative scales were recognised: a plain buffer of 2/32 factors."""
    return sb3_wildfire.load_model(sb3_wildfire.pretrained_model_path())


def _extractors(model):
    return [module for module in model.policy.modules() if isinstance(module, ScaledObservation)]


def _observations(grid_size, n_drones=5, steps=5):
    """Observations of a few seeded steps on a grid (the greedy policy moving the drones)."""
    from sb3_wildfire.evaluation.baselines import make_heuristic

    env = WildfireVecEnv(n_envs=2, seed=3, grid_size=grid_size, n_drones=n_drones)
    policy = make_heuristic("greedy", env=env, seed=3)
    observations, seen = env.reset(), []
    for _ in range(steps):
        seen.append(observations)
        observations, *_ = env.step(policy.predict(observations)[0])
    return np.concatenate(seen)


def test_the_shipped_model_loads_grid_relative_and_rescales(shipped):
    extractors = _extractors(shipped)
    assert len(extractors) == 2  # the online and the target network
    assert all(extractor.grid_relative and extractor.grid_size == 32 for extractor in extractors)
    try:
        assert rescale_for(shipped, 64) == 32
        for extractor in extractors:
            assert extractor.grid_size == 64
            assert extractor.scale.tolist() == [2 / 64] * 5 + [1.0] * 10  # exact: 2/64 is a power of two
        assert rescale_for(shipped, 64) is None  # already there: nothing changes
    finally:
        assert rescale_for(shipped, WildfireVecEnv(n_envs=1, grid_size=32)) == 64
    assert all(extractor.scale.tolist() == [2 / 32] * 5 + [1.0] * 10 for extractor in extractors)


def test_on_grid_32_nothing_changes_and_actions_are_equal_exactly(shipped):
    observations = _observations(32)
    before = shipped.predict(observations, deterministic=True)[0]
    with rescaled(shipped, 32) as previous:
        assert previous is None
        assert np.array_equal(shipped.predict(observations, deterministic=True)[0], before)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning on the model's own grid
        result = evaluate(shipped, 4, grid_size=32)
    assert result.n_episodes == 4


def test_a_rescaled_model_acts_as_one_built_for_that_grid(shipped):
    observations = _observations(64)
    native = ScaledObservation(WildfireVecEnv(n_envs=1, grid_size=64).observation_space, scale="grid")
    assert native.grid_relative and native.grid_size == 64
    with pytest.warns(UserWarning, match="rescaled from grid 32 to grid 64"), rescaled(shipped, 64) as previous:
        assert previous == 32
        scaled = shipped.policy.q_net.features_extractor(torch.as_tensor(observations))
        assert torch.equal(scaled, native(torch.as_tensor(observations)))
    assert shipped.policy.q_net.features_extractor.grid_size == 32  # restored after the block


def test_evaluate_and_play_rescale_with_a_warning_naming_both_grids(shipped):
    from sb3_wildfire.evaluation.episodes import record_episode

    with pytest.warns(UserWarning, match="rescaled from grid 32 to grid 24"):
        scaled = evaluate(shipped, 4, grid_size=24)
    assert shipped.policy.q_net.features_extractor.grid_size == 32  # the caller's model is left as it was
    with pytest.warns(UserWarning, match="to grid 24"), rescaled(shipped, 24):
        by_hand = evaluate(shipped, 4, grid_size=24)  # scaled already: nothing more to do
    np.testing.assert_array_equal(scaled.scores, by_hand.scores)
    with pytest.warns(UserWarning, match="rescaled from grid 32 to grid 16"):
        frames, _ = record_episode(shipped, seed=0, grid_size=16, max_frames=2)
    assert frames[0].shape[:2] == frames[-1].shape[:2]
    assert shipped.policy.q_net.features_extractor.grid_size == 32


def test_weather_factors_keep_their_values():
    model = sb3_wildfire.load_model(sb3_wildfire.pretrained_model_path("spetses"))
    extractor = model.policy.q_net.features_extractor
    assert extractor.grid_relative and extractor.grid_size == 32
    assert rescale_for(model, 64) == 32
    assert extractor.scale.tolist() == pytest.approx([*observation_scale(64), 0.1, 0.1, 1.0, 1.0, 1.0], rel=1e-7)


@pytest.mark.parametrize("scale", [None, [0.1] * 15, [2 / 32] * 4 + [0.5] + [1.0] * 10, [2 / 16] * 5 + [1.0] * 10])
def test_a_scale_that_is_not_grid_relative_is_left_alone(scale):
    env = WildfireVecEnv(n_envs=1, grid_size=32)
    kwargs = {"net_arch": [8], "features_extractor_class": ScaledObservation, "features_extractor_kwargs": {"scale": scale}}
    model = DQN("MlpPolicy", env, policy_kwargs=kwargs, device="cpu", seed=0)
    before = [extractor.scale.clone() for extractor in _extractors(model)]
    assert not any(extractor.grid_relative for extractor in _extractors(model))
    assert model.policy.q_net.features_extractor.grid_size is None
    assert rescale_for(model, 64) is None
    assert all(torch.equal(extractor.scale, old) for extractor, old in zip(_extractors(model), before, strict=True))
    with pytest.raises(ValueError, match="not grid-relative"):
        model.policy.q_net.features_extractor.rescale(64)


def test_a_saved_grid_relative_model_rescales_after_loading(tmp_path):
    env = WildfireVecEnv(n_envs=1, grid_size=16)
    kwargs = {"net_arch": [8], "features_extractor_class": ScaledObservation, "features_extractor_kwargs": {"scale": "grid"}}
    DQN("MlpPolicy", env, policy_kwargs=kwargs, device="cpu", seed=0).save(tmp_path / "model.zip")
    model = sb3_wildfire.load_model(tmp_path / "model.zip")
    assert model.policy.q_net.features_extractor.grid_size == 16
    assert rescale_for(model, 48) == 16
    assert model.policy.q_net.features_extractor.scale[0].item() == pytest.approx(2 / 48)


def test_rescale_for_refuses_what_is_not_a_grid():
    with pytest.raises(ValueError, match="grid_size"):
        rescale_for(DQN("MlpPolicy", WildfireVecEnv(n_envs=1), device="cpu"), 0)
    with pytest.raises(TypeError, match="`env` must be a grid size"):
        rescale_for(DQN("MlpPolicy", WildfireVecEnv(n_envs=1), device="cpu"), "64")


def test_the_experiment_scores_every_cell_on_the_same_fires_resumes_and_draws(tmp_path, monkeypatch, shipped):
    results = run_transfer(tmp_path, 3, grid_sizes=[16, 24], team_sizes=[1, 2], verbose=0)
    policies = ["shipped calm model", *BASELINES]
    assert [(c["grid_size"], c["n_drones"], c["policy"]) for c in results["cells"]] == [
        (grid, team, policy) for grid in (16, 24) for team in (1, 2) for policy in policies
    ]
    assert results["models"]["shipped calm model"]["grid_relative"] is True
    saved = json.loads((tmp_path / "transfer" / "results.json").read_text())
    assert saved["cells"] == results["cells"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        alone = evaluate(shipped, 3, grid_size=24, n_drones=2)  # the same fires, scored alone
    cell = next(c for c in saved["cells"] if (c["grid_size"], c["n_drones"], c["policy"]) == (24, 2, "shipped calm model"))
    assert cell["score_mean"] == pytest.approx(alone.mean_score, abs=1e-12)
    assert 0.0 <= cell["capped_fraction"] <= 1.0

    def refuse(*args, **kwargs):
        raise AssertionError("a cell already scored was scored again")

    monkeypatch.setattr("sb3_wildfire.experiments.transfer.evaluate", refuse)
    monkeypatch.setattr("sb3_wildfire.experiments.transfer.evaluate_baseline", refuse)
    assert run_transfer(tmp_path, 3, grid_sizes=[16, 24], team_sizes=[1, 2], verbose=0)["cells"] == results["cells"]
    table = transfer_table(tmp_path)
    assert "**shipped calm model - full-map oracle**" in table and "| 24 |" in table
    csv_rows = transfer_csv(results).splitlines()
    assert csv_rows[0].startswith("grid_size,n_drones,policy,score_mean") and len(csv_rows) == 1 + 4 * len(policies)
    pytest.importorskip("matplotlib")
    assert plot_transfer(tmp_path, tmp_path / "transfer.png").stat().st_size > 0
    with pytest.raises(ValueError, match="`model` must be one of"):
        plot_transfer(results, tmp_path / "other.png", model="nope")


def test_the_experiment_refuses_bad_input(tmp_path):
    with pytest.raises(ValueError, match="grid_sizes"):
        run_transfer(tmp_path, 2, grid_sizes=[16, 16])
    with pytest.raises(ValueError, match="team_sizes"):
        run_transfer(tmp_path, 2, team_sizes=[0])
    with pytest.raises(ValueError, match="labels must differ"):
        run_transfer(tmp_path, 2, models={"local greedy": sb3_wildfire.pretrained_model_path()})
    assert not (tmp_path / "transfer").exists()


def test_the_cli_runs_a_small_matrix_and_plots_it(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    args = ["experiment", "transfer", "--episodes", "2", "--grid-sizes", "16", "--team-sizes", "1", "--output", str(tmp_path)]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "**full-map oracle**" in out and (tmp_path / "transfer" / "results.csv").is_file()
    assert (tmp_path / "transfer" / "transfer.png").is_file()
    figure = tmp_path / "heat.png"
    assert main(["plot", "transfer", "--results", str(tmp_path), "--output", str(figure)]) == 0
    assert figure.is_file()
    named = ["plot", "transfer", "--results", str(tmp_path), "--model", "shipped calm model", "--output", str(figure)]
    assert main(named) == 0
    assert main([*named[:-3], "nope", "--output", str(figure)]) == 2
    assert "`model` must be one of the results' models ['shipped calm model'], got 'nope'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["experiment", "robustness", "--grid-sizes", "16", "--summary-only", "--output", str(tmp_path)])
    assert "argument --grid-sizes: only the transfer experiment takes it, not robustness" in capsys.readouterr().err


def test_models_are_labelled_by_label_file_pairs_or_their_stems(tmp_path):
    from sb3_wildfire.experiments.transfer import parse_model_labels
    from sb3_wildfire.runs.pretrained import pretrained_model_path

    labels = parse_model_labels(["mine=runs/a/best_model.zip", "other.zip", "pretrained:spetses"])
    assert labels == {
        "mine": tmp_path.__class__("runs/a/best_model.zip"),
        "other": tmp_path.__class__("other.zip"),
        "madqn_spetses_grid32_drones5": pretrained_model_path("spetses"),
    }
    assert list(parse_model_labels(["a/best_model.zip", "b/best_model.zip"])) == ["a/best_model", "b/best_model"]
    with pytest.raises(ValueError, match=r"FILE or LABEL=FILE, got '=x.zip'"):
        parse_model_labels(["=x.zip"])
    with pytest.raises(ValueError, match=r"distinct labels, got \['x', 'x'\]"):
        parse_model_labels(["x=a.zip", "x=b.zip"])
    with pytest.raises(ValueError, match=r"scenario.*universal.*'nope'"):
        parse_model_labels(["pretrained:nope"])


def test_a_model_trained_without_the_help_feature_is_scored_without_it(tmp_path, shipped):
    from sb3_wildfire.algos import MODEL_RECORD, model_record

    setattr(shipped, MODEL_RECORD, model_record("dqn", {"help_feature": False, "grid_size": 64}))
    try:
        shipped.save(tmp_path / "blind.zip")
    finally:
        delattr(shipped, MODEL_RECORD)
    blind = f"no help={tmp_path / 'blind.zip'}"
    results = run_transfer(tmp_path, 3, models=[blind], grid_sizes=[24], team_sizes=[2], verbose=0)
    assert results["models"]["no help"]["env_kwargs"] == {"help_feature": False}  # the grid is the cell's
    cell = next(c for c in results["cells"] if c["policy"] == "no help")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        without = evaluate(shipped, 3, grid_size=24, n_drones=2, help_feature=False)
        with_help = evaluate(shipped, 3, grid_size=24, n_drones=2)
    assert cell["score_mean"] == pytest.approx(without.mean_score, abs=1e-12)
    assert without.mean_score != pytest.approx(with_help.mean_score, abs=1e-9)  # the test tells the two apart
    default = run_transfer(tmp_path / "shipped", 1, grid_sizes=[16], team_sizes=[1], verbose=0)
    assert default["models"]["shipped calm model"]["env_kwargs"] == {}  # no record: the env's defaults


def test_the_drones_figure_draws_the_models_of_transfer_results(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    import shutil
    from pathlib import Path

    from sb3_wildfire.experiments.figures import plot_drones

    drones = tmp_path / "drones"
    drones.mkdir()
    for job in sorted(Path("docs/results/drones").glob("*.json"))[:6]:
        shutil.copy(job, drones / job.name)
    run_transfer(tmp_path, 2, grid_sizes=[32], team_sizes=[2, 3], verbose=0)
    figure = plot_drones(tmp_path, tmp_path / "fig5b.png", transfer=tmp_path)
    assert figure.stat().st_size > 0
    with pytest.raises(ValueError, match="no cell of grid 32"):
        plot_drones(tmp_path, tmp_path / "none.png", transfer={"episodes": 2, "seed": 0, "cells": [], "models": {}})
    args = ["plot", "drones", "--results", str(tmp_path), "--transfer", str(tmp_path), "--output", str(tmp_path / "c.png")]
    assert main(args) == 0
    with pytest.raises(SystemExit):
        main(["plot", "transfer", "--transfer", str(tmp_path), "--output", str(tmp_path / "d.png")])
    assert "argument --transfer: only the drones figure takes it" in capsys.readouterr().err


def test_the_cli_scores_the_fires_of_the_seed_it_is_given(tmp_path, capsys):
    args = ["experiment", "transfer", "--episodes", "2", "--grid-sizes", "16", "--team-sizes", "2", "--output"]
    assert main([*args, str(tmp_path / "a"), "--fire-seed", "5"]) == 0
    results = json.loads((tmp_path / "a" / "transfer" / "results.json").read_text())
    expected = sb3_wildfire.evaluation.baselines.evaluate_baseline("greedy", 2, seed=5, grid_size=16, n_drones=2)
    assert results["seed"] == 5
    greedy = next(c for c in results["cells"] if c["policy"] == "local greedy")
    assert greedy["score_mean"] == pytest.approx(expected.mean_score, abs=1e-12)
    with pytest.raises(SystemExit):
        main(["experiment", "drones", "--fire-seed", "5", "--summary-only", "--output", str(tmp_path)])
    assert "argument --fire-seed: only the transfer experiment takes it" in capsys.readouterr().err


def test_every_size_is_checked_before_the_first_cell_is_scored(tmp_path, capsys):
    with pytest.raises(
        ValueError, match=r"`grid_sizes` holds 3, which no env takes: `grid_size` must be in \[5, 1024\], got 3"
    ):
        run_transfer(tmp_path, 1, grid_sizes=[16, 3], team_sizes=[1], verbose=0)
    with pytest.raises(ValueError, match=r"`team_sizes` holds 2000, which no env takes: `n_drones` must be in \[0, 1024\]"):
        run_transfer(tmp_path, 1, grid_sizes=[16], team_sizes=[1, 2000], verbose=0)
    assert not (tmp_path / "transfer").exists()  # nothing scored
    args = ["experiment", "transfer", "--episodes", "1", "--grid-sizes", "16", "3", "--team-sizes", "1", "--output"]
    assert main([*args, str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "`grid_sizes` holds 3" in error and not (tmp_path / "transfer").exists()


def test_a_label_given_another_model_file_is_scored_again(tmp_path):
    import shutil

    from sb3_wildfire.runs.pretrained import pretrained_model_path

    model = tmp_path / "model.zip"
    shutil.copy(pretrained_model_path("paper"), model)
    sizes = {"grid_sizes": [16], "team_sizes": [2], "verbose": 0}
    first = run_transfer(tmp_path, 2, models={"mine": model}, **sizes)
    assert len(first["models"]["mine"]["sha256"]) == 64
    shutil.copy(pretrained_model_path("universal"), model)  # the same label and file name, another model
    with pytest.warns(UserWarning, match=r"the transfer results of \['mine'\] were scored from another model file"):
        second = run_transfer(tmp_path, 2, models={"mine": model}, **sizes)
    assert second["models"]["mine"]["sha256"] != first["models"]["mine"]["sha256"]
    scored = evaluate(sb3_wildfire.load_model(model), 2, seed=first["seed"], grid_size=16, n_drones=2)
    cell = next(c for c in second["cells"] if c["policy"] == "mine")
    assert cell["score_mean"] == pytest.approx(scored.mean_score, abs=1e-12)  # the new file's score, not the old one's
    kept = json.loads((tmp_path / "transfer" / "results.json.previous-1").read_text())
    assert kept["cells"] == first["cells"]  # the earlier results are kept
    baselines = [c for c in second["cells"] if c["policy"] != "mine"]
    assert baselines == [c for c in first["cells"] if c["policy"] != "mine"]  # the heuristics' cells are kept


@pytest.mark.parametrize(
    "text", ['{"episodes": 2, "seed": 1, "cells": [{"grid_size": 16', '{"episodes": 2, "seed": 1, "cells": [{"policy": 3}]}']
)
def test_crafted_or_partial_transfer_and_robustness_results_are_refused_in_one_line(tmp_path, capsys, text):
    for experiment in ("transfer", "robustness"):
        (tmp_path / experiment).mkdir(exist_ok=True)
        (tmp_path / experiment / "results.json").write_text(text)
        assert main(["experiment", experiment, "--summary-only", "--output", str(tmp_path)]) == 2
        error = capsys.readouterr().err
        assert error.count("\n") == 1 and f"{experiment} results" in error and "results.json" in error, error
    assert main(["plot", "transfer", "--results", str(tmp_path), "--output", str(tmp_path / "t.png")]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "does not hold transfer results" in error, error
    assert (tmp_path / "transfer" / "results.json").read_text() == text  # nothing written over it
