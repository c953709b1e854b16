"""MkDocs hook: pages made from the one source of what they show.

- ``<!-- env-card -->``: the env module's docstring, its card written once (as PettingZoo does);
- ``<!-- guidance-keywords -->``: the guidance keywords' table, from ``GUIDE_KWARGS`` and ``GUIDE_HELP``.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
from pathlib import Path
from typing import Any

MARKER = "<!-- env-card -->"
GUIDANCE_MARKER = "<!-- guidance-keywords -->"


def _guidance_table() -> str:
    config = importlib.import_module("sb3_wildfire.guidance.config")
    rows = [f"| `{name}` | `{default!r}` | {config.GUIDE_HELP[name]} |" for name, default in config.GUIDE_KWARGS.items()]
    return "\n".join(["| keyword | default | what it does |", "|---|---|---|", *rows])


def _roles() -> Any:
    """Return the docstrings' role converter (``sphinx_roles.py`` beside this file; hooks are loaded by path)."""
    spec = importlib.util.spec_from_file_location("sphinx_roles", Path(__file__).with_name("sphinx_roles.py"))
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


def on_page_markdown(markdown: str, page: Any, **kwargs: Any) -> str:
    """Replace the markers with what they stand for."""
    if MARKER in markdown:
        module = importlib.import_module("sb3_wildfire.envs.pettingzoo_env")
        roles = _roles()
        markdown = markdown.replace(MARKER, roles.convert_roles(inspect.getdoc(module) or "", roles.api_identifiers()))
    if GUIDANCE_MARKER in markdown:
        markdown = markdown.replace(GUIDANCE_MARKER, _guidance_table())
    return markdown
