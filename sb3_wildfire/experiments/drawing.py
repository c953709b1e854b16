"""What every figure of the experiments shares: matplotlib, imported on first use, and the image written atomically."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from sb3_wildfire.common.extras import MissingExtraError
from sb3_wildfire.common.files import atomic_write

__all__ = ["pyplot", "save_figure"]


def pyplot() -> Any:
    """Return ``matplotlib.pyplot`` on the Agg backend (no display); ``MissingExtraError`` without matplotlib."""
    try:  # deferred: matplotlib is the `experiments` extra, and slow to import
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as error:
        raise MissingExtraError(
            "plotting needs matplotlib: install the `experiments` extra, pip install 'sb3-wildfire[experiments]'"
        ) from error
    return plt


def save_figure(figure: Any, path: str | os.PathLike) -> Path:
    """Write ``figure`` as an image to ``path`` (format from its suffix), atomically, and close it."""
    plt = pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda tmp: figure.savefig(tmp, dpi=120))
    plt.close(figure)
    return path
