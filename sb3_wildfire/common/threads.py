"""One BLAS thread for the simulator's small matrix products, whatever the process's thread settings.

The temperature update is a batch of small matrix products. With BLAS free to use every core, a loaded
machine runs them many times slower than one thread does (threads wait on each other for work that
takes microseconds), and the rounding may depend on the thread count. :func:`one_blas_thread` pins the
BLAS libraries numpy and scipy loaded to one thread for the duration of a simulator step, through
threadpoolctl, and restores what was set before; the rest of the process (torch, the learner) keeps its
own settings.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["one_blas_thread"]

_controllers: list[Any] | None = None


def _blas_controllers() -> list[Any]:
    """Return threadpoolctl's controllers of the BLAS libraries loaded now (found once, after numpy is loaded)."""
    global _controllers
    if _controllers is None:
        import numpy  # noqa: F401  (its BLAS must be loaded before the libraries are listed)
        from threadpoolctl import ThreadpoolController

        _controllers = list(ThreadpoolController().select(user_api="blas").lib_controllers)
    return _controllers


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run the body with every loaded BLAS library on one thread, then restore each library's thread count."""
    changed = []
    for library in _blas_controllers():
        threads = library.get_num_threads()
        if threads != 1:
            library.set_num_threads(1)
            changed.append((library, threads))
    try:
        yield
    finally:
        for library, threads in changed:
            library.set_num_threads(threads)
