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
import sb3_wildfire.common.compat

DATA = Path(__file__).parent / "data"


@pytest.mark.parametrize(
    ("old", "name", "new"),
    [
        ("sb3_wildfire.policies", "PAPER_DQN_KWARGS", "sb3_wildfire.algos.presets"),
        ("sb3_wildfire.policies", "tuned_dqn_kwargs", "sb3_wildfire.algos.presets"),
        ("sb3_wildfire.wildfire", "parallel_env", "sb3_wildfire.envs.pettingzoo_env"),
        ("sb3_wildfire.vec_env", "make_vec_env", "sb3_wildfire.envs.vec_env"),
        ("sb3_wildfire.train", "load_model", "sb3_wildfire.runs.model_files"),
        ("sb3_wildfire.train", "default_hyperparams", "sb3_wildfire.algos.presets"),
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


# ------------------------------------------------------------------ the flat modules of 0.2, in subpackages since 0.3
#: Every old path version 0.3 moved, with a name it held (a public one, which warns).
MOVED_IN_0_3 = [
    ("sb3_wildfire.hyperparams", "default_hyperparams"),
    ("sb3_wildfire.torch_layers", "observation_scale"),
    ("sb3_wildfire.mappo", "ActorCriticMlp"),
    ("sb3_wildfire.baselines", "evaluate_baseline"),
    ("sb3_wildfire.planner", "LookaheadPlanner"),
    ("sb3_wildfire.episodes", "record_episode"),
    ("sb3_wildfire.train", "resume"),
    ("sb3_wildfire.model_files", "load_model"),
    ("sb3_wildfire.pretrained", "pretrained_model_path"),
    ("sb3_wildfire.torchrl", "WildfireTorchRLEnv"),
    ("sb3_wildfire.benchmarl", "scenario_kwargs"),
    ("sb3_wildfire.experiments.plots", "plot_drones"),
]


def test_every_path_moved_in_0_3_is_tested():
    moved = {old for old, entry in sb3_wildfire.common.compat.MOVED_MODULES.items() if entry.since == "0.3"}
    assert moved - {"sb3_wildfire.common.guidance", "sb3_wildfire.ars"} == {old for old, _ in MOVED_IN_0_3}


@pytest.mark.parametrize(("old", "name"), MOVED_IN_0_3)
def test_a_path_moved_in_0_3_imports_with_a_warning_naming_the_new_one(old, name):
    import importlib

    from sb3_wildfire.common.compat import MOVED_MODULES

    new = MOVED_MODULES[old].new
    if old in ("sb3_wildfire.torchrl", "sb3_wildfire.benchmarl"):
        pytest.importorskip("torchrl")
    if old == "sb3_wildfire.benchmarl":
        pytest.importorskip("benchmarl")
    with pytest.warns(DeprecationWarning, match=rf"{old}\.{name} is deprecated: import {name} from {new}"):
        value = getattr(importlib.import_module(old), name)
    assert value is getattr(importlib.import_module(new), name)


@pytest.mark.parametrize(
    ("name", "new"),
    [
        ("plot_curves", "sb3_wildfire.experiments.curves"),
        ("fire_series", "sb3_wildfire.experiments.curves"),
        ("plot_compare", "sb3_wildfire.experiments.curves"),
        ("plot_transfer", "sb3_wildfire.experiments.figures"),
        ("PLOTS", "sb3_wildfire.experiments.figures"),
    ],
)
def test_the_plots_module_split_by_job_keeps_every_name(name, new):
    """``experiments.plots`` became ``figures`` (the sweeps') and ``curves`` (a run's): each old name warns where it is."""
    import importlib

    import sb3_wildfire.experiments.plots as plots

    with pytest.warns(DeprecationWarning, match=rf"plots\.{name} is deprecated: import {name} from {new}"):
        value = getattr(plots, name)
    assert value is getattr(importlib.import_module(new), name)
    assert name in plots.__all__


@pytest.mark.parametrize(
    ("old", "name"),
    [
        ("sb3_wildfire.torch_layers", "ScaledObservation"),
        ("sb3_wildfire.policies", "ScaledObservation"),
        ("sb3_wildfire.mappo", "CentralCriticPolicy"),
        ("sb3_wildfire.mappo", "DictEntry"),
        ("sb3_wildfire.mappo", "StateCNN"),
        ("sb3_wildfire.mappo", "StateFlatten"),
    ],
)
def test_the_names_saved_files_carry_resolve_silently_and_through_the_safe_unpickler(old, name):
    import importlib
    import pickletools

    from sb3_wildfire.algos import pickled_classes
    from sb3_wildfire.common.compat import resolve_moved
    from sb3_wildfire.common.safe_pickle import safe_loads

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        value = getattr(importlib.import_module(old), name)
    module, new_name = resolve_moved(old, name)
    assert value is getattr(importlib.import_module(module), new_name)
    # a pickle naming the class by its old path, as a file of an earlier version does
    data = pickletools.optimize(b"\x80\x04c" + old.encode() + b"\n" + name.encode() + b"\n.")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert safe_loads(data, pickled_classes()) is value


def test_ars_files_of_0_2_name_the_old_path_and_resolve_silently():
    pytest.importorskip("sb3_contrib")
    import importlib

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        old = importlib.import_module("sb3_wildfire.ars").ARS
    assert old is importlib.import_module("sb3_wildfire.algos.ars").ARS


def test_the_new_packages_keep_the_old_modules_names_without_a_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        from sb3_wildfire.algos import ALGO_NAMES, ALGORITHMS, register_algorithm  # noqa: F401
        from sb3_wildfire.evaluation import EVAL_SEED, evaluate, takes_action_masks  # noqa: F401
        from sb3_wildfire.runs import RunConfig, load_evaluations, save_checkpoint, save_train_state  # noqa: F401
        from sb3_wildfire.tune import make_storage, open_study  # noqa: F401
        from sb3_wildfire.zoo import config_file, parameter_sharing  # noqa: F401
    with pytest.warns(DeprecationWarning, match=r"sb3_wildfire\.algos\.load_model is deprecated"):
        from sb3_wildfire.algos import load_model  # noqa: F401


@pytest.mark.parametrize(
    "path",
    sorted(
        str(path.relative_to(Path(__file__).parent.parent))
        for path in [*(Path(__file__).parent.parent / "sb3_wildfire" / "data").glob("*.zip"), *DATA.rglob("*.zip")]
    ),
)
def test_every_shipped_and_saved_model_zip_loads(path):
    from sb3_wildfire.runs.model_files import load_model

    root = Path(__file__).parent.parent
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        warnings.simplefilter("ignore", UserWarning)  # the tiny 0.1 run's max_cycles
        model = load_model(root / path)
    assert model.policy is not None


def test_every_other_saved_file_of_tests_data_loads():
    from sb3_wildfire.runs import load_replay_buffer, load_train_state, read_run_config
    from sb3_wildfire.runs.model_files import load_model

    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        warnings.simplefilter("ignore", UserWarning)
        for run in (DATA / "run_ppo_v0.1", DATA / "run_dqn_full_state"):
            assert read_run_config(run) is not None
        with (DATA / "parallel_env_v0.1.pkl").open("rb") as file:
            assert pickle.load(file) is not None
        run = DATA / "run_dqn_full_state"
        config = read_run_config(run)
        env = sb3_wildfire.make_vec_env(n_envs=config.n_envs, **config.env_kwargs)
        model = load_model(run / "checkpoints" / "model_200_steps.zip", env=env)
        load_replay_buffer(model, run / "checkpoints" / "replay_buffer_200_steps.npz")
        load_train_state(model, run / "checkpoints" / "state_200_steps.npz")
