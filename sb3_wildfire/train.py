"""Training runs with checkpoints, resumption and nothing lost: what ``sb3-wildfire train`` calls.

A run folder holds ``config.json`` (everything needed to resume or evaluate), ``tb/`` (TensorBoard),
``checkpoints/`` (model and replay buffer every ``checkpoint_freq`` timesteps and on interruption),
``eval/`` (``best_model.zip``, ``evaluations.npz``) and ``final_model.zip``.
"""

from __future__ import annotations

import copy
import importlib
import inspect
import json
import numbers
import os
import re
import signal
import time
import warnings
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch
from stable_baselines3 import A2C, DQN, PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from sb3_wildfire.callbacks.metrics import WildfireMetricsCallback
from sb3_wildfire.config import WildfireConfig
from sb3_wildfire.policies import MADQN_POLICY_KWARGS, PAPER_DQN_KWARGS, tuned_dqn_kwargs
from sb3_wildfire.vec_env import WildfireVecEnv

__all__ = [
    "ALGORITHMS",
    "DEFAULT_HYPERPARAMS",
    "PRESETS",
    "QRDQN_N_QUANTILES",
    "ModelFileError",
    "TrainingInterrupted",
    "algorithm_class",
    "default_hyperparams",
    "load_model",
    "resume",
    "save_checkpoint",
    "train",
]

ALGORITHMS = ("dqn", "ppo", "a2c", "qrdqn")
PRESETS = ("tuned", "paper")

#: Quantiles of our QR-DQN (sb3-contrib's default is 200): the quantile Huber loss compares every pair of
#: quantiles, and at 200 one loss and backward pass at batch 128 took 222.5 ms on one CPU thread against
#: 3.7 ms at 25 (``docs/results.md``, algorithms); rl-zoo3 uses 10 to 25 on its small control tasks.
QRDQN_N_QUANTILES = 25

#: Keyword arguments of the paper's preset for each algorithm (the same 512-256 ReLU network everywhere).
DEFAULT_HYPERPARAMS: dict[str, dict[str, Any]] = {
    "dqn": PAPER_DQN_KWARGS,
    "qrdqn": {
        **PAPER_DQN_KWARGS,
        "policy_kwargs": {**PAPER_DQN_KWARGS["policy_kwargs"], "n_quantiles": QRDQN_N_QUANTILES},
    },
    "ppo": {"policy_kwargs": MADQN_POLICY_KWARGS},
    "a2c": {"policy_kwargs": MADQN_POLICY_KWARGS},
}


def default_hyperparams(algo: str, preset: str, total_timesteps: int, grid_size: int = 32) -> dict[str, Any]:
    """Keyword arguments of ``algo`` for ``preset``: ``"tuned"`` (our settings, DQN and QR-DQN only; see
    :func:`~sb3_wildfire.policies.tuned_dqn_kwargs`) or ``"paper"`` (the paper's, SB3's defaults elsewhere)."""
    if preset not in PRESETS:
        raise ValueError(f"`preset` must be one of {list(PRESETS)}, got {preset!r}")
    if preset == "tuned" and algo == "dqn":
        return tuned_dqn_kwargs(total_timesteps, grid_size)
    if preset == "tuned" and algo == "qrdqn":
        kwargs = tuned_dqn_kwargs(total_timesteps, grid_size)
        kwargs["policy_kwargs"]["n_quantiles"] = QRDQN_N_QUANTILES
        return kwargs
    return copy.deepcopy(DEFAULT_HYPERPARAMS[algo])


class ModelFileError(ValueError):
    """A model file that is missing, truncated or not a Stable-Baselines3 model."""


class TrainingInterrupted(RuntimeError):
    """Training stopped by SIGINT or SIGTERM, after a checkpoint was written."""

    def __init__(self, checkpoint: Path, signum: int) -> None:
        super().__init__(f"interrupted by {signal.Signals(signum).name}; checkpoint written to {checkpoint}")
        self.checkpoint = checkpoint
        self.signum = signum


def algorithm_class(algo: str) -> type[BaseAlgorithm]:
    """The class of ``algo`` (one of :data:`ALGORITHMS`); QR-DQN needs the ``contrib`` extra."""
    if algo == "dqn":
        return DQN
    if algo == "ppo":
        return PPO
    if algo == "a2c":
        return A2C
    if algo == "qrdqn":
        try:
            from sb3_contrib import QRDQN
        except ImportError as error:
            raise ImportError(
                "QR-DQN needs sb3-contrib: install the `contrib` extra, pip install 'sb3-wildfire[contrib]'"
            ) from error
        return QRDQN
    raise ValueError(f"`algo` must be one of {list(ALGORITHMS)}, got {algo!r}")


# ------------------------------------------------------------------------ model files
def _algo_of_model_file(path: Path) -> str:
    """Which algorithm saved ``path``, read from the zip's ``data`` entry, with clear errors."""
    if not path.exists():
        raise ModelFileError(f"model file {str(path)!r} does not exist")
    if not path.is_file():
        raise ModelFileError(f"model file {str(path)!r} is not a file")
    if not zipfile.is_zipfile(path):
        raise ModelFileError(f"{str(path)!r} is not a Stable-Baselines3 model (not a zip archive, or truncated)")
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            if "data" not in names or "policy.pth" not in names:
                raise ModelFileError(f"{str(path)!r} is a zip archive but not a Stable-Baselines3 model (no data/policy.pth)")
            data = json.loads(archive.read("data"))
            bad = archive.testzip()
    except (zipfile.BadZipFile, json.JSONDecodeError, OSError, EOFError) as error:
        raise ModelFileError(f"{str(path)!r} is damaged or truncated: {error}") from error
    if bad is not None:
        raise ModelFileError(f"{str(path)!r} is damaged: entry {bad!r} fails its CRC check")
    policy = json.dumps(data.get("policy_class", ""))
    if "sb3_contrib.qrdqn" in policy:
        return "qrdqn"
    if "stable_baselines3.dqn" in policy:
        return "dqn"
    if "clip_range" in data:
        return "ppo"
    if "ActorCriticPolicy" in policy:
        return "a2c"
    raise ModelFileError(f"{str(path)!r} was saved by an algorithm sb3-wildfire does not know ({policy[:120]})")


def load_model(path: str | os.PathLike, env: Any = None, **kwargs: Any) -> BaseAlgorithm:
    """Load a model saved by any algorithm of :data:`ALGORITHMS`; a bad file raises :class:`ModelFileError`."""
    path = Path(path)
    algo = _algo_of_model_file(path)
    try:
        return algorithm_class(algo).load(path, env=env, device="cpu", **kwargs)
    except (zipfile.BadZipFile, EOFError, RuntimeError, KeyError, ValueError) as error:
        raise ModelFileError(f"could not load {str(path)!r} as a {algo} model: {error}") from error


# ----------------------------------------------------------------------------- runs
def _new_run_dir(output: Path, algo: str, run_name: str | None) -> Path:
    output.mkdir(parents=True, exist_ok=True)
    if run_name is not None:
        run_dir = output / run_name
        if run_dir.exists():
            raise FileExistsError(f"run folder {str(run_dir)!r} already exists; choose another name or --resume it")
        run_dir.mkdir()
        return run_dir
    for index in range(1, 100_000):
        run_dir = output / f"{algo}_{index}"
        try:
            run_dir.mkdir()
        except FileExistsError:
            continue
        return run_dir
    raise RuntimeError(f"no free run folder name under {str(output)!r}")


def _latest_checkpoint(run_dir: Path) -> tuple[Path, Path | None, int]:
    """The newest complete checkpoint (a readable zip) and its replay buffer, if any."""
    checkpoints = []
    for file in (run_dir / "checkpoints").glob("model_*_steps.zip"):
        match = re.fullmatch(r"model_(\d+)_steps\.zip", file.name)
        if match and zipfile.is_zipfile(file):
            checkpoints.append((int(match.group(1)), file))
    if not checkpoints:
        raise FileNotFoundError(f"no complete checkpoint in {str(run_dir / 'checkpoints')!r} to resume from")
    steps, file = max(checkpoints)
    buffer = run_dir / "checkpoints" / f"replay_buffer_{steps}_steps.pkl"
    return file, buffer if buffer.exists() else None, steps


def _atomic(path: Path, write: Any) -> None:
    """``write(tmp)`` then rename onto ``path``, so a file that exists is complete."""
    tmp = path.with_name(f".{path.name}.tmp")
    write(tmp)
    os.replace(tmp, path)


def save_checkpoint(model: BaseAlgorithm, run_dir: Path, fires: int = 0) -> Path:
    """Save the model (and the replay buffer of off-policy algorithms) under ``run_dir/checkpoints``, with
    ``model_N_steps.json`` recording the number of fires finished so far.

    Every file is written under a temporary name and renamed, and the model last, so a checkpoint whose
    zip exists is complete. Older replay buffers (large) are deleted once the new checkpoint is complete;
    older models are kept.
    """
    folder = run_dir / "checkpoints"
    folder.mkdir(parents=True, exist_ok=True)
    steps = model.num_timesteps
    path = folder / f"model_{steps}_steps.zip"
    buffer = folder / f"replay_buffer_{steps}_steps.pkl"
    if isinstance(model, OffPolicyAlgorithm):
        _atomic(buffer, lambda tmp: model.save_replay_buffer(tmp))
    meta = json.dumps({"timesteps": steps, "fires": fires}) + "\n"
    _atomic(folder / f"model_{steps}_steps.json", lambda tmp: tmp.write_text(meta))
    _atomic(path, lambda tmp: model.save(tmp))
    for old in folder.glob("replay_buffer_*_steps.pkl"):
        if old != buffer:
            old.unlink()
    return path


def _checkpoint_fires(model_file: Path) -> int:
    meta = model_file.with_suffix(".json")
    try:
        return int(json.loads(meta.read_text())["fires"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


class _CheckpointCallback(BaseCallback):
    """Model and replay buffer each time ``num_timesteps`` passes a multiple of ``save_freq`` (so a resumed
    run keeps the cadence of the original one)."""

    def __init__(self, *, run_dir: Path, save_freq: int, metrics: WildfireMetricsCallback) -> None:
        super().__init__()
        self.run_dir = run_dir
        self.save_freq = save_freq
        self.metrics = metrics

    def _on_step(self) -> bool:
        step = self.model.n_envs
        if self.num_timesteps // self.save_freq != (self.num_timesteps - step) // self.save_freq:
            save_checkpoint(self.model, self.run_dir, fires=self.metrics.n_fires)
        return True


class _StopOnSignal(BaseCallback):
    """Ends ``learn`` cleanly at the next step once SIGINT or SIGTERM arrived (see :func:`_signals_stop`)."""

    def __init__(self, flag: dict[str, int | None]) -> None:
        super().__init__()
        self.flag = flag

    def _on_step(self) -> bool:
        if self.flag["signum"] is None:
            return True
        if isinstance(self.model, OffPolicyAlgorithm) and "replay_buffer" in self.locals:
            # SB3 stops before storing this step's transition, though it already counted the step: store it,
            # as collect_rollouts would have, so the checkpoint's buffer matches its step count
            loc = self.locals
            self.model._update_info_buffer(loc["infos"], loc["dones"])
            self.model._store_transition(
                loc["replay_buffer"], loc["buffer_actions"], loc["new_obs"], loc["rewards"], loc["dones"], loc["infos"]
            )
        return False


@contextmanager
def _signals_stop() -> Iterator[dict[str, int | None]]:
    """While active, SIGINT and SIGTERM only set ``flag["signum"]``; :class:`_StopOnSignal` then ends
    ``learn`` at the next step, in a consistent state."""
    flag: dict[str, int | None] = {"signum": None}

    def handler(signum: int, frame: Any) -> None:
        flag["signum"] = signum

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield flag
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def _json_ready(value: Any) -> Any:
    """Hyperparameters as JSON: classes (activation, optimizer, ...) become ``{"class": "module.Name"}``."""
    if isinstance(value, dict):
        return {key: _json_ready(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(item) for item in value]
    if isinstance(value, type):
        return {"class": f"{value.__module__}.{value.__qualname__}"}
    return value


def _from_json(value: Any) -> Any:
    if isinstance(value, dict):
        if set(value) == {"class"} and isinstance(value["class"], str):
            module, _, name = value["class"].rpartition(".")
            return getattr(importlib.import_module(module), name)
        return {key: _from_json(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_from_json(item) for item in value]
    return value


def _check_run_arguments(**values: int) -> None:
    lows = {
        "n_envs": 1,
        "total_timesteps": 1,
        "seed": 0,
        "checkpoint_freq": 0,
        "eval_freq": 0,
        "eval_episodes": 1,
        "threads": 1,
    }
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < lows[name]:
            raise ValueError(f"`{name}` must be an int >= {lows[name]}, got {value!r}")


def _check_hyperparams(cls: type[BaseAlgorithm], params: dict[str, Any]) -> None:
    """Unknown keyword arguments, or ones ``train`` sets itself, fail before any file is written."""
    accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env"}
    reserved = {"seed", "tensorboard_log", "verbose", "device", "_init_setup_model"}
    unknown = sorted(set(params) - accepted)
    if unknown:
        raise ValueError(
            f"`hyperparams` has keys {cls.__name__} does not take: {unknown}; it takes {sorted(accepted - reserved)}"
        )
    clashing = sorted(set(params) & reserved)
    if clashing:
        raise ValueError(f"`hyperparams` must not set {clashing}: train() sets them (use its own arguments)")


def train(
    algo: str = "dqn",
    *,
    n_envs: int = 8,
    total_timesteps: int = 400_000,
    seed: int = 0,
    preset: str = "tuned",
    env_kwargs: dict[str, Any] | None = None,
    hyperparams: dict[str, Any] | None = None,
    output: str | os.PathLike,
    run_name: str | None = None,
    checkpoint_freq: int = 100_000,
    eval_freq: int = 25_000,
    eval_episodes: int = 200,
    stop_score: float | None = None,
    progress_bar: bool = False,
    threads: int = 1,
    verbose: int = 1,
    callbacks: list[BaseCallback] | None = None,
) -> tuple[BaseAlgorithm, Path]:
    """Train ``algo`` on the parameter-sharing vector env in a new folder under ``output``; returns the model
    and the folder. Every argument is checked before any file is written.

    Frequencies (``checkpoint_freq``, ``eval_freq``) count timesteps as SB3 does, one per drone per step
    (``n_envs * n_drones`` per vector step); 0 disables. ``hyperparams`` update the ``preset``'s keyword
    arguments (:func:`default_hyperparams`: ``"tuned"``, our DQN settings, or ``"paper"``). SIGINT or
    SIGTERM writes a checkpoint and raises :class:`TrainingInterrupted`; :func:`resume` continues from the
    last checkpoint.
    """
    cls = algorithm_class(algo)  # validates algo and the extra before any file is written
    env_kwargs = dict(env_kwargs or {})
    config = WildfireConfig(**env_kwargs).require_drones()  # validates the env
    _check_run_arguments(
        n_envs=n_envs,
        total_timesteps=total_timesteps,
        seed=seed,
        checkpoint_freq=checkpoint_freq,
        eval_freq=eval_freq,
        eval_episodes=eval_episodes,
        threads=threads,
    )
    params = default_hyperparams(algo, preset, total_timesteps, config.grid_size)
    params.update(hyperparams or {})
    _check_hyperparams(cls, params)
    run_dir = _new_run_dir(Path(output), algo, run_name)
    record = {
        "algo": algo,
        "n_envs": n_envs,
        "total_timesteps": total_timesteps,
        "seed": seed,
        "preset": preset,
        "env_kwargs": env_kwargs,
        "hyperparams": _json_ready(params),
        "checkpoint_freq": checkpoint_freq,
        "eval_freq": eval_freq,
        "eval_episodes": eval_episodes,
        "stop_score": stop_score,
    }
    (run_dir / "config.json").write_text(json.dumps(record, indent=2) + "\n")
    if verbose:
        print(f"Run folder: {run_dir}")
    return _run(
        run_dir, record, resume_from=None, progress_bar=progress_bar, threads=threads, verbose=verbose, callbacks=callbacks
    )


def resume(
    run_dir: str | os.PathLike,
    *,
    total_timesteps: int | None = None,
    progress_bar: bool = False,
    threads: int = 1,
    verbose: int = 1,
    callbacks: list[BaseCallback] | None = None,
) -> tuple[BaseAlgorithm, Path]:
    """Continue the run in ``run_dir`` from its last checkpoint, with its step count and replay buffer.

    The environment restarts with fresh fires (the model, the env and SB3's global generators are seeded
    with the run's seed plus the step count), so a resumed run is not bit-identical to an uninterrupted one.
    Evaluations go on in ``eval/evaluations.npz`` and ``eval/best_model.zip`` is replaced only by a better
    one. A run whose last checkpoint has no replay buffer resumes with an empty one, with a warning.
    """
    run_dir = Path(run_dir)
    config_file = run_dir / "config.json"
    if not config_file.is_file():
        raise FileNotFoundError(f"{str(run_dir)!r} is not a run folder (no config.json)")
    config = json.loads(config_file.read_text())
    checkpoint = _latest_checkpoint(run_dir)
    if total_timesteps is not None and total_timesteps != config["total_timesteps"]:
        config["total_timesteps"] = total_timesteps
        config_file.write_text(json.dumps(config, indent=2) + "\n")
    return _run(
        run_dir,
        config,
        resume_from=checkpoint,
        progress_bar=progress_bar,
        threads=threads,
        verbose=verbose,
        callbacks=callbacks,
    )


def _run(
    run_dir: Path,
    config: dict[str, Any],
    *,
    resume_from: tuple[Path, Path | None, int] | None,
    progress_bar: bool,
    threads: int,
    verbose: int,
    callbacks: list[BaseCallback] | None,
) -> tuple[BaseAlgorithm, Path]:
    from sb3_wildfire.callbacks.evaluation import WildfireEvalCallback

    torch.set_num_threads(threads)
    algo, n_envs, seed = config["algo"], config["n_envs"], config["seed"]
    env_kwargs = config["env_kwargs"]
    cls = algorithm_class(algo)
    start_steps = resume_from[2] if resume_from else 0
    env = WildfireVecEnv(n_envs=n_envs, seed=seed + start_steps, **env_kwargs)
    if resume_from is None:
        params = _from_json(config["hyperparams"])
        model = cls("MlpPolicy", env, seed=seed, tensorboard_log=str(run_dir / "tb"), verbose=verbose, device="cpu", **params)
    else:
        model_file, buffer_file, _ = resume_from
        model = load_model(model_file, env=env, tensorboard_log=str(run_dir / "tb"), verbose=verbose)
        model.set_random_seed(seed + start_steps)  # load() re-seeded everything with the run's own seed
        if isinstance(model, OffPolicyAlgorithm):
            if buffer_file is not None:
                model.load_replay_buffer(buffer_file)
            else:
                warnings.warn(
                    f"{model_file.name} has no replay buffer beside it: resuming with an empty one", UserWarning, stacklevel=2
                )
        if verbose:
            print(f"Resuming {run_dir} from {model_file.name} ({model.num_timesteps} timesteps)")
    per_call = env.num_envs
    fires_before = _checkpoint_fires(resume_from[0]) if resume_from else 0
    metrics = WildfireMetricsCallback(start_fire=fires_before)
    callback_list: list[BaseCallback] = [metrics]
    if config["checkpoint_freq"]:
        callback_list.append(_CheckpointCallback(run_dir=run_dir, save_freq=config["checkpoint_freq"], metrics=metrics))
    if config["eval_freq"]:
        callback_list.append(
            WildfireEvalCallback(
                env_kwargs=env_kwargs,
                n_eval_episodes=config["eval_episodes"],
                eval_freq=max(config["eval_freq"] // per_call, 1),
                best_model_save_path=str(run_dir / "eval"),
                stop_score=config.get("stop_score"),
                start_fires=fires_before,
                verbose=verbose,
            )
        )
    callback_list.extend(callbacks or [])
    remaining = config["total_timesteps"] - model.num_timesteps
    started, first_step = time.perf_counter(), model.num_timesteps
    with _signals_stop() as flag:
        if remaining > 0:
            model.learn(
                remaining,
                callback=CallbackList([_StopOnSignal(flag), *callback_list]),
                reset_num_timesteps=resume_from is None,
                tb_log_name=algo,
                progress_bar=progress_bar,
            )
        if flag["signum"] is not None:
            checkpoint = save_checkpoint(model, run_dir, fires=metrics.n_fires)
            raise TrainingInterrupted(checkpoint, flag["signum"])
    save_checkpoint(model, run_dir, fires=metrics.n_fires)
    model.save(run_dir / "final_model")
    if verbose:
        print(
            f"Trained {model.num_timesteps - first_step} timesteps ({model.num_timesteps} in all) in "
            f"{time.perf_counter() - started:.0f} s; final model: {run_dir / 'final_model.zip'}"
        )
    return model, run_dir
