"""Code and files of version 0.1 keep working after the restructure: old import paths, models, runs, pickles.

``tests/data`` holds files written by version 0.1 itself: a pickled PettingZoo env and a PPO run folder
(config, final model, last checkpoint; a tiny network so the files stay small). The shipped MADQN was
saved by 0.1 too.
"""

from __future__ import annotations

import json
import pickle
import shutil
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

import sb3_wildfire

DATA = Path(__file__).parent / "data"


@pytest.mark.parametrize(
    ("old", "name", "new"),
    [
        ("sb3_wildfire.policies", "PAPER_DQN_KWARGS", "sb3_wildfire.hyperparams"),
        ("sb3_wildfire.policies", "tuned_dqn_kwargs", "sb3_wildfire.hyperparams"),
        ("sb3_wildfire.wildfire", "parallel_env", "sb3_wildfire.envs.pettingzoo_env"),
        ("sb3_wildfire.vec_env", "make_vec_env", "sb3_wildfire.envs.vec_env"),
        ("sb3_wildfire.train", "load_model", "sb3_wildfire.model_files"),
        ("sb3_wildfire.train", "default_hyperparams", "sb3_wildfire.hyperparams"),
        ("sb3_wildfire.forest", "HEALTHY", "sb3_wildfire.envs.forest"),
        ("sb3_wildfire.render", "save_gif", "sb3_wildfire.envs.render"),
    ],
)
def test_old_import_paths_work_and_say_where_the_name_moved(old, name, new):
    import importlib

    with pytest.warns(DeprecationWarning, match=rf"{old}\.{name} is deprecated: import {name} from {new}"):
        value = getattr(importlib.import_module(old), name)
    assert value is getattr(importlib.import_module(new), name)


def test_old_class_paths_that_saved_files_name_resolve_silently():
    from sb3_wildfire import wildfire
    from sb3_wildfire.envs.pettingzoo_env import WildfireParallelEnv
    from sb3_wildfire.torch_layers import ScaledObservation

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        from sb3_wildfire.config import WildfireConfig
        from sb3_wildfire.policies import ScaledObservation as old_layer

        assert wildfire.raw_env is WildfireParallelEnv  # 0.1's raw_env was the ParallelEnv class
    assert old_layer is ScaledObservation and WildfireConfig is sb3_wildfire.WildfireConfig
    with pytest.raises(AttributeError, match="has no attribute 'nothing'"):
        wildfire.nothing  # noqa: B018


def test_the_shipped_model_names_the_old_path_and_loads_without_a_warning():
    import base64

    from stable_baselines3 import DQN

    from sb3_wildfire.torch_layers import ScaledObservation

    data = json.loads(zipfile.ZipFile(sb3_wildfire.pretrained_model_path()).read("data"))
    pickled = base64.b64decode(data["policy_kwargs"][":serialized:"])
    assert b"sb3_wildfire.policies" in pickled  # cloudpickle names the class by its 0.1 module
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        model = DQN.load(sb3_wildfire.pretrained_model_path(), device="cpu")
    assert isinstance(model.policy.q_net.features_extractor, ScaledObservation)


def test_an_env_pickled_by_version_0_1_unpickles_and_steps():
    env = pickle.loads((DATA / "parallel_env_v0.1.pkl").read_bytes())
    assert isinstance(env, sb3_wildfire.WildfireParallelEnv) and env.config.grid_size == 8
    assert env.max_cycles == 40 and env.agents == ["drone_0", "drone_1"]
    _, rewards, *_ = env.step({"drone_0": 0, "drone_1": 2})
    assert set(rewards) == {"drone_0", "drone_1"}


def test_a_run_of_version_0_1_evaluates_and_resumes(tmp_path, capsys):
    """A PPO run folder of 0.1: its models carry no record of their algorithm; the run's config.json says it."""
    from sb3_wildfire.cli import main
    from sb3_wildfire.model_files import load_model
    from sb3_wildfire.train import resume

    run = tmp_path / "run"
    shutil.copytree(DATA / "run_ppo_v0.1", run)
    assert "wildfire" not in json.loads(zipfile.ZipFile(run / "final_model.zip").read("data"))
    assert type(load_model(run / "final_model.zip")).__name__ == "PPO"
    assert main(["evaluate", str(run / "final_model.zip"), "--episodes", "4", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["env_kwargs"] == {"grid_size": 8, "max_cycles": 40} and summary["episodes"] == 4
    with pytest.warns(UserWarning):  # max_cycles below 50
        model, _ = resume(run, total_timesteps=320, verbose=0)
    assert model.num_timesteps == 320 and model.wildfire["algo"] == "ppo"
    assert np.isfinite(load_model(run / "final_model.zip").policy.parameters().__next__().detach().numpy()).all()


def test_star_imports_of_old_modules_bring_their_names():
    namespace: dict[str, object] = {}
    with pytest.warns(DeprecationWarning):
        exec("from sb3_wildfire.wildfire import *", namespace)
    assert namespace["parallel_env"] is sb3_wildfire.parallel_env and namespace["raw_env"] is sb3_wildfire.WildfireParallelEnv
    import importlib

    old_forest = importlib.import_module("sb3_wildfire.forest")
    assert "Forest" in dir(old_forest) and "HEALTHY" in old_forest.__all__


def test_python_m_bench_still_runs_and_says_where_it_went():
    import subprocess
    import sys

    result = subprocess.run(
        [sys.executable, "-W", "default", "-m", "sb3_wildfire.bench", "--help"], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0 and "sb3-wildfire bench" in result.stdout
    assert "deprecated: run sb3-wildfire bench" in result.stderr


def test_old_train_names_keep_their_types():
    import sb3_wildfire.train as train_module
    from sb3_wildfire.algos import ALGOS, UnknownAlgorithmError

    with pytest.warns(DeprecationWarning):
        names = train_module.ALGORITHMS
    assert isinstance(names, tuple) and names[:4] == ("dqn", "ppo", "a2c", "qrdqn")  # a tuple, as in 0.1, and the new ones
    assert {"trpo", "ars", "ppo-lstm", "ppo-mask"} <= set(names)
    assert ALGOS.get("sac") is None and "sac" not in ALGOS
    with pytest.raises(
        UnknownAlgorithmError,
        match=r"`algo` must be one of \['dqn', 'ppo', 'a2c', 'qrdqn', 'guided-dqn', 'guided-qrdqn', 'trpo', .*\], got 'sac'",
    ):
        ALGOS["sac"]
    assert issubclass(UnknownAlgorithmError, KeyError) and issubclass(UnknownAlgorithmError, ValueError)
