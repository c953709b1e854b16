"""How run folders and sweeps write and open files: no-follow locks, exclusive temporaries, regular files only.

Each test reproduces a defect of issue 18 (it fails before the fix) and checks the fix.
"""

from __future__ import annotations

import dataclasses
import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from sb3_wildfire.cli import main
from sb3_wildfire.common.files import UnsafeFileError, held_lock, write_json
from sb3_wildfire.runs import RunFileError
from sb3_wildfire.runs.train import resume, train

TINY_ENV = {"grid_size": 8, "max_cycles": 40}
SMALL_NET = {"learning_starts": 20, "buffer_size": 1_000, "policy_kwargs": {"net_arch": [8]}}
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def tiny_run(output: Path, **kwargs):
    settings = {
        "n_envs": 1,
        "total_timesteps": 200,
        "seed": 0,
        "env_kwargs": TINY_ENV,
        "hyperparams": SMALL_NET,
        "output": output,
        "run_name": "run",
        "checkpoint_freq": 100,
        "eval_freq": 0,
        "verbose": 0,
        **kwargs,
    }
    return train(**settings)


def _victim(tmp_path: Path) -> Path:
    victim = tmp_path / "elsewhere" / "precious.txt"
    victim.parent.mkdir(exist_ok=True)
    victim.write_text("not the run's to touch")
    return victim


# ------------------------------------------------------------------------------------- locks
def test_a_symlinked_run_lock_is_refused_and_what_it_points_to_is_untouched(tmp_path, capsys):
    _, run = tiny_run(tmp_path / "runs")
    victim = _victim(tmp_path)
    (run / ".lock").unlink()
    (run / ".lock").symlink_to(victim)
    with pytest.raises(UnsafeFileError, match=r"\.lock' is a symbolic link"):
        resume(run, total_timesteps=300, verbose=0)
    assert victim.read_text() == "not the run's to touch"  # neither truncated nor written
    assert main(["train", "--resume", str(run), "--timesteps", "300", "--quiet"]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and "is a symbolic link" in error and "Traceback" not in error
    assert victim.read_text() == "not the run's to touch"


def test_a_dangling_symlinked_lock_creates_nothing(tmp_path):
    target = tmp_path / "elsewhere" / "created.txt"
    target.parent.mkdir()
    lock = tmp_path / ".lock"
    lock.symlink_to(target)
    with pytest.raises(UnsafeFileError, match="symbolic link"), held_lock(lock, "the folder"):
        pass
    assert not target.exists() and lock.is_symlink()


def test_a_lock_that_is_a_hard_link_or_a_fifo_is_refused(tmp_path):
    victim = _victim(tmp_path)
    (tmp_path / "hard.lock").hardlink_to(victim)
    with pytest.raises(UnsafeFileError, match="hard link"), held_lock(tmp_path / "hard.lock", "the folder"):
        pass
    assert victim.read_text() == "not the run's to touch"
    os.mkfifo(tmp_path / "fifo.lock")
    with pytest.raises(UnsafeFileError, match="not a plain file"), held_lock(tmp_path / "fifo.lock", "the folder"):
        pass


def test_a_symlinked_job_lock_of_a_sweep_is_refused(tmp_path):
    from sb3_wildfire.experiments import jobs_for, run_job

    job = next(job for job in jobs_for("algorithms", seeds=[0]) if job.algo == "baseline")
    job = dataclasses.replace(job, final_episodes=2, env_kwargs=TINY_ENV)
    folder = tmp_path / job.experiment
    folder.mkdir()
    target = tmp_path / "elsewhere" / "created.txt"
    target.parent.mkdir()
    (folder / f"{job.name}.lock").symlink_to(target)
    with pytest.raises(UnsafeFileError, match="symbolic link"):
        run_job(job, tmp_path)
    assert not target.exists() and not (folder / f"{job.name}.json").exists()


# ------------------------------------------------------------------------------- temporaries
def test_a_temporary_is_never_written_through_a_link_planted_under_a_guessable_name(tmp_path):
    victim = _victim(tmp_path)
    path = tmp_path / "config.json"
    for guess in (f".config.{os.getpid()}.tmp.json", ".config.tmp.json"):  # the names of version 0.2
        (tmp_path / guess).symlink_to(victim)
    write_json(path, {"a": 1})
    assert victim.read_text() == "not the run's to touch"
    assert json.loads(path.read_text()) == {"a": 1} and not path.is_symlink()
    mask = os.umask(0o022)
    os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask  # the permissions of any new file, not mkstemp's 0600


def _plant_temporaries(folder: Path, outside: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    planted = [folder / ".config.4242.tmp.json", folder / ".evaluations.ab_c9xyz.tmp.npz"]
    for file in planted:
        file.write_text("half a file")
    link = folder / ".best_model.k7x0q2ab.tmp.zip"
    link.symlink_to(outside)  # removed as a link; what it points to stays
    return [*planted, link]


def test_temporaries_left_by_a_kill_anywhere_in_a_run_folder_are_cleaned_on_resume(tmp_path):
    _, run = tiny_run(tmp_path / "runs")
    victim = _victim(tmp_path)
    planted = [file for folder in ("", "checkpoints", "eval") for file in _plant_temporaries(run / folder, victim)]
    model, _ = resume(run, total_timesteps=300, verbose=0)
    assert model.num_timesteps == 300
    assert [file for file in planted if os.path.lexists(file)] == []
    assert victim.read_text() == "not the run's to touch"
    assert (run / ".lock").is_file() and not (run / ".lock").is_symlink()


def test_a_sweep_job_cleans_its_own_temporaries_and_no_other_jobs(tmp_path):
    from sb3_wildfire.experiments import jobs_for, run_job

    job = next(job for job in jobs_for("algorithms", seeds=[0]) if job.algo == "baseline")
    job = dataclasses.replace(job, final_episodes=2, env_kwargs=TINY_ENV)
    folder = tmp_path / job.experiment
    folder.mkdir()
    ours = folder / f".{job.name}.q1w2e3r4.tmp.json"
    ours.write_text("half a result")
    theirs = folder / f".{job.name}1.q1w2e3r4.tmp.json"  # another job's, whose worker may be writing it now
    theirs.write_text("half of another result")
    killed_run = folder / "runs" / job.name / "dqn_1"
    planted = _plant_temporaries(killed_run / "eval", _victim(tmp_path))
    assert run_job(job, tmp_path)["episodes"] == 2
    assert not ours.exists() and theirs.exists()
    assert [file for file in planted if os.path.lexists(file)] == []


# ------------------------------------------------------------------------------- tb/ folder
@pytest.mark.parametrize("where", ["tb", "tb/dqn_1"])
def test_a_symlinked_tensorboard_folder_is_refused_not_written_through(tmp_path, where):
    _, run = tiny_run(tmp_path / "runs")
    elsewhere = tmp_path / "elsewhere"
    (run / where).rename(elsewhere)
    (run / where).symlink_to(elsewhere)
    before = sorted((path.relative_to(elsewhere), path.stat().st_size) for path in elsewhere.rglob("*"))
    with pytest.raises(RunFileError, match=f"'{run / where}' is a symbolic link"):
        resume(run, total_timesteps=300, verbose=0)
    assert sorted((path.relative_to(elsewhere), path.stat().st_size) for path in elsewhere.rglob("*")) == before


# ------------------------------------------------------------------------ regular files only
def _run_python(code: str, *args: str) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter; a read that blocks on a FIFO fails the test at the timeout."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}
    try:
        return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=120, env=env)
    except subprocess.TimeoutExpired:
        pytest.fail("the process blocked opening a FIFO named like a run file")


_RESUME = (
    "import sys; from sb3_wildfire.runs.train import resume; "
    "print(resume(sys.argv[1], total_timesteps=300, verbose=0)[0].num_timesteps)"
)


@pytest.mark.parametrize(
    ("fifo", "set_aside"),
    [
        ("checkpoints/model_900_steps.zip", True),  # the newest checkpoint, by its name
        ("checkpoints/replay_buffer_200_steps.npz", True),  # the buffer of the newest real one
        ("checkpoints/model_200_steps.json", False),  # its fire count: read as 0
    ],
)
def test_a_fifo_named_like_a_checkpoint_is_never_opened_and_the_resume_goes_on(tmp_path, fifo, set_aside):
    _, run = tiny_run(tmp_path / "runs")
    (run / fifo).unlink(missing_ok=True)
    os.mkfifo(run / fifo)
    result = _run_python(_RESUME, str(run))
    assert result.returncode == 0 and result.stdout.split() == ["300"], result.stderr
    aside = run / f"{fifo}.damaged-1"
    assert stat.S_ISFIFO(os.lstat(aside if set_aside else run / fifo).st_mode)  # kept, not deleted
    assert (run / ".lock").read_text() == ""  # the lock was released


def test_a_fifo_named_like_an_evaluation_history_or_a_result_is_refused_not_waited_on(tmp_path):
    os.mkfifo(tmp_path / "evaluations.npz")
    code = "import sys; from sb3_wildfire.runs import load_evaluations; load_evaluations(sys.argv[1])"
    result = _run_python(code, str(tmp_path / "evaluations.npz"))
    assert result.returncode == 1 and "UnsafeFileError" in result.stderr and "is not a regular file" in result.stderr
    from sb3_wildfire.experiments import jobs_for

    job = next(job for job in jobs_for("algorithms", seeds=[0]) if job.algo == "baseline")
    (tmp_path / job.experiment).mkdir()
    os.mkfifo(tmp_path / job.experiment / f"{job.name}.json")
    code = (
        "import sys; from sb3_wildfire.experiments import jobs_for, run_job; "
        "job = next(j for j in jobs_for('algorithms', seeds=[0]) if j.algo == 'baseline'); run_job(job, sys.argv[1])"
    )
    result = _run_python(code, str(tmp_path))
    assert result.returncode == 1 and "is not a regular file" in result.stderr


def test_a_fifo_evaluation_history_of_a_run_is_set_aside_with_a_warning(tmp_path):
    _, run = tiny_run(tmp_path / "runs", eval_freq=100, eval_episodes=2)
    (run / "eval" / "evaluations.npz").unlink()
    os.mkfifo(run / "eval" / "evaluations.npz")
    with pytest.warns(UserWarning, match=r"evaluations.npz' is damaged \(UnsafeFileError: .* is not a regular file"):
        resume(run, total_timesteps=300, verbose=0)
    assert stat.S_ISFIFO(os.lstat(run / "eval" / "evaluations.npz.damaged-1").st_mode)


# --------------------------------------------------------------- killed before a checkpoint
def test_a_run_sigkilled_before_its_first_checkpoint_resumes_from_step_0_and_its_name_says_what_to_do(tmp_path, capsys):
    import signal
    import time

    hyperparams = json.dumps(SMALL_NET)
    args = ["--n-envs", "1", "--grid-size", "8", "--max-cycles", "40", "--checkpoint-freq", "1000000"]
    args += ["--eval-freq", "50", "--eval-episodes", "2", "--hyperparams", hyperparams, "--timesteps", "1000000"]
    args += ["--output", str(tmp_path), "--run-name", "run", "--quiet"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}
    process = subprocess.Popen([sys.executable, "-m", "sb3_wildfire.cli", "train", *args], env=env, stderr=subprocess.PIPE)
    run = tmp_path / "run"
    try:
        deadline = time.monotonic() + 120  # a generous bound, not a timing assertion
        while not (run / "eval" / "evaluations.npz").exists() and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert (run / "eval" / "evaluations.npz").exists(), "the run never evaluated"
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=60)
    assert not list((run / "checkpoints").glob("model_*")) and (run / "config.json").is_file()
    # a new run of the same name is refused, saying what to do; nothing is touched
    assert main(["train", "--output", str(tmp_path), "--run-name", "run", "--timesteps", "300", "--quiet"]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and "already exists" in error and "--resume" in error
    evaluations = (run / "eval" / "evaluations.npz").read_bytes()
    # the resume starts it again from step 0 with its config, the first attempt's evaluations kept aside
    assert main(["train", "--resume", str(run), "--timesteps", "300", "--quiet"]) == 0
    assert (run / "final_model.zip").is_file() and (run / "checkpoints" / "model_300_steps.zip").is_file()
    assert (run / "eval.partial-1" / "evaluations.npz").read_bytes() == evaluations
    config = json.loads((run / "config.json").read_text())
    assert config["resumes"] == [{"from_timesteps": 0, "total_timesteps": 300, "previous_total": 1_000_000}]
    assert config["hyperparams"]["learning_starts"] == 20 and config["env_kwargs"]["grid_size"] == 8


def test_a_run_killed_while_it_started_says_what_to_do_and_its_name_can_be_trained_again(tmp_path, capsys):
    run = tmp_path / "run"  # what a kill while the model was built leaves: the folder, its lock, a temporary
    run.mkdir()
    (run / ".lock").write_text("host:4242")
    (run / ".config.ab12cd34.tmp.json").write_text('{"algo": ')
    assert main(["train", "--resume", str(run), "--quiet"]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and "stopped while it started" in error
    assert f"--output {tmp_path} --run-name run" in error
    model, run_dir = tiny_run(tmp_path)
    assert run_dir == run and model.num_timesteps == 200 and (run / "final_model.zip").is_file()
    assert not (run / ".config.ab12cd34.tmp.json").exists() and (run / ".lock").read_text() == ""
    with pytest.raises(FileExistsError, match="already exists"):  # a folder that holds a run is never reused
        tiny_run(tmp_path)


def test_a_run_with_damaged_checkpoints_only_is_not_restarted_from_step_0(tmp_path):
    _, run = tiny_run(tmp_path, checkpoint_freq=0)
    (run / "final_model.zip").unlink()
    (run / "checkpoints" / "model_200_steps.zip").write_bytes(b"not a zip")
    with pytest.raises(FileNotFoundError, match="no complete checkpoint"):
        resume(run, total_timesteps=300, verbose=0)
    assert (run / "checkpoints" / "model_200_steps.zip.damaged-1").is_file()
