"""Every Python block of the documentation site runs as printed, page by page, in a scratch folder.

The home page is the README's landing page, whose training snippet (300,000 timesteps) tests/test_readme.py runs
with a shorter budget; every other page's blocks run as printed.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

DOCS = Path(__file__).parent.parent / "docs"
PAGES = sorted(
    path for path in DOCS.rglob("*.md") if "_hooks" not in path.parts and "data" not in path.parts and path.name != "index.md"
)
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
