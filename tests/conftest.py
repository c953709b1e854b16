"""Shared test setup: one torch thread, quiet warnings about the deliberately odd settings we test."""

from __future__ import annotations

import contextlib
import functools
import io
import json
import os
import signal
import subprocess
import traceback
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

try:
    import torch
except ImportError:  # the environment tests need no torch
    torch = None
else:
    torch.set_num_threads(1)

settings.register_profile("ci", max_examples=40, deadline=None, derandomize=True)
settings.register_profile("dev", max_examples=25, deadline=None)
settings.register_profile("thorough", max_examples=1000, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(autouse=True)
def _one_torch_thread():
    if torch is not None:
        torch.set_num_threads(1)
    yield


#: The warning filters of a fresh ``python`` process (no ``-W``, no ``PYTHONWARNINGS``), newest first.
PROCESS_WARNING_FILTERS = (
    ("default", DeprecationWarning, "__main__"),
    ("ignore", DeprecationWarning, None),
    ("ignore", PendingDeprecationWarning, None),
    ("ignore", ImportWarning, None),
    ("ignore", ResourceWarning, None),
)


def _print_warning(stream, message, category, filename, lineno, file=None, line=None):
    stream.write(warnings.formatwarning(message, category, filename, lineno, line))


class CommandTimeout(BaseException):
    """An in-process command ran past its time (a ``BaseException``: no handler of the command's may swallow it)."""


def _time_out(signum, frame):
    raise CommandTimeout("the command ran past its timeout")


def run_cli(*args, cwd, check: bool = True, show_warnings: bool = False, timeout: int = 600) -> subprocess.CompletedProcess:
    """Run ``sb3-wildfire ARGS`` in this process from the folder ``cwd``, as ``python -m sb3_wildfire.cli`` would.

    Return what ``subprocess.run`` would: the exit status (argparse's usage errors included), stdout and stderr,
    where an uncaught exception is a traceback and exit 1, and warnings are printed as a fresh interpreter's
    filters print them; UserWarnings are left out unless ``show_warnings`` (a subprocess's ``-W
    ignore::UserWarning``). With ``check``, a non-zero exit raises ``AssertionError`` with both streams. A command
    still running after ``timeout`` seconds is stopped by ``SIGALRM`` (:class:`CommandTimeout`), as by
    ``subprocess.run``'s ``timeout``. Torch's thread count is restored after the command.

    This spares each command the seconds of importing torch and SB3 again; the process boundary itself (the
    entry points, signals) is tested in processes of its own.
    """
    from sb3_wildfire.cli import main

    argv = [str(arg) for arg in args]
    stdout, stderr = io.StringIO(), io.StringIO()
    threads = torch.get_num_threads() if torch is not None else None
    with (
        contextlib.chdir(cwd),
        contextlib.redirect_stdout(stdout),
        contextlib.redirect_stderr(stderr),
        warnings.catch_warnings(),
    ):
        warnings.resetwarnings()
        for action, category, module in reversed(PROCESS_WARNING_FILTERS):
            warnings.filterwarnings(action, category=category, module=module or "")
        if not show_warnings:
            warnings.simplefilter("ignore", UserWarning)
        warnings.showwarning = functools.partial(_print_warning, stderr)
        previous_alarm = signal.signal(signal.SIGALRM, _time_out)
        signal.alarm(timeout)
        try:
            returncode = main(argv)
        except SystemExit as stop:  # argparse's usage errors, --help and --version
            returncode = stop.code if isinstance(stop.code, int) else 0 if stop.code is None else 1
            if isinstance(stop.code, str):
                print(stop.code, file=stderr)
        except Exception:  # what the interpreter prints of an uncaught exception
            traceback.print_exc(file=stderr)
            returncode = 1
        finally:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, previous_alarm)
            if threads is not None:
                torch.set_num_threads(threads)
    result = subprocess.CompletedProcess(["sb3-wildfire", *argv], returncode, stdout.getvalue(), stderr.getvalue())
    if check and result.returncode != 0:
        raise AssertionError(f"exit {result.returncode}\n{result.stdout}\n{result.stderr}")
    return result


def tiny_run(output, **kwargs):
    """Train a tiny DQN run (grid 8, one forest, an 8-unit network) under ``output``: for tests of run folders."""
    from sb3_wildfire.runs.train import train

    settings = {
        "n_envs": 1,
        "total_timesteps": 200,
        "seed": 0,
        "env_kwargs": {"grid_size": 8, "max_cycles": 40},
        "hyperparams": {"learning_starts": 50, "buffer_size": 1_000, "policy_kwargs": {"net_arch": [8]}},
        "output": output,
        "checkpoint_freq": 100,
        "eval_freq": 0,
        "verbose": 0,
        **kwargs,
    }
    return train(**settings)


def rewritten_model(
    tmp_path: Path, name: str, change_data=None, entries=None, compression=zipfile.ZIP_STORED, source=None
) -> Path:
    """Write the shipped model (or the model zip ``source``) with its ``data`` changed and entries replaced or added.

    Return its path.

    ``change_data(data)`` edits the JSON ``data`` in place; ``entries`` maps entry names to new bytes. The file,
    ``tmp_path/NAME.zip``, is what a stranger's crafted or damaged model looks like.
    """
    import sb3_wildfire

    path = tmp_path / f"{name}.zip"
    entries = dict(entries or {})
    original = sb3_wildfire.pretrained_model_path() if source is None else source
    with zipfile.ZipFile(original) as model, zipfile.ZipFile(path, "w", compression) as target:
        for item in model.infolist():
            content = entries.pop(item.filename, model.read(item.filename))
            if item.filename == "data" and change_data is not None:
                data = json.loads(content)
                change_data(data)
                content = json.dumps(data).encode()
            target.writestr(item.filename, content)
        for filename, content in entries.items():
            target.writestr(filename, content)
    return path


def random_actions(rng: np.random.Generator, env) -> np.ndarray:
    """Return one uniform random move per slot of the SB3 vector env ``env``."""
    return rng.integers(env.action_space.n, size=env.num_envs)


def seeded_rollout(env, seed: int, steps: int) -> np.ndarray:
    """Seed ``env``, reset it, step it ``steps`` times with random moves (``default_rng(0)``); return every observation."""
    env.seed(seed)
    frames = [env.reset()]
    rng = np.random.default_rng(0)
    for _ in range(steps):
        frames.append(env.step(random_actions(rng, env))[0])
    return np.stack(frames)


def assert_vec_env_plays_parallel_env(vec, par, seed: int, steps: int) -> None:
    """Assert a one-forest vector env plays the PettingZoo env's fires from ``seed``.

    Both take the same random moves for up to ``steps`` steps (until the fire ends); every step's observations
    must be equal.
    """
    observations = vec.reset()
    par_obs, _ = par.reset(seed=seed)
    rng = np.random.default_rng(0)
    for _ in range(steps):
        assert np.array_equal(observations, np.stack([par_obs[a] for a in par.possible_agents]))
        actions = rng.integers(8, size=vec.num_envs)
        observations, _, dones, _ = vec.step(actions)
        par_obs, *_ = par.step(dict(zip(par.agents, actions.tolist(), strict=True)))
        if dones[0]:
            break


#: A BenchMARL task and experiment small enough for a test: a grid of 8, two drones, batches of 40 frames.
MARL_TINY_TASK = {"grid_size": 8, "n_drones": 2, "max_cycles": 20, "state_format": "flat"}
MARL_TINY = {
    "on_policy_collected_frames_per_batch": 40,
    "on_policy_n_envs_per_worker": 2,
    "on_policy_minibatch_size": 20,
    "on_policy_n_minibatch_iters": 1,
    "off_policy_collected_frames_per_batch": 40,
    "off_policy_n_envs_per_worker": 2,
    "off_policy_n_optimizer_steps": 1,
    "off_policy_train_batch_size": 16,
    "off_policy_memory_size": 100,
}


def same_weights(a, b) -> bool:
    """Say whether two SB3 models' policies hold exactly the same parameters and buffers."""
    import torch

    first, second = a.policy.state_dict(), b.policy.state_dict()
    return list(first) == list(second) and all(torch.equal(first[key], second[key]) for key in first)


def train_and_resume_exactly(tmp_path, algo: str, settings: dict, total: int = 320, half: int = 160):
    """Train ``algo`` to ``total`` timesteps straight and, in another folder, to ``half`` then resumed to ``total``.

    Check the resumed model's weights are the straight one's, bit for bit, and that the straight run's final model
    loads (through the safe loader) with the same weights; return the straight model, its run folder and the loaded model.
    """
    from sb3_wildfire.runs.model_files import load_model
    from sb3_wildfire.runs.train import resume, train

    model, run_dir = train(algo, total_timesteps=total, output=tmp_path / "straight", checkpoint_freq=half, **settings)
    loaded = load_model(run_dir / "final_model.zip")
    assert same_weights(loaded, model)
    _, half_dir = train(algo, total_timesteps=half, output=tmp_path / "halves", checkpoint_freq=half, **settings)
    resumed, _ = resume(half_dir, total_timesteps=total, verbose=0)
    assert resumed.num_timesteps == model.num_timesteps == total
    assert same_weights(resumed, model)
    return model, run_dir, loaded
