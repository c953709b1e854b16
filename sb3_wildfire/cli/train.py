"""``sb3-wildfire train``: a new run or ``--resume``; every flag's default is ``train()``'s own."""

from __future__ import annotations

import argparse
import functools
import inspect
import sys
from collections.abc import Callable
from typing import Any

from sb3_wildfire.algos import PRESETS, algo_names
from sb3_wildfire.cli.common import (
    ENV_FIELDS,
    add_device_argument,
    add_env_arguments,
    default_of,
    fail,
    float_value,
    hyperparams_value,
    int_at_least,
    non_negative_float,
    parse_env_kwargs,
    seed_value,
    threads_value,
    unit_float,
)
from sb3_wildfire.common.validation import MAX_THREADS
from sb3_wildfire.guidance.config import GUIDE_HELP, GUIDE_KWARGS, guide_names
from sb3_wildfire.runs import RunFileError
from sb3_wildfire.runs.model_files import ModelFileError
from sb3_wildfire.runs.train import train

__all__ = ["DEFAULT_TIMESTEPS", "GUIDE_FLAGS", "add_guide_arguments", "add_train"]


#: Timesteps of ``sb3-wildfire train`` when ``--timesteps`` is not given.
DEFAULT_TIMESTEPS = inspect.signature(train).parameters["total_timesteps"].default


#: The heuristic-guidance flags of ``train`` and ``bench train``, as train()'s argument names (``margin``
#: only through ``--hyperparams``).
GUIDE_FLAGS = tuple(name for name in GUIDE_KWARGS if name != "margin")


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
    "init_model",
    *GUIDE_FLAGS,
)


def add_train(commands: Any) -> None:
    parser = commands.add_parser("train", help="train a policy shared by all drones (default: our tuned MADQN)")
    default = default_of

    def new_run(flag: str, **kwargs: Any) -> None:
        name = flag.removeprefix("--").replace("-", "_")
        kwargs["help"] += f" (default: {default(train, name)})"
        parser.add_argument(flag, default=None, **kwargs)

    new_run("--algo", choices=algo_names(), help="algorithm")
    new_run(
        "--preset",
        choices=PRESETS,
        help="hyperparameters: tuned (ours: each algorithm's own, the best of a random search of the same budget) "
        "or paper (the paper's settings for DQN's family; the paper's network on the libraries' defaults for the others)",
    )
    new_run("--n-envs", type=int_at_least(1), help="forests stepped together")
    parser.add_argument(
        "--timesteps",
        type=int_at_least(1),
        default=None,
        help=f"total timesteps, one per drone per step (default: {DEFAULT_TIMESTEPS}; with --resume: the run's own)",
    )
    new_run("--seed", type=seed_value, help="seed of the model and the training fires")
    parser.add_argument("--output", default="runs", help="folder that receives the new run folder (default: ./runs)")
    new_run("--run-name", help="name of the run folder (ALGO_N, the first free N, when None)")
    new_run("--checkpoint-freq", type=int_at_least(0), help="timesteps between checkpoints, 0 for none")
    new_run("--keep-checkpoints", type=int_at_least(1), help="how many of the newest checkpoints are kept")
    new_run("--eval-freq", type=int_at_least(0), help="timesteps between evaluations, 0 for none")
    new_run("--eval-episodes", type=int_at_least(1), help="fires per evaluation")
    new_run("--stop-score", type=float_value, help="stop once an evaluation reaches this mean score")
    new_run("--hyperparams", type=hyperparams_value, help="JSON object (or file) updating the preset's keyword arguments")
    new_run(
        "--init-model",
        metavar="FILE",
        help="start from this model's policy (same algorithm and network; fresh buffer, schedules and exploration)",
    )
    add_guide_arguments(new_run)
    parser.add_argument("--resume", metavar="RUN", default=None, help="continue the run folder RUN from its last checkpoint")
    threads = default(train, "threads")
    parser.add_argument(
        "--threads", type=threads_value, default=threads, help=f"torch threads, 1 to {MAX_THREADS} (default: {threads})"
    )
    parser.add_argument(
        "--progress-bar",
        action=argparse.BooleanOptionalAction,
        default=sys.stderr.isatty(),
        help="show a progress bar (default: on a terminal)",
    )
    add_device_argument(parser, "the learner (also with --resume)")
    log_interval = default(train, "log_interval")
    parser.add_argument(
        "--log-interval",
        type=int_at_least(0),
        default=log_interval,
        metavar="FIRES",
        help=f"fires between SB3's console tables (0: none; default: {log_interval})",
    )
    loudness = parser.add_mutually_exclusive_group()
    loudness.add_argument("--quiet", action="store_true", help="print only the run folder")
    loudness.add_argument(
        "--verbose", action="store_true", help="also a line per 100 fires and each evaluation's spread of scores"
    )
    add_env_arguments(parser, mixed=True)  # --grid-size 24 32 --n-drones 2 5: one model on a mix of configs
    parser.set_defaults(handler=functools.partial(_train, parser))


def add_guide_arguments(add: Callable[..., None]) -> None:
    """Add the heuristic-guidance flags (:mod:`sb3_wildfire.guidance`; with any of them, DQN and QR-DQN are guided).

    One flag per keyword of :data:`GUIDE_FLAGS` (``margin`` only through ``--hyperparams``), its help from
    :data:`~sb3_wildfire.guidance.config.GUIDE_HELP`.
    """
    kinds: dict[str, dict[str, Any]] = {
        "guide": {"choices": guide_names()},
        "guide_fraction": {"type": unit_float},
        "guide_decay": {"type": non_negative_float},
        "demo_fires": {"type": int_at_least(0)},
        "protect_demos": {"action": argparse.BooleanOptionalAction},
        "margin_weight": {"type": non_negative_float},
        "pretrain_steps": {"type": int_at_least(0)},
    }
    for name in GUIDE_FLAGS:
        add("--" + name.replace("_", "-"), help=GUIDE_HELP[name].replace("%", "%%"), **kinds[name])


def _train(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from sb3_wildfire.common.files import FolderInUseError
    from sb3_wildfire.runs.train import TrainingInterrupted, resume

    verbose = 0 if args.quiet else 2 if args.verbose else 1
    # what a new run and a resumed one take alike: how it learns and what it shows
    learning = {
        "progress_bar": args.progress_bar, "threads": args.threads, "verbose": verbose,
        "log_interval": args.log_interval, "device": args.device,
    }  # fmt: skip
    given = [name for name in _NEW_RUN_ONLY if getattr(args, name) is not None]
    given += [field.name for field in ENV_FIELDS if hasattr(args, field.name)]
    given += ["scenario"] if args.scenario is not None else []
    try:
        if args.resume is not None:
            if given:
                flags = ", ".join("--" + name.replace("_", "-") for name in given)
                parser.error(f"argument --resume: continues the run with its own settings; drop {flags}")
            _, run_dir = resume(args.resume, total_timesteps=args.timesteps, **learning)
        else:
            chosen = {name: getattr(args, name) for name in _NEW_RUN_ONLY if getattr(args, name) is not None}
            if args.timesteps is not None:
                chosen["total_timesteps"] = args.timesteps
            _, run_dir = train(**chosen, env_kwargs=parse_env_kwargs(parser, args), output=args.output, **learning)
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
        return fail(str(error))
    print(run_dir)
    return 0
