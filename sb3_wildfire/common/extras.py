"""The error for a missing optional dependency, which names the extra of this package that installs it."""

from __future__ import annotations

__all__ = ["MissingExtraError"]


class MissingExtraError(ImportError):
    """An optional dependency is not installed; the message names it and the command that installs it.

    An ``ImportError``, so ``except ImportError`` still catches it; the ``sb3-wildfire`` command prints it
    in one line and exits with status 2, as for any other bad input.
    """
