"""Every Python block of the documentation site runs as printed, and every results table quotes its results pages.

Blocks run page by page, in a scratch folder. The home page is the README's landing page, whose training snippet
(300,000 timesteps) tests/test_readme.py runs with a shorter budget; every other page's blocks run as printed.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
DOCS = ROOT / "docs"
PAGES = sorted(
    path
    for path in DOCS.rglob("*.md")
    if "_hooks" not in path.parts and "data" not in path.parts and path != DOCS / "index.md"
)
RESULTS = sorted((DOCS / "results").glob("*.md"))
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def _blocks(page: Path) -> list[str]:
    return BLOCK.findall(page.read_text())


def test_the_site_has_pages_with_code():
    assert sum(len(_blocks(page)) for page in PAGES) >= 5


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("page", [page for page in PAGES if _blocks(page)], ids=lambda page: str(page.relative_to(DOCS)))
def test_the_python_blocks_of_a_page_run(page, tmp_path, monkeypatch):
    from sb3_wildfire.envs import rewards, scenarios

    monkeypatch.chdir(tmp_path)  # files a block writes land in the scratch folder
    monkeypatch.setattr(scenarios, "SCENARIOS", dict(scenarios.SCENARIOS))  # a block may register a scenario
    monkeypatch.setattr(rewards, "REWARD_COMPONENTS", dict(rewards.REWARD_COMPONENTS))  # or a reward component
    namespace: dict = {"__name__": "__docs__"}
    for number, block in enumerate(_blocks(page)):
        exec(compile(block, f"{page.name}, block {number + 1}", "exec"), namespace)


# ------------------------------------------------------------------ the summary tables quote the results pages
LINK = re.compile(r"\]\(([^)#]+\.md)(?:#[^)]*)?\)")
FIGURE = re.compile(r"\d[\d,]*(?:\.\d+)?(?: ± \d+\.\d+)?")


def _table(path: Path, header: str) -> list[list[str]]:
    """Return the rows (below the header and its rule) of the table of ``path`` that starts with ``header``."""
    text = path.read_text()
    lines = text[text.index(header) :].split("\n\n")[0].splitlines()[2:]
    return [[cell.strip() for cell in line.strip().strip("|").split("|")] for line in lines]


@pytest.mark.parametrize(
    ("path", "header", "column"),
    [
        (ROOT / "README.md", "| | this package | the paper |", 1),
        (DOCS / "index.md", "| | this package | the paper |", 1),
        (DOCS / "results" / "index.md", "| page | headline | figure |", 2),
    ],
    ids=["README", "home page", "results overview"],
)
def test_every_figure_of_a_summary_table_is_on_the_page_its_row_links_to(path, header, column):
    rows = _table(path, header)
    assert len(rows) >= 10
    for row in rows:
        target = (path.parent / LINK.search(row[0]).group(1)).resolve()
        page = target.read_text()
        figures = FIGURE.findall(row[column])
        assert figures, row
        for figure in figures:
            assert figure in page, f"{figure!r} of {path.name}'s row {row[0]!r} is not on {target.relative_to(ROOT)}"


def test_the_readme_and_the_home_page_have_one_results_table():
    header = "| | this package | the paper |"
    readme = [[cell.replace("docs/", "") for cell in row] for row in _table(ROOT / "README.md", header)]
    assert readme == _table(DOCS / "index.md", header)


def test_every_results_page_is_in_the_overview_the_old_page_and_the_nav():
    overview = (DOCS / "results" / "index.md").read_text()
    old = (DOCS / "results.md").read_text()
    nav = (ROOT / "mkdocs.yml").read_text()
    assert len(RESULTS) >= 10
    for page in RESULTS:
        assert f"results/{page.name}" in nav, page.name
        if page.name != "index.md":
            assert f"]({page.name})" in overview and f"](results/{page.name})" in old, page.name
