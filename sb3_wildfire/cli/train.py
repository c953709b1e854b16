"""``sb3-wildfire train``: a new run or ``--resume``; a flag per setting of :class:`~sb3_wildfire.runs.RunConfig`."""

from __future__ import annotations

import argparse
import functools
import sys
from collections.abc import Callable
from typing import Any

from sb3_wildfire.cli.common import (
    ENV_FIELDS,
    add_device_argument,
    add_env_arguments,
    add_run_arguments,
    default_of,
    fail,
    int_at_least,
    parse_env_kwargs,
    run_settings,
    setting_argument,
    threads_value,
)
from sb3_wildfire.common.files import FolderInUseError
from sb3_wildfire.common.validation import MAX_THREADS
from sb3_wildfire.guidance.config import GUIDE_KWARGS
from sb3_wildfire.runs import RunConfig, RunFileError
from sb3_wildfire.runs.model_files import ModelFileError
from sb3_wildfire.runs.train import TrainingInterrupted, resume, train

__all__ = ["DEFAULT_TIMESTEPS", "GUIDE_FLAGS", "add_guide_arguments", "add_train"]


#: Timesteps of ``sb3-wildfire train`` when ``--timesteps`` is not given.
DEFAULT_TIMESTEPS = RunConfig.total_timesteps


#: The heuristic-guidance flags of ``train`` and ``bench train``, as train()'s argument names (``margin``
#: only through ``--hyperparams``).
GUIDE_FLAGS = tuple(name for name in GUIDE_KWARGS if name != "margin")


def add_train(commands: Any) -> None:
    parser = commands.add_parser("train", help="train a policy shared by all drones (default: our tuned MADQN)")
    add_run_arguments(parser)  # one flag per setting of RunConfig
    parser.add_argument("--output", default="runs", help="folder that receives the new run folder (default: ./runs)")
    parser.add_argument("--run-name", default=None, help="name of the run folder (default: ALGO_N, the first free N)")
    parser.add_argument("--resume", metavar="RUN", default=None, help="continue the run folder RUN from its last checkpoint")
    threads = default_of(train, "threads")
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
    log_interval = default_of(train, "log_interval")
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

    ``add(flag, **kwargs)`` once per keyword of :data:`GUIDE_FLAGS` (``margin`` only through ``--hyperparams``), with
    its field's ``add_argument`` keywords (:func:`~sb3_wildfire.cli.common.setting_argument`), its help without default.
    """
    for name in GUIDE_FLAGS:
        flag, kwargs = setting_argument(name)
        add(flag, **kwargs)


def _train(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    verbose = 0 if args.quiet else 2 if args.verbose else 1
    # what a new run and a resumed one take alike: how it learns and what it shows
    learning = {
        "progress_bar": args.progress_bar, "threads": args.threads, "verbose": verbose,
        "log_interval": args.log_interval, "device": args.device,
    }  # fmt: skip
    try:
        if args.resume is not None:
            given = [flag for flag, _ in map(setting_argument, run_settings(args, resumable=False))]
            given += ["--run-name"] if args.run_name is not None else []
            given += ["--" + field.name.replace("_", "-") for field in ENV_FIELDS if hasattr(args, field.name)]
            given += ["--scenario"] if args.scenario is not None else []
            if given:
                parser.error(f"argument --resume: continues the run with its own settings; drop {', '.join(given)}")
            _, run_dir = resume(args.resume, **run_settings(args, resumable=True), **learning)
        else:
            settings = run_settings(args)
            env_kwargs = parse_env_kwargs(parser, args)
            _, run_dir = train(**settings, env_kwargs=env_kwargs, output=args.output, run_name=args.run_name, **learning)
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
