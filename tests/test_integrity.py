"""Training integrity: exact resumes, atomic files, locked run folders, nothing misleading left behind.

Each test reproduces a defect of version 0.1 (it fails there) and checks the fix.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback

from sb3_wildfire.common.files import FolderInUseError
from sb3_wildfire.runs import latest_checkpoint, load_evaluations
from sb3_wildfire.runs.train import resume, train

TINY_ENV = {"grid_size": 8, "max_cycles": 60}
SMALL_NET = {"learning_starts": 20, "buffer_size": 100_000, "policy_kwargs": {"net_arch": [16]}}
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def tiny_run(tmp_path: Path, **kwargs):
    settings = {
        "n_envs": 1,  # 5 drone slots per vector step
        "total_timesteps": 500,
        "seed": 0,
        "env_kwargs": TINY_ENV,
        "hyperparams": SMALL_NET,
        "output": tmp_path,
        "checkpoint_freq": 100,
        "eval_freq": 0,
        "verbose": 0,
        **kwargs,
    }
    return train(**settings)


def _buffer_rows(path: Path) -> int:
    with np.load(path, allow_pickle=False) as data:
        return int(json.loads(str(data["meta"]))["pos"])


class _Record(BaseCallback):
    """Record the exploration rate at the first two steps (the second after DQN updated it), then stop."""

    def __init__(self) -> None:
        super().__init__()
        self.rates: list[float] = []

    def _on_step(self) -> bool:
        self.rates.append(float(self.model.exploration_rate))
        return len(self.rates) < 2


def test_extending_a_finished_run_keeps_its_final_epsilon(tmp_path):
    _, run = tiny_run(tmp_path, hyperparams={**SMALL_NET, "exploration_fraction": 0.5}, total_timesteps=1_000)
    record = _Record()
    model, _ = resume(run, total_timesteps=10_000, callbacks=[record], verbose=0)
    assert record.rates[-1] == pytest.approx(model.exploration_final_eps)  # 0.1 went back to about 0.9
    assert model.exploration_schedule(1 - 1_000 / 10_000) == pytest.approx(model.exploration_final_eps)
    config = json.loads((run / "config.json").read_text())
    assert config["total_timesteps"] == 10_000
    assert config["resumes"] == [{"from_timesteps": 1_000, "total_timesteps": 10_000, "previous_total": 1_000}]


def test_a_checkpoint_holds_exactly_the_transitions_of_its_step_count(tmp_path):
    _, run = tiny_run(tmp_path, total_timesteps=330, checkpoint_freq=100, keep_checkpoints=10)
    checkpoints = run / "checkpoints"
    steps = sorted(int(p.name.split("_")[1]) for p in checkpoints.glob("model_*_steps.zip"))
    assert steps == [100, 200, 300, 330]
    buffers = sorted(p.name for p in checkpoints.glob("replay_buffer_*_steps.npz"))  # the two newest are kept
    assert buffers == ["replay_buffer_300_steps.npz", "replay_buffer_330_steps.npz"]
    assert _buffer_rows(checkpoints / buffers[0]) == 300 // 5  # a periodic checkpoint, taken mid-run
    assert _buffer_rows(checkpoints / buffers[1]) == 330 // 5
    # resumed from a periodic checkpoint: the buffer and the step count agree as well
    _, run2 = tiny_run(tmp_path / "second", total_timesteps=300, checkpoint_freq=100)
    assert _buffer_rows(run2 / "checkpoints" / "replay_buffer_300_steps.npz") == 300 // 5


def test_old_checkpoints_are_pruned_to_the_count_kept(tmp_path):
    _, run = tiny_run(tmp_path, total_timesteps=600, checkpoint_freq=100, keep_checkpoints=2)
    names = sorted(p.name for p in (run / "checkpoints").iterdir())
    assert names == [
        "model_500_steps.json",
        "model_500_steps.zip",
        "model_600_steps.json",
        "model_600_steps.zip",
        "replay_buffer_500_steps.npz",
        "replay_buffer_600_steps.npz",
        "state_500_steps.npz",
        "state_600_steps.npz",
    ]


def test_a_damaged_latest_checkpoint_falls_back_to_the_previous_one(tmp_path):
    _, run = tiny_run(tmp_path, total_timesteps=300, checkpoint_freq=100)
    newest = run / "checkpoints" / "model_300_steps.zip"
    data = bytearray(newest.read_bytes())
    data[len(data) // 2 : len(data) // 2 + 64] = b"\0" * 64  # damage inside an entry: the CRC check fails
    newest.write_bytes(bytes(data))
    with pytest.warns(UserWarning, match=r"model_300_steps.zip' is damaged \(kept as model_300_steps.zip.damaged-1\)"):
        checkpoint = latest_checkpoint(run)
    assert checkpoint.timesteps == 200 and (run / "checkpoints" / "model_300_steps.zip.damaged-1").exists()
    assert checkpoint.buffer_file is not None and _buffer_rows(checkpoint.buffer_file) == 200 // 5  # an exact fallback
    model, _ = resume(run, total_timesteps=400, verbose=0)
    assert model.num_timesteps == 400


def test_a_damaged_evaluation_history_is_set_aside_and_the_run_resumes(tmp_path):
    _, run = tiny_run(tmp_path, total_timesteps=200, checkpoint_freq=100, eval_freq=100, eval_episodes=2)
    history = run / "eval" / "evaluations.npz"
    history.write_bytes(history.read_bytes()[:40])  # truncated, as a kill during a non-atomic write left it
    with pytest.warns(UserWarning, match="evaluations.npz' is damaged"):
        resume(run, total_timesteps=300, verbose=0)
    assert (run / "eval" / "evaluations.npz.damaged-1").read_bytes() and len(load_evaluations(history)) == 1


def test_evaluations_and_models_are_written_atomically(tmp_path, monkeypatch):
    """A writer killed mid-file leaves the previous complete file, never half of one."""
    import sb3_wildfire.common.files as files

    _, run = tiny_run(tmp_path, total_timesteps=200, checkpoint_freq=100, eval_freq=100, eval_episodes=2)
    before = (run / "eval" / "evaluations.npz").read_bytes()
    real_replace = os.replace

    def crash(src, dst):
        if str(dst).endswith("evaluations.npz"):
            raise KeyboardInterrupt  # the process dies between writing and renaming
        return real_replace(src, dst)

    monkeypatch.setattr(files.os, "replace", crash)
    with pytest.raises(KeyboardInterrupt):
        resume(run, total_timesteps=300, verbose=0)
    assert (run / "eval" / "evaluations.npz").read_bytes() == before
    assert not list((run / "eval").glob(".*tmp*"))  # the temporary file went with the failure


def test_a_run_folder_in_use_is_not_resumed_twice(tmp_path):
    _, run = tiny_run(tmp_path, total_timesteps=100)
    from sb3_wildfire.common.files import held_lock

    before = (run / "config.json").read_bytes()
    with held_lock(run / ".lock", "the run"), pytest.raises(FolderInUseError, match="is in use by"):
        resume(run, total_timesteps=200, verbose=0)
    assert (run / "config.json").read_bytes() == before
    (run / ".lock").write_text(f"{os.uname().nodename}:{os.getppid()}")  # what a killed holder leaves: no lock
    model, _ = resume(run, total_timesteps=200, verbose=0)
    assert model.num_timesteps == 200 and (run / ".lock").read_text() == ""


def test_a_failed_resume_leaves_the_config_as_it_was(tmp_path):
    _, run = tiny_run(tmp_path, total_timesteps=100)
    buffer = max((run / "checkpoints").glob("replay_buffer_*.npz"), key=lambda p: int(p.name.split("_")[2]))
    buffer.write_bytes(b"garbage")
    before = (run / "config.json").read_bytes()
    from sb3_wildfire.runs import RunFileError

    with pytest.raises(RunFileError, match="is damaged"):
        resume(run, total_timesteps=5_000, verbose=0)
    assert (run / "config.json").read_bytes() == before


def test_a_run_that_cannot_start_leaves_no_folder(tmp_path):
    with pytest.raises((ValueError, TypeError)):
        tiny_run(tmp_path, hyperparams={**SMALL_NET, "policy_kwargs": {"net_arch": "wide"}})
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match=r"`hyperparams\['batch_size'\]` must be >= 1"):  # checked before anything
        tiny_run(tmp_path, hyperparams={**SMALL_NET, "batch_size": -5})
    assert list(tmp_path.iterdir()) == []


class _Fail(BaseCallback):
    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = at

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.at:
            raise RuntimeError("the machine fell over")
        return True


def test_a_run_that_fails_while_training_keeps_what_it_wrote(tmp_path):
    with pytest.raises(RuntimeError, match="fell over"):  # the error itself, not relabelled
        tiny_run(tmp_path, total_timesteps=1_000, checkpoint_freq=0, eval_freq=100, eval_episodes=2, callbacks=[_Fail(300)])
    (run,) = tmp_path.iterdir()
    assert (run / "config.json").is_file() and (run / "eval" / "best_model.zip").is_file()


def test_a_checkpoint_holds_the_gradient_steps_of_its_step_count(tmp_path):
    """Taken after the rollout's training: a resume never skips the gradient steps of the rollout before it."""
    from sb3_wildfire.runs.model_files import load_model

    hyperparams = {**SMALL_NET, "learning_starts": 20, "train_freq": 1, "gradient_steps": 1}
    _, run = tiny_run(tmp_path, total_timesteps=150, checkpoint_freq=100, hyperparams=hyperparams)
    model = load_model(run / "checkpoints" / "model_100_steps.zip")
    # SB3 trains after each rollout (5 slot-steps) once past learning_starts: after 25, 30, ..., 100
    assert model.num_timesteps == 100 and model._n_updates == (100 - 25) // 5 + 1


def test_a_resume_that_died_before_its_checkpoint_does_not_inflate_epsilon(tmp_path):
    _, run = tiny_run(tmp_path, hyperparams={**SMALL_NET, "exploration_fraction": 0.5}, total_timesteps=1_000)
    with pytest.raises(RuntimeError, match="fell over"):
        resume(run, total_timesteps=10_000, callbacks=[_Fail(1_010)], verbose=0)  # no checkpoint written
    assert json.loads((run / "config.json").read_text())["total_timesteps"] == 10_000
    record = _Record()
    model, _ = resume(run, callbacks=[record], verbose=0)
    assert record.rates[-1] == pytest.approx(model.exploration_final_eps)


def test_a_run_folder_with_a_symlinked_subfolder_is_refused(tmp_path):
    from sb3_wildfire.runs import RunFileError

    _, run = tiny_run(tmp_path, total_timesteps=100)
    elsewhere = tmp_path / "elsewhere"
    (run / "checkpoints").rename(elsewhere)
    (run / "checkpoints").symlink_to(elsewhere)
    (elsewhere / ".keep.tmp.zip").write_text("not ours to delete")
    with pytest.raises(RunFileError, match="is a symbolic link"):
        resume(run, total_timesteps=200, verbose=0)
    assert (elsewhere / ".keep.tmp.zip").exists()


def _cli(*args: str, cwd: Path) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}
    return subprocess.Popen(
        [sys.executable, "-m", "sb3_wildfire.cli", *args], cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )


def test_sigkill_during_training_and_checkpoints_then_resume_is_exact(tmp_path):
    """Kill the run with SIGKILL at random moments (some inside checkpoint writes), then resume it.

    It ends at the exact step count with exactly one transition per slot-step in its buffer.
    """
    hyperparams = json.dumps({**SMALL_NET, "train_freq": 1, "gradient_steps": 1})
    args = ["--n-envs", "1", "--grid-size", "8", "--max-cycles", "60", "--checkpoint-freq", "50", "--eval-freq", "0"]
    args += ["--hyperparams", hyperparams, "--timesteps", "3000", "--output", str(tmp_path), "--run-name", "run", "--quiet"]
    first = _cli("train", *args, cwd=tmp_path)
    run = tmp_path / "run"
    rng = np.random.default_rng(0)
    process = first
    for _ in range(6):
        deadline = time.time() + 60
        while not list((run / "checkpoints").glob("model_*_steps.zip")) and time.time() < deadline:
            time.sleep(0.05)
        time.sleep(float(rng.uniform(0.2, 1.2)))
        if process.poll() is None:
            process.send_signal(signal.SIGKILL)
        process.wait()
        process = _cli("train", "--resume", str(run), "--quiet", cwd=tmp_path)
    assert process.wait(timeout=300) == 0, process.stderr.read().decode() if process.stderr else ""
    checkpoint = latest_checkpoint(run)
    assert checkpoint.timesteps == 3000 and (run / "final_model.zip").is_file()
    assert _buffer_rows(checkpoint.buffer_file) == 3000 // 5
    assert json.loads((run / "config.json").read_text())["total_timesteps"] == 3000
    assert not list((run / "checkpoints").glob(".*tmp*")) and (run / ".lock").read_text() == ""


def _mount_tmpfs(path: Path, size: str) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    try:
        result = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True, timeout=30
        )
    except (OSError, subprocess.SubprocessError):
        return False
    return result.returncode == 0


def test_a_full_disk_is_one_line_and_leaves_no_half_file(tmp_path):
    disk = tmp_path / "disk"
    if not _mount_tmpfs(disk, "600k"):
        pytest.skip("this machine does not let the tests mount a small tmpfs (needs root and mount permission)")
    try:
        hyperparams = json.dumps({**SMALL_NET, "policy_kwargs": {"net_arch": [256, 256]}})
        args = ["--n-envs", "1", "--grid-size", "8", "--max-cycles", "60", "--checkpoint-freq", "100", "--eval-freq", "0"]
        process = _cli("train", *args, "--hyperparams", hyperparams, "--timesteps", "400", "--output", str(disk), cwd=tmp_path)
        _, stderr = process.communicate(timeout=300)
        text = stderr.decode()
        assert process.returncode == 2 and "Traceback" not in text and "No space left on device" in text, text
        assert not [p for p in disk.rglob("*") if ".tmp" in p.name]  # no half-written file is left
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True, timeout=30)


def test_an_unwritable_output_folder_is_one_line(tmp_path):
    """As an unprivileged user: root runs the command without the capabilities that bypass permission bits."""
    import shutil

    folder = tmp_path / "locked"
    folder.mkdir()
    folder.chmod(0o555)  # readable, not writable
    command = [sys.executable, "-m", "sb3_wildfire.cli", "train", "--output", str(folder / "runs"), "--timesteps", "10"]
    if os.geteuid() == 0:
        setpriv = shutil.which("setpriv")
        if setpriv is None:
            pytest.skip("running as root without util-linux's setpriv: cannot drop the capability to bypass permissions")
        drop = "-dac_override,-dac_read_search"
        command = [setpriv, f"--bounding-set={drop}", f"--inh-caps={drop}", "--", *command]
    try:
        result = subprocess.run(
            command, capture_output=True, text=True, timeout=300, env={**os.environ, "PYTHONWARNINGS": "ignore"}
        )
    finally:
        folder.chmod(0o755)
    if "Operation not permitted" in result.stderr and "setpriv" in result.stderr:
        pytest.skip(f"this machine does not let the tests drop capabilities: {result.stderr.strip()}")
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert "Permission denied" in result.stderr and str(folder / "runs") in result.stderr
    assert not (folder / "runs").exists()


def test_a_read_only_output_folder_is_one_line(tmp_path):
    """The same for root, whom permission bits do not stop: a read-only mount."""
    folder = tmp_path / "ro"
    if not _mount_tmpfs(folder, "1m"):
        pytest.skip("this machine does not let the tests mount a tmpfs (needs root and mount permission)")
    try:
        subprocess.run(["mount", "-o", "remount,ro", str(folder)], check=True, capture_output=True, timeout=30)
        process = _cli("train", "--output", str(folder / "runs"), "--timesteps", "10", cwd=tmp_path)
        _, stderr = process.communicate(timeout=300)
        text = stderr.decode()
        assert process.returncode == 2 and "Traceback" not in text, text
        assert "Read-only file system" in text and str(folder / "runs") in text
    finally:
        subprocess.run(["umount", str(folder)], capture_output=True, timeout=30)


def test_two_concurrent_resumes_of_one_run_do_not_both_run(tmp_path):
    _, run = tiny_run(tmp_path, total_timesteps=100)
    first = _cli("train", "--resume", str(run), "--timesteps", "200000", "--quiet", cwd=tmp_path)
    try:
        deadline = time.time() + 60
        while not ((run / ".lock").exists() and (run / ".lock").read_text()) and time.time() < deadline:
            time.sleep(0.05)
        with pytest.raises(FolderInUseError, match=f"is in use by .*:{first.pid}"):
            resume(run, total_timesteps=300, verbose=0)
        second = _cli("train", "--resume", str(run), "--timesteps", "300", cwd=tmp_path)
        _, stderr = second.communicate(timeout=120)
        assert second.returncode == 2 and "is in use by" in stderr.decode() and "Traceback" not in stderr.decode()
    finally:
        first.send_signal(signal.SIGTERM)  # stops it; a lock it could not remove is stale and taken over
        first.wait(timeout=120)
    resume(run, total_timesteps=model_steps(run) + 5, verbose=0)  # the lock died with its process
    assert (run / ".lock").read_text() == ""


def model_steps(run: Path) -> int:
    return latest_checkpoint(run).timesteps


def test_a_crash_while_a_checkpoint_is_written_leaves_the_previous_checkpoint(tmp_path, monkeypatch):
    import sb3_wildfire.common.files as files

    _, run = tiny_run(tmp_path, total_timesteps=200, checkpoint_freq=100)
    real_replace = os.replace

    def crash(src, dst):
        if Path(dst).name == "model_300_steps.zip":
            raise KeyboardInterrupt  # killed between writing the zip and renaming it
        return real_replace(src, dst)

    monkeypatch.setattr(files.os, "replace", crash)
    with pytest.raises(KeyboardInterrupt):
        resume(run, total_timesteps=400, verbose=0)
    monkeypatch.setattr(files.os, "replace", real_replace)
    assert latest_checkpoint(run).timesteps == 200
    model, _ = resume(run, total_timesteps=400, verbose=0)
    assert model.num_timesteps == 400


def _rewrite_npz(path: Path, change) -> None:
    with np.load(path, allow_pickle=False) as data:
        arrays = {key: data[key] for key in data.files}
    change(arrays)
    np.savez(path, **arrays)


def _set(key: str, index: tuple, value: float):
    def change(arrays: dict) -> None:
        arrays[key] = arrays[key].astype(np.float64) if np.isnan(value) else arrays[key].copy()
        arrays[key][index] = value

    return change


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        (_set("actions", (0, 0, 0), 9), "its actions hold values outside the actions 0 to 7"),
        (_set("observations", (3, 0, 2), np.nan), "its observations hold values that are not finite"),
        (_set("rewards", (1, 0), np.nan), "its rewards hold values that are not finite"),
        (lambda arrays: arrays.update(dones=arrays["dones"][:-1]), "its dones have (59, 5) rows x envs, its meta says 60 x 5"),
    ],
)
def test_a_damaged_replay_buffer_is_set_aside_and_the_resume_falls_back(tmp_path, change, problem):
    """Out-of-range actions crashed training mid-run; NaN observations trained NaN weights silently."""
    from sb3_wildfire.runs import RunFileError, load_replay_buffer
    from sb3_wildfire.runs.model_files import load_model

    _, run = tiny_run(tmp_path, total_timesteps=300, checkpoint_freq=100)
    checkpoints = run / "checkpoints"
    buffer = checkpoints / "replay_buffer_300_steps.npz"
    _rewrite_npz(buffer, change)
    model = load_model(checkpoints / "model_300_steps.zip")
    with pytest.raises(RunFileError, match=re.escape(problem)):
        load_replay_buffer(model, buffer)
    with pytest.warns(UserWarning, match=re.escape(problem)):
        checkpoint = latest_checkpoint(run)
    assert checkpoint.timesteps == 200 and _buffer_rows(checkpoint.buffer_file) == 200 // 5
    assert (checkpoints / "replay_buffer_300_steps.npz.damaged-1").exists()
    assert (checkpoints / "model_300_steps.zip.damaged-1").exists() and not buffer.exists()


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        (_set("score_mean", (0,), np.nan), "its `score_mean` hold values that are not finite"),
        (lambda arrays: arrays.update(results=arrays["results"][:0]), "its `results` has the shape (0, 2)"),
    ],
)
def test_a_damaged_evaluation_history_is_set_aside(tmp_path, change, problem):
    """A NaN score would keep best_model.zip frozen: the history is set aside, and a new one starts."""
    _, run = tiny_run(tmp_path, total_timesteps=200, checkpoint_freq=100, eval_freq=100, eval_episodes=2)
    history = run / "eval" / "evaluations.npz"
    _rewrite_npz(history, change)
    with pytest.raises(ValueError, match=re.escape(problem)):
        load_evaluations(history)
    with pytest.warns(UserWarning, match=re.escape(problem)):
        resume(run, total_timesteps=300, verbose=0)
    assert (run / "eval" / "evaluations.npz.damaged-1").exists() and len(load_evaluations(history)) == 1
