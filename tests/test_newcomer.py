"""A newcomer's first hour: missing extras, warnings, plain SB3 saves, reprs, HParams, shared flags, the API page.

Each test is one friction a newcomer met: a traceback for a missing extra, the universal model warning when used as
advertised, a plain SB3 save refused, 120 lines for one printed evaluation, HParams without the env's defaults, flags
one command takes and another refuses, and Sphinx roles shown as literal text on the documentation site.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import re
import sys
import warnings
from pathlib import Path

import pytest
from conftest import tiny_run

import sb3_wildfire
from sb3_wildfire.cli import main
from sb3_wildfire.evaluation import evaluate
from sb3_wildfire.runs.model_files import load_model

ROOT = Path(__file__).resolve().parents[1]


def _sphinx_roles():
    spec = importlib.util.spec_from_file_location("sphinx_roles", ROOT / "docs" / "_hooks" / "sphinx_roles.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# ------------------------------------------------------------------ a missing extra (one line, exit 2)
@pytest.mark.parametrize("algo", ["qrdqn", "trpo", "ppo-lstm"])
def test_an_algorithm_of_a_missing_extra_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys, algo):
    monkeypatch.setitem(sys.modules, "sb3_contrib", None)  # `import sb3_contrib` raises ImportError
    status = main(["train", "--algo", algo, "--timesteps", "100", "--output", str(tmp_path / "runs")])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "needs sb3-contrib: install the `contrib` extra, pip install 'sb3-wildfire[contrib]'" in err
    assert not (tmp_path / "runs").exists()  # nothing written


def test_a_missing_extra_is_still_an_import_error():
    from sb3_wildfire.common.extras import MissingExtraError

    assert issubclass(MissingExtraError, ImportError)


def test_ctrl_c_outside_training_is_one_line(monkeypatch, capsys):
    import sb3_wildfire.cli.models as models

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(models, "_load", interrupted)
    assert main(["evaluate", "--pretrained", "--episodes", "1"]) == 130
    err = capsys.readouterr().err
    assert err == "sb3-wildfire evaluate: interrupted\n"


# ------------------------------------------------------------------ the universal model, used as advertised
def test_the_universal_model_warns_nothing_on_its_own_grids_and_teams(capsys):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main(["evaluate", "--pretrained", "universal", "--grid-size", "64", "--n-drones", "3", "--episodes", "1"]) == 0
    assert [str(w.message) for w in caught if issubclass(w.category, UserWarning)] == []
    assert "madqn_universal.zip: 1 fires" in capsys.readouterr().out


def test_the_universal_model_warns_once_outside_its_mix(capsys):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main(["evaluate", "--pretrained", "universal", "--grid-size", "40", "--n-drones", "20", "--episodes", "1"]) == 0
    messages = [str(w.message) for w in caught if issubclass(w.category, UserWarning)]
    transfer = [m for m in messages if "measure transfer" in m]
    assert len(transfer) == 1 and len(set(messages)) == len(messages)  # no warning twice
    assert "`grid_size`=[16, 24, 32, 48, 64, 96, 128] there, 40 here" in transfer[0]
    assert "`n_drones`=[1, 2, 3, 5, 8] there, 20 here" in transfer[0]


def test_a_model_of_one_grid_warns_once_on_another(capsys):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main(["evaluate", "--pretrained", "--grid-size", "40", "--episodes", "1"]) == 0
    messages = [str(w.message) for w in caught if issubclass(w.category, UserWarning)]
    assert sum("measure transfer" in m for m in messages) == 1
    assert sum("rescaled from grid 32 to grid 40" in m for m in messages) == 1


def test_the_shipped_universal_zip_records_its_mix_as_its_card_does():
    from sb3_wildfire.algos import trained_configs
    from sb3_wildfire.runs.pretrained import pretrained_info, pretrained_model_path

    model = load_model(pretrained_model_path("universal"))
    card = pretrained_info("universal")["env_kwargs"]
    assert trained_configs(model) == list(zip(card["grid_size"], card["n_drones"], strict=True))
    assert trained_configs(load_model(pretrained_model_path())) is None


def test_a_mixed_run_records_its_configs_and_a_crafted_record_is_refused(tmp_path):
    from sb3_wildfire.algos import trained_configs
    from sb3_wildfire.runs.model_files import ModelFileError

    _, run_dir = tiny_run(
        tmp_path, n_envs=2, total_timesteps=100, checkpoint_freq=0, env_kwargs={"grid_size": [8, 10], "n_drones": [2, 3]}
    )
    model = load_model(run_dir / "final_model.zip")
    assert trained_configs(model) == [(8, 2), (10, 3)]
    from conftest import rewritten_model

    crafted = rewritten_model(
        tmp_path,
        "crafted",
        lambda d: d["wildfire"].update(trained_on=[{"grid_size": "8", "n_drones": 2}]),
        source=run_dir / "final_model.zip",
    )
    with pytest.raises(ModelFileError, match="`trained_on` must be a list"):
        load_model(crafted)


# ------------------------------------------------------------------ plain SB3 saves and short reprs
@pytest.mark.parametrize("name", ["PPO", "A2C", "TRPO"])
def test_a_plain_sb3_save_is_told_by_its_entries(tmp_path, name):
    import sb3_contrib
    import stable_baselines3

    from sb3_wildfire import make_vec_env
    from sb3_wildfire.runs.model_files import algo_of_model_file

    cls = getattr(stable_baselines3, name, None) or getattr(sb3_contrib, name)
    env = make_vec_env(n_envs=1, seed=0, grid_size=8)
    extra = {} if name == "A2C" else {"batch_size": 16}
    cls("MlpPolicy", env, n_steps=16, seed=0, policy_kwargs={"net_arch": [8]}, **extra).save(tmp_path / "plain.zip")
    assert algo_of_model_file(tmp_path / "plain.zip") == name.lower()
    assert type(load_model(tmp_path / "plain.zip")).__name__ == name


def test_an_evaluation_prints_in_one_line():
    result = evaluate(load_model(sb3_wildfire.pretrained_model_path()), 2, seed=0)
    text = repr(result)
    assert "\n" not in text and len(text) < 200
    assert re.fullmatch(
        r"EvaluationResult\(episodes=2, score_mean=0\.\d{4}, score_ci95=\d\.\d{4}, episode_length_mean=\d+\.\d, "
        r"components=\(clean=-?\d+\.\d{3}, temperature=-?\d+\.\d{3}, help=-?\d+\.\d{3}\)\)",
        text,
    ), text
    assert f"score_mean={result.summary()['score_mean']:.4f}" in text


# ------------------------------------------------------------------ HParams: the resolved config
def test_hparams_record_every_env_field_of_a_default_run(tmp_path):
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader
    from tensorboard.plugins.hparams import plugin_data_pb2

    from sb3_wildfire.envs.config import WildfireConfig

    _, run_dir = tiny_run(tmp_path, total_timesteps=100, checkpoint_freq=0)
    written = [
        value.metadata.plugin_data.content
        for events in sorted((run_dir / "tb").rglob("events.out.tfevents.*"))
        for event in EventFileLoader(str(events)).Load()
        for value in event.summary.value
        if value.tag == "_hparams_/session_start_info"
    ]
    hparams = plugin_data_pb2.HParamsPluginData.FromString(written[-1]).session_start_info.hparams
    defaults = WildfireConfig()
    assert hparams["env.grid_size"].number_value == 8  # given
    assert hparams["env.n_drones"].number_value == defaults.n_drones  # not given: the default
    assert hparams["env.cooling"].number_value == pytest.approx(defaults.cooling)
    assert hparams["env.ignition_rate"].number_value == pytest.approx(defaults.ignition_rate)
    import dataclasses

    assert {f"env.{field.name}" for field in dataclasses.fields(WildfireConfig)} <= set(hparams)


# ------------------------------------------------------------------ flags every model command shares
@pytest.mark.parametrize("command", [["render", "--pretrained", "--output", "OUT.gif"], ["baseline", "--policy", "random"]])
def test_render_and_baseline_take_threads(tmp_path, capsys, command):
    command = [str(tmp_path / part) if part == "OUT.gif" else part for part in command]
    extra = ["--episodes", "1"] if command[0] == "baseline" else []
    assert main([*command, *extra, "--threads", "2", "--grid-size", "8", "--max-cycles", "5"]) == 0


def test_an_unknown_flag_is_reported_by_its_command(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["baseline", "--policy", "random", "--bogus", "1"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "usage: sb3-wildfire baseline" in err and "sb3-wildfire baseline: error: unrecognized arguments: --bogus 1" in err


def test_the_training_guide_and_the_readme_name_every_algorithm_and_its_extra():
    from sb3_wildfire.algos import ALGORITHMS, algo_names

    guide = (ROOT / "docs" / "guides" / "training.md").read_text()
    assert f"`--algo {{{','.join(algo_names())}}}`" in guide
    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("## Swap in another algorithm") : readme.index("## Results")]
    for name in algo_names():
        assert re.search(rf"(`|--algo ){re.escape(name)}\b", section) or name == "dqn", name
    contrib = [name for name, algorithm in ALGORITHMS.items() if algorithm.extra == "contrib" and algorithm.guides is None]
    assert "`contrib` extra" in section and all(f"`{name}`" in section or name == "qrdqn" for name in contrib)


def test_train_help_says_every_algorithm_has_a_tuned_preset(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "for DQN and QR-DQN" not in text and "each algorithm's own" in text


def test_evaluate_help_says_whose_fires_its_default_seed_draws(capsys):
    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "which chose a run's best model" in text


# ------------------------------------------------------------------ the API reference as the site renders it
def test_sphinx_roles_become_links_or_code():
    roles = _sphinx_roles()
    known = frozenset({"sb3_wildfire.runs.train.train"})
    text = (
        "See :func:`~sb3_wildfire.runs.train.train`, :class:`sb3_wildfire.envs.vec_env.WildfireVecEnv`, "
        ":meth:`EvaluationResult.summary`, :data:`the registry <sb3_wildfire.algos.ALGORITHMS>` and :func:`f()`.\n"
        ":param x: untouched"
    )
    assert roles.convert_roles(text, known) == (
        "See [`train`][sb3_wildfire.runs.train.train], `sb3_wildfire.envs.vec_env.WildfireVecEnv`, "
        "`EvaluationResult.summary`, `the registry` and `f()`.\n:param x: untouched"
    )


def test_no_docstring_on_the_api_page_shows_a_sphinx_role():
    roles = _sphinx_roles()
    identifiers = roles.api_identifiers()
    assert len(identifiers) > 30
    leftover = {}
    for identifier in identifiers:
        module_name, _, name = identifier.rpartition(".")
        module_name = (
            module_name.replace("callbacks.", "sb3_wildfire.callbacks.", 1)
            if module_name.startswith("callbacks.")
            else module_name
        )
        obj = getattr(importlib.import_module(module_name), name)
        docs = [inspect.getdoc(obj) or ""]
        docs += [inspect.getdoc(member) or "" for _, member in inspect.getmembers(obj) if inspect.isfunction(member)]
        converted = roles.convert_roles("\n".join(docs), identifiers)
        if re.search(r":[a-z]+:`", converted):
            leftover[identifier] = re.findall(r":[a-z]+:`[^`]*`", converted)[:3]
    assert leftover == {}
    assert "docs/_hooks/sphinx_roles.py" in (ROOT / "mkdocs.yml").read_text()
