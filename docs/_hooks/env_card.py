"""MkDocs hook: pages made from the one source of what they show.

- ``<!-- env-card -->``: the env module's docstring, its card written once (as PettingZoo does);
- ``<!-- guidance-keywords -->``: the guidance keywords' table, from ``GUIDE_KWARGS`` and ``GUIDE_HELP``.
"""

from __future__ import annotations

import importlib
import inspect
from typing import Any

MARKER = "<!-- env-card -->"
GUIDANCE_MARKER = "<!-- guidance-keywords -->"


def _guidance_table() -> str:
    config = importlib.import_module("sb3_wildfire.guidance.config")
    rows = [f"| `{name}` | `{default!r}` | {config.GUIDE_HELP[name]} |" for name, default in config.GUIDE_KWARGS.items()]
    return "\n".join(["| keyword | default | what it does |", "|---|---|---|", *rows])


def on_page_markdown(markdown: str, page: Any, **kwargs: Any) -> str:
    """Replace the markers with what they stand for."""
    if MARKER in markdown:
        module = importlib.import_module("sb3_wildfire.envs.pettingzoo_env")
        markdown = markdown.replace(MARKER, inspect.getdoc(module) or "")
    if GUIDANCE_MARKER in markdown:
        markdown = markdown.replace(GUIDANCE_MARKER, _guidance_table())
    return markdown
