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
    assert model.num_timesteps >= 2_000 and model.gradient_steps == 4 and model.batch_size == 128
    assert (tmp_path / "madqn.zip").is_file() and list((tmp_path / "runs").rglob("events.out.tfevents.*"))
