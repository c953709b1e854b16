"""Argument checks used by every public function: ``TypeError`` for a wrong type, ``ValueError`` for a wrong value.

Each message names the argument, the value and what is allowed, e.g. "`n_drones` must be >= 1, got 0".
"""

from __future__ import annotations

import math
import numbers
import os
import re
import sys
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, TypeVar

T = TypeVar("T")

__all__ = [
    "DEVICES",
    "MAX_ENV_CELLS",
    "MAX_SEED",
    "MAX_THREADS",
    "check_bool",
    "check_cells",
    "check_choice",
    "check_device",
    "check_entry_name",
    "check_float",
    "check_int",
    "check_registry_name",
    "check_seed",
    "check_threads",
    "user_stacklevel",
]

#: Seeds are stored as unsigned 32-bit integers by SB3 and NumPy's legacy seeding: 0 to 2**32 - 1.
MAX_SEED = 2**32 - 1
#: Most torch threads a function or flag accepts: far above any machine's useful count, far below what
#: OpenMP refuses (tens of thousands abort in libgomp, more crash the process).
MAX_THREADS = 256

#: Most forest cells one vector env holds, its forests times ``grid_size**2`` (about 30 to 80 bytes each while
#: stepping, with the weather and the terrain: 2 to 5 GB): 64 forests of 1024 x 1024, 65,536 of 32 x 32.
MAX_ENV_CELLS = 2**26

_PACKAGE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def user_stacklevel() -> int:
    """Return the ``stacklevel`` that makes a warning point at the first caller outside the package.

    Frames of the package and of the ``__init__`` that ``dataclasses`` generates are skipped, so the warning
    names the user's call.
    """
    frame = sys._getframe(1)
    level = 1
    while frame is not None:
        code = frame.f_code
        generated = code.co_filename.startswith("<") and code.co_name == "__init__"  # the dataclass's __init__
        if not (code.co_filename.startswith(_PACKAGE) or generated):
            return level
        frame = frame.f_back  # type: ignore[assignment]
        level += 1
    return 1


def check_int(name: str, value: Any, low: int | None = None, high: int | None = None) -> int:
    """Return ``value`` as an ``int`` in ``[low, high]`` (either bound may be ``None``); bools are refused."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"`{name}` must be an int, got {value!r} of type {type(value).__name__}")
    value = int(value)
    if (low is not None and value < low) or (high is not None and value > high):
        if high is None:
            allowed = f">= {low}"
        elif low is None:
            allowed = f"<= {high}"
        else:
            allowed = f"in [{low}, {high}]"
        raise ValueError(f"`{name}` must be {allowed}, got {value}")
    return value


def check_float(
    name: str,
    value: Any,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
) -> float:
    """Return ``value`` as a finite ``float`` in ``[low, high]`` (``(low, high]`` with ``low_open``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"`{name}` must be a float, got {value!r} of type {type(value).__name__}")
    value = float(value)
    too_low = low is not None and (value <= low if low_open else value < low)
    too_high = high is not None and value > high
    if not math.isfinite(value) or too_low or too_high:
        left = "(" if low_open else "["
        if low is None and high is None:
            allowed = ""
        elif high is None:
            allowed = f" > {low}" if low_open else f" >= {low}"
        elif low is None:
            allowed = f" <= {high}"
        else:
            allowed = f" in {left}{low}, {high}]"
        raise ValueError(f"`{name}` must be a finite float{allowed}, got {value}")
    return value


def check_cells(counts: Sequence[int], grid_sizes: Sequence[int], name: str = "n_envs") -> int:
    """Return the cells of ``counts[i]`` forests of ``grid_sizes[i]`` each, or raise if above :data:`MAX_ENV_CELLS`.

    Called before anything is allocated, so a batch too large for memory is refused naming its arguments rather
    than failing (or swapping) once built.

    :param counts: the forests of each config (one config: a list of one)
    :param grid_sizes: each config's ``grid_size``
    :param name: the argument that gives the forests
    """
    cells = sum(int(count) * int(size) ** 2 for count, size in zip(counts, grid_sizes, strict=True))
    if cells > MAX_ENV_CELLS:
        terms = " + ".join(f"{count} * {size}**2" for count, size in zip(counts, grid_sizes, strict=True))
        raise ValueError(
            f"`{name}` * `grid_size`**2 must be <= {MAX_ENV_CELLS:,} cells (30 to 80 bytes each while stepping), "
            f"got {terms} = {cells:,}: use fewer forests or a smaller grid"
        )
    return cells


def check_bool(name: str, value: Any) -> bool:
    """Return ``value`` if it is a ``bool`` (``0``, ``1`` and strings are refused)."""
    if not isinstance(value, bool):
        raise TypeError(f"`{name}` must be a bool, got {value!r} of type {type(value).__name__}")
    return value


def check_seed(name: str, value: Any, *, optional: bool = True) -> int | None:
    """Return ``value`` as a seed in ``[0, 2**32 - 1]``, or ``None`` where ``optional``."""
    if value is None and optional:
        return None
    if value is None:
        raise TypeError(f"`{name}` must be an int, got None")
    return check_int(name, value, 0, MAX_SEED)


def check_threads(name: str, value: Any) -> int:
    """Return ``value`` as a thread count in ``[1, MAX_THREADS]`` (:data:`MAX_THREADS`)."""
    return check_int(name, value, 1, MAX_THREADS)


def check_choice(name: str, value: T, choices: Iterable[T]) -> T:
    """Return ``value`` if it is one of ``choices``, else raise ``ValueError`` listing them."""
    allowed = list(choices)
    if value not in allowed:
        raise ValueError(f"`{name}` must be one of {allowed}, got {value!r}")
    return value


#: The torch devices a model can train and run on, as SB3 names them (``"cuda:N"`` picks one GPU).
DEVICES = ("auto", "cpu", "cuda")


def check_device(name: str, value: Any) -> str:
    """Return ``value`` if it is ``"auto"``, ``"cpu"``, ``"cuda"`` or ``"cuda:N"`` torch can use, else raise.

    ``"auto"`` is SB3's convention (a GPU when torch sees one, else the CPU). A CUDA device torch does not
    see is refused here, where SB3 would fall back to the CPU without a word.
    """
    if not isinstance(value, str):
        raise TypeError(f"`{name}` must be a str, one of {list(DEVICES)} or 'cuda:N', got {value!r}")
    kind, _, index = value.partition(":")
    if kind not in DEVICES or (index and (kind != "cuda" or not index.isdigit())):
        raise ValueError(f"`{name}` must be one of {list(DEVICES)} or 'cuda:N', got {value!r}")
    if kind == "cuda":
        import torch

        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if int(index or 0) >= count:
            raise ValueError(
                f"`{name}` must name a CUDA device torch sees ({count} here), got {value!r}: "
                "use 'auto' (a GPU when there is one) or 'cpu'"
            )
    return value


#: What :func:`check_entry_name` accepts: the name is part of keys, tags and config values.
_ENTRY_NAME = re.compile(r"[a-z][a-z0-9_]*")


def check_entry_name(kind: str, name: Any, registry: Mapping[str, Any], overwrite: bool, used_as: str) -> str:
    """Return ``name`` for a new entry of ``registry`` (lower-case letters, digits and ``_``, starting with a letter).

    ``ValueError`` for another name, saying what it is ``used_as``, or for a name ``registry`` holds unless ``overwrite``.

    :param kind: what the registry holds, for the message (``"reward component"``)
    """
    if not isinstance(name, str) or not _ENTRY_NAME.fullmatch(name):
        raise ValueError(
            f"`name` must be lower-case letters, digits and '_', starting with a letter ({used_as}), got {name!r}"
        )
    if name in registry and not overwrite:
        raise ValueError(f"{kind} {name!r} is already registered; pass overwrite=True to replace it")
    return name


#: What :func:`check_registry_name` accepts.
_REGISTRY_NAME = re.compile(r"[a-z0-9][a-z0-9-]{0,63}")


def check_registry_name(name: Any) -> str:
    """Return ``name`` if it can name a registry entry, else raise ``ValueError``.

    The name of a scenario, heuristic or algorithm: a command-line choice and part of run-folder names, so
    ASCII lower-case letters, digits and ``-``, starting with a letter or a digit (``-h`` or ``--`` would read
    as a flag), at most 64 characters.
    """
    if not isinstance(name, str) or _REGISTRY_NAME.fullmatch(name) is None:
        raise ValueError(
            f"`name` must be ASCII lower-case letters, digits and '-', starting with a letter or a digit, "
            f"at most 64 characters, got {name!r}"
        )
    return name
