"""The ``sb3-wildfire`` command: a thin dispatcher over the package's functions.

Each subcommand has one parser (``add_parser`` with ``set_defaults(handler=...)``) and one small handler.
Defaults are read from the function or dataclass a flag configures, never written here twice, and the
learning libraries are imported inside the handlers, so ``sb3-wildfire --help`` stays fast.

One module per command group (``train``, ``models``, ``experiments``, ``tune``, ``bench``) adds its
parser and holds its handler; :mod:`sb3_wildfire.cli.common` what they share.
"""

from __future__ import annotations

import argparse
import contextlib
import re
import signal
import sys
import threading
from collections.abc import Iterator
from typing import Any

from sb3_wildfire import __version__
from sb3_wildfire.cli.bench import add_bench
from sb3_wildfire.cli.common import fail
from sb3_wildfire.cli.experiments import add_experiment, add_plot
from sb3_wildfire.cli.models import add_baseline, add_ceiling, add_evaluate, add_render
from sb3_wildfire.cli.train import add_train
from sb3_wildfire.cli.tune import add_tune
from sb3_wildfire.common.extras import MissingExtraError
from sb3_wildfire.common.files import UnsafeFileError
from sb3_wildfire.runs import RunFileError
from sb3_wildfire.runs.model_files import ModelFileError
from sb3_wildfire.runs.train import TrainingInterrupted

__all__ = ["Terminated", "main"]


class _Parser(argparse.ArgumentParser):
    """argparse's parser, reading every negative number (``-1e3``, ``-inf``, ``-nan``) as a value, not as a flag.

    argparse takes ``-5`` and ``-.5`` for values but ``-1e3`` and ``-inf`` for unknown flags ("expected one
    argument"). No flag of ours starts with a digit, ``inf`` or ``nan``, so each such word is a value, which
    the flag's type then accepts or refuses (``-inf`` where a finite number is needed) in one line.
    Subcommands' parsers are of this class too (``add_subparsers`` makes parsers of the parser's class).
    """

    #: the subcommands' action (``add_subparsers``), whose ``choices`` are the subcommands' parsers
    commands: Any = None

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)(e[+-]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


def _parser() -> _Parser:
    parser = _Parser(prog="sb3-wildfire", description="Multi-drone wildfire suppression with Stable-Baselines3.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (add_train, add_evaluate, add_render, add_baseline, add_ceiling, add_experiment, add_plot, add_tune, add_bench):
        add(commands)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the command is, so that what it was writing is cleaned up as for Ctrl-C."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextlib.contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """While active (in the main thread), SIGTERM raises :class:`Terminated`; training installs its own handler."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise Terminated(signum)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: list[str] | None = None) -> int:
    """Run ``sb3-wildfire`` with ``argv`` (the process's arguments when ``None``); return the exit status."""
    parser = _parser()
    args, unknown = parser.parse_known_args(argv)
    if unknown:  # said by the subcommand's parser, with its usage (argparse's own error shows the top level's)
        parser.commands.choices[args.command].error(f"unrecognized arguments: {' '.join(unknown)}")
    try:
        with _terminate_as_interrupt():
            return int(args.handler(args))
    except (ModelFileError, RunFileError, UnsafeFileError) as error:  # a missing, damaged, foreign or unsafe file
        return fail(str(error))
    except MissingExtraError as error:  # an algorithm or a command of an extra that is not installed
        return fail(str(error))
    except TrainingInterrupted as stop:  # SIGINT or SIGTERM in a job of `experiment` or a trial of `tune`
        print(f"sb3-wildfire {args.command}: {stop}; run the same command again to go on from it", file=sys.stderr)
        return 128 + stop.signum
    except KeyboardInterrupt as stop:  # Ctrl-C or SIGTERM outside training (which checkpoints, says how to resume)
        signum = stop.signum if isinstance(stop, Terminated) else signal.SIGINT
        by = f" by {signal.Signals(signum).name}" if signum != signal.SIGINT else ""
        print(f"sb3-wildfire {args.command}: interrupted{by}", file=sys.stderr)
        return 128 + signum
    except OSError as error:  # an unwritable folder, a full disk: the OS names the file
        return fail(f"could not read or write a file: {error}")


if __name__ == "__main__":
    sys.exit(main())
