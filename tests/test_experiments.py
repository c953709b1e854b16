"""The experiment sweeps: jobs, parallel and resumable runs, the storage grid, the tables and the curves."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from sb3_wildfire import experiments
from sb3_wildfire.experiments import Job, jobs_for, run_job, run_jobs, run_jobs_on_storage, summarize
from sb3_wildfire.experiments.curves import fire_series

TINY = {"grid_size": 8, "max_cycles": 60}
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def tiny(job: Job) -> Job:
    return dataclasses.replace(
        job, timesteps=600, n_envs=1, final_episodes=6, eval_freq=300, env_kwargs={**job.env_kwargs, **TINY}
    )


def test_job_tables():
    ablation = jobs_for("ablation", seeds=range(5))
    assert len(ablation) == 20 and len({job.name for job in ablation}) == 20
    assert {(j.env_kwargs["help_feature"], j.env_kwargs["log_temperature"]) for j in ablation} == set(
        experiments.PAPER_TABLE_I
    )
    drones = [job for job in jobs_for("drones", seeds=range(5)) if job.algo == "dqn"]
    assert len(drones) == 8 * 2 * 5 and {j.env_kwargs["n_drones"] for j in drones} == set(range(1, 9))
    heuristics = [job for job in jobs_for("drones", seeds=range(5)) if job.algo == "baseline"]
    assert {(j.policy, j.env_kwargs["n_drones"]) for j in heuristics} == {
        (name, n) for name in ("greedy", "oracle", "coordinated") for n in range(1, 9)
    } and len(heuristics) == 3 * 8 * 5
    # every team size steps about 40 drone slots per vector step: 40 forests of 1 drone, 8 of 5, 5 of 8
    slots = {j.env_kwargs["n_drones"]: j.n_envs * j.env_kwargs["n_drones"] for j in drones}
    assert slots[1] == slots[5] == slots[8] == experiments.DRONE_SLOTS and all(38 <= n <= 42 for n in slots.values())
    # seed-major: all 16 configurations at seed 0 come before any at seed 1
    assert [j.seed for j in drones] == sorted(j.seed for j in drones) and len({j.config for j in drones[:16]}) == 16
    from sb3_wildfire.envs.scenarios import SCENARIOS

    algorithms = jobs_for("algorithms", seeds=[0])
    compared = experiments.compared_algos()
    assert {"dqn", "qrdqn", "ppo", "a2c", "trpo", "ars", "ppo-lstm", "ppo-mask"} <= set(compared)
    n = len(compared) + 5  # every algorithm, then the five baselines; in calm air, then under spetses
    assert [j.algo for j in algorithms] == [*compared, *["baseline"] * 5] * 2
    assert [j.policy for j in algorithms[len(compared) : n]] == ["none", "random", "greedy", "oracle", "coordinated"]
    assert all(j.preset == "tuned" for j in algorithms) and all(not j.env_kwargs for j in algorithms[:n])
    assert all(j.env_kwargs == SCENARIOS["spetses"] and j.config.startswith("spetses-") for j in algorithms[n:])
    assert all(j.timesteps == algorithms[0].timesteps for j in algorithms)  # an equal budget
    assert all(j.final_episodes >= 500 for j in ablation)
    with pytest.raises(ValueError, match="experiment"):
        jobs_for("curves")


def test_parallel_runs_resume_and_summary(tmp_path):
    jobs = [tiny(job) for job in jobs_for("ablation", seeds=[0])][:2]
    results = run_jobs(jobs, tmp_path, workers=2)
    assert [r["job"]["config"] for r in results] == [jobs[0].config, jobs[1].config]
    for result in results:
        assert result["episodes"] == 6 and 0 <= result["score_mean"] <= 1
        assert result["device"] == "cpu"  # the learner's device, written with the result
    with pytest.raises(ValueError, match="`device` must be one of"):
        run_jobs(jobs, tmp_path, device="gpu")
    first = tmp_path / "ablation" / f"{jobs[0].name}.json"
    before = first.read_text()
    again = run_job(jobs[0], tmp_path)  # finished jobs are skipped, their results kept
    assert first.read_text() == before and again == json.loads(before)
    # the same name with other settings (an older sweep's folder) is refused, and the result kept
    with pytest.raises(ValueError, match=r"another job of the same name \(timesteps: 600 there, 700 here\)"):
        run_job(dataclasses.replace(jobs[0], timesteps=700), tmp_path)
    assert first.read_text() == before
    table = summarize("ablation", tmp_path)
    assert table.splitlines()[2].startswith("| helpOn_logOn | 1 |") and "0.90 |" in table


def test_baseline_jobs_score_fires_of_the_final_seed_without_training(tmp_path):
    from sb3_wildfire.evaluation.baselines import evaluate_baseline

    jobs = [tiny(job) for job in jobs_for("algorithms", seeds=[3]) if job.algo == "baseline" and not job.env_kwargs]
    results = run_jobs(jobs, tmp_path)
    assert [r["job"]["policy"] for r in results] == ["none", "random", "greedy", "oracle", "coordinated"]
    assert all(r["model"] is None and r["train_seconds"] == 0 for r in results)
    expected = evaluate_baseline("random", 6, seed=experiments.FINAL_SEED, policy_seed=3, **TINY)
    assert results[1]["score_mean"] == expected.mean_score and results[1]["episodes"] == 6
    assert not (tmp_path / "algorithms" / "runs").exists()  # nothing trained, no run folder
    assert "| baseline_oracle | 1 |" in summarize("algorithms", tmp_path)


def test_an_algorithms_job_records_its_learning_and_the_table_shows_it(tmp_path):
    job = tiny(next(job for job in jobs_for("algorithms", seeds=[0]) if job.algo == "ppo"))
    job = dataclasses.replace(job, timesteps=1280)
    from sb3_wildfire.algos.presets import default_hyperparams

    preset = default_hyperparams("ppo", "tuned", 1280)
    rollout = preset["n_steps"] * 5  # one forest of 5 drones
    rollouts = -(-1280 // rollout)
    (result,) = run_jobs([job], tmp_path)
    assert len(result["evaluations"]) == 4 and result["final_model"]["episodes"] == 6
    assert all(e["learning_seconds"] is not None for e in result["evaluations"])
    seconds = [e["learning_seconds"] for e in result["evaluations"]]
    assert seconds == sorted(seconds) and seconds[-1] < result["train_seconds"]  # the evaluations' time taken out
    assert result["updates"]["sb3_updates"] == rollouts * preset["n_epochs"]  # PPO counts its epochs
    minibatches = -(-rollout // preset["batch_size"])  # the preset's batch is for 40 slots: one minibatch here
    assert result["updates"]["gradient_steps"] == rollouts * preset["n_epochs"] * minibatches
    assert set(result["to_target"]) == {
        "target", "reached", "fires", "timesteps", "seconds", "learning_seconds", "learning_cpu_seconds"
    }  # fmt: skip
    cpu = [e["learning_cpu_seconds"] for e in result["evaluations"]]
    assert all(c is not None and c > 0 for c in cpu) and cpu == sorted(cpu)
    row = next(line for line in summarize("algorithms", tmp_path).splitlines() if line.startswith("| ppo_tuned |"))
    cells = [cell.strip() for cell in row.strip("|").split("|")]
    assert cells[1] == "1" and cells[7] == str(result["updates"]["gradient_steps"]) and "(T = " in cells[9]
    # the sweep's figure, against fires and against learning seconds
    for x in ("fires", "seconds"):
        figure = experiments.plot_algorithms(tmp_path, tmp_path / f"algorithms_{x}.png", x=x)
        assert figure.stat().st_size > 10_000
    with pytest.raises(ValueError, match="`x` must be one of"):
        experiments.plot_algorithms(tmp_path, tmp_path / "x.png", x="timesteps")


def test_jobs_spread_through_an_optuna_storage(tmp_path):
    jobs = [tiny(job) for job in jobs_for("ablation", seeds=[0])][:2]
    run_jobs_on_storage(jobs, tmp_path, f"journal:{tmp_path / 'grid.log'}", "grid")
    assert sorted(p.name for p in (tmp_path / "ablation").glob("*.json")) == sorted(f"{j.name}.json" for j in jobs)


def test_curves_from_a_training_run(tmp_path):
    from sb3_wildfire.runs.train import train

    _, run_dir = train(
        n_envs=4,
        total_timesteps=6_000,
        env_kwargs=TINY,
        output=tmp_path,
        checkpoint_freq=0,
        eval_freq=0,
        verbose=0,
        hyperparams={"buffer_size": 5_000},
    )
    series = fire_series(run_dir)
    n_fires = len(series["wildfire/score"])
    assert n_fires > 50 and series["wildfire/fires"].tolist() == list(range(1, n_fires + 1))
    assert all(len(values) == n_fires for values in series.values())
    np.testing.assert_allclose(series["wildfire/burned_fraction"], 1 - series["wildfire/score"], atol=1e-6)
    assert 100 <= n_fires < 500
    with pytest.warns(UserWarning, match=f"curves_10000.png not written: its moving average takes 500 fires .* has {n_fires}"):
        written = experiments.plot_curves(run_dir, tmp_path / "figures")  # no line to draw over 500 fires
    assert [p.name for p in written] == ["curves_1000.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in written)
    with pytest.raises(FileNotFoundError):
        experiments.plot_curves(tmp_path / "nothing", tmp_path / "figures")


def test_fire_series_reads_event_files_stepped_by_fire(tmp_path):
    """Version 0.2 stepped the per-fire points by fire, beside SB3's logger's wildfire/fires (one per dump)."""
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(log_dir=str(tmp_path / "tb" / "dqn_1"))
    scores = [0.5, 0.6, 0.7, 0.8, 0.9]
    for fire, score in enumerate(scores, start=1):
        writer.add_scalar("wildfire/score", score, fire)
        writer.add_scalar("wildfire/burned_fraction", 1 - score, fire)
    for timesteps, fires in ((400, 2), (1000, 5)):  # the logger's dumps, stepped by timestep
        writer.add_scalar("wildfire/fires", fires, timesteps)
        writer.add_scalar("wildfire/score_mean", 0.6, timesteps)
    writer.close()
    series = fire_series(tmp_path)
    np.testing.assert_allclose(series["wildfire/score"], scores, rtol=1e-6)
    np.testing.assert_allclose(series["wildfire/burned_fraction"], 1 - np.array(scores), rtol=1e-6)


def test_drones_figure_and_table_from_finished_jobs(tmp_path, capsys):
    from sb3_wildfire.cli import main

    folder = tmp_path / "drones"
    folder.mkdir()
    for job in jobs_for("drones", seeds=[0, 1]):
        if job.env_kwargs["n_drones"] in (1, 8):  # a partial sweep: two team sizes, two seeds, and baselines
            score = 0.5 + 0.05 * job.env_kwargs["n_drones"] + 0.01 * job.seed
            result = {"job": dataclasses.asdict(job), "episodes": 500, "score_mean": score, "train_seconds": 1.0}
            (folder / f"{job.name}.json").write_text(json.dumps(result))
    assert main(["experiment", "drones", "--output", str(tmp_path), "--summary-only"]) == 0
    printed = capsys.readouterr().out
    assert "| drones1_helpOn | 2 | 0.555 ± 0.064 | 0.550, 0.560 | 500 | 1 |" in printed
    assert "| drones8_oracle | 2 | 0.905 ± 0.064 | 0.900, 0.910 | 500 | 1 |" in printed
    # each curve of the figure takes its own jobs: models by help feature, baselines by policy
    from sb3_wildfire.experiments.figures import _matches

    oracle, help_on = {"algo": "baseline", "policy": "oracle"}, {"algo": "dqn", "help_feature": True}
    assert _matches({"algo": "baseline", "policy": "oracle", "env_kwargs": {"n_drones": 8}}, 8, oracle)
    assert not _matches({"algo": "baseline", "policy": "greedy", "env_kwargs": {"n_drones": 8}}, 8, oracle)
    assert not _matches({"algo": "baseline", "policy": "oracle", "env_kwargs": {"n_drones": 8}}, 8, help_on)
    assert _matches({"env_kwargs": {"n_drones": 2}}, 2, help_on)  # defaults: DQN, help on
    assert not _matches({"algo": "dqn", "env_kwargs": {"n_drones": 2, "help_feature": False}}, 2, help_on)
    assert printed.splitlines()[-1] == str(tmp_path / "drones.png")
    assert (tmp_path / "drones.png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(FileNotFoundError, match="no finished drones job"):
        experiments.plot_drones(tmp_path / "empty", tmp_path / "x.png")


def test_a_job_held_by_another_live_worker_is_skipped(tmp_path):
    import os
    import socket

    job = tiny(jobs_for("ablation", seeds=[0])[0])
    folder = tmp_path / "ablation"
    folder.mkdir()
    from sb3_wildfire.common.files import held_lock

    with held_lock(folder / f"{job.name}.lock", "the job"):  # another worker holds it
        assert run_job(job, tmp_path) is None and not (folder / f"{job.name}.json").exists()
    (folder / f"{job.name}.lock").write_text(f"{socket.gethostname()}:{os.getppid()}")  # a file alone locks nothing
    assert run_job(job, tmp_path)["episodes"] == 6


def test_results_of_version_0_1_read_with_the_policy_in_its_own_field(tmp_path):
    """0.1 named a baseline's policy in `preset`: such results still count, and are not taken for other jobs."""
    job = tiny(next(job for job in jobs_for("algorithms", seeds=[0]) if job.policy == "oracle"))  # baseline_oracle
    old = {key: value for key, value in job.record().items() if key != "policy"}
    old["preset"] = job.policy
    folder = tmp_path / "algorithms"
    folder.mkdir()
    (folder / f"{job.name}.json").write_text(json.dumps({"job": old, "episodes": 6, "score_mean": 0.9, "train_seconds": 0}))
    assert run_job(job, tmp_path)["score_mean"] == 0.9  # recognised as the same job: not run again
    (result,) = experiments.load_results("algorithms", tmp_path)
    assert result["job"]["policy"] == "oracle" and result["job"]["preset"] == "tuned"
    with pytest.raises(ValueError, match="a job has a `policy` exactly when `algo` is 'baseline'"):
        dataclasses.replace(job, policy=None)


def test_the_weather_sweep_trains_per_scenario_beside_the_baselines():
    from sb3_wildfire.envs.scenarios import SCENARIOS
    from sb3_wildfire.experiments.sweeps import WEATHER_SCENARIOS

    jobs = jobs_for("weather", seeds=range(2))
    assert len(jobs) == 2 * len(WEATHER_SCENARIOS) * 6
    for scenario in WEATHER_SCENARIOS:
        mine = [job for job in jobs if job.config.startswith(f"{scenario}_")]
        assert {job.env_kwargs == SCENARIOS[scenario] for job in mine} == {True}
        assert sorted(job.policy for job in mine if job.algo == "baseline") == sorted(
            ["none", "random", "greedy", "oracle", "coordinated"] * 2
        )


def test_the_tuned_preset_trains_under_weather():
    """The weather features get their own scale factors, so the tuned extractor fits the longer observation."""
    import tempfile

    from sb3_wildfire.runs.train import train

    with tempfile.TemporaryDirectory() as folder:
        model, _ = train(
            total_timesteps=200,
            n_envs=1,
            env_kwargs={"grid_size": 8, "wind_speed": 5.0, "moisture": 0.2, "terrain_relief": 50.0},
            output=folder,
            checkpoint_freq=0,
            eval_freq=0,
            verbose=0,
        )
    scale = model.policy.q_net.features_extractor.scale
    assert model.observation_space.shape == (20,) and scale.shape == (20,) and scale[15].item() == pytest.approx(0.1)


def test_a_result_of_another_preset_is_not_taken_for_todays_job(tmp_path):
    """A result written before results recorded the hyperparameters' digest (or with another preset) is refused."""
    job = tiny(next(job for job in jobs_for("algorithms", seeds=[0]) if job.algo == "dqn"))
    old = {key: value for key, value in job.record().items() if key != "hyperparams_digest"}
    folder = tmp_path / "algorithms"
    folder.mkdir()
    (folder / f"{job.name}.json").write_text(json.dumps({"job": old, "episodes": 6, "score_mean": 0.9}))
    digest = r"\(hyperparams_digest: None there, '[0-9a-f]{16}' here\)"
    with pytest.raises(ValueError, match=r"another job of the same name " + digest):
        run_job(job, tmp_path)
    assert job.record()["hyperparams_digest"] != dataclasses.replace(job, preset="paper").record()["hyperparams_digest"]


def test_crafted_or_partial_results_are_skipped_with_a_warning_naming_them(tmp_path, capsys):
    from sb3_wildfire.cli import main
    from sb3_wildfire.experiments import load_results, summarize

    folder = tmp_path / "drones"
    folder.mkdir()
    job = next(job for job in jobs_for("drones", seeds=[0]) if job.algo == "baseline")
    good = {"job": dataclasses.asdict(job), "episodes": 500, "score_mean": 0.9, "train_seconds": 1.0}
    (folder / f"{job.name}.json").write_text(json.dumps(good))
    (folder / "half.json").write_text(json.dumps(good)[:40])
    (folder / "nojob.json").write_text(json.dumps({**good, "job": None}))
    (folder / "text.json").write_text(json.dumps({**good, "score_mean": "high"}))
    (folder / "curve.json").write_text(json.dumps({**good, "evaluations": [{"timesteps": 1}]}))
    with pytest.warns(UserWarning, match="is skipped") as caught:
        assert [result["job"]["config"] for result in load_results("drones", tmp_path)] == [job.config]
    assert sorted(str(w.message).split(str(folder) + "/")[1].split(" ")[0] for w in caught) == [
        "curve.json",
        "half.json",
        "nojob.json",
        "text.json",
    ]
    assert "'score_mean' must be a number, got 'high'" in " ".join(str(w.message) for w in caught)
    with pytest.warns(UserWarning):
        assert f"| {job.config} | 1 |" in summarize("drones", tmp_path)
    assert main(["experiment", "drones", "--output", str(tmp_path), "--summary-only"]) == 0
    captured = capsys.readouterr()
    assert f"| {job.config} | 1 |" in captured.out
    assert captured.err.count("sb3-wildfire: warning:") == 4 and "Traceback" not in captured.err
