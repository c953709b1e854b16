"""Algorithms compared over run folders (``plot compare``), and ``plot curves`` on short runs."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_wildfire.cli import main
from sb3_wildfire.evaluation import mean_ci
from sb3_wildfire.experiments.curves import compare_curves, plot_compare, plot_curves
from sb3_wildfire.runs import RunConfig, elapsed_seconds, save_evaluations, write_run_config

pytest.importorskip("matplotlib")


def fake_run(folder, algo, seed, evaluations):
    """Write a run folder with its config.json and an evaluations.npz of ``(timesteps, fires, seconds, score)`` rows."""
    folder.mkdir(parents=True)
    config = RunConfig(algo=algo, n_envs=1, total_timesteps=1_000, seed=seed, env_kwargs={}, hyperparams={})
    write_run_config(folder, config)
    if evaluations is not None:
        (folder / "eval").mkdir()
        history = [
            {"timesteps": t, "fires_trained": f, "wall_clock_s": s, "train_seconds": s, "score_mean": score}
            for t, f, s, score in evaluations
        ]
        save_evaluations(folder / "eval" / "evaluations.npz", history)
    return folder


@pytest.fixture
def runs(tmp_path):
    fake_run(tmp_path / "all" / "dqn_1", "dqn", 0, [(0, 0, 1.0, 0.2), (100, 10, 3.0, 0.4), (200, 20, 5.0, 0.6)])
    fake_run(tmp_path / "all" / "dqn_2", "dqn", 1, [(0, 0, 2.0, 0.4), (100, 20, 4.0, 0.8), (200, 40, 6.0, 1.0)])
    fake_run(tmp_path / "all" / "ppo_1", "ppo", 0, [(0, 0, 1.0, 0.5), (200, 10, 2.0, 0.7)])
    return tmp_path / "all"


def test_compare_groups_by_algorithm_on_a_common_grid(runs):
    curves = compare_curves([runs], x="fires", points=3)
    assert list(curves) == ["dqn", "ppo"]
    dqn = curves["dqn"]
    assert [p.name for p in dqn["runs"]] == ["dqn_1", "dqn_2"]
    np.testing.assert_allclose(dqn["x"], [0.0, 10.0, 20.0])
    seed_0, seed_1 = np.array([0.2, 0.4, 0.6]), np.array([0.4, 0.6, 0.8])  # seed 1 at 10 fires: halfway to 0.8
    np.testing.assert_allclose(dqn["mean"], (seed_0 + seed_1) / 2)
    expected = [mean_ci(np.array([a, b]))[1] for a, b in zip(seed_0, seed_1, strict=True)]
    np.testing.assert_allclose(dqn["ci95"], expected)
    assert curves["ppo"]["ci95"] is None  # one seed: no band
    np.testing.assert_allclose(curves["ppo"]["mean"], [0.5, 0.6, 0.7])


def test_compare_against_timesteps_and_seconds(runs):
    by_steps = compare_curves([runs / "dqn_1", runs / "dqn_2"], x="timesteps", points=3)
    np.testing.assert_allclose(by_steps["dqn"]["x"], [0.0, 100.0, 200.0])
    np.testing.assert_allclose(by_steps["dqn"]["mean"], [0.3, 0.6, 0.8])
    by_seconds = compare_curves(runs, x="seconds", points=2)
    np.testing.assert_allclose(by_seconds["dqn"]["x"], [2.0, 5.0])  # from the later start to the earlier end
    np.testing.assert_allclose(by_seconds["dqn"]["mean"], [(0.3 + 0.4) / 2, (0.6 + 0.9) / 2])


def test_plot_compare_writes_a_png(runs, tmp_path):
    path = plot_compare([runs], tmp_path / "figures" / "compare.png", x="timesteps")
    assert path.read_bytes()[:4] == b"\x89PNG"


def test_compare_errors_name_the_folder(runs, tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match=r"empty.*is not a run folder"):
        compare_curves([runs, tmp_path / "empty"])
    fake_run(tmp_path / "noeval" / "a2c_1", "a2c", 0, None)
    with pytest.raises(FileNotFoundError, match=r"a2c_1.*has no evaluations"):
        compare_curves([tmp_path / "noeval"])
    with pytest.raises(ValueError, match="`x` must be one of"):
        compare_curves([runs], x="episodes")
    assert not (tmp_path / "out.png").exists()


def test_cli_plot_compare(runs, tmp_path, capsys):
    output = tmp_path / "compare.png"
    assert main(["plot", "compare", str(runs / "dqn_1"), str(runs / "ppo_1"), "--output", str(output), "--x", "seconds"]) == 0
    assert capsys.readouterr().out.strip() == str(output)
    assert output.read_bytes()[:4] == b"\x89PNG"
    assert main(["plot", "compare", str(tmp_path / "nowhere"), "--output", str(tmp_path / "x.png")]) == 2
    assert "nowhere" in capsys.readouterr().err and not (tmp_path / "x.png").exists()
    with pytest.raises(SystemExit):
        main(["plot", "curves", str(runs), "--run", str(runs), "--output", str(tmp_path)])
    assert "only the compare figure takes run folders" in capsys.readouterr().err


def test_elapsed_seconds_over_resumes():
    new = [{"wall_clock_s": 1.0, "train_seconds": 1.0}, {"wall_clock_s": 0.5, "train_seconds": 7.5}]
    assert elapsed_seconds(new) == [1.0, 7.5]
    # an older version kept only each part's clock: a part starts where it goes back
    old = [{"wall_clock_s": 2.0}, {"wall_clock_s": 4.0}, {"wall_clock_s": 1.0}, {"wall_clock_s": 3.0}]
    assert elapsed_seconds(old) == [2.0, 4.0, 5.0, 7.0]
    # a resumed old run goes on with train_seconds (NaN in the records before, as save_evaluations writes them)
    mixed = [{"wall_clock_s": 2.0, "train_seconds": np.nan}, {"wall_clock_s": 1.0, "train_seconds": 3.0}]
    assert elapsed_seconds(mixed) == [2.0, 3.0]
    with pytest.raises(ValueError, match="evaluation 0 records no time"):
        elapsed_seconds([{"timesteps": 0}])


def fake_fires(folder, n_fires):
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(log_dir=str(folder / "tb" / "dqn_1"))
    for fire in range(1, n_fires + 1):
        writer.add_scalar("wildfire/fires", fire, fire * 10)
        writer.add_scalar("wildfire/score", 0.5, fire * 10)
        writer.add_scalar("wildfire/team_return", 1.0, fire * 10)
    writer.close()
    return folder


def test_curves_below_the_moving_average_warn_and_write_nothing(tmp_path, capsys):
    short = fake_fires(tmp_path / "short", 99)
    with pytest.warns(UserWarning) as caught:
        assert plot_curves(short, tmp_path / "figures") == []
    messages = [str(warning.message) for warning in caught]
    assert len(messages) == 2 and "curves_1000.png not written: its moving average takes 100 fires" in messages[0]
    assert messages[0].endswith("has 99") and "curves_10000.png not written" in messages[1]
    assert not list((tmp_path / "figures").iterdir())
    assert main(["plot", "curves", "--run", str(short), "--output", str(tmp_path / "cli")]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("sb3-wildfire: warning:") == 2
    medium = fake_fires(tmp_path / "medium", 100)
    with pytest.warns(UserWarning, match="curves_10000.png not written"):
        written = plot_curves(medium, tmp_path / "medium_figures")
    assert [p.name for p in written] == ["curves_1000.png"]
