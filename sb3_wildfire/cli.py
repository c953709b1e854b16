"""The ``sb3-wildfire`` command: a thin dispatcher over the package's functions.

Each subcommand has one parser (``add_parser`` with ``set_defaults(handler=...)``) and one small handler.
Defaults are read from the function or dataclass a flag configures, never written here twice, and the
learning libraries are imported inside the handlers, so ``sb3-wildfire --help`` stays fast.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import inspect
import json
import re
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from sb3_wildfire import __version__
from sb3_wildfire.algos import PRESETS, algo_names
from sb3_wildfire.baselines import baseline_names
from sb3_wildfire.common.files import UnsafeFileError
from sb3_wildfire.common.validation import MAX_THREADS, check_device, check_float, check_int, check_seed, check_threads
from sb3_wildfire.envs import scenarios
from sb3_wildfire.envs.config import IGNITIONS, WildfireConfig
from sb3_wildfire.envs.scenarios import scenario_kwargs
from sb3_wildfire.evaluation import EVAL_SEED, component_means, evaluate
from sb3_wildfire.experiments.plots import PLOTS
from sb3_wildfire.experiments.sweeps import EXPERIMENTS, MAX_SEEDS, jobs_for
from sb3_wildfire.guidance.config import GUIDE_KWARGS, check_guidance, guide_names
from sb3_wildfire.model_files import ModelFileError
from sb3_wildfire.runs import RunFileError
from sb3_wildfire.train import train

__all__ = ["main"]

_ENV_FIELDS = dataclasses.fields(WildfireConfig)
#: Timesteps of ``sb3-wildfire train`` when ``--timesteps`` is not given.
DEFAULT_TIMESTEPS = inspect.signature(train).parameters["total_timesteps"].default
#: Where ``experiment`` writes its results and ``plot drones`` reads them.
EXPERIMENTS_FOLDER = "runs/experiments"
#: The heuristic-guidance flags of ``train`` and ``bench train``, as train()'s argument names (``margin``
#: only through ``--hyperparams``).
_GUIDE_FLAGS = tuple(name for name in GUIDE_KWARGS if name != "margin")
#: ``train`` flags that describe a new run, so they cannot go with ``--resume`` (each is an argument of train()).
_NEW_RUN_ONLY = (
    "algo",
    "preset",
    "n_envs",
    "seed",
    "checkpoint_freq",
    "keep_checkpoints",
    "eval_freq",
    "eval_episodes",
    "run_name",
    "stop_score",
    "hyperparams",
    *_GUIDE_FLAGS,
)


def _default(function: Callable[..., Any], name: str) -> Any:
    """Return the default of ``function``'s parameter ``name``."""
    return inspect.signature(function).parameters[name].default


# ------------------------------------------------------------------ argument types
def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None


def _argument(check: Callable[[], Any]) -> Any:
    """Return ``check()``; its ``ValueError`` (from :mod:`sb3_wildfire.common.validation`) as argparse's error."""
    try:
        return check()
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error).removeprefix("`value` ")) from None


def _int_at_least(low: int) -> Callable[[str], int]:
    """Return an argparse type: an integer >= ``low``, checked by :func:`check_int`."""

    def parse(text: str) -> int:
        return int(_argument(lambda: check_int("value", _int(text), low)))

    parse.__name__ = f"int >= {low}"
    return parse


def _int_in(low: int, high: int) -> Callable[[str], int]:
    """Return an argparse type: an integer in ``[low, high]``, checked by :func:`check_int`."""

    def parse(text: str) -> int:
        return int(_argument(lambda: check_int("value", _int(text), low, high)))

    parse.__name__ = f"int in [{low}, {high}]"
    return parse


def _positive_float(text: str) -> float:
    """Parse a finite number > 0, checked by :func:`check_float`."""
    return float(_argument(lambda: check_float("value", _float(text), 0.0, low_open=True)))


def _hyperparams(text: str) -> dict[str, Any]:
    source = Path(text).read_text() if not text.lstrip().startswith("{") and Path(text).is_file() else text
    try:
        value = json.loads(source)
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(f"must be a JSON object or a JSON file, got {text!r} ({error})") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object, got {text!r}")
    return value


def _threads(text: str) -> int:
    """Parse a thread count in [1, MAX_THREADS], checked by :func:`check_threads`."""
    return int(_argument(lambda: check_threads("value", _int(text))))


def _seed(text: str) -> int:
    """Parse a seed: an integer in [0, 2**32 - 1], checked by :func:`check_seed`."""
    return int(_argument(lambda: check_seed("value", _int(text), optional=False)))


# ------------------------------------------------------------------ environment flags
def _add_env_arguments(parser: argparse.ArgumentParser, show_defaults: bool = True) -> None:
    """Add one flag per field of :class:`WildfireConfig`, with the field's default (unset flags are absent)."""
    group = parser.add_argument_group("environment", "keyword arguments of the wildfire env")
    _add_scenario_argument(group)  # type: ignore[arg-type]
    for field in _ENV_FIELDS:
        flag = "--" + field.name.replace("_", "-")
        shown = f" (default: {field.default})" if show_defaults else ""
        if field.type in ("bool", bool):
            group.add_argument(
                flag,
                dest=field.name,
                action=argparse.BooleanOptionalAction,
                default=argparse.SUPPRESS,
                help=f"`{field.name}`{shown}",
            )
        elif field.name == "ignition":
            group.add_argument(
                flag, dest=field.name, choices=IGNITIONS, default=argparse.SUPPRESS, help=f"`{field.name}`{shown}"
            )
        elif field.name == "reward_weights":
            group.add_argument(
                flag,
                dest=field.name,
                type=_float,
                nargs=3,
                metavar=("CLEAN", "TEMPERATURE", "HELP"),
                default=argparse.SUPPRESS,
                help=f"`{field.name}`{shown}: the weight of each reward component in a drone's reward",
            )
        elif field.name == "wind_direction":
            group.add_argument(
                flag,
                dest=field.name,
                type=_direction,
                default=argparse.SUPPRESS,
                help=f"`{field.name}`{shown}: degrees clockwise from up, or 'random' (drawn per fire)",
            )
        else:
            kind = _int if field.type in ("int", int) else _float
            group.add_argument(flag, dest=field.name, type=kind, default=argparse.SUPPRESS, help=f"`{field.name}`{shown}")


def _env_kwargs(parser: argparse.ArgumentParser, args: argparse.Namespace) -> dict[str, Any]:
    """Return the environment flags given, validated by :class:`WildfireConfig` (a usage error otherwise)."""
    kwargs = {field.name: getattr(args, field.name) for field in _ENV_FIELDS if hasattr(args, field.name)}
    kwargs = scenario_kwargs(getattr(args, "scenario", None), kwargs)
    try:
        WildfireConfig(**kwargs).require_drones()  # every command plays drones
    except (TypeError, ValueError) as error:
        parser.error(str(error))
    return kwargs


def _direction(text: str) -> float | None:
    """Parse a wind direction: degrees, or ``random`` (``None``: drawn per fire)."""
    return None if text.lower() in ("random", "none") else _float(text)


def _add_scenario_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenario",
        choices=list(scenarios.SCENARIOS),  # the registry as it is now (register_scenario)
        default=None,
        help="a named set of environment keywords (the flags given override it; default: none, the paper's model)",
    )


def _on_terminal() -> bool:
    """Say whether progress bars are wanted: stderr is a terminal (a log file or a pipe gets none)."""
    return sys.stderr.isatty()


def _error(message: str) -> int:
    print(f"sb3-wildfire: error: {message}", file=sys.stderr)
    return 2


# ------------------------------------------------------------------------ train
def _add_train(commands: Any) -> None:
    parser = commands.add_parser("train", help="train a policy shared by all drones (default: our tuned MADQN)")
    default = _default

    def new_run(flag: str, **kwargs: Any) -> None:
        name = flag.removeprefix("--").replace("-", "_")
        kwargs["help"] += f" (default: {default(train, name)})"
        parser.add_argument(flag, default=None, **kwargs)

    new_run("--algo", choices=algo_names(), help="algorithm")
    new_run("--preset", choices=PRESETS, help="hyperparameters: tuned (ours, for DQN and QR-DQN) or paper (the paper's)")
    new_run("--n-envs", type=_int_at_least(1), help="forests stepped together")
    parser.add_argument(
        "--timesteps",
        type=_int_at_least(1),
        default=None,
        help=f"total timesteps, one per drone per step (default: {DEFAULT_TIMESTEPS}; with --resume: the run's own)",
    )
    new_run("--seed", type=_seed, help="seed of the model and the training fires")
    parser.add_argument("--output", default="runs", help="folder that receives the new run folder (default: ./runs)")
    new_run("--run-name", help="name of the run folder (ALGO_N, the first free N, when None)")
    new_run("--checkpoint-freq", type=_int_at_least(0), help="timesteps between checkpoints, 0 for none")
    new_run("--keep-checkpoints", type=_int_at_least(1), help="how many of the newest checkpoints are kept")
    new_run("--eval-freq", type=_int_at_least(0), help="timesteps between evaluations, 0 for none")
    new_run("--eval-episodes", type=_int_at_least(1), help="fires per evaluation")
    new_run("--stop-score", type=_float, help="stop once an evaluation reaches this mean score")
    new_run("--hyperparams", type=_hyperparams, help="JSON object (or file) updating the preset's keyword arguments")
    _add_guide_arguments(new_run)
    parser.add_argument("--resume", metavar="RUN", default=None, help="continue the run folder RUN from its last checkpoint")
    threads = default(train, "threads")
    parser.add_argument(
        "--threads", type=_threads, default=threads, help=f"torch threads, 1 to {MAX_THREADS} (default: {threads})"
    )
    parser.add_argument(
        "--progress-bar",
        action=argparse.BooleanOptionalAction,
        default=sys.stderr.isatty(),
        help="show a progress bar (default: on a terminal)",
    )
    _add_device_argument(parser, "the learner (also with --resume)")
    log_interval = default(train, "log_interval")
    parser.add_argument(
        "--log-interval",
        type=_int_at_least(0),
        default=log_interval,
        metavar="FIRES",
        help=f"fires between SB3's console tables (0: none; default: {log_interval})",
    )
    loudness = parser.add_mutually_exclusive_group()
    loudness.add_argument("--quiet", action="store_true", help="print only the run folder")
    loudness.add_argument(
        "--verbose", action="store_true", help="also a line per 100 fires and each evaluation's spread of scores"
    )
    _add_env_arguments(parser)
    parser.set_defaults(handler=functools.partial(_train, parser))


def _add_guide_arguments(add: Callable[..., None]) -> None:
    """Add the heuristic-guidance flags (:mod:`sb3_wildfire.guidance`; with any of them, DQN and QR-DQN are guided)."""
    add("--guide", choices=guide_names(), help="heuristic that takes a share of the exploratory actions")
    add("--guide-fraction", type=_unit_float, help="share of the exploratory actions the heuristic takes")
    add("--guide-decay", type=_non_negative_float, help="share of training over which that share falls to 0 (0: constant)")
    add("--demo-fires", type=_int_at_least(0), help="fires the heuristic plays into the replay buffer before learning")
    add(
        "--protect-demos",
        action=argparse.BooleanOptionalAction,
        help="keep the demonstrations in the buffer for good",
    )
    add("--margin-weight", type=_non_negative_float, help="weight of DQfD's large-margin loss on demonstrations (DQN)")
    add("--pretrain-steps", type=_int_at_least(0), help="gradient steps on the demonstrations alone before training")


def _add_device_argument(parser: Any, what: str) -> None:
    parser.add_argument(
        "--device",
        type=_device,
        default="cpu",
        help=f"torch device of {what}: auto (a GPU when torch sees one), cpu or cuda[:N] (default: cpu)",
    )


def _device(text: str) -> str:
    return str(_argument(lambda: check_device("value", text)))


def _fps(text: str) -> float:
    """Parse a frame rate :func:`~sb3_wildfire.envs.render.save_video` can write (checked before the fire)."""
    from sb3_wildfire.envs.render import check_fps

    return float(_argument(lambda: check_fps(_float(text))))


def _unit_float(text: str) -> float:
    return _argument(lambda: check_float("value", _float(text), 0.0, 1.0))


def _non_negative_float(text: str) -> float:
    return _argument(lambda: check_float("value", _float(text), 0.0))


def _train(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from sb3_wildfire.common.files import FolderInUseError
    from sb3_wildfire.train import TrainingInterrupted, resume

    verbose = 0 if args.quiet else 2 if args.verbose else 1
    given = [name for name in _NEW_RUN_ONLY if getattr(args, name) is not None]
    given += [field.name for field in _ENV_FIELDS if hasattr(args, field.name)]
    given += ["scenario"] if args.scenario is not None else []
    try:
        if args.resume is not None:
            if given:
                flags = ", ".join("--" + name.replace("_", "-") for name in given)
                parser.error(f"argument --resume: continues the run with its own settings; drop {flags}")
            _, run_dir = resume(
                args.resume,
                total_timesteps=args.timesteps,
                progress_bar=args.progress_bar,
                threads=args.threads,
                verbose=verbose,
                log_interval=args.log_interval,
                device=args.device,
            )
        else:
            chosen = {name: getattr(args, name) for name in _NEW_RUN_ONLY if getattr(args, name) is not None}
            if args.timesteps is not None:
                chosen["total_timesteps"] = args.timesteps
            _, run_dir = train(
                **chosen,
                env_kwargs=_env_kwargs(parser, args),
                output=args.output,
                progress_bar=args.progress_bar,
                threads=args.threads,
                verbose=verbose,
                log_interval=args.log_interval,
                device=args.device,
            )
    except TrainingInterrupted as stop:
        print(
            f"sb3-wildfire: {stop}; continue with: sb3-wildfire train --resume {stop.checkpoint.parent.parent}",
            file=sys.stderr,
        )
        return 128 + stop.signum
    except (
        FileExistsError,
        FileNotFoundError,
        FolderInUseError,
        ModelFileError,
        RunFileError,
        ValueError,
        TypeError,
    ) as error:
        return _error(str(error))
    print(run_dir)
    return 0


# ------------------------------------------------------------- evaluate and render
def _add_model_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", nargs="?", help="a model .zip (a run folder's final_model.zip, best model or checkpoint)")
    parser.add_argument(
        "--pretrained",
        action="store_true",
        help="the MADQN shipped with the package for --scenario (the calm one without it), instead of MODEL",
    )
    parser.add_argument(
        "--algo",
        choices=algo_names(),
        default=None,
        help="the algorithm that saved MODEL (default: read from the file; PPO and A2C files saved by SB3 itself need it)",
    )


def _model_path(parser: argparse.ArgumentParser, args: argparse.Namespace) -> str:
    """MODEL or --pretrained, exactly one of them."""
    if args.pretrained == (args.model is not None):
        parser.error("give either MODEL or --pretrained")
    if args.pretrained:
        from sb3_wildfire.pretrained import PRETRAINED_SCENARIOS, pretrained_model_path

        scenario = getattr(args, "scenario", None)
        if scenario is not None and scenario not in PRETRAINED_SCENARIOS:
            if getattr(args, "weather_features", True):
                parser.error(
                    f"no pretrained model for --scenario {scenario}; models are shipped for "
                    f"{', '.join(PRETRAINED_SCENARIOS)} (add --no-weather-features to score the calm model under it)"
                )
            scenario = None  # the calm model, blind to the weather
        return str(pretrained_model_path(scenario))
    return str(args.model)


def _load(path: str, algo: str | None, device: str = "cpu") -> tuple[Any, dict[str, Any]]:
    """Return the model at ``path`` and the environment keywords it was trained on.

    The keywords are the run folder's (``config.json``), else the model's own record, else none (the
    defaults). A bad file raises :class:`ModelFileError`, which :func:`main` prints in one line.
    """
    from sb3_wildfire.algos import recorded_env_kwargs
    from sb3_wildfire.model_files import load_model
    from sb3_wildfire.runs import run_config_for

    model = load_model(path, algo=algo, device=device)
    run = run_config_for(Path(path))
    from_run = run.env_kwargs if run is not None else None
    return model, dict(from_run if isinstance(from_run, dict) else recorded_env_kwargs(model) or {})


def _check_fits(model: Any, path: str, env_kwargs: dict[str, Any]) -> None:
    """Refuse, as a bad model file, a model built for other spaces than the env it is about to play."""
    from sb3_wildfire.envs.spaces import drone_action_space, drone_observation_space
    from sb3_wildfire.evaluation import check_model_fits

    try:
        config = WildfireConfig(**env_kwargs).require_drones()
        check_model_fits(model, drone_observation_space(config), drone_action_space(), config)
    except ValueError as error:
        raise ModelFileError(f"{path!r} does not fit this env: {error}") from None


def _add_evaluate(commands: Any) -> None:
    parser = commands.add_parser("evaluate", help="mean score of a model over K fires, with a 95%% confidence interval")
    _add_model_arguments(parser)
    episodes = _default(evaluate, "n_episodes")
    parser.add_argument("--episodes", type=_int_at_least(1), default=episodes, help=f"number of fires (default: {episodes})")
    parser.add_argument("--seed", type=_seed, default=EVAL_SEED, help=f"seed of the fires (default: {EVAL_SEED})")
    parser.add_argument("--stochastic", action="store_true", help="sample actions instead of acting greedily")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--threads", type=_threads, default=1, help=f"torch threads, 1 to {MAX_THREADS} (default: 1)")
    _add_device_argument(parser, "the model")
    _add_env_arguments(parser, show_defaults=False)
    parser.set_defaults(handler=functools.partial(_evaluate, parser))


def _evaluate(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    import torch

    torch.set_num_threads(args.threads)
    path = _model_path(parser, args)
    model, run_env = _load(path, args.algo, args.device)
    env_kwargs = {**run_env, **_env_kwargs(parser, args)}
    _check_fits(model, path, env_kwargs)
    result = evaluate(
        model, args.episodes, seed=args.seed, deterministic=not args.stochastic, progress_bar=_on_terminal(), **env_kwargs
    )
    _print_result(path, args.seed, {"model": path, "seed": args.seed, "env_kwargs": env_kwargs, **result.summary()}, args.json)
    return 0


def _add_render(commands: Any) -> None:
    from sb3_wildfire.envs.render import FPS_RANGE, save_video

    parser = commands.add_parser("render", help="one fire played by a model, as a GIF or an MP4")
    _add_model_arguments(parser)
    parser.add_argument(
        "--output", required=True, help="the .gif (Pillow) or .mp4 (the `video` extra) to write; it must not exist"
    )
    parser.add_argument("--overwrite", action="store_true", help="replace --output if it exists (never through a link)")
    parser.add_argument("--seed", type=_seed, default=0, help="seed of the fire (default: 0)")
    fps, (low, high) = _default(save_video, "fps"), FPS_RANGE
    parser.add_argument("--fps", type=_fps, default=fps, help=f"frames per second, {low:g} to {high:g} (default: {fps:g})")
    _add_device_argument(parser, "the model")
    _add_env_arguments(parser, show_defaults=False)
    parser.set_defaults(handler=functools.partial(_render, parser))


def _render(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    import numpy as np

    from sb3_wildfire.envs.render import check_video_path, legend, save_video
    from sb3_wildfire.episodes import play_episode

    output = Path(args.output)
    try:  # the name first: a wrong suffix or a missing extra fails before the fire is played
        check_video_path(output)
    except (ValueError, ImportError) as error:
        parser.error(f"argument --output: {error}")
    if output.is_symlink():
        parser.error(f"argument --output: {str(output)!r} is a symbolic link; it is not written through")
    if output.is_dir() or (output.exists() and not args.overwrite):
        what = "is a folder" if output.is_dir() else "already exists (add --overwrite to replace it)"
        parser.error(f"argument --output: {str(output)!r} {what}")
    if not output.parent.exists():
        parser.error(f"argument --output: folder {str(output.parent)!r} does not exist")
    path = _model_path(parser, args)
    model, run_env = _load(path, args.algo, args.device)
    env_kwargs = {**run_env, **_env_kwargs(parser, args)}
    _check_fits(model, path, env_kwargs)
    played: list[Any] = [0, {}]  # frames so far, the last info

    def keyed_frames() -> Iterator[Any]:  # to the writer as they come: the memory does not grow with the fire
        key = None
        for frame, info in play_episode(model, seed=args.seed, annotate=True, **env_kwargs):
            key = legend(frame.shape[1]) if key is None else key
            played[:] = [played[0] + 1, info]
            yield np.concatenate([frame, key], axis=0)

    save_video(keyed_frames(), output, fps=args.fps)
    print(f"{output}: {played[0]} frames, score {played[1]['score']:.3f}")
    return 0


def _print_result(label: str, seed: int, summary: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(json.dumps(summary, indent=2))
        return
    print(f"{label}: {summary['episodes']} fires (seed {seed})")
    print(f"  score          {summary['score_mean']:.4f} +/- {summary['score_ci95']:.4f} (95% CI)")
    print(f"  episode length {summary['episode_length_mean']:.1f}")
    print(f"  team return    {summary['team_return_mean']:.3f}")
    components = ", ".join(f"{name} {mean:.3f}" for name, mean in component_means(summary).items())
    print(f"  components     {components}")


# ------------------------------------------------------------------------ baseline
def _add_baseline(commands: Any) -> None:
    from sb3_wildfire.baselines import evaluate_baseline

    parser = commands.add_parser("baseline", help="mean score of a heuristic baseline over K fires")
    parser.add_argument("--policy", choices=baseline_names(), required=True, help="the baseline")
    episodes = _default(evaluate_baseline, "n_episodes")
    parser.add_argument("--episodes", type=_int_at_least(1), default=episodes, help=f"number of fires (default: {episodes})")
    parser.add_argument("--seed", type=_seed, default=EVAL_SEED, help=f"seed of the fires (default: {EVAL_SEED})")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    _add_env_arguments(parser)
    parser.set_defaults(handler=functools.partial(_baseline, parser))


def _baseline(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from sb3_wildfire.baselines import evaluate_baseline

    env_kwargs = _env_kwargs(parser, args)
    result = evaluate_baseline(args.policy, args.episodes, seed=args.seed, progress_bar=_on_terminal(), **env_kwargs)
    summary = {"policy": args.policy, "seed": args.seed, "env_kwargs": env_kwargs, **result.summary()}
    _print_result(f"baseline {args.policy}", args.seed, summary, args.json)
    return 0


# ----------------------------------------------------------------- experiment and plot
def _add_experiment(commands: Any) -> None:
    from sb3_wildfire.experiments.runner import run_jobs

    parser = commands.add_parser(
        "experiment",
        help="the paper's experiments and ours beyond it, as resumable sweeps",
    )
    parser.add_argument(
        "name",
        choices=(*EXPERIMENTS, "robustness"),
        help="the experiment (robustness scores the shipped model and the weather sweep's models: run weather first)",
    )
    parser.add_argument("--output", default=EXPERIMENTS_FOLDER, help=f"folder of the results (default: {EXPERIMENTS_FOLDER})")
    seeds = len(_default(jobs_for, "seeds"))
    timesteps, final = _default(jobs_for, "timesteps"), _default(jobs_for, "final_episodes")
    parser.add_argument(
        "--seeds",
        type=_int_in(1, MAX_SEEDS),
        default=seeds,
        help=f"seeds per configuration, 1 to {MAX_SEEDS} (default: {seeds})",
    )
    parser.add_argument(
        "--timesteps", type=_int_at_least(1), default=timesteps, help=f"timesteps per run (default: {timesteps})"
    )
    parser.add_argument(
        "--final-episodes", type=_int_at_least(1), default=final, help=f"fires scoring each model (default: {final})"
    )
    workers = _default(run_jobs, "workers")
    parser.add_argument("--workers", type=_int_at_least(1), default=workers, help=f"parallel processes (default: {workers})")
    parser.add_argument(
        "--storage",
        default=None,
        help="spread the jobs over machines through this Optuna storage (as tune's; env:NAME reads it from variable NAME)",
    )
    parser.add_argument("--study-name", default=None, help="with --storage: the grid study (default: the experiment name)")
    parser.add_argument(
        "--summary-only",
        action="store_true",
        help="print the table of the finished jobs and exit (drones, guidance also write OUTPUT/NAME.png, with or without it)",
    )
    _add_device_argument(parser, "each job's learner")
    parser.set_defaults(handler=functools.partial(_experiment, parser))


def _experiment(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from sb3_wildfire.experiments import (
        load_results,
        plot_drones,
        plot_guidance,
        run_jobs,
        run_jobs_on_storage,
        summarize,
    )

    if args.name == "robustness":
        return _robustness(args)
    jobs = jobs_for(args.name, range(args.seeds), args.timesteps, args.final_episodes)
    if not args.summary_only:
        if args.storage is not None:
            try:
                run_jobs_on_storage(
                    jobs,
                    args.output,
                    args.storage,
                    args.study_name or args.name,
                    device=args.device,
                    progress_bar=_on_terminal(),
                )
            except ValueError as error:
                parser.error(f"argument --storage: {error}")
        else:
            run_jobs(jobs, args.output, workers=args.workers, device=args.device, progress_bar=_on_terminal())
    print(summarize(args.name, args.output))
    plot = {"drones": plot_drones, "guidance": plot_guidance}.get(args.name)
    if plot is not None and load_results(args.name, args.output):
        try:
            print(plot(args.output, Path(args.output) / f"{args.name}.png"))
            if args.name == "guidance":
                print(plot_guidance(args.output, Path(args.output) / "guidance_timesteps.png", x="timesteps"))
        except ImportError as error:  # the table is the result; the figure needs an extra
            print(f"no figure: {error}", file=sys.stderr)
    return 0


def _robustness(args: argparse.Namespace) -> int:
    """Score the robustness sweep (evaluations only), print its table and draw its figure."""
    from sb3_wildfire.experiments.robustness import AXES, POLICIES, plot_robustness, run_robustness

    try:
        results = (
            json.loads((Path(args.output) / "robustness" / "results.json").read_text())
            if args.summary_only
            else run_robustness(args.output, args.final_episodes, verbose=0)
        )
    except FileNotFoundError as error:
        return _error(str(error).strip("'\""))
    for axis in AXES:
        print(f"| {axis} | " + " | ".join(POLICIES) + " |")
        print("|---:|" + "---:|" * len(POLICIES))
        scored = {(p["value"], p["policy"]): p for p in results["points"] if p["axis"] == axis}
        for value in AXES[axis][0]:
            cells = [scored.get((value, policy)) for policy in POLICIES]
            row = [f"{c['score_mean']:.3f} ± {c['score_ci95']:.3f}" if c else "" for c in cells]
            print(f"| {value:g} | " + " | ".join(row) + " |")
        print()
    try:
        print(plot_robustness(results, Path(args.output) / "robustness" / "robustness.png"))
    except ImportError as error:  # the table is the result; the figure needs an extra
        print(f"no figure: {error}", file=sys.stderr)
    return 0


def _add_plot(commands: Any) -> None:
    parser = commands.add_parser(
        "plot", help="figures: curves (Fig. 3, from a run), drones (Fig. 5b), guidance (learning curves)"
    )
    parser.add_argument("name", choices=PLOTS, help="the figure")
    parser.add_argument("--run", default=None, help="curves: the training run folder to plot")
    parser.add_argument(
        "--results",
        default=EXPERIMENTS_FOLDER,
        help=f"drones, guidance: the experiment folder holding drones/ or guidance/ (default: {EXPERIMENTS_FOLDER})",
    )
    parser.add_argument("--output", required=True, help="curves: the folder of the PNGs; drones, guidance: the PNG to write")
    parser.set_defaults(handler=functools.partial(_plot, parser))


def _plot(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from sb3_wildfire.experiments.plots import plot_curves, plot_drones, plot_guidance

    try:
        if args.name == "curves":
            if args.run is None:
                parser.error("argument --run: the curves figure needs a training run folder")
            paths = plot_curves(args.run, args.output)
        elif args.name == "guidance":
            paths = [plot_guidance(args.results, args.output)]
        else:
            paths = [plot_drones(args.results, args.output)]
    except (FileNotFoundError, ValueError, ImportError) as error:
        return _error(str(error))
    for path in paths:
        print(path)
    return 0


# ------------------------------------------------------------------------ tune
def _add_tune(commands: Any) -> None:
    from sb3_wildfire.tune import run_worker

    parser = commands.add_parser(
        "tune", help="random hyperparameter search (Optuna), around our preset or the paper's, shared by many workers"
    )
    parser.add_argument(
        "--storage",
        default=None,
        help="journal:PATH, a .log file, an RDB URL such as postgresql://..., or env:NAME, the URL in the environment "
        "variable NAME, which keeps a password off the command line (default: in memory)",
    )
    parser.add_argument("--study-name", default="madqn", help="the study every worker joins (default: madqn)")
    parser.add_argument("--n-trials", type=_int_at_least(0), default=10, help="trials this worker runs (default: 10)")
    for flag, name, low, text in (
        ("--timesteps", "timesteps", 1, "training timesteps per trial"),
        ("--n-envs", "n_envs", 1, "forests per trial"),
        ("--eval-episodes", "eval_episodes", 1, "fires of each trial's evaluation"),
        ("--threads", "threads", 1, f"torch threads, 1 to {MAX_THREADS}"),
    ):
        value = _default(run_worker, name)
        kind = _threads if name == "threads" else _int_at_least(low)
        parser.add_argument(flag, type=kind, default=value, help=f"{text} (default: {value})")
    parser.add_argument("--seed", type=_seed, default=None, help="seed of this worker's sampler (default: fresh)")
    parser.add_argument("--create-only", action="store_true", help="create the study and exit (start workers after)")
    parser.add_argument("--show-best", action="store_true", help="print the best trial's hyperparameters as JSON and exit")
    parser.add_argument(
        "--guided",
        action="store_true",
        help="search heuristic guidance too (guide, guide_fraction, demo_fires, margin_weight) with guided-dqn",
    )
    preset = _default(run_worker, "preset")
    parser.add_argument(
        "--preset",
        choices=PRESETS,
        default=preset,
        help=f"the search space: around our tuned settings, or the paper's random search (default: {preset})",
    )
    _add_device_argument(parser, "each trial's learner")
    _add_env_arguments(parser)
    parser.set_defaults(handler=functools.partial(_tune, parser))


def _tune(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from sb3_wildfire.tune import best_hyperparams, check_study_space, describe, make_storage, open_study, run_worker

    try:
        storage = make_storage(args.storage)
    except ValueError as error:
        parser.error(f"argument --storage: {error}")
    env_kwargs = _env_kwargs(parser, args)
    try:
        if args.show_best:
            study = open_study(storage, args.study_name)
            if not any(t.value is not None for t in study.trials):
                return _error(f"study {args.study_name!r} has no finished trial yet")
            print(json.dumps(best_hyperparams(study)))
            return 0
        if args.create_only:
            study = open_study(storage, args.study_name)
            check_study_space(study, args.preset, args.guided)
            print(f"study {study.study_name!r} ready ({len(study.trials)} trials so far)")
            return 0
        study = run_worker(
            storage,
            args.study_name,
            args.n_trials,
            timesteps=args.timesteps,
            n_envs=args.n_envs,
            eval_episodes=args.eval_episodes,
            env_kwargs=env_kwargs,
            seed=args.seed,
            threads=args.threads,
            guided=args.guided,
            preset=args.preset,
            device=args.device,
        )
    except ValueError as error:  # a study of another search space, a journal that does not replay
        return _error(str(error))
    print(describe(study))
    return 0


# ------------------------------------------------------------------------ bench
def _add_bench(commands: Any) -> None:
    from sb3_wildfire.bench import bench_dqn, bench_train, bench_vec_env

    parser = commands.add_parser(
        "bench", help="throughput of the envs and of DQN (env, the default), or time to a 0.90 MADQN (train)"
    )
    parser.add_argument("what", nargs="?", choices=["env", "train"], default="env", help="what to measure (default: env)")
    _add_device_argument(parser, "the learner (train)")
    target, preset, seed = _default(bench_train, "target"), _default(bench_train, "preset"), _default(bench_train, "seed")
    fires = _default(bench_train, "eval_episodes")
    parser.add_argument(
        "--target",
        type=_unit_float,
        default=target,
        help=f"train: the {fires}-fire score to reach, 0 to 1 (default: {target})",
    )
    parser.add_argument("--seed", type=_seed, default=seed, help=f"train: the training seed (default: {seed})")
    parser.add_argument("--preset", choices=PRESETS, default=preset, help=f"train: the hyperparameters (default: {preset})")
    seconds, timesteps = _default(bench_vec_env, "seconds"), _default(bench_dqn, "total_timesteps")
    parser.add_argument("--seconds", type=_positive_float, default=seconds, help=f"time per env figure (default: {seconds:g})")
    parser.add_argument(
        "--dqn-timesteps",
        type=_int_at_least(1000),
        default=timesteps,
        help=f"timesteps of the DQN measurement (default: {timesteps})",
    )
    n_drones = WildfireConfig().n_drones
    parser.add_argument(
        "--n-drones", type=_int_at_least(1), default=n_drones, help=f"env: drones per forest (default: {n_drones})"
    )

    def guide_flag(flag: str, **kwargs: Any) -> None:
        name = flag.removeprefix("--").replace("-", "_")
        more = "; with any guidance flag, the unguided and the guided run side by side" if name == "guide" else ""
        kwargs["help"] = f"train: {kwargs['help']} (default: {GUIDE_KWARGS[name]}){more}"
        parser.add_argument(flag, default=None, **kwargs)

    _add_guide_arguments(guide_flag)
    parser.set_defaults(handler=functools.partial(_bench, parser))


def _bench(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from sb3_wildfire.bench import (
        GRIDS,
        bench_dqn,
        bench_grid,
        bench_parallel_env,
        bench_simulator,
        bench_train,
        bench_vec_env,
    )

    if args.what == "train":
        guidance = {name: getattr(args, name) for name in _GUIDE_FLAGS if getattr(args, name) is not None}
        if not guidance:
            print(
                json.dumps(bench_train(target=args.target, seed=args.seed, preset=args.preset, device=args.device), indent=2)
            )
            return 0
        try:
            check_guidance(**guidance)
        except ValueError as error:
            parser.error(str(error))
        side_by_side = {
            "unguided": bench_train(target=args.target, seed=args.seed, preset=args.preset, device=args.device),
            "guided": bench_train(
                target=args.target, seed=args.seed, preset=args.preset, guidance=guidance, device=args.device
            ),
        }
        print(json.dumps(side_by_side, indent=2))
        return 0
    n_drones, grid = args.n_drones, WildfireConfig().grid_size
    print(f"PettingZoo ParallelEnv, {n_drones} drones, uniform random actions, one process")
    print(f"{'grid':>8} {'env steps/s':>14} {'drone-steps/s':>14}")
    for grid_size in (grid, 2 * grid):
        figures = bench_parallel_env(grid_size, n_drones, seconds=args.seconds)
        print(f"{grid_size:>8} {figures['steps_per_s']:>14,.0f} {figures['drone_steps_per_s']:>14,.0f}")
    backends = (
        ("Batched simulator", bench_simulator),
        ("Vector env (infos and auto-reset)", bench_vec_env),
        ("Vector env, SuperSuit backend (make_vec_env(wrappers=[]))", functools.partial(bench_vec_env, wrappers=[])),
    )
    for label, bench in backends:
        print()
        print(f"{label}, grid {grid}, {n_drones} drones per forest, random actions, finished forests reset")
        print(f"{'forests':>8} {'slots':>6} {'drone-steps/s':>14}")
        for n_forests in (1, 16, 64):
            figures = bench(n_forests, n_drones=n_drones, seconds=args.seconds)
            print(f"{n_forests:>8} {n_forests * n_drones:>6} {figures['drone_steps_per_s']:>14,.0f}")
    print()
    print(f"Vector env under each scenario, grid {grid}, 64 forests (the calm figure measured again beside them)")
    calm = bench_vec_env(64, n_drones=n_drones, seconds=args.seconds)
    print(f"{'scenario':>16} {'drone-steps/s':>14} {'of calm':>8} {'steps per fire':>15}")
    for scenario in scenarios.SCENARIOS:
        figures = (
            calm if scenario == "paper" else bench_vec_env(64, n_drones=n_drones, seconds=args.seconds, scenario=scenario)
        )
        print(
            f"{scenario:>16} {figures['drone_steps_per_s']:>14,.0f} "
            f"{100 * figures['drone_steps_per_s'] / calm['drone_steps_per_s']:>7.0f}% {figures['mean_fire_length']:>15.1f}"
        )
    print()
    print("Cost per cell-step by grid (nanoseconds): the simulator's step, and its temperature update alone with")
    print("BLAS on one thread (what the simulator does) and on the process's default thread count")
    print(f"{'grid':>8} {'forests':>8} {'step':>10} {'temp, 1 thread':>15} {'temp, default':>14}")
    for grid_size in GRIDS:
        figures = bench_grid(grid_size, seconds=args.seconds)
        print(
            f"{grid_size:>8} {figures['forests']:>8} {figures['step_ns_per_cell']:>10.1f} "
            f"{figures['temperature_pinned_ns_per_cell']:>15.1f} {figures['temperature_default_ns_per_cell']:>14.1f}"
        )
    forests = _default(bench_dqn, "n_envs")
    for preset in reversed(PRESETS):
        figures = bench_dqn(args.dqn_timesteps, preset=preset)
        print()
        print(f"DQN ({preset} preset), {forests} forests, {args.dqn_timesteps} timesteps, 1 torch thread")
        print(f"  slot-steps/s        {figures['timesteps_per_s']:,.0f}")
        print(f"  share in the env    {100 * figures['env_share']:.1f}%")
    return 0


# ------------------------------------------------------------------------ main
class _Parser(argparse.ArgumentParser):
    """argparse's parser, reading every negative number (``-1e3``, ``-inf``, ``-nan``) as a value, not as a flag.

    argparse takes ``-5`` and ``-.5`` for values but ``-1e3`` and ``-inf`` for unknown flags ("expected one
    argument"). No flag of ours starts with a digit, ``inf`` or ``nan``, so each such word is a value, which
    the flag's type then accepts or refuses (``-inf`` where a finite number is needed) in one line.
    Subcommands' parsers are of this class too (``add_subparsers`` makes parsers of the parser's class).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)(e[+-]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="sb3-wildfire", description="Multi-drone wildfire suppression with Stable-Baselines3.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (_add_train, _add_evaluate, _add_render, _add_baseline, _add_experiment, _add_plot, _add_tune, _add_bench):
        add(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``sb3-wildfire`` with ``argv`` (the process's arguments when ``None``); return the exit status."""
    args = _parser().parse_args(argv)
    try:
        return int(args.handler(args))
    except (ModelFileError, RunFileError, UnsafeFileError) as error:  # a missing, damaged, foreign or unsafe file
        return _error(str(error))
    except OSError as error:  # an unwritable folder, a full disk: the OS names the file
        return _error(f"could not read or write a file: {error}")


if __name__ == "__main__":
    sys.exit(main())
