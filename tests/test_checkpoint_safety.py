"""Checkpoints from strangers: training states checked key by key, sizes bounded before inflating, NaN refused.

Each test reproduces a defect of issue 29 (it fails without its fix).
"""

from __future__ import annotations

import errno
import io
import json
import re
import shutil
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import rewritten_model, tiny_run
from stable_baselines3.common.callbacks import BaseCallback

from sb3_wildfire.envs.vec_env import make_vec_env
from sb3_wildfire.runs import (
    RunFileError,
    load_evaluations,
    load_replay_buffer,
    load_train_state,
    read_run_config,
)
from sb3_wildfire.runs.model_files import ModelFileError, load_model
from sb3_wildfire.runs.train import resume

pytestmark = pytest.mark.filterwarnings("ignore:`max_cycles`")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One tiny DQN run of 300 timesteps, checkpoints at 100, 200 and 300, and one evaluation."""
    output = tmp_path_factory.mktemp("trained")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, run = tiny_run(output, total_timesteps=300, eval_freq=300, eval_episodes=2)
    return run


@pytest.fixture
def run(trained, tmp_path):
    """Return a copy of the tiny run, for a test to damage."""
    return Path(shutil.copytree(trained, tmp_path / "run"))


def _live_model(run: Path, steps: int = 300):
    """Load the checkpoint at ``steps`` onto a new env of the run's settings, as a resume does, without its state."""
    config = read_run_config(run)
    env = make_vec_env(n_envs=config.n_envs, seed=config.seed + steps, **config.env_kwargs)
    return load_model(run / "checkpoints" / f"model_{steps}_steps.zip", env=env, force_reset=False)


def _rewrite(path: Path, change) -> None:
    """Rewrite the ``.npz`` at ``path`` with ``change(meta, arrays)`` applied (meta: its JSON, or ``None``)."""
    with np.load(path, allow_pickle=False) as data:
        arrays = {key: data[key] for key in data.files}
    meta = json.loads(str(arrays.pop("meta"))) if "meta" in arrays else None
    change(meta, arrays)
    if meta is not None:
        arrays["meta"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)


def _state(run: Path, steps: int = 300) -> Path:
    return run / "checkpoints" / f"state_{steps}_steps.npz"


def _set(name: str, value, index=(0, 0, 0)):
    def change(meta, arrays):
        arrays[name] = arrays[name].copy()
        arrays[name][index] = value

    return change


def _resumes(run: Path) -> list:
    return json.loads((run / "config.json").read_text()).get("resumes", [])


# ------------------------------------------------------------------ item 1: the training state, key by key
def test_a_state_file_cannot_rewrite_the_reward_table(run):
    """A crafted file rewrote the reward table (rewards x1000, trained silently): tables come from config.json."""
    live = _live_model(run)
    table = live.get_env().unwrapped.sim.drones.reward_table.copy()

    def thousandfold(meta, arrays):
        meta["sim"]["object"]["drones"]["object"]["reward_table"] = {"array": "sim.drones.reward_table"}
        arrays["sim.drones.reward_table"] = table * 1000

    _rewrite(_state(run), thousandfold)
    model, _ = resume(run, verbose=0)  # the run's own total: it loads and writes its final model
    assert np.array_equal(model.get_env().unwrapped.sim.drones.reward_table, table)
    assert _resumes(run)[-1]["from_timesteps"] == 300  # the state itself was sound: an exact resume


def _new_attribute(meta, arrays):
    meta["sim"]["object"]["forest"]["object"]["ignition_rate"] = 1.0


def _other_array(meta, arrays):
    arrays["extra"] = np.zeros(3)


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        (_set("sim.forest.temperature", np.nan), "its `sim.forest.temperature` holds values that are not finite"),
        (_set("sim.forest.cells", 7), "its `sim.forest.cells` holds values other than 0, 1 or 2"),
        (_set("sim.drones.positions", 8), "its `sim.drones.positions` holds values other than cells of the grid, 0 to 7"),
        (_set("sim.lengths", 41, (0,)), "its `sim.lengths` holds values other than steps 0 to max_cycles=40"),
        (_set("returns", np.inf, (0,)), "its `returns` holds values that are not finite"),
        (
            lambda meta, arrays: arrays.update({"sim.forest.cells": arrays["sim.forest.cells"][:, :4]}),
            "its member 'sim.forest.cells' ((1, 4, 8) of int8): the env's is (1, 8, 8) of int8",
        ),
        (_new_attribute, "it names the unknown ['ignition_rate']"),
        (_other_array, "it holds arrays this run's state has not: ['extra']"),
        (lambda meta, arrays: meta.update(python=[3, [1, 2], None]), "its Python generator state is not one"),
    ],
    ids=["nan", "cells", "positions", "lengths", "returns", "shape", "attribute", "array", "python"],
)
def test_a_damaged_state_is_refused_naming_the_file_and_nothing_is_half_restored(run, change, problem):
    """NaN temperature trained NaN weights, new attributes were created, a bad Python state left the env half-restored."""
    _rewrite(_state(run), change)
    model = _live_model(run)
    sim = model.get_env().unwrapped.sim
    before = (sim.forest.cells.copy(), sim.forest.temperature.copy(), sim.rng.bit_generator.state)
    with pytest.raises(RunFileError, match=re.escape(f"{str(_state(run))!r}") + ".*" + re.escape(problem)):
        load_train_state(model, _state(run))
    after = (sim.forest.cells, sim.forest.temperature, sim.rng.bit_generator.state)
    assert np.array_equal(before[0], after[0]) and np.array_equal(before[1], after[1]) and before[2] == after[2]
    assert not hasattr(sim.forest, "ignition_rate")


def test_a_damaged_state_is_set_aside_and_the_resume_falls_back(run):
    """A wrong-shape state made every later resume fail the same way: it is set aside, the one before resumes."""
    _rewrite(_state(run), _set("sim.forest.temperature", np.nan))
    aside = r"state_300_steps.npz'.*kept as state_300_steps.npz.damaged-1.*the checkpoint before"
    with pytest.warns(UserWarning, match=aside):
        model, _ = resume(run, verbose=0)
    assert model.num_timesteps == 300 and _resumes(run)[-1]["from_timesteps"] == 200
    checkpoints = run / "checkpoints"
    assert (checkpoints / "state_300_steps.npz.damaged-1").exists()
    assert (checkpoints / "model_300_steps.zip.damaged-1").exists()  # set aside with it; a new one was written
    assert np.isfinite(model.get_env().unwrapped.sim.forest.temperature).all()


def test_the_oldest_checkpoint_with_a_damaged_state_resumes_with_fresh_fires(run):
    for steps in (200, 300):
        for file in (run / "checkpoints").glob(f"*_{steps}_steps.*"):
            file.unlink()
    _rewrite(_state(run, 100), _set("sim.forest.cells", 3))
    with pytest.warns(UserWarning, match=r"state_100_steps.npz'.*with fresh fires"):
        model, _ = resume(run, total_timesteps=200, verbose=0)
    assert model.num_timesteps == 200 and (run / "checkpoints" / "state_100_steps.npz.damaged-1").exists()


# ------------------------------------------------------------------ item 2: sizes bounded before inflating
def _huge_member(path: Path, name: str) -> None:
    """Replace the member ``name`` of the ``.npz`` at ``path`` by a header declaring 2**37 float64 and 8 bytes."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": (1 << 37,)})
    members = {}
    with zipfile.ZipFile(path) as archive:
        for info in archive.infolist():
            members[info.filename] = archive.read(info)
    members[f"{name}.npy"] = np.lib.format.MAGIC_PREFIX + b"\x01\x00" + header.getvalue()[8:] + b"\0" * 8
    with zipfile.ZipFile(path, "w") as archive:
        for filename, content in members.items():
            archive.writestr(filename, content)


def test_a_header_declaring_two_to_the_37_floats_is_one_error(run):
    """A header declaring 2^37 float64 gave a traceback (or asked for 1 TiB)."""
    state = _state(run)
    _huge_member(state, "sim.forest.temperature")
    with pytest.raises(RunFileError, match=r"state_300_steps.npz'.*sim.forest.temperature.*137438953472"):
        load_train_state(_live_model(run), state)
    buffer = run / "checkpoints" / "replay_buffer_300_steps.npz"
    _huge_member(buffer, "observations")
    with pytest.raises(RunFileError, match=r"replay_buffer_300_steps.npz' is damaged.*observations"):
        load_replay_buffer(_live_model(run), buffer)
    history = run / "eval" / "evaluations.npz"
    _huge_member(history, "results")
    with pytest.raises(RunFileError, match=r"evaluations.npz' are damaged.*results"):
        load_evaluations(history)


def test_a_member_that_inflates_a_thousandfold_is_refused_before_it_is_read(run):
    """A 2.1 MB replay buffer took 2.7 GB: a member inflating more than 50 times is refused from the zip's directory."""
    buffer = run / "checkpoints" / "replay_buffer_300_steps.npz"

    with np.load(buffer) as data:
        arrays = {key: data[key] for key in data.files}
    arrays["observations"] = np.zeros((20_000, *arrays["observations"].shape[1:]), dtype=np.float32)  # 6 MB of zeros
    np.savez_compressed(buffer, **arrays)
    with pytest.raises(RunFileError, match=r"its member 'observations' would inflate \d+ bytes to \d+"):
        load_replay_buffer(_live_model(run), buffer)


def test_a_state_array_larger_than_the_env_is_refused_before_it_is_read(run, monkeypatch):
    """The state's arrays must have the live env's shapes: a 2.2 MB file took 2.4 GB at --resume."""
    _rewrite(_state(run), lambda meta, arrays: arrays.update({"sim.forest.density": np.zeros((1, 300, 300))}))
    read = []
    original = np.lib.npyio.NpzFile.__getitem__
    monkeypatch.setattr(np.lib.npyio.NpzFile, "__getitem__", lambda self, key: read.append(key) or original(self, key))
    with pytest.raises(RunFileError, match=r"'sim.forest.density' \(\(1, 300, 300\) of float64\): the env's is \(1, 8, 8\)"):
        load_train_state(_live_model(run), _state(run))
    assert "sim.forest.density" not in read


# ------------------------------------------------------------------ item 6: the low ones
def test_a_stray_demonstration_array_is_set_aside_and_the_resume_falls_back(run):
    """A replay buffer with a stray demo array blocked the resume instead of being set aside."""
    buffer = run / "checkpoints" / "replay_buffer_300_steps.npz"
    _rewrite(buffer, lambda meta, arrays: arrays.update(demo_actions=np.zeros((4, 1), dtype=np.int64)))
    with pytest.warns(UserWarning, match=r"replay_buffer_300_steps.npz' is damaged.*demonstrations must be all of"):
        resume(run, verbose=0)
    assert _resumes(run)[-1]["from_timesteps"] == 200
    assert (run / "checkpoints" / "replay_buffer_300_steps.npz.damaged-1").exists()


def test_demonstrations_a_plain_model_has_not_are_set_aside_at_load(run):
    buffer = run / "checkpoints" / "replay_buffer_300_steps.npz"

    def demos(meta, arrays):
        for name in ("demo_observations", "demo_next_observations"):
            arrays[name] = np.zeros((4, arrays["observations"].shape[-1]), dtype=np.float32)
        arrays.update(demo_actions=np.zeros((4, 1), dtype=np.int64), demo_rewards=np.zeros(4), demo_dones=np.zeros(4))

    _rewrite(buffer, demos)
    with pytest.warns(UserWarning, match=r"replay_buffer_300_steps.npz'.*has no such array.*the checkpoint before"):
        resume(run, verbose=0)
    assert _resumes(run)[-1]["from_timesteps"] == 200


class _FailsToStart(BaseCallback):
    def _init_callback(self) -> None:
        raise RuntimeError("this callback cannot start")

    def _on_step(self) -> bool:
        return True


def test_a_resume_that_fails_is_not_recorded(run):
    """A resume that failed still appended to config.json's resumes."""
    before = (run / "config.json").read_bytes()
    with pytest.raises(RuntimeError, match="cannot start"):
        resume(run, total_timesteps=400, verbose=0, callbacks=[_FailsToStart()])
    assert (run / "config.json").read_bytes() == before
    resume(run, total_timesteps=400, verbose=0)
    assert _resumes(run) == [{"from_timesteps": 300, "total_timesteps": 400, "previous_total": 300}]


def test_a_full_disk_names_the_file_the_last_checkpoint_and_the_command(run, monkeypatch, capsys):
    from sb3_wildfire.cli import main

    savez = np.savez

    def full(file, *args, **kwargs):
        if ".state_400_steps." in str(file):
            raise OSError(errno.ENOSPC, "No space left on device")
        return savez(file, *args, **kwargs)

    monkeypatch.setattr(np, "savez", full)
    assert main(["train", "--resume", str(run), "--timesteps", "400", "--quiet"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "Traceback" not in error, error
    assert f"could not write {str(run / 'checkpoints' / 'state_400_steps.npz')!r}" in error
    assert "No space left on device" in error
    assert f"the last complete checkpoint is {str(run / 'checkpoints' / 'model_300_steps.zip')!r}" in error
    assert f"continue with: sb3-wildfire train --resume {run}" in error


def test_a_model_with_nan_weights_is_refused_naming_the_parameter(run, tmp_path, capsys):
    """--init-model accepted NaN weights, and evaluate scored such a model silently."""
    from sb3_wildfire.cli import main

    source = run / "final_model.zip"
    with zipfile.ZipFile(source) as archive:
        weights = torch.load(io.BytesIO(archive.read("policy.pth")), weights_only=True)
    name = next(iter(weights))
    weights[name] = torch.full_like(weights[name], float("nan"))
    content = io.BytesIO()
    torch.save(weights, content)
    poisoned = rewritten_model(tmp_path, "poisoned", entries={"policy.pth": content.getvalue()}, source=source)
    refused = re.escape(f"{str(poisoned)!r}: its parameter {name!r} holds values that are not finite")
    with pytest.raises(ModelFileError, match=refused):
        load_model(poisoned)
    assert main(["evaluate", str(poisoned), "--episodes", "1"]) == 2
    assert f"its parameter {name!r}" in capsys.readouterr().err
    with pytest.raises(ModelFileError, match=f"`init_model`: .*its parameter {re.escape(repr(name))}"):
        tiny_run(tmp_path, init_model=poisoned, total_timesteps=100)


def test_init_model_is_checked_as_a_zip_before_it_is_hashed(tmp_path, monkeypatch):
    """--init-model hashed the whole file in memory before checking it is a zip."""
    import sb3_wildfire.runs.init_model as init_model_module

    not_a_model = tmp_path / "big.zip"
    not_a_model.write_bytes(b"\0" * (1 << 16))
    monkeypatch.setattr(init_model_module.hashlib, "sha256", lambda *args: pytest.fail("hashed before it was checked"))
    with pytest.raises(ModelFileError, match=r"`init_model`: .*big.zip' is not a Stable-Baselines3 model"):
        tiny_run(tmp_path / "out", init_model=not_a_model)
