"""Griffe extension: the docstrings' Sphinx roles (``:class:`~a.B```) as the site renders them.

The docstrings keep SB3's style (reST field lists and roles, read by IDEs and ``help()``); mkdocstrings renders
the field lists but shows inline roles as literal text. This extension rewrites each role before rendering:
a link (mkdocstrings' ``[text][identifier]``) where the target has its own entry on the API page, else the name
in code. ``~`` shows the last component only, as in Sphinx; ``:role:`text <target>``` shows ``text``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import griffe

__all__ = ["SphinxRoles", "api_identifiers", "convert_roles"]

#: A Sphinx role of the Python domain: ``:class:`~pkg.mod.Name```, ``:func:`text <pkg.f>```, ``:py:meth:`A.b```.
ROLE = re.compile(r":(?:py:)?(?:class|func|meth|data|mod|attr|exc|obj|const|ref|term):`(~?)([^`<]*?)\s*(?:<([^`>]+)>)?`")
#: The API page, whose ``::: identifier`` entries are the link targets.
API_PAGE = Path(__file__).resolve().parents[1] / "api.md"


def api_identifiers(page: Path = API_PAGE) -> frozenset[str]:
    """Return the identifiers the API page renders (each ``::: identifier`` line)."""
    return frozenset(re.findall(r"^::: (\S+)\s*$", page.read_text(), flags=re.M))


def convert_roles(text: str, known: frozenset[str] = frozenset()) -> str:
    """Return ``text`` with every Sphinx role replaced by a link to a ``known`` identifier, or by code."""

    def replace(match: re.Match[str]) -> str:
        short, name, explicit = match.groups()
        target = (explicit or name).strip().lstrip("~").removesuffix("()")
        shown = name.strip() if explicit else (target.rsplit(".", 1)[-1] if short else target)
        if explicit is None and name.strip().endswith("()") and not shown.endswith("()"):
            shown += "()"
        return f"[`{shown}`][{target}]" if target in known else f"`{shown}`"

    return ROLE.sub(replace, text)


class SphinxRoles(griffe.Extension):
    """Rewrite the Sphinx roles of every docstring Griffe loads (:func:`convert_roles`)."""

    def __init__(self) -> None:
        super().__init__()
        self.known = api_identifiers()

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = convert_roles(obj.docstring.value, self.known)
