"""A run's settings are written once, in RunConfig: train()'s keywords, the command line's flags, config.json."""

from __future__ import annotations

import dataclasses
import inspect
import json

import pytest

from sb3_wildfire.cli import main
from sb3_wildfire.runs import RunConfig, RunFileError
from sb3_wildfire.runs import config as config_module
from sb3_wildfire.runs import train as train_module
from sb3_wildfire.runs.config import setting_help, settings_fields
from sb3_wildfire.runs.train import _NOT_SETTINGS, train


def test_every_train_keyword_is_a_setting_or_a_documented_non_setting():
    parameters = inspect.signature(train).parameters
    settings = settings_fields()
    for name, parameter in parameters.items():
        assert name in settings or name in _NOT_SETTINGS, name
        if name in settings:  # the same default as the field (a dict field: None, taken as {})
            field = settings[name]
            expected = None if field.default is dataclasses.MISSING else field.default
            assert parameter.default == expected, name
    assert set(settings) <= set(parameters), "every setting is a keyword of train()"
    assert set(_NOT_SETTINGS) <= set(parameters), "every non-setting is an argument of train()"
    doc = inspect.getdoc(train) or ""
    for name in ("algo", *_NOT_SETTINGS):
        assert f":param {name}:" in doc, name  # train() documents its own arguments; the settings are RunConfig's
    assert all(setting_help()[name] for name in settings), "every setting has its help"


def test_a_keyword_that_is_no_setting_is_refused_naming_it(tmp_path):
    with pytest.raises(TypeError, match=r"unexpected keyword arguments \['n_env'\]: it takes the run's settings"):
        train(output=tmp_path, n_env=2)
    assert not list(tmp_path.iterdir())


def test_a_bad_setting_gets_the_fields_error_from_train_the_cli_and_config_json(tmp_path, capsys):
    with pytest.raises(ValueError, match=r"`eval_episodes` must be >= 1, got 0"):
        train(output=tmp_path, eval_episodes=0)
    with pytest.raises(SystemExit):
        main(["train", "--output", str(tmp_path), "--eval-episodes", "0"])
    assert "argument --eval-episodes: must be >= 1, got 0" in capsys.readouterr().err
    record = RunConfig(env_kwargs={"grid_size": 8}).to_json()
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "config.json").write_text(json.dumps({**record, "eval_episodes": 0}))
    with pytest.raises(RunFileError, match=r"not a valid run config: `eval_episodes` must be >= 1, got 0"):
        config_module.read_run_config(tmp_path / "run")
    assert sorted(item.name for item in tmp_path.iterdir()) == ["run"]


def test_config_json_keeps_its_keys_and_guidance_stays_in_the_hyperparams():
    record = RunConfig(algo="guided-dqn", hyperparams={"guide": "greedy", "demo_fires": 3}, guide="greedy", demo_fires=3)
    saved = record.to_json()
    assert "guide" not in saved and saved["hyperparams"]["guide"] == "greedy"
    read = RunConfig.from_json(saved, config_module.Path("config.json"))
    assert (read.guide, read.demo_fires) == ("greedy", 3) and read.to_json() == saved


def test_a_new_run_config_field_is_a_flag_and_reaches_train(tmp_path, monkeypatch, capsys):
    """Adding a setting is one field: its flag, its help, its check and train()'s keyword follow."""

    def check_rate(name, value):
        if not 0 < value < 1:
            raise ValueError(f"`{name}` must be in (0, 1), got {value!r}")
        return value

    toy = dataclasses.make_dataclass(
        "RunConfig",
        [("toy_rate", float, dataclasses.field(default=0.5, metadata={"check": check_rate}))],
        bases=(RunConfig,),
    )
    toy.__doc__ = (RunConfig.__doc__ or "") + "\n    :param toy_rate: how fast the toy learns\n"
    for module in (config_module, train_module, pytest.importorskip("sb3_wildfire.cli.common")):
        monkeypatch.setattr(module, "RunConfig", toy)
    setting_help.cache_clear()  # and again once the test is over

    class Reached(Exception):
        pass

    def build(run_dir, record, *args):
        raise Reached(record)

    monkeypatch.setattr(train_module, "_build", build)
    try:
        with pytest.raises(SystemExit):
            main(["train", "--help"])
        assert "--toy-rate TOY_RATE how fast the toy learns (default: 0.5)" in " ".join(capsys.readouterr().out.split())
        with pytest.raises(Reached) as reached:
            main(["train", "--output", str(tmp_path), "--toy-rate", "0.25", "--timesteps", "100", "--grid-size", "8"])
        record = reached.value.args[0]
        assert isinstance(record, toy) and record.toy_rate == 0.25 and record.total_timesteps == 100
        assert record.to_json()["toy_rate"] == 0.25  # and config.json would hold it
        with pytest.raises(SystemExit):
            main(["train", "--output", str(tmp_path), "--toy-rate", "2"])
        assert "argument --toy-rate: must be in (0, 1), got 2.0" in capsys.readouterr().err
        with pytest.raises(Reached) as reached:
            train(output=tmp_path, toy_rate=0.75, total_timesteps=100, env_kwargs={"grid_size": 8})
        assert reached.value.args[0].toy_rate == 0.75
        assert not list(tmp_path.iterdir())  # the run never started: no folder left behind
    finally:
        setting_help.cache_clear()
