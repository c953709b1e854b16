"""The random search on Optuna: two real worker processes share one study (journal file, PostgreSQL)."""

from __future__ import annotations

import inspect
import json
import os
import subprocess
import sys

import optuna
import pytest

from sb3_wildfire.algos.presets import SEARCH_SPACES, preset_trial
from sb3_wildfire.runs.train import train
from sb3_wildfire.tune import best_hyperparams, check_study_space, check_tunable, make_storage, open_study

POSTGRES_URL = os.environ.get("SB3_WILDFIRE_POSTGRES_URL")
TRIAL = [
    "--n-trials",
    "1",
    "--timesteps",
    "400",
    "--n-envs",
    "2",
    "--eval-episodes",
    "4",
    "--grid-size",
    "8",
    "--max-cycles",
    "60",
]


def tune(*args, cwd, wait=True):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}
    process = subprocess.Popen(
        [sys.executable, "-m", "sb3_wildfire.cli", "tune", *map(str, args)],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    if not wait:
        return process
    stdout, stderr = process.communicate(timeout=600)
    assert process.returncode == 0, stderr[-3000:]
    return stdout


def two_workers_one_study(storage_url, study_name, cwd):
    tune("--storage", storage_url, "--study-name", study_name, "--create-only", cwd=cwd)
    workers = [tune("--storage", storage_url, "--study-name", study_name, *TRIAL, cwd=cwd, wait=False) for _ in range(2)]
    for worker in workers:
        _, stderr = worker.communicate(timeout=600)
        assert worker.returncode == 0, stderr[-3000:]
    study = optuna.load_study(study_name=study_name, storage=make_storage(storage_url))
    finished = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(finished) == 2
    assert len({t.user_attrs["worker"] for t in finished}) == 2  # one trial from each process
    assert all(0.0 <= t.value <= 1.0 for t in finished)  # the objective is the mean score
    presets = [t for t in finished if t.user_attrs.get("preset_trial")]
    assert len(presets) == 1 and presets[0].params == preset_trial("dqn")  # the preset is the first trial
    best = json.loads(tune("--storage", storage_url, "--study-name", study_name, "--show-best", cwd=cwd))
    # the default space is the tuned preset's (epsilon's final rate, not a fixed one)
    assert set(best) == {
        "learning_rate",
        "gamma",
        "batch_size",
        "exploration_final_eps",
        "gradient_steps",
        "target_update_interval",
    }
    assert study.user_attrs == {"preset": "tuned", "guided": False, "algo": "dqn"}
    return best


def test_two_workers_share_a_journal_study(tmp_path):
    best = two_workers_one_study(f"journal:{tmp_path / 'journal.log'}", "journal-study", tmp_path)
    # the best trial feeds straight back into training
    subprocess.run(
        [
            sys.executable,
            "-m",
            "sb3_wildfire.cli",
            "train",
            "--timesteps",
            "200",
            "--n-envs",
            "1",
            "--grid-size",
            "8",
            "--eval-freq",
            "0",
            "--checkpoint-freq",
            "0",
            "--quiet",
            "--hyperparams",
            json.dumps(best),
        ],
        cwd=tmp_path,
        check=True,
        capture_output=True,
        timeout=300,
    )
    config = json.loads((tmp_path / "runs" / "dqn_1" / "config.json").read_text())
    assert config["preset"] == "tuned"
    for key in ("learning_rate", "gradient_steps", "target_update_interval", "exploration_final_eps"):
        assert config["hyperparams"][key] == best[key]
    assert config["hyperparams"]["exploration_initial_eps"] == 1.0  # the tuned preset's decay, kept


@pytest.mark.skipif(POSTGRES_URL is None and not os.environ.get("CI"), reason="set SB3_WILDFIRE_POSTGRES_URL (.ci/run does)")
def test_two_workers_share_a_postgresql_study(tmp_path):
    assert POSTGRES_URL is not None, "CI must start PostgreSQL and set SB3_WILDFIRE_POSTGRES_URL"
    name = f"pg-study-{os.getpid()}"
    two_workers_one_study(POSTGRES_URL, name, tmp_path)
    optuna.delete_study(study_name=name, storage=make_storage(POSTGRES_URL))


@pytest.mark.parametrize("algo", ["ppo", "ars"])
def test_tune_searches_another_algorithm_in_its_own_space(tmp_path, algo):
    stdout = tune(
        "--algo", algo, "--storage", f"journal:{tmp_path / 'j.log'}", "--n-trials", "2", "--timesteps", "300",
        "--n-envs", "1", "--grid-size", "8", "--eval-episodes", "2", "--seed", "3", cwd=tmp_path,
    )  # fmt: skip
    assert f"study '{algo}': 2 finished trials" in stdout  # the study is named after the algorithm
    study = optuna.load_study(study_name=algo, storage=make_storage(f"journal:{tmp_path / 'j.log'}"))
    assert study.user_attrs["algo"] == algo
    assert study.trials[0].params == preset_trial(algo)  # the preset first, then the sampler's points
    assert study.trials[1].params != preset_trial(algo)
    best = json.loads(tune("--algo", algo, "--storage", f"journal:{tmp_path / 'j.log'}", "--show-best", cwd=tmp_path))
    assert best == study.best_trial.user_attrs["hyperparams"]  # train's own keywords: batch sizes, networks
    assert "net_arch" in best["policy_kwargs"]
    # the best trial trains again through train(), its network merged over the preset's observation scaling
    _, run = train(
        algo, total_timesteps=300, n_envs=1, env_kwargs={"grid_size": 8}, hyperparams=best, output=tmp_path / "runs",
        eval_freq=0, checkpoint_freq=0, verbose=0,
    )  # fmt: skip
    recorded = json.loads((run / "config.json").read_text())["hyperparams"]["policy_kwargs"]
    assert recorded["net_arch"] == best["policy_kwargs"]["net_arch"]
    if algo == "ppo":
        assert recorded["features_extractor_class"] == {"class": "sb3_wildfire.algos.torch_layers.ScaledObservation"}


def test_a_study_of_one_algorithm_refuses_a_worker_of_another(tmp_path):
    storage = make_storage(f"journal:{tmp_path / 'j.log'}")
    study = open_study(storage, "s")
    check_study_space(study, "tuned", False, "ppo")
    with pytest.raises(ValueError, match=r"searches ppo in preset 'tuned', this worker a2c in preset 'tuned'"):
        check_study_space(study, "tuned", False, "a2c")
    with pytest.raises(ValueError, match=r"`preset` 'paper' is the paper's random search of DQN"):
        check_tunable("ppo", "paper", False)
    with pytest.raises(ValueError, match=r"`algo` must be one of .*got 'guided-dqn'"):
        check_tunable("guided-dqn", "tuned", False)


def test_creating_the_same_study_twice_joins_it(tmp_path):
    storage = make_storage(f"journal:{tmp_path / 'j.log'}")
    first, second = open_study(storage, "s"), open_study(storage, "s")
    assert first._study_id == second._study_id


@pytest.mark.parametrize(
    "url, message",
    [
        ("bogus://x", "must be journal:PATH"),
        ("journal:", "needs a file path"),
        ("journal:/no/such/dir/j.log", "does not exist"),
        ("postgresql://nobody@127.0.0.1:1/none", "could not be opened"),
    ],
)
def test_bad_storage_urls(url, message):
    with pytest.raises(ValueError, match=message):
        make_storage(url)


def test_bad_storage_on_the_command_line(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "sb3_wildfire.cli", "tune", "--storage", "bogus://x"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and "argument --storage" in result.stderr and "Traceback" not in result.stderr


def test_a_study_keeps_the_search_space_it_was_created_with(tmp_path):
    from sb3_wildfire.tune import check_study_space

    storage = make_storage(f"journal:{tmp_path / 'j.log'}")
    study = open_study(storage, "s")
    check_study_space(study, "paper", guided=False)
    check_study_space(open_study(storage, "s"), "paper", guided=False)  # a worker of the same space joins
    with pytest.raises(ValueError, match=r"searches dqn in preset 'paper', this worker dqn in preset 'tuned'"):
        check_study_space(open_study(storage, "s"), "tuned", guided=False)
    with pytest.raises(ValueError, match=r"this worker dqn in preset 'paper' with guidance"):
        check_study_space(open_study(storage, "s"), "paper", guided=True)
    with pytest.raises(ValueError, match="`preset` must be one of"):
        check_study_space(study, "fast", guided=False)
    journal = f"journal:{tmp_path / 'j.log'}"
    result = subprocess.run(
        [sys.executable, "-m", "sb3_wildfire.cli", "tune", "--storage", journal, "--study-name", "s", "--create-only"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and "searches dqn in preset 'paper'" in result.stderr and "Traceback" not in result.stderr
    # a study written before spaces were recorded searched the paper's space
    old = optuna.create_study(direction="maximize")
    old.add_trial(
        optuna.trial.create_trial(
            params={"gamma": 0.95}, distributions={"gamma": optuna.distributions.FloatDistribution(0.9, 0.999)}, value=0.5
        )
    )
    check_study_space(old, "paper", guided=False)
    with pytest.raises(ValueError, match="searches dqn in preset 'paper'"):
        check_study_space(old, "tuned", guided=False)


def test_a_paper_trial_is_the_papers_settings_with_the_sampled_values():
    from sb3_wildfire.tune import run_worker

    study = run_worker(
        None,
        "paper",
        1,
        timesteps=200,
        n_envs=1,
        eval_episodes=2,
        env_kwargs={"grid_size": 8, "max_cycles": 60},
        seed=0,
        preset="paper",
    )
    (trial,) = study.trials
    assert set(trial.params) == {"learning_rate", "gamma", "exploration_final_eps", "batch_size"}
    assert study.user_attrs["preset"] == "paper" and 0.0 <= trial.value <= 1.0
    best = best_hyperparams(study)
    assert best["exploration_initial_eps"] == best["exploration_final_eps"] == trial.params["exploration_final_eps"]


def test_best_hyperparams_turns_epsilon_into_a_fixed_schedule():
    study = optuna.create_study(direction="maximize")
    study.add_trial(
        optuna.trial.create_trial(
            params={"learning_rate": 1e-4, "gamma": 0.98, "exploration_final_eps": 0.15, "batch_size": 32},
            distributions={
                "learning_rate": optuna.distributions.FloatDistribution(1e-5, 1e-3, log=True),
                "gamma": optuna.distributions.FloatDistribution(0.9, 0.999),
                "exploration_final_eps": optuna.distributions.FloatDistribution(0.01, 0.3),
                "batch_size": optuna.distributions.CategoricalDistribution([16, 32, 64, 128, 256]),
            },
            value=0.9,
        )
    )
    assert best_hyperparams(study) == {
        "learning_rate": 1e-4,
        "gamma": 0.98,
        "batch_size": 32,
        "exploration_initial_eps": 0.15,
        "exploration_final_eps": 0.15,
    }
    study.set_user_attr("preset", "tuned")  # in the tuned space epsilon is the final rate of the decay
    assert "exploration_initial_eps" not in best_hyperparams(study)


@pytest.mark.parametrize(
    "url, secret",
    [
        ("postgresql://alice:s3cret-pw@127.0.0.1:1/none", "s3cret-pw"),  # a server that does not answer
        ("bogus://alice:s3cret-pw@db-host/wildfire", "s3cret-pw"),  # an unknown scheme
        ("mysql://alice:s3cret-pw@127.0.0.1:1/none", "s3cret-pw"),  # a driver that is not installed
        ("postgresql://alice:s3cret?pw@127.0.0.1:1/none", "cret?pw"),  # valid URLs: SQLAlchemy's password is s3cret?pw
        ("bogus://alice:s3cret?pw@db-host/wildfire", "cret?pw"),
        ("postgresql://alice:s3cret//pw@127.0.0.1:1/none", "cret//pw"),
        ("mysql://alice:s3cret//pw@127.0.0.1:1/none", "cret//pw"),
    ],
)
def test_a_storage_password_is_never_printed(url, secret, tmp_path):
    from sb3_wildfire.tune import mask_url

    with pytest.raises(ValueError) as raised:
        make_storage(url)
    assert secret not in str(raised.value) and "alice:***@" in str(raised.value)
    for command in (["tune", "--storage", url, "--create-only"], ["experiment", "ablation", "--storage", url, "--seeds", "1"]):
        result = subprocess.run(
            [sys.executable, "-m", "sb3_wildfire.cli", *command], cwd=tmp_path, capture_output=True, text=True, timeout=120
        )
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
        assert secret not in result.stderr + result.stdout and "alice:***@" in result.stderr
    assert mask_url("postgresql://bob@host/db") == "postgresql://bob@host/db"  # no password, nothing to mask
    assert mask_url("postgresql://bob:p@ss@host/db") == "postgresql://bob:***@host/db"


@pytest.mark.parametrize(
    "url, masked, secret",
    [
        ("postgresql://bob:p@ss@host/db", "postgresql://bob:***@host/db", "p@ss"),
        ("postgresql:/bob:pw@db/x", "postgresql:/bob:***@db/x", "pw"),
        ("bob:pw@db", "bob:***@db", "pw"),
        ("postgresql://h/db?user=a&password=s3c&x=1", "postgresql://h/db?user=a&password=***&x=1", "s3c"),
        ("sqlite:///path/with@sign.db", "sqlite:///path/with@sign.db", None),
        ("postgresql://bob:p?w@host/db", "postgresql://bob:***@host/db", "p?w"),
        ("postgresql://bob:p//w@host/db?password=q1", "postgresql://bob:***@host/db?password=***", "p//w"),
        ("mysql://bob:a:b?c//d@host:3306/db", "mysql://bob:***@host:3306/db", "a:b?c//d"),
        ("postgresql://host:5432/db", "postgresql://host:5432/db", None),
    ],
)
def test_every_form_of_password_is_masked(url, masked, secret):
    from sb3_wildfire.tune import mask_url
    from sb3_wildfire.tune.study import _without_secret

    assert mask_url(url) == masked
    if secret is not None:
        assert secret not in _without_secret(f"driver said: password {secret} rejected", url)
    assert _without_secret("auth failed for p@ss", "postgresql://bob:p%40ss@host/db") == "auth failed for ***"


def test_the_storage_url_can_come_from_an_environment_variable(tmp_path):
    journal = f"journal:{tmp_path / 'from-env.log'}"
    env = {**os.environ, "SB3_WILDFIRE_STORAGE": journal, "PYTHONWARNINGS": "ignore"}
    command = [sys.executable, "-m", "sb3_wildfire.cli", "tune", "--storage", "env:SB3_WILDFIRE_STORAGE", "--create-only"]
    result = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "from-env.log").is_file()
    env["SB3_WILDFIRE_STORAGE"] = "postgresql://alice:s3cret?pw@127.0.0.1:1/none"
    result = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert "cret?pw" not in result.stderr and "alice:***@" in result.stderr
    del env["SB3_WILDFIRE_STORAGE"]
    result = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "argument --storage" in result.stderr and "SB3_WILDFIRE_STORAGE" in result.stderr
    assert len(result.stderr.strip().splitlines()[-1]) > 0 and "Traceback" not in result.stderr


@pytest.mark.parametrize(
    "log",
    [
        "not json\n",
        '{"op_code": 0, "worker_id": "x", "study_name": "madqn", "directions": [1]}\n{"op_code": 99}\n',  # an unknown op
        '{"op_code": 0}\n',  # a study without its name
        "[1, 2]\n",  # a line that is not an object
        '{"op_code": 0, "worker_id": "x", "study_name": "madqn", "directions": "up"}\n',
    ],
)
def test_a_crafted_journal_is_one_line_and_left_as_it_was(log, tmp_path):
    journal = tmp_path / "crafted.log"
    journal.write_text(log)
    for command in (
        ["tune", "--storage", f"journal:{journal}", "--create-only"],
        ["tune", "--storage", f"journal:{journal}", "--show-best"],
        ["experiment", "ablation", "--seeds", "1", "--storage", f"journal:{journal}", "--output", tmp_path / "out"],
    ):
        result = subprocess.run(
            [sys.executable, "-m", "sb3_wildfire.cli", *map(str, command)],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
        last = result.stderr.strip().splitlines()[-1]  # argparse's usage, then the error in one line
        assert "error: argument --storage: `storage` journal file" in last and "is damaged or not an Optuna journal" in last
    assert journal.read_text() == log and sorted(p.name for p in tmp_path.iterdir()) == ["crafted.log"]


@pytest.mark.parametrize("algo", sorted(SEARCH_SPACES))
def test_each_preset_trial_is_its_preset_in_the_sampler_space(algo):
    # the trial a new study runs first must train the algorithm's tuned preset, not a near copy of it
    from sb3_wildfire.algos import ALGORITHMS, ALGOS
    from sb3_wildfire.algos.presets import DEFAULT_SLOTS, default_hyperparams, merge_hyperparams

    preset = default_hyperparams(algo, "tuned", 100_000)
    sampled = ALGORITHMS[algo].load_sampler()(optuna.trial.FixedTrial(preset_trial(algo)), 8, DEFAULT_SLOTS, {})
    if sampled.get("normalize_reward") is False:  # the env as it is: the preset's default
        del sampled["normalize_reward"]
    # a key the preset leaves out is sampled at the library's default value; every other key is the preset's
    defaults = inspect.signature(ALGOS[algo]).parameters
    extra = {key: sampled[key] for key in set(sampled) - set(preset)}
    assert extra == {key: defaults[key].default for key in extra}
    assert merge_hyperparams(preset, sampled) == {**preset, **extra}


def test_a_resumed_seeded_study_draws_new_parameters_and_a_new_one_repeats(tmp_path):
    def draws(url, name):
        study = open_study(make_storage(url), name, seed=7)
        study.optimize(lambda trial: trial.suggest_float("x", 0.0, 1.0), n_trials=3)
        return [trial.params["x"] for trial in study.trials]

    first = draws(f"journal:{tmp_path / 'a.log'}", "search")
    resumed = draws(f"journal:{tmp_path / 'a.log'}", "search")  # the rerun with the same --seed
    assert resumed[:3] == first and len(set(resumed)) == 6  # three new parameters, none of the first three
    assert draws(f"journal:{tmp_path / 'b.log'}", "search") == first  # a new study of the same seed repeats exactly
