"""Model and buffer files from strangers: loading one never runs code from it."""

from __future__ import annotations

import base64
import functools
import json
import os
import pickle
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import sb3_wildfire
from sb3_wildfire.common.safe_pickle import UnsafePickleError, safe_loads
from sb3_wildfire.runs.model_files import ModelFileError, load_model
from tests.conftest import rewritten_model

DATA = Path(__file__).parent / "data"
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


class _Payload:
    """Unpickling this calls ``os.system`` (writes ``marker``): what a crafted file would do."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _crafted_model(tmp_path: Path, entry: str = "observation_space") -> tuple[Path, Path]:
    """Write the shipped model with one pickled entry replaced by the payload; return it and the marker."""
    marker = tmp_path / "pwned"
    payload = base64.b64encode(pickle.dumps(_Payload(marker))).decode()
    return rewritten_model(tmp_path, "crafted", lambda data: data[entry].update({":serialized:": payload})), marker


def test_plain_pickle_would_run_the_payload(tmp_path):
    """The control: the crafted entry really runs code when unpickled the usual way."""
    crafted, marker = _crafted_model(tmp_path)
    data = json.loads(zipfile.ZipFile(crafted).read("data"))
    pickle.loads(base64.b64decode(data["observation_space"][":serialized:"]))
    assert marker.exists()


@pytest.mark.parametrize("entry", ["observation_space", "policy_kwargs", "exploration_schedule", "_last_obs"])
def test_a_crafted_model_is_refused_and_runs_nothing(tmp_path, entry):
    crafted, marker = _crafted_model(tmp_path, entry)
    with pytest.raises(
        ModelFileError, match=rf"refusing to load .*its '{entry}' entry cannot be loaded safely: it names (posix|os)\.system"
    ):
        load_model(crafted)
    assert not marker.exists()


def test_the_command_line_refuses_a_crafted_model_in_one_line(tmp_path):
    crafted, marker = _crafted_model(tmp_path)
    for command in (
        ["evaluate", str(crafted), "--episodes", "2"],
        ["render", str(crafted), "--output", str(tmp_path / "f.gif")],
    ):
        result = subprocess.run(
            [sys.executable, "-m", "sb3_wildfire.cli", *command], cwd=tmp_path, capture_output=True, text=True, timeout=300
        )
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
        assert len(result.stderr.strip().splitlines()) == 1 and "refusing to load" in result.stderr
    assert not marker.exists() and not (tmp_path / "f.gif").exists()


def test_safe_loading_gives_the_same_model():
    from stable_baselines3 import DQN

    plain = DQN.load(sb3_wildfire.pretrained_model_path(), device="cpu")
    safe = load_model(sb3_wildfire.pretrained_model_path())
    assert safe.observation_space == plain.observation_space and safe.exploration_rate == plain.exploration_rate
    observations = np.random.default_rng(0).normal(size=(64, 15)).astype(np.float32)
    assert np.array_equal(
        safe.predict(observations, deterministic=True)[0], plain.predict(observations, deterministic=True)[0]
    )
    with pytest.raises(UnsafePickleError, match=r"it names builtins\.eval"):
        safe_loads(pickle.dumps(eval))


def _run_v01(tmp_path: Path) -> Path:
    run = tmp_path / "run"
    shutil.copytree(DATA / "run_ppo_v0.1", run)
    return run


def test_a_crafted_replay_buffer_is_refused_on_resume(tmp_path):
    """A run folder of 0.1 stores its replay buffer as a pickle; a crafted one must not run on --resume."""
    from conftest import tiny_run

    from sb3_wildfire.cli import main

    _, run = tiny_run(tmp_path)
    checkpoints = run / "checkpoints"
    npz = max(checkpoints.glob("replay_buffer_*_steps.npz"), key=lambda p: int(p.name.split("_")[2]))
    marker = tmp_path / "pwned"
    npz.with_suffix(".pkl").write_bytes(pickle.dumps(_Payload(marker)))
    npz.unlink()
    with pytest.warns(UserWarning, match=r"refusing to load the replay buffer .*: resuming from the checkpoint before"):
        assert main(["train", "--resume", str(run), "--timesteps", "300", "--quiet"]) == 0  # set aside, as a damaged one
    assert not marker.exists() and npz.with_suffix(".pkl.damaged-1").exists()


def test_the_replay_buffer_round_trips_without_pickle(tmp_path):
    from stable_baselines3 import DQN

    from sb3_wildfire.runs import load_replay_buffer, save_replay_buffer

    env = sb3_wildfire.make_vec_env(n_envs=2, seed=0, grid_size=8)
    model = DQN("MlpPolicy", env, seed=0, learning_starts=50, buffer_size=300, policy_kwargs={"net_arch": [8]}, device="cpu")
    for steps in (200, 600):  # part-filled, then wrapped around
        model.learn(steps, reset_num_timesteps=False)
        save_replay_buffer(model, tmp_path / "buffer.npz")
        other = DQN(
            "MlpPolicy", env, seed=1, learning_starts=50, buffer_size=300, policy_kwargs={"net_arch": [8]}, device="cpu"
        )
        load_replay_buffer(other, tmp_path / "buffer.npz")
        a, b = model.replay_buffer, other.replay_buffer
        assert (a.pos, a.full) == (b.pos, b.full)
        for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
    with np.load(tmp_path / "buffer.npz", allow_pickle=False) as data:  # readable with pickle off
        assert "observations" in data.files
    small = DQN("MlpPolicy", env, buffer_size=100, policy_kwargs={"net_arch": [8]}, device="cpu")
    from sb3_wildfire.runs import RunFileError

    with pytest.raises(RunFileError, match=r"holds a buffer of 30 rows x 10 envs, the model's has 10 x 10"):
        load_replay_buffer(small, tmp_path / "buffer.npz")


def test_a_tampered_run_config_imports_nothing_outside_the_learning_libraries():
    from sb3_wildfire.runs import RunFileError, from_json

    assert from_json({"activation_fn": {"class": "torch.nn.modules.activation.ReLU"}})["activation_fn"].__name__ == "ReLU"
    with pytest.raises(RunFileError, match="may name classes of"):
        from_json({"activation_fn": {"class": "os.system"}})
    with pytest.raises(RunFileError, match="is not a class"):
        from_json({"activation_fn": {"class": "torch.nn.functional.relu"}})


# ------------------------------------------------------------ what a crafted file cannot do any more
def test_an_env_entry_in_the_data_is_refused_and_imports_nothing(tmp_path):
    """SB3 gives a ``data["env"]`` string to gym.make, which imports the module it names."""
    marker = tmp_path / "imported"
    (tmp_path / "evil_module.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    crafted = rewritten_model(tmp_path, "crafted", lambda data: data.update(env="evil_module:Anything-v0"))
    result = subprocess.run(
        [sys.executable, "-m", "sb3_wildfire.cli", "evaluate", str(crafted), "--episodes", "2"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 2 and "entries SB3 does not write for our algorithms: ['env']" in result.stderr
    assert not marker.exists()


class _Reduce:
    """Pickles as ``function(*arguments)``: how a crafted file calls an allowed name with its own arguments."""

    def __init__(self, function, *arguments):
        self.function, self.arguments = function, arguments

    def __reduce__(self):
        return self.function, self.arguments


def test_object_dtypes_are_refused():
    """An object dtype over raw bytes would read memory at addresses the file chooses."""
    with pytest.raises(UnsafePickleError, match="dtype"):
        safe_loads(pickle.dumps(_Reduce(np.dtype, "O")))
    from numpy._core.numeric import _frombuffer

    with pytest.raises(UnsafePickleError, match="dtype"):
        safe_loads(pickle.dumps(_Reduce(_frombuffer, b"A" * 8, np.dtype("O"), (1,), "C")))
    with pytest.raises(UnsafePickleError, match="do not match its shape"):
        safe_loads(pickle.dumps(_Reduce(_frombuffer, b"A" * 7, np.dtype("f8"), (1,), "C")))
    array = np.arange(6, dtype=np.float32).reshape(2, 3)
    assert np.array_equal(safe_loads(pickle.dumps(array)), array)  # plain arrays still load


def test_a_pickle_cannot_rewrite_an_allowed_class():
    # protocol 0 by hand: push the class, push the state (None, {"sample": 1}), BUILD
    payload = b"cstable_baselines3.common.buffers\nReplayBuffer\nN}S'sample'\nI1\ns\x86b."
    from stable_baselines3.common.buffers import ReplayBuffer

    sample = ReplayBuffer.sample
    with pytest.raises(UnsafePickleError, match="sets attributes of the class ReplayBuffer"):
        safe_loads(payload)
    assert ReplayBuffer.sample is sample


def test_a_dtype_with_a_state_of_its_own_is_refused():
    # numpy.dtype('f8', False, True), then a BUILD with another byte order than the one it has
    payload = b"cnumpy\ndtype\n(S'f8'\nI00\nI01\ntR(I3\nS'>'\nNNNI-1\nI-1\nI0\ntb."
    with pytest.raises(UnsafePickleError, match="a state of its own"):
        safe_loads(payload)


def test_arrays_of_the_older_protocols_load_and_ndarray_cannot_be_called():
    array = np.arange(6, dtype=np.int16).reshape(3, 2)
    for protocol in (2, 3, 4):
        assert np.array_equal(safe_loads(pickle.dumps(array, protocol=protocol)), array)
    with pytest.raises(UnsafePickleError, match=r"calls numpy\.ndarray directly"):
        safe_loads(pickle.dumps(_Reduce(np.ndarray, (1,), "O", b"A" * 8)))


# ------------------------------------------------------------------ issue 18: the second attack round
@pytest.mark.parametrize("protocol", [2, 3, 4, 5])
def test_an_array_referenced_twice_loads_whole_both_times(protocol):
    """Protocols 2 to 4 build an array, memoise it, then set its state: the memo must give the finished array."""
    array = np.arange(6, dtype=np.float32).reshape(2, 3)
    fortran = np.asfortranarray(np.arange(12, dtype=np.int64).reshape(3, 4))
    loaded = safe_loads(pickle.dumps({"a": array, "b": array, "pair": [array, fortran, fortran]}, protocol=protocol))
    for value in (loaded["a"], loaded["b"], loaded["pair"][0]):
        assert np.array_equal(value, array) and value.dtype == array.dtype
    assert np.array_equal(loaded["pair"][2], fortran) and loaded["pair"][2].flags.f_contiguous
    assert loaded["a"] is loaded["b"]


def test_an_int_given_as_an_array_buffer_is_refused():
    """``bytes(n)`` of an int allocates n bytes: a 78-byte pickle would take 1.9 GB."""
    from numpy._core.numeric import _frombuffer

    payload = pickle.dumps(_Reduce(_frombuffer, 1_900_000_000, np.dtype("u1"), (1_900_000_000,), "C"), protocol=2)
    assert len(payload) < 200
    with pytest.raises(UnsafePickleError, match="builds an array from a int, not from bytes"):
        safe_loads(payload)


def _nested_key_pickle(depth: int = 64) -> bytes:
    """``{t: 1}`` where ``t`` is ``depth`` tuples each holding the one before twice (by memo): 2**depth items."""
    return b"\x80\x02})q\x000" + b"h\x00h\x00\x86q\x000" * depth + b"h\x00K\x01s."


_NESTED_SCRIPT = """
import sys
from sb3_wildfire.common.safe_pickle import UnsafePickleError, safe_loads
try:
    safe_loads(bytes.fromhex(sys.argv[1]))
except UnsafePickleError as error:
    print(error)
"""


def test_a_deeply_nested_pickle_is_refused_quickly():
    """Hashing the key would visit 2**64 tuples: the loader hung at 100% CPU. Run apart, with a generous timeout."""
    payload = _nested_key_pickle()
    assert len(payload) < 600
    result = subprocess.run([sys.executable, "-c", _NESTED_SCRIPT, payload.hex()], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and "it nests objects more than 32 deep" in result.stdout, result.stderr
    with pytest.raises(UnsafePickleError, match="it holds more than 1000000 items"):
        safe_loads(_nested_key_pickle(20))  # 20 deep, 2**20 items
    with pytest.raises(UnsafePickleError, match="nests objects more than 32 deep"):
        safe_loads(b"\x80\x02N" + b"\x85" * 40 + b".")  # 40 tuples, one inside the other
    assert safe_loads(_nested_key_pickle(8)) == {functools.reduce(lambda t, _: (t, t), range(8), ()): 1}


def test_a_crafted_model_with_a_nested_pickle_is_one_line(tmp_path):
    nested = base64.b64encode(_nested_key_pickle()).decode()
    crafted = rewritten_model(tmp_path, "crafted", lambda data: data["policy_kwargs"].update({":serialized:": nested}))
    result = subprocess.run(
        [sys.executable, "-m", "sb3_wildfire.cli", "evaluate", str(crafted), "--episodes", "2"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "'policy_kwargs' entry cannot be loaded safely: it nests objects more than 32 deep" in result.stderr


def test_a_pickle_cannot_call_a_space_or_buffer_constructor():
    """``Box(0, 1, shape)`` with the file's shape would allocate what the file asks; SB3 pickles build them by NEWOBJ."""
    from gymnasium.spaces import Box

    with pytest.raises(UnsafePickleError, match="it calls Box with arguments of its own"):
        safe_loads(pickle.dumps(_Reduce(Box, 0.0, 1.0, (2, 2))))
    assert safe_loads(pickle.dumps(Box(0.0, 1.0, (2, 2)))) == Box(0.0, 1.0, (2, 2))


def _torch_bytes(value) -> bytes:
    import io

    import torch

    buffer = io.BytesIO()
    torch.save(value, buffer)
    return buffer.getvalue()


_PARAMETER_SCRIPT = """
import sys, torch
from sb3_wildfire.runs.model_files import ModelFileError, load_model
before = torch.nn.Parameter.__dict__.get("data")
try:
    load_model(sys.argv[1])
except ModelFileError as error:
    print("refused:", error)
print("untouched" if torch.nn.Parameter.__dict__.get("data") is before else "REWRITTEN")
"""


def test_a_weight_file_key_cannot_rewrite_a_class(tmp_path):
    """SB3 sets ``model.<key>.data`` for each key of pytorch_variables.pth: this one would be ``nn.Parameter.data``."""
    import torch

    crafted = rewritten_model(
        tmp_path,
        "variables",
        entries={"pytorch_variables.pth": _torch_bytes({"policy.q_net.q_net.0.weight.__class__": torch.zeros(1)})},
    )
    result = subprocess.run(
        [sys.executable, "-c", _PARAMETER_SCRIPT, str(crafted)], capture_output=True, text=True, timeout=120
    )
    assert "untouched" in result.stdout and "REWRITTEN" not in result.stdout, result.stdout + result.stderr
    assert "its pytorch_variables.pth holds ['policy.q_net.q_net.0.weight.__class__']" in result.stdout


@pytest.mark.parametrize(
    ("entries", "message"),
    [
        ({"policy.pth": _torch_bytes({"q_net.__class__": 1})}, "its policy.pth is not a state dict"),
        ({"policy.optimizer.pth": _torch_bytes({"state": [], "x": 1})}, "its policy.optimizer.pth is not an optimizer"),
        ({"policy.q_net.pth": b"anything"}, "it holds the entry 'policy.q_net.pth', which SB3 does not write"),
    ],
)
def test_weight_files_sb3_does_not_write_are_refused(tmp_path, entries, message):
    with pytest.raises(ModelFileError, match=re.escape(message)):
        load_model(rewritten_model(tmp_path, "weights", entries=entries))


def _serialized(value) -> dict:
    return {":type:": "<class 'object'>", ":serialized:": base64.b64encode(pickle.dumps(value)).decode()}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(n_envs=0), "its data field `n_envs` must be >= 1, got 0"),
        (lambda d: d.update(n_envs="two"), "its data field `n_envs` must be an int, got 'two'"),
        (lambda d: d.update(learning_rate="fast"), "its data field `learning_rate` must be a float"),
        (lambda d: d.update(gamma=float("nan")), "its data field `gamma` must be a finite float, got nan"),
        (lambda d: d.update(observation_space=5), "its data field `observation_space` must be a pickled entry"),
        (lambda d: d["policy_kwargs"].update({":serialized:": 7}), "`policy_kwargs` is a pickled entry whose bytes"),
        (lambda d: d.update(use_sde="no"), "its data field `use_sde` must be a bool"),
        (  # a torch device no torch has
            lambda d: d.update(policy_kwargs=_serialized({"net_arch": [8], "device": _Reduce(torch_device(), "bogus")})),
            "its 'policy_kwargs' entry is damaged: RuntimeError",
        ),
        (  # an observation space whose shape overflows
            lambda d: d.update(observation_space=_serialized(_box_of_shape((2**40, 2**40)))),
            "its data field `observation_space` has the shape (1099511627776, 1099511627776)",
        ),
        (lambda d: d.update(wildfire={"algo": "dqn", "version": "0.2.0", "env_kwargs": {"grid_size": -3}}), "`grid_size`"),
        (lambda d: d.update(wildfire=[1]), "its 'wildfire' record must be a JSON object"),
    ],
)
def test_a_damaged_or_foreign_model_is_one_error_naming_the_field(tmp_path, change, message):
    path = rewritten_model(tmp_path, "foreign", change)
    with pytest.raises(ModelFileError, match=re.escape(message)) as error:
        load_model(path)
    assert str(path) in str(error.value) and "\n" not in str(error.value)


def torch_device():
    import torch

    return torch.device


def _box_of_shape(shape):
    from gymnasium.spaces import Box

    box = Box(0.0, 1.0, (2,))
    box._shape = shape
    return box


def test_a_model_of_a_newer_version_is_one_line_naming_the_keyword(tmp_path):
    record = {"algo": "dqn", "version": "9.0.0", "env_kwargs": {"grid_size": 32, "wind_gusts": True}}
    path = rewritten_model(tmp_path, "newer", lambda d: d.update(wildfire=record))
    result = subprocess.run(
        [sys.executable, "-m", "sb3_wildfire.cli", "evaluate", str(path), "--episodes", "2"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "was written by a newer or other version (sb3-wildfire '9.0.0'" in result.stderr
    assert "its env keywords ['wind_gusts'] are unknown to this version" in result.stderr


def test_a_zip_bomb_is_refused_by_its_declared_sizes_before_inflating(tmp_path, monkeypatch):
    bomb = rewritten_model(tmp_path, "bomb", entries={"policy.pth": bytes(40 << 20)}, compression=zipfile.ZIP_DEFLATED)
    assert bomb.stat().st_size < 2 << 20  # 40 MiB of weights in the 1 MiB of the optimizer state
    inflated = []
    real_read = zipfile.ZipFile.read
    monkeypatch.setattr(
        zipfile.ZipFile, "read", lambda self, name, pwd=None: inflated.append(name) or real_read(self, name, pwd)
    )
    with pytest.raises(
        ModelFileError, match=r"its entry 'policy.pth' would inflate \d+ bytes to 41943040 \(more than 50 times"
    ):
        load_model(bomb)
    assert "policy.pth" not in inflated
    monkeypatch.undo()
    big = rewritten_model(tmp_path, "big", entries={"_stable_baselines3_version": b"2" * 2000})
    with pytest.raises(
        ModelFileError, match=r"its entry '_stable_baselines3_version' declares 2000 bytes, more than the 1024"
    ):
        load_model(big)


@pytest.mark.parametrize("axes", [(2, 0, 1), (1, 0, 2), (0, 2, 1)])
def test_an_array_in_another_memory_order_loads_as_numpy_pickled_it(axes):
    """Protocol 5 pickles a transposed array as its bytes in memory order, ``"K"`` and its axis order."""
    array = np.arange(24, dtype=np.float32).reshape(2, 3, 4).transpose(axes)
    loaded = safe_loads(pickle.dumps(array, protocol=5))
    assert np.array_equal(loaded, array) and loaded.dtype == array.dtype
    assert np.array_equal(pickle.loads(pickle.dumps(array, protocol=5)), loaded)


def test_an_array_of_a_bad_axis_order_is_refused():
    array = np.arange(24, dtype=np.float32).reshape(2, 3, 4).transpose(2, 0, 1)
    payload = pickle.dumps(array, protocol=5)
    axes = b"K\x02K\x00K\x01\x87"  # the tuple (2, 0, 1), as pickle writes three small ints
    assert payload.count(axes) == 1
    bad = payload.replace(axes, b"K\x02K\x02K\x01\x87")  # (2, 2, 1): no permutation
    with pytest.raises(UnsafePickleError, match="axis order"):
        safe_loads(bad)
