"""The MADQN shipped with the package, for the default environment (grid 32, 5 drones)."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = ["pretrained_info", "pretrained_model_path"]

_MODEL = "madqn_grid32_drones5.zip"


def pretrained_model_path() -> Path:
    """Path of the shipped MADQN model (an SB3 ``DQN`` zip) for ``parallel_env()``'s defaults.

    Load it with ``stable_baselines3.DQN.load(pretrained_model_path())``; ``pretrained_info()`` says how it
    was trained and what it scores.
    """
    path = Path(str(resources.files("sb3_wildfire") / "data" / _MODEL))
    if not path.is_file():
        raise FileNotFoundError(f"the pretrained model is missing from the installed package ({path})")
    return path


def pretrained_info() -> dict[str, Any]:
    """How the shipped model was trained and its measured score (``madqn_grid32_drones5.json``)."""
    return json.loads((resources.files("sb3_wildfire") / "data" / "madqn_grid32_drones5.json").read_text())
