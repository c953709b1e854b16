"""MkDocs hook: the environment page is the env module's docstring, its card written once (as PettingZoo does)."""

from __future__ import annotations

import importlib
import inspect
from typing import Any

MARKER = "<!-- env-card -->"


def on_page_markdown(markdown: str, page: Any, **kwargs: Any) -> str:
    """Replace :data:`MARKER` with the docstring of :mod:`sb3_wildfire.envs.pettingzoo_env`."""
    if MARKER not in markdown:
        return markdown
    module = importlib.import_module("sb3_wildfire.envs.pettingzoo_env")
    return markdown.replace(MARKER, inspect.getdoc(module) or "")
