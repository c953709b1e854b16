"""Training runs with checkpoints, resumption and nothing lost: what ``sb3-wildfire train`` calls.

The files of a run folder are described in :mod:`sb3_wildfire.runs`. Importing this module is cheap (the
learning libraries are imported when a run starts), so the command line reads its defaults from
:func:`train`'s signature.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
import os
import shutil
import signal
import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sb3_wildfire.algos import ALGOS, guided_algos, is_guided, stamp_model
from sb3_wildfire.common.files import atomic_write, held_lock
from sb3_wildfire.common.validation import check_device, check_float, check_int, check_seed, check_threads
from sb3_wildfire.envs.mixing import env_configs, reference_config, split_counts
from sb3_wildfire.guidance.config import GUIDE_KWARGS, check_guidance
from sb3_wildfire.runs import (
    CONFIG,
    KEEP_CHECKPOINTS,
    LOCK,
    Checkpoint,
    RunConfig,
    RunFileError,
    check_folder_name,
    check_run_subfolders,
    fall_back_from,
    from_json,
    holds_nothing_saved,
    json_ready,
    latest_checkpoint,
    load_replay_buffer,
    load_train_state,
    never_checkpointed,
    new_run_dir,
    read_run_config,
    remove_run_temporaries,
    save_checkpoint,
    write_run_config,
)

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["TrainingInterrupted", "resume", "train"]


#: Fires between two of SB3's console tables (``train(log_interval=...)``, ``--log-interval``).
LOG_INTERVAL = 500


class TrainingInterrupted(RuntimeError):
    """Training stopped by SIGINT or SIGTERM, after a checkpoint was written."""

    def __init__(self, checkpoint: Path, signum: int) -> None:
        super().__init__(f"interrupted by {signal.Signals(signum).name}; checkpoint written to {checkpoint}")
        self.checkpoint = checkpoint
        self.signum = signum


@contextmanager
def _signals_stop() -> Iterator[dict[str, Any]]:
    """While active, SIGINT and SIGTERM set ``flag["signum"]``; the stop callback then ends ``learn``.

    During an on-policy gradient update (``flag["phase"] == "update"``, set by the stop callback) the
    handler also raises :class:`~sb3_wildfire.callbacks.checkpoint.UpdateInterrupted`, which cuts it short.
    """
    from sb3_wildfire.callbacks.checkpoint import UpdateInterrupted

    flag: dict[str, Any] = {"signum": None, "phase": None}

    def handler(signum: int, frame: Any) -> None:
        flag["signum"] = signum
        if flag["phase"] == "update":
            flag["phase"] = None  # raised once: a second signal only sets the flag
            raise UpdateInterrupted

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield flag
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def _check_hyperparams(cls: type[BaseAlgorithm], params: dict[str, Any]) -> None:
    """Refuse unknown keyword arguments, or ones ``train`` sets itself, before any file is written."""
    accepted = (_init_parameters(cls) - {"self", "policy", "env"}) | set(ENV_HYPERPARAMS)
    reserved = {"seed", "tensorboard_log", "verbose", "device", "_init_setup_model"}
    unknown = sorted(set(params) - accepted)
    if unknown:
        raise ValueError(
            f"`hyperparams` has keys {cls.__name__} does not take: {unknown}; it takes {sorted(accepted - reserved)}"
        )
    if params.get("normalize_reward") and "gamma" not in accepted:
        raise ValueError(f"`hyperparams['normalize_reward']` scales discounted returns: {cls.__name__} has no discount")
    clashing = sorted(set(params) & reserved)
    if clashing:
        raise ValueError(f"`hyperparams` must not set {clashing}: train() sets them (use its own arguments)")
    for name, value in params.items():  # the values SB3 would reject deep inside, or not at all
        if name in _POSITIVE_INTS:
            check_int(f"hyperparams['{name}']", value, 1)
        elif name == "learning_starts":
            check_int(f"hyperparams['{name}']", value, 0)
        elif name == "gradient_steps":
            check_int(f"hyperparams['{name}']", value, -1)
        elif name in _UNIT_FLOATS:
            check_float(f"hyperparams['{name}']", value, 0.0, 1.0)
        elif name in ("learning_rate", "max_grad_norm", "exploration_fraction") and not callable(value):
            check_float(f"hyperparams['{name}']", value, 0.0, low_open=True)
        elif name == "train_freq" and not isinstance(value, (list, tuple)):
            check_int(f"hyperparams['{name}']", value, 1)
        elif name in ENV_HYPERPARAMS and not isinstance(value, bool):
            raise ValueError(f"`hyperparams['{name}']` must be True or False, got {value!r}")


def _check_mix(algo: str, n_configs: int, n_envs: int, eval_episodes: int | None) -> None:
    """Refuse a mix of configs that ``algo``, ``n_envs`` or ``eval_episodes`` cannot serve, before any file is written."""
    from sb3_wildfire.algos import ALGORITHMS

    if ALGORITHMS[algo].env_wrapper is not None or is_guided(algo):
        raise ValueError(
            f"`algo` {algo!r} wraps its env (heuristic guidance), which needs one config: "
            "a mix of `grid_size` and `n_drones` lists trains the algorithms without a wrapper "
            f"({[name for name, entry in ALGORITHMS.items() if entry.env_wrapper is None and not is_guided(name)]})"
        )
    split_counts(n_envs, n_configs, "n_envs")
    if eval_episodes is not None:
        split_counts(eval_episodes, n_configs, "eval_episodes")


def _init_parameters(cls: type) -> set[str]:
    """Return the keyword arguments ``cls(...)`` takes, following ``**kwargs`` up to the base classes."""
    accepted: set[str] = set()
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        parameters = inspect.signature(vars(klass)["__init__"]).parameters.values()
        accepted |= {p.name for p in parameters if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)}
        if not any(p.kind == p.VAR_KEYWORD for p in parameters):
            break
    return accepted


#: Hyperparameters of the training env rather than of the algorithm: ``normalize_reward`` trains on rewards scaled
#: by a running estimate of the discounted return's spread (SB3's ``VecNormalize(norm_obs=False, norm_reward=True)``,
#: rl-zoo3's ``normalize`` without the observations, which the policy scales itself). ``train`` takes them out of
#: the algorithm's keywords; the run's ``config.json`` keeps them, so a resume wraps its env the same way.
ENV_HYPERPARAMS = ("normalize_reward",)


def wrap_for_hyperparams(env: Any, params: dict[str, Any], cls: type[BaseAlgorithm]) -> Any:
    """Take :data:`ENV_HYPERPARAMS` out of ``params`` (in place) and return ``env`` wrapped as they ask.

    ``normalize_reward``: SB3's ``VecNormalize`` of the rewards only, discounted with the learner's ``gamma``
    (``params``'s, else ``cls``'s default).
    """
    from stable_baselines3.common.vec_env import VecNormalize

    env_params = {name: params.pop(name) for name in ENV_HYPERPARAMS if name in params}
    if env_params.get("normalize_reward"):
        gamma = params.get("gamma", inspect.signature(cls).parameters["gamma"].default)
        env = VecNormalize(env, norm_obs=False, norm_reward=True, gamma=gamma)
    return env


#: Hyperparameters that must be integers >= 1, and floats in [0, 1].
_POSITIVE_INTS = ("batch_size", "buffer_size", "target_update_interval", "n_steps", "n_epochs")
_UNIT_FLOATS = ("gamma", "tau", "exploration_initial_eps", "exploration_final_eps", "gae_lambda")


def train(
    algo: str = "dqn",
    *,
    n_envs: int = 8,
    total_timesteps: int = 400_000,
    seed: int = 0,
    preset: str = "tuned",
    env_kwargs: dict[str, Any] | None = None,
    hyperparams: dict[str, Any] | None = None,
    init_model: str | os.PathLike | None = None,
    output: str | os.PathLike,
    run_name: str | None = None,
    checkpoint_freq: int = 100_000,
    keep_checkpoints: int = KEEP_CHECKPOINTS,
    eval_freq: int = 25_000,
    eval_episodes: int = 200,
    stop_score: float | None = None,
    progress_bar: bool = False,
    threads: int = 1,
    verbose: int = 1,
    log_interval: int = LOG_INTERVAL,
    device: str = "cpu",
    callbacks: list[BaseCallback] | None = None,
    guide: str = "none",
    guide_fraction: float = 1.0,
    guide_decay: float = 0.0,
    demo_fires: int = 0,
    protect_demos: bool = False,
    margin_weight: float = 0.0,
    pretrain_steps: int = 0,
) -> tuple[BaseAlgorithm, Path]:
    """Train ``algo`` on the parameter-sharing vector env in a new folder under ``output``.

    Return the model and the folder. Every argument is checked before any file is written, and
    ``config.json`` is written only once the model is built; a run that cannot start leaves no folder
    behind (one that fails while training keeps what it wrote). The folder is locked while the run goes
    on (``.lock``), so a ``resume`` of it from another process is refused.

    Frequencies (``checkpoint_freq``, ``eval_freq``) count timesteps as SB3 does, one per drone per step
    (``n_envs * n_drones`` per vector step); 0 disables. Only the newest ``keep_checkpoints`` checkpoints are
    kept. ``hyperparams`` update the ``preset``'s keyword arguments
    (:func:`~sb3_wildfire.algos.presets.default_hyperparams`: ``"tuned"``, each algorithm's tuned settings, or
    ``"paper"``), ``policy_kwargs`` key by key (:func:`~sb3_wildfire.algos.presets.merge_hyperparams`: a new
    ``net_arch`` keeps the preset's observation scaling).

    ``init_model`` (a model file) starts the run from that model's policy: the model is built as usual (its
    own hyperparameters, an empty replay buffer or rollout buffer, its own schedules and exploration), then
    its policy's parameters are set from the file's (SB3's ``policy.load_state_dict``; a grid-relative
    observation scale is first rescaled for the run's grid, the largest of a mix, as
    :func:`~sb3_wildfire.algos.torch_layers.rescale_for` does; DQN's and QR-DQN's target network starts equal to
    the online one). A missing file, a model of another algorithm or a policy of another architecture is
    refused; ``config.json`` records the file's path and sha256 (a run restarted from step 0 starts from the
    same file again; a resume from a checkpoint goes on from the checkpoint).
    SIGINT or SIGTERM writes a checkpoint within seconds and raises :class:`TrainingInterrupted`; :func:`resume`
    continues from the last checkpoint exactly, repeating the uninterrupted run bit for bit (an on-policy
    algorithm checkpoints the model as of the end of its last whole update and discards the partial rollout
    or update: :class:`~sb3_wildfire.callbacks.checkpoint.StopOnSignalCallback`).

    The console: ``verbose=0`` prints nothing; 1 (the default) SB3's table every ``log_interval`` fires
    (0: never; on-policy algorithms once per rollout, SB3's unit) and one line per evaluation; 2 also a
    line per 100 fires and each evaluation's spread of scores. ``progress_bar`` adds SB3's bar (tqdm and
    rich, dependencies for this).

    ``device`` is the torch device of the learner: ``"cpu"`` (the default: the network is small, and seeded
    CPU runs repeat bit for bit), ``"auto"`` (SB3's convention: a GPU when torch sees one) or ``"cuda"``;
    a run resumed on another device goes on from the same checkpoint.

    Heuristic guidance (:mod:`sb3_wildfire.guidance`; DQN and QR-DQN only): ``guide`` (``"none"``,
    ``"greedy"`` or ``"oracle"``) takes ``guide_fraction`` of the exploratory actions, that share falling
    linearly to 0 over ``guide_decay`` of training (0: constant); ``demo_fires`` fires played by the
    same heuristic fill the replay buffer before learning (``guide_fraction=0``: demonstrations only), for
    good with ``protect_demos``; ``margin_weight`` adds DQfD's large-margin loss on them (DQN only), and
    ``pretrain_steps`` gradient steps on them alone come before the first environment step. A
    ``guide`` trains ``guided-dqn`` (``guided-qrdqn``) in place of ``dqn`` (``qrdqn``), and the run folder
    and model record that name; with ``guide="none"`` the model is SB3's own class, as before. The same
    keys in ``hyperparams`` (and ``margin``) take precedence over these arguments.
    """
    from sb3_wildfire.algos.presets import default_hyperparams, merge_hyperparams

    hyperparams = dict(hyperparams or {})
    given = {
        "guide": guide,
        "guide_fraction": guide_fraction,
        "guide_decay": guide_decay,
        "demo_fires": demo_fires,
        "protect_demos": protect_demos,
        "margin_weight": margin_weight,
        "pretrain_steps": pretrain_steps,
    }
    # guidance keys in `hyperparams` (a guided search's best trial) count as the arguments
    given.update({name: hyperparams.pop(name) for name in list(hyperparams) if name in GUIDE_KWARGS})
    guidance = check_guidance(**given)
    if guidance["guide"] != "none":
        guided = guided_algos()
        if algo not in guided:
            raise ValueError(f"`guide` ({guidance['guide']!r}) works with `algo` {list(guided)}, got {algo!r}")
        algo = guided[algo]
    from sb3_wildfire.algos import ALGORITHMS

    cls = ALGOS[algo]  # validates algo and the extra before any file is written
    env_kwargs = ALGORITHMS[algo].env_kwargs_for(env_kwargs)  # MAPPO's observation, recorded in config.json
    configs = env_configs(env_kwargs)  # validates the env (a mix: each of its configs)
    config = reference_config(configs)  # a mix is observed in units of its largest grid
    check_int("n_envs", n_envs, 1)
    if len(configs) > 1:
        _check_mix(algo, len(configs), n_envs, eval_episodes if eval_freq else None)
    check_int("total_timesteps", total_timesteps, 1)
    check_seed("seed", seed, optional=False)
    check_int("checkpoint_freq", checkpoint_freq, 0)
    check_int("keep_checkpoints", keep_checkpoints, 1)
    check_int("eval_freq", eval_freq, 0)
    check_int("eval_episodes", eval_episodes, 1)
    check_threads("threads", threads)
    check_int("log_interval", log_interval, 0)
    check_device("device", device)
    if stop_score is not None:
        check_float("stop_score", stop_score)
    if run_name is not None:
        check_folder_name("run_name", run_name)
    params = default_hyperparams(algo, preset, total_timesteps, config.grid_size, config)
    if is_guided(algo):
        params.update({name: value for name, value in guidance.items() if name in GUIDE_KWARGS})
    params = merge_hyperparams(params, hyperparams)
    _check_hyperparams(cls, params)
    start = _load_init_model(init_model, algo, device) if init_model is not None else None
    record = RunConfig(
        algo=algo,
        n_envs=n_envs,
        total_timesteps=total_timesteps,
        seed=seed,
        preset=preset,
        env_kwargs=env_kwargs,
        hyperparams=json_ready(params),
        checkpoint_freq=checkpoint_freq,
        keep_checkpoints=keep_checkpoints,
        eval_freq=eval_freq,
        eval_episodes=eval_episodes,
        stop_score=stop_score,
        init_model=start[1] if start is not None else None,
    )
    run_dir = new_run_dir(Path(output), algo, run_name)  # reserves the name: an empty folder
    with held_lock(run_dir / LOCK, f"run folder {str(run_dir)!r}"):
        if not holds_nothing_saved(run_dir):  # a reused folder (killed while starting) that a run took meanwhile
            raise FileExistsError(f"run folder {str(run_dir)!r} already exists; choose another name or --resume it")
        remove_run_temporaries(run_dir)
        try:
            model, _ = _build(run_dir, record, None, verbose, device)
        except BaseException as error:
            shutil.rmtree(run_dir, ignore_errors=True)  # the run never started: no folder is left behind
            if isinstance(error, (ValueError, TypeError, RuntimeError, AssertionError, IndexError)):
                # SB3 rejects some values deep inside (with assert): say which argument to look at
                raise ValueError(
                    f"the run could not start with these settings ({type(error).__name__}: {error}); check "
                    f"`hyperparams` {json.dumps(record.hyperparams, default=str)}"
                ) from error
            raise
        try:
            if start is not None:
                _start_from(model, start[0], str(init_model), config.grid_size)
            write_run_config(run_dir, record)
        except BaseException:
            shutil.rmtree(run_dir, ignore_errors=True)
            raise
        if verbose:
            print(f"Run folder: {run_dir}")
        return _learn(model, run_dir, record, None, progress_bar, threads, (verbose, log_interval), callbacks)


def resume(
    run_dir: str | os.PathLike,
    *,
    total_timesteps: int | None = None,
    progress_bar: bool = False,
    threads: int = 1,
    verbose: int = 1,
    log_interval: int = LOG_INTERVAL,
    device: str = "cpu",
    callbacks: list[BaseCallback] | None = None,
) -> tuple[BaseAlgorithm, Path]:
    """Continue the run in ``run_dir`` from its last checkpoint, with its step count and replay buffer.

    The checkpoint's ``state_N_steps.npz`` puts the env's fires and the random generators back, so the
    resumed run repeats the uninterrupted one bit for bit; a checkpoint of an older version without it
    restarts the environment with fresh fires (the model, the env and SB3's global generators seeded with
    the run's seed plus the step count).
    A ``total_timesteps`` other than the run's extends (or shortens) it and keeps its exploration schedule:
    epsilon decays over the same timesteps as before, so a finished run goes on at its final epsilon.
    ``config.json`` records each resume (from which step, to which total), and is rewritten only once the
    checkpoint has loaded and training has started (a resume that fails before is not recorded).
    Evaluations go on in ``eval/evaluations.npz`` on the run's grid of multiples of
    ``eval_freq``, those past the checkpoint set aside in ``eval/set_aside/``, and ``eval/best_model.zip`` is
    replaced only by a better one (see :class:`~sb3_wildfire.callbacks.WildfireEvalCallback`). A damaged
    newest checkpoint is skipped for the one before, with a warning; so is one whose training state or replay
    buffer does not load (set aside, with a warning naming it: see :func:`~sb3_wildfire.runs.fall_back_from`);
    a checkpoint without a replay buffer resumes with an empty one, with a warning. A run folder another
    process is training or resuming is refused (:class:`~sb3_wildfire.common.files.FolderInUseError`).

    A run stopped before its first checkpoint (killed; or with ``checkpoint_freq=0``, before its end) has
    no model to go on from: it starts again from step 0 with its ``config.json``, with a warning, and the
    evaluations of its first attempt are kept aside in ``eval.partial-N`` (its TensorBoard events stay, in
    their own ``tb/ALGO_N``).
    """
    check_threads("threads", threads)
    check_int("log_interval", log_interval, 0)
    check_device("device", device)
    run_dir = Path(run_dir)
    if total_timesteps is not None:
        check_int("total_timesteps", total_timesteps, 1)
    read_run_config(run_dir)  # a clear error for a folder that is not a run, before taking its lock
    with held_lock(run_dir / LOCK, f"run folder {str(run_dir)!r}"):
        config = read_run_config(run_dir)  # read under the lock: another process may have just written it
        check_run_subfolders(run_dir)
        remove_run_temporaries(run_dir)  # a writer killed mid-file left these
        checkpoint = None if never_checkpointed(run_dir) else latest_checkpoint(run_dir)
        start = None
        if checkpoint is None and config.init_model is not None:  # started again from step 0: from the same file
            path, sha256 = config.init_model["path"], config.init_model["sha256"]
            start = (_load_init_model(path, config.algo, device, sha256=sha256)[0], path)
        model, checkpoint = _build(run_dir, config, checkpoint, verbose, device)
        if start is not None:
            _start_from(model, *start, reference_config(env_configs(config.env_kwargs)).grid_size)
        if checkpoint is None:
            _restart_from_scratch(run_dir)
        previous_total = config.total_timesteps
        if total_timesteps is not None:
            config.total_timesteps = total_timesteps
        # the schedule in the checkpoint was set for the total the model was learning towards then (a
        # resume that died before its first checkpoint left config.json ahead of it)
        schedule_total = int(getattr(model, "_total_timesteps", 0) or previous_total)
        if checkpoint is not None and config.total_timesteps != schedule_total:  # a new model learns to the total
            _keep_exploration_schedule(model, schedule_total, config.total_timesteps)
        record = {
            "from_timesteps": checkpoint.timesteps if checkpoint else 0,
            "total_timesteps": config.total_timesteps,
            "previous_total": previous_total,
        }

        def record_resume() -> None:  # once training has started: a resume that fails before is not recorded
            config.resumes.append(record)
            write_run_config(run_dir, config)

        return _learn(
            model, run_dir, config, checkpoint, progress_bar, threads, (verbose, log_interval), callbacks, record_resume
        )


def _load_init_model(
    init_model: str | os.PathLike, algo: str, device: str, sha256: str | None = None
) -> tuple[BaseAlgorithm, dict[str, str]]:
    """Load the model a new run of ``algo`` starts from (``train(init_model=...)``), and its record for ``config.json``.

    A missing file, or a model of another algorithm than ``algo`` (a guided algorithm's and the one it guides
    are the same policy), is refused; with ``sha256`` (a run started again from step 0), so is a file that
    changed since. The file is loaded before the run's model is built: SB3's ``load`` seeds the global
    generators with the file's seed, and the new model then seeds them with the run's.
    """
    from sb3_wildfire.algos import ALGORITHMS
    from sb3_wildfire.runs.model_files import ModelFileError, algo_of_model_file, load_model

    path = Path(init_model)
    if not path.is_file():
        reason = "is not a file" if os.path.lexists(path) else "does not exist"
        raise FileNotFoundError(f"`init_model` must be a model file saved by SB3 (a .zip), got {str(path)!r}, which {reason}")
    try:
        file_algo = algo_of_model_file(path)  # a zip of SB3's entries, checked before a byte of it is hashed
    except ModelFileError as error:
        raise ModelFileError(f"`init_model`: {error}") from None
    digest = _sha256(path)
    if sha256 is not None and digest != sha256:
        raise ValueError(
            f"`init_model` {str(path)!r} has changed since the run started from it: its sha256 is {digest}, "
            f"the run's {CONFIG} records {sha256}"
        )
    try:
        model = load_model(path, algo=file_algo, device=device)
    except ModelFileError as error:
        raise ModelFileError(f"`init_model`: {error}") from None
    family = {name for name in ALGORITHMS if (ALGORITHMS[name].guides or name) == (ALGORITHMS[algo].guides or algo)}
    if file_algo not in family:
        raise ValueError(
            f"`init_model` must be a model of {sorted(family)} for a run of {algo!r}, got a {file_algo!r} model: {str(path)!r}"
        )
    return model, {"path": os.path.abspath(path), "sha256": digest}


def _sha256(path: Path) -> str:
    """Return the sha256 of the file at ``path``, read in chunks of 1 MiB."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _start_from(model: BaseAlgorithm, init: BaseAlgorithm, init_model: str, grid_size: int) -> None:
    """Set the parameters of ``model``'s policy to those of ``init``'s (``train(init_model=...)``), in place.

    ``init``'s grid-relative observation scales are first rescaled for ``grid_size``, as
    :func:`~sb3_wildfire.algos.torch_layers.rescale_for` does (a fixed scale is copied as it is), then its state dict
    is loaded with SB3's own ``policy.load_state_dict``; a target network (``q_net_target``,
    ``quantile_net_target``) starts equal to its online network. A policy of another architecture (other
    ``net_arch``, features extractor, observation shape or action space) raises ``ValueError`` naming what differs.
    """
    import torch
    from gymnasium import spaces

    from sb3_wildfire.algos.torch_layers import ScaledObservation, rescale_for

    def shapes(space: spaces.Space) -> Any:
        return {key: box.shape for key, box in space.spaces.items()} if isinstance(space, spaces.Dict) else space.shape

    where = f"`init_model` {init_model!r}"
    if shapes(init.observation_space) != shapes(model.observation_space) or init.action_space != model.action_space:
        raise ValueError(
            f"{where} must observe and act as this run's policy ({shapes(model.observation_space)}, {model.action_space}), "
            f"got a policy of {shapes(init.observation_space)}, {init.action_space}"
        )
    theirs = {key: tuple(value.shape) for key, value in init.policy.state_dict().items()}
    ours = {key: tuple(value.shape) for key, value in model.policy.state_dict().items()}
    if theirs != ours:
        differ = sorted(key for key in ours.keys() | theirs.keys() if ours.get(key) != theirs.get(key))
        shown = "; ".join(f"{key}: {theirs.get(key, 'none')} in the file, {ours.get(key, 'none')} here" for key in differ[:3])
        raise ValueError(
            f"{where} must hold a policy of this run's architecture (net_arch, features extractor), got other "
            f"parameters: {shown}{'; ...' if len(differ) > 3 else ''}"
        )
    rescale_for(init, grid_size)
    model.policy.load_state_dict(init.policy.state_dict())
    extractors = [[m for m in policy.modules() if isinstance(m, ScaledObservation)] for policy in (model.policy, init.policy)]
    for ours_module, theirs_module in zip(*extractors, strict=True):
        ours_module.grid_relative = theirs_module.grid_relative  # the file's scale, rescaled or fixed, is the run's now
    for name, target in model.policy.named_children():
        online = getattr(model.policy, name.removesuffix("_target"), None)
        if name.endswith("_target") and isinstance(online, torch.nn.Module):
            target.load_state_dict(online.state_dict())


def _restart_from_scratch(run_dir: Path) -> None:
    """Set aside the evaluations of a run stopped before its first checkpoint, which starts again from step 0."""
    evaluations = run_dir / "eval"
    kept = ""
    if os.path.lexists(evaluations):
        aside = next(
            run_dir / f"eval.partial-{n}" for n in range(1, 100_000) if not os.path.lexists(run_dir / f"eval.partial-{n}")
        )
        os.replace(evaluations, aside)
        kept = f"; the evaluations of its first attempt are kept in {aside.name}"
    warnings.warn(
        f"{str(run_dir)!r} has no checkpoint (stopped before its first): training it again from step 0 with its "
        f"{CONFIG}{kept}",
        UserWarning,
        stacklevel=3,
    )


def _keep_exploration_schedule(model: BaseAlgorithm, previous_total: int, total: int) -> None:
    """Rescale a DQN-style exploration schedule so that it decays over the same timesteps under ``total``.

    SB3 evaluates schedules at the progress ``num_timesteps / total``; without this, extending a run would
    move it back into the decay (epsilon from 0.05 up to 0.9 for a finished run).
    """
    from stable_baselines3.common.utils import LinearSchedule

    fraction = getattr(model, "exploration_fraction", None)
    if fraction is None:
        return
    if getattr(model, "guide_decay", 0):  # a guided model's guide share decays over the same timesteps too
        model.guide_decay = model.guide_decay * previous_total / total  # type: ignore[attr-defined]
    new_fraction = fraction * previous_total / total  # above 1 when shortened: SB3's schedule allows it
    model.exploration_fraction = new_fraction  # type: ignore[attr-defined]
    model.exploration_schedule = LinearSchedule(  # type: ignore[attr-defined]
        model.exploration_initial_eps,  # type: ignore[attr-defined]
        model.exploration_final_eps,  # type: ignore[attr-defined]
        new_fraction,
    )


def _build(
    run_dir: Path, config: RunConfig, checkpoint: Checkpoint | None, verbose: int, device: str = "cpu"
) -> tuple[BaseAlgorithm, Checkpoint | None]:
    """Build the model of a new run, or load it (and its replay buffer) from ``checkpoint``; return it and the checkpoint.

    Nothing is written, but for a checkpoint whose training state or replay buffer does not load: it is set
    aside and the checkpoint :func:`~sb3_wildfire.runs.fall_back_from` names is loaded instead (the one returned).
    """
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    from sb3_wildfire.algos import ALGORITHMS  # not at the top: `train.ALGORITHMS` is version 0.1's name list
    from sb3_wildfire.envs.vec_env import make_vec_env
    from sb3_wildfire.runs.model_files import load_model

    algo, n_envs, seed = config.algo, config.n_envs, config.seed
    env_kwargs = ALGORITHMS[algo].env_kwargs_for(config.env_kwargs)  # a run of 0.3 named none
    start_steps = checkpoint.timesteps if checkpoint else 0
    params = from_json(config.hyperparams)
    env = ALGORITHMS[algo].wrap_env(make_vec_env(n_envs=n_envs, seed=seed + start_steps, **env_kwargs))
    env = wrap_for_hyperparams(env, params, ALGOS[algo])
    if checkpoint is None:
        policy, tensorboard_log = ALGORITHMS[algo].policy_class(env.observation_space), str(run_dir / "tb")
        model = ALGOS[algo](policy, env, seed=seed, tensorboard_log=tensorboard_log, verbose=verbose, device=device, **params)
    else:
        exact = checkpoint.state_file is not None  # the env's fires and the generators go on where they were
        model = load_model(
            checkpoint.model_file,
            env=env,
            tensorboard_log=str(run_dir / "tb"),
            verbose=verbose,
            device=device,
            force_reset=not exact,
        )
        damaged = checkpoint.state_file  # the file loading, set aside if it does not load
        try:
            if exact:
                load_train_state(model, checkpoint.state_file)  # type: ignore[arg-type]
            else:  # a checkpoint of an older version: fresh fires
                model.set_random_seed(seed + start_steps)  # load() re-seeded everything with the run's own seed
            if isinstance(model, OffPolicyAlgorithm) and checkpoint.buffer_file is not None:
                damaged = checkpoint.buffer_file
                load_replay_buffer(model, checkpoint.buffer_file)
        except RunFileError as error:
            return _build(run_dir, config, fall_back_from(run_dir, checkpoint, damaged, error), verbose, device)
        if isinstance(model, OffPolicyAlgorithm):
            if checkpoint.buffer_file is None:
                warnings.warn(
                    f"{checkpoint.model_file.name} has no replay buffer beside it: resuming with an empty one",
                    UserWarning,
                    stacklevel=3,
                )
        if verbose:
            print(f"Resuming {run_dir} from {checkpoint.model_file.name} ({model.num_timesteps} timesteps)")
    # every later file records its algo and env (a mix: its largest grid's config, the units the model observes in)
    configs = env_configs(env_kwargs)
    stamp_model(model, dataclasses.asdict(reference_config(configs)), algo, configs)
    return model, checkpoint


def _learn(
    model: BaseAlgorithm,
    run_dir: Path,
    config: RunConfig,
    checkpoint: Checkpoint | None,
    progress_bar: bool,
    threads: int,
    display: tuple[int, int],
    callbacks: list[BaseCallback] | None,
    on_start: Callable[[], None] | None = None,
) -> tuple[BaseAlgorithm, Path]:
    """Train ``model`` to the run's total with its checkpoints and evaluations; write the final model.

    ``on_start`` is called once training has started (every callback set up), before the first step.

    ``display`` is ``(verbose, log_interval)``: SB3's console table every ``log_interval`` fires (an
    off-policy algorithm counts one episode per drone, so ``log_interval * n_drones`` of them; an on-policy
    one dumps once per rollout, SB3's own unit); 0 never.
    """

    import torch
    from stable_baselines3.common.callbacks import CallbackList

    from sb3_wildfire.callbacks.checkpoint import (
        CallOnTrainingStart,
        RunCheckpointCallback,
        StopOnSignalCallback,
        UpdateInterrupted,
    )
    from sb3_wildfire.callbacks.evaluation import WildfireEvalCallback
    from sb3_wildfire.callbacks.hparams import WildfireHParamsCallback, run_hparams
    from sb3_wildfire.callbacks.metrics import WildfireMetricsCallback

    verbose, log_interval = display
    torch.set_num_threads(threads)
    keep = config.keep_checkpoints
    fires_before = checkpoint.fires if checkpoint else 0
    metrics = WildfireMetricsCallback(start_fire=fires_before, verbose=1 if verbose >= 2 else 0)
    callback_list: list[BaseCallback] = [metrics, WildfireHParamsCallback(hparams=run_hparams(config))]
    if on_start is not None:
        callback_list.insert(0, CallOnTrainingStart(action=on_start))
    if config.checkpoint_freq:
        callback_list.append(
            RunCheckpointCallback(run_dir=run_dir, save_freq=config.checkpoint_freq, fires=lambda: metrics.n_fires, keep=keep)
        )
    if config.eval_freq:
        callback_list.append(
            WildfireEvalCallback(
                env_kwargs=config.env_kwargs,
                n_eval_episodes=config.eval_episodes,
                eval_freq=max(config.eval_freq // model.n_envs, 1),
                best_model_save_path=str(run_dir / "eval"),
                stop_score=config.stop_score,
                start_fires=fires_before,
                verbose=verbose,
            )
        )
    callback_list.extend(callbacks or [])
    remaining = config.total_timesteps - model.num_timesteps
    started, first_step = time.perf_counter(), model.num_timesteps
    with _signals_stop() as flag:
        stop = StopOnSignalCallback(flag=flag, run_dir=run_dir, fires=lambda: metrics.n_fires, keep=keep)
        interrupted = False
        if remaining <= 0 and on_start is not None:
            on_start()  # nothing to train: the resume goes straight to the final model
        if remaining > 0:
            try:
                model.learn(
                    remaining,
                    callback=CallbackList([stop, *callback_list]),
                    reset_num_timesteps=checkpoint is None,
                    tb_log_name=config.algo,
                    progress_bar=progress_bar,
                    log_interval=_sb3_log_interval(model, log_interval),  # type: ignore[arg-type]  # SB3: None is never
                )
            except UpdateInterrupted:
                interrupted = True
            finally:
                flag["phase"] = None
        if flag["signum"] is not None:
            saved = stop.checkpoint(rollback=interrupted or stop.stopped)
            raise TrainingInterrupted(saved, flag["signum"])
    save_checkpoint(model, run_dir, fires=metrics.n_fires, keep=keep)
    atomic_write(run_dir / "final_model.zip", model.save)
    if verbose:
        print(
            f"Trained {model.num_timesteps - first_step} timesteps ({model.num_timesteps} in all) in "
            f"{time.perf_counter() - started:.0f} s; final model: {run_dir / 'final_model.zip'}"
        )
    return model, run_dir


def _sb3_log_interval(model: BaseAlgorithm, fires: int) -> int | None:
    """Return SB3's ``log_interval`` for a table every ``fires`` fires (``None``: never)."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    if fires == 0:
        return None
    from sb3_wildfire.envs.slots import forest_starts_of

    if isinstance(model, OffPolicyAlgorithm):
        env: Any = model.get_env()
        n_drones = env.num_envs / len(forest_starts_of(env))  # a mix: its mean team
        return max(round(fires * n_drones), 1)  # SB3 counts one episode per drone
    return 1  # on-policy: once per rollout
