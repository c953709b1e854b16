"""Modules that moved: their old paths keep working, with a ``DeprecationWarning`` naming the new one.

Files saved by earlier versions (models, pickled envs) name classes by module path; those names resolve
through the aliases below, and the ones saved files carry resolve without a warning.
"""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["moved_module"]


def moved_module(
    old: str, new: str, *, renamed: Mapping[str, tuple[str, str]] | None = None, silent: frozenset[str] = frozenset()
) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """Return the ``__getattr__``, ``__dir__`` and ``__all__`` of the alias module ``old``, whose names now live in ``new``.

    ``__all__`` is the new module's ``__all__`` and the ``renamed`` names, so ``from old import *`` keeps
    importing what it did (with a warning per name).

    :param old: the old module path
    :param new: the module that holds the names now
    :param renamed: names that moved elsewhere or changed meaning: ``{old_name: (module, new_name)}``
    :param silent: names that saved files refer to, resolved without a warning (a user who loads an old
        file has nothing to change)
    """
    renamed = dict(renamed or {})

    def __getattr__(name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        module, target = renamed.get(name, (new, name))
        try:
            value = getattr(importlib.import_module(module), target)
        except AttributeError:
            raise AttributeError(f"module {old!r} has no attribute {name!r} (it moved to {new!r})") from None
        if name not in silent:
            warnings.warn(f"{old}.{name} is deprecated: import {target} from {module}", DeprecationWarning, stacklevel=2)
        return value

    names = sorted({*getattr(importlib.import_module(new), "__all__", ()), *renamed})

    def __dir__() -> list[str]:
        return names

    return __getattr__, __dir__, list(names)
