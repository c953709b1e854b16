"""One source for every default, and the layout's rules.

The env's defaults live in WildfireConfig; the PettingZoo signature, the env docstring's Arguments block
(which is the documentation site's environment page) and the command line's flags agree with it; the
command line reads the defaults of the functions it calls; ``--help`` loads no learning library.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest

import sb3_wildfire
from sb3_wildfire.envs import pettingzoo_env
from sb3_wildfire.envs.config import WildfireConfig, env_defaults

DOCS = Path(__file__).parent.parent / "docs"


def _call_keywords(text: str, marker: str) -> dict[str, object]:
    """Return the keyword arguments of the first ``parallel_env(...)`` call in the code block after ``marker``."""
    block = text[text.index(marker) :]
    block = block[block.index("```python") + len("```python") : block.index("```", block.index("```python") + 3)]
    for node in ast.walk(ast.parse(block)):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "parallel_env" and node.keywords:
            return {keyword.arg: ast.literal_eval(keyword.value) for keyword in node.keywords}
    raise AssertionError(f"no parallel_env(...) call with keywords after {marker!r}")


EXPECTED = {**env_defaults(), "scenario": None, "render_mode": None, "state_format": "grid"}


def test_env_defaults_are_the_config_dataclass():
    assert env_defaults() == {field.name: field.default for field in dataclasses.fields(WildfireConfig)}
    assert dataclasses.asdict(WildfireConfig()) == env_defaults()


def test_the_pettingzoo_signature_has_the_config_defaults():
    parameters = inspect.signature(sb3_wildfire.WildfireParallelEnv).parameters
    assert {name: parameter.default for name, parameter in parameters.items()} == EXPECTED
    assert list(parameters)[:-3] == list(env_defaults())  # same order as the dataclass


def test_the_docstring_block_lists_every_default_and_is_the_environment_page():
    assert _call_keywords(pettingzoo_env.__doc__ or "", "### Arguments") == EXPECTED
    assert (DOCS / "environment.md").read_text().strip() == "<!-- env-card -->"  # the page is the docstring, once
    for name in env_defaults():  # every argument is described in the docstring
        assert f"`{name}`:" in (pettingzoo_env.__doc__ or ""), name


def test_every_env_keyword_is_a_flag_with_its_default():
    from sb3_wildfire.cli import _parser

    subparsers = _parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    text = subparsers["train"].format_help()
    for name, default in env_defaults().items():
        flag = "--" + name.replace("_", "-")
        assert flag in text, flag
        if not isinstance(default, bool):
            # nargs flags show one metavar per value; train's mixable flags (grid size, drones) one or more
            values = r"(?: [A-Z_]+)+" if isinstance(default, tuple) else r" \S+(?: \[[A-Z_]+ \.\.\.\])?"
            assert re.search(rf"{flag}{values}\s+`{name}` \(default: {re.escape(str(default))}\)", text), flag


def test_command_line_defaults_are_read_from_the_functions():
    from sb3_wildfire.cli import _parser
    from sb3_wildfire.evaluation import evaluate
    from sb3_wildfire.experiments import jobs_for
    from sb3_wildfire.runs.train import train

    parser = _parser()
    evaluate_args = parser.parse_args(["evaluate", "model.zip"])
    assert evaluate_args.episodes == inspect.signature(evaluate).parameters["n_episodes"].default
    experiment_args = parser.parse_args(["experiment", "ablation"])
    assert experiment_args.timesteps == inspect.signature(jobs_for).parameters["timesteps"].default
    assert experiment_args.seeds == len(inspect.signature(jobs_for).parameters["seeds"].default)
    subparsers = parser._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    text = " ".join(subparsers["train"].format_help().split())
    for name in ("n_envs", "checkpoint_freq", "eval_freq", "eval_episodes", "total_timesteps"):
        assert f"(default: {inspect.signature(train).parameters[name].default}" in text, name


@pytest.mark.parametrize("argv", [["--help"], ["train", "--help"], ["evaluate", "--help"], ["bench", "--help"], ["--version"]])
def test_help_and_version_load_no_learning_library(argv):
    code = (
        "import sys\n"
        "from sb3_wildfire.cli import main\n"
        "try:\n"
        f"    main({argv!r})\n"
        "except SystemExit as stop:\n"
        "    assert stop.code == 0, stop.code\n"
        "heavy = [m for m in ('torch', 'stable_baselines3', 'optuna', 'sb3_contrib', 'matplotlib') if m in sys.modules]\n"
        "print('HEAVY', heavy)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "HEAVY []" in result.stdout
    if argv == ["--version"]:
        assert result.stdout.startswith(f"sb3-wildfire {sb3_wildfire.__version__}")


def test_the_package_version_is_the_wheel_version():
    from importlib.metadata import version

    assert version("sb3-wildfire") == sb3_wildfire.__version__


def test_max_cycles_changes_go_through_a_validated_config():
    env = sb3_wildfire.parallel_env(grid_size=8)
    env.max_cycles = 77
    assert env.config.max_cycles == 77 and env.config == WildfireConfig(grid_size=8, max_cycles=77)
    with pytest.raises(ValueError, match=r"`max_cycles` must be in \[1, 10000\], got 0"):
        env.max_cycles = 0
    with pytest.raises(ValueError, match=r"`max_cycles` must be in \[1, 10000\], got 1000000000"):
        env.max_cycles = 10**9
    with pytest.raises(TypeError, match="`max_cycles` must be an int"):
        env.max_cycles = 1.5
    assert env.max_cycles == 77
    vec = sb3_wildfire.make_vec_env(n_envs=2, grid_size=8)
    vec.set_attr("max_cycles", 33)
    assert vec.config.max_cycles == 33 == vec.sim.config.max_cycles


def test_no_face_imports_another_face():
    faces = {"pettingzoo_env", "gymnasium_env", "vec_env"}
    folder = Path(pettingzoo_env.__file__).parent
    for face in faces:
        tree = ast.parse((folder / f"{face}.py").read_text())
        imported = {
            node.module.rsplit(".", 1)[-1] for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module
        }
        assert not imported & (faces - {face}), (face, imported & faces)


def test_no_literal_action_count_in_the_package():
    """The number of actions is ``len(MOVES)`` (``N_ACTIONS``), never written as 8 in code (docstrings may say it)."""
    package = Path(sb3_wildfire.__file__).parent
    pattern = re.compile(r"Discrete\(8\)|integers\(8\b|\[8\] \*|[<>]=? 8\b|\[0, 7\]|== 8\b")
    for path in package.rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):  # drop the docstrings; ast.unparse drops the comments
            body = getattr(node, "body", None)
            if isinstance(body, list) and body and isinstance(body[0], ast.Expr):
                if isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
                    body[0] = ast.Pass()
        match = pattern.search(ast.unparse(tree))
        assert match is None, (path, match)
