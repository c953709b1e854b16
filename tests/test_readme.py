"""The README's training snippet runs as printed (with a shorter budget) and trains a tuned MADQN."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).parent.parent / "README.md"


def _snippet(heading: str) -> str:
    text = README.read_text()
    section = text[text.index(heading) :]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_the_train_in_a_few_lines_snippet_runs(tmp_path, monkeypatch):
    code = _snippet("## Train in a few lines")
    assert "tuned_dqn_kwargs(300_000)" in code and "model.learn(300_000" in code
    short = code.replace("300_000", "2_000").replace("progress_bar=True", "progress_bar=False")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(short, "README.md", "exec"), namespace)  # the README's own code
    model = namespace["model"]
    assert model.num_timesteps >= 2_000 and model.gradient_steps == 1 and model.batch_size == 512
    assert (tmp_path / "madqn.zip").is_file() and list((tmp_path / "runs").rglob("events.out.tfevents.*"))


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_the_swap_snippet_trains_each_algorithm_with_its_own_preset(tmp_path, monkeypatch, capsys):
    code = _snippet("## Swap in another algorithm")
    assert 'default_hyperparams("ppo", "tuned", 200_000)' in code and "buffer_size" not in code  # no DQN keywords
    assert 'model.save("ppo_model")' in code and "print(evaluate(model, n_episodes=200" in code  # saved and scored
    short = code.replace("200_000", "1_280").replace("n_envs=8", "n_envs=1").replace("n_episodes=200", "n_episodes=2")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(short, "README.md", "exec"), namespace)
    from sb3_wildfire.algos.presets import default_hyperparams

    model, preset = namespace["model"], default_hyperparams("ppo", "tuned", 1_280)
    assert type(model).__name__ == "PPO" and model.num_timesteps >= 1_280
    assert (model.n_steps, model.n_epochs, model.batch_size) == (preset["n_steps"], preset["n_epochs"], preset["batch_size"])
    printed = capsys.readouterr().out.strip().splitlines()
    assert printed[-1].startswith("EvaluationResult(episodes=2, score_mean=") and len(printed[-1]) < 300
    # the command the README gives next reads the plain SB3 save without --algo
    from sb3_wildfire.cli import main

    assert main(["evaluate", "ppo_model.zip", "--episodes", "2", "--json"]) == 0
    assert '"episodes": 2' in capsys.readouterr().out
