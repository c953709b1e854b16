"""zoo_configs/ is what the writer makes of the presets (sb3_wildfire.zoo.configs), and the writer's command."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from sb3_wildfire.algos import presets
from sb3_wildfire.zoo.configs import ZOO_ENV_ID, main, render_config, write_configs, zoo_configs

ROOT = Path(__file__).resolve().parents[1]
REGENERATE = "python -m sb3_wildfire.zoo.configs zoo_configs"


def test_the_committed_configs_are_the_presets():
    changed = write_configs(ROOT / "zoo_configs", check=True)
    assert changed == [], f"zoo_configs/{', '.join(changed)} differ from the presets: regenerate them with `{REGENERATE}`"


def test_the_writer_writes_every_shipped_file_and_no_other():
    shipped = sorted(str(path.relative_to(ROOT / "zoo_configs")) for path in (ROOT / "zoo_configs").rglob("*.yml"))
    assert sorted(config.path for config in zoo_configs()) == shipped


def test_a_file_follows_its_preset(monkeypatch):
    ppo = next(config for config in zoo_configs() if config.path == "ppo.yml")
    before = yaml.safe_load(render_config(ppo))[ZOO_ENV_ID]
    tuned = presets.ppo_defaults

    def retuned(preset, *args):
        return {**tuned(preset, *args), "gamma": 0.8, "max_grad_norm": 0.3}

    monkeypatch.setattr(presets, "ppo_defaults", retuned)
    after = yaml.safe_load(render_config(ppo))[ZOO_ENV_ID]
    assert after == {**before, "gamma": 0.8, "max_grad_norm": 0.3}
    assert "How this block was tuned: it is what `sb3-wildfire train` trains with" in render_config(ppo)


@pytest.mark.parametrize("value", [2e-4, 2.67e-4, 1.04e-3, 2.9e-3, 0.009, 0.0373, 0.375, 1.0, 4e5, 2e6, 1 / 3])
def test_floats_are_written_as_rl_zoo3_writes_them_and_read_back_exactly(value, monkeypatch):
    from sb3_wildfire.zoo import configs

    text = configs._float(value)
    assert yaml.safe_load(f"x: {text}")["x"] == value
    assert text.startswith("!!float") == (abs(value) < 5e-3 or abs(value) >= 1e5)


def test_the_command_writes_checks_and_names_what_differs(tmp_path, capsys):
    assert main([str(tmp_path)]) == 0
    assert (tmp_path / "paper" / "dqn.yml").read_text() == (ROOT / "zoo_configs" / "paper" / "dqn.yml").read_text()
    capsys.readouterr()
    assert main([str(tmp_path), "--check"]) == 0 and capsys.readouterr().out == ""
    (tmp_path / "a2c.yml").write_text("edited by hand\n")
    assert main([str(tmp_path), "--check"]) == 1
    assert capsys.readouterr().out == f"differs: {tmp_path / 'a2c.yml'}\n"
    assert (tmp_path / "a2c.yml").read_text() == "edited by hand\n"  # --check writes nothing
    with pytest.raises(SystemExit) as stop:
        main([str(tmp_path / "missing")])
    assert stop.value.code == 2
    assert "`folder` must be an existing folder" in capsys.readouterr().err
