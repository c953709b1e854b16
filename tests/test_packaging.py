"""The built wheel and sdist: built without a warning, holding every data file; the changelog and the version agree."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

import sb3_wildfire

ROOT = Path(__file__).resolve().parents[1]
#: The files of the repository that must be inside the wheel, under the package's paths.
DATA = {
    **{
        f"sb3_wildfire/data/{file.relative_to(ROOT / 'sb3_wildfire' / 'data')}": file
        for file in (ROOT / "sb3_wildfire" / "data").rglob("*")
        if file.is_file()
    },
    **{
        f"sb3_wildfire/zoo_configs/{file.relative_to(ROOT / 'zoo_configs')}": file
        for file in (ROOT / "zoo_configs").rglob("*.yml")
    },
    "sb3_wildfire/py.typed": ROOT / "sb3_wildfire" / "py.typed",
}
#: Lines of setuptools' output that say "warning" about the machine, not the project (PYTHONDONTWRITEBYTECODE).
_MACHINE_NOTES = re.compile(r"byte-compiling is disabled")


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """Build the wheel and the sdist from a copy of the repository (nothing is written into the checkout)."""
    source = tmp_path_factory.mktemp("source") / "sb3-wildfire"
    nested = shutil.ignore_patterns(".git", ".venv", "*.egg-info", "__pycache__", ".*_cache")
    top = {"build", "dist", "site", "runs"}  # the checkout's outputs, not sb3_wildfire/runs

    def ignored(folder: str, names: list[str]) -> set[str]:
        return set(nested(folder, names)) | ({name for name in names if name in top} if Path(folder) == ROOT else set())

    shutil.copytree(ROOT, source, ignore=ignored)
    out = tmp_path_factory.mktemp("dist")
    result = subprocess.run(
        [sys.executable, "-m", "build", "--wheel", "--sdist", "--no-isolation", "--outdir", str(out), str(source)],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONWARNINGS": "always"},
        check=False,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return out, result.stdout + result.stderr


def test_the_build_prints_no_warning(built):
    _, output = built
    warnings = [
        line for line in output.splitlines() if re.search(r"warn|deprecat", line, re.I) and not _MACHINE_NOTES.search(line)
    ]
    assert warnings == []


def test_the_wheel_holds_every_data_file_and_the_licence(built):
    out, _ = built
    (wheel,) = out.glob("*.whl")
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        for name, file in DATA.items():
            assert name in names, name
            assert archive.read(name) == file.read_bytes(), name
    assert any(name.endswith(".dist-info/licenses/LICENSE") for name in names)
    assert any(name.startswith("sb3_wildfire/callbacks/") for name in names)
    metadata = next(name for name in names if name.endswith(".dist-info/METADATA"))
    with zipfile.ZipFile(wheel) as archive:
        text = archive.read(metadata).decode()
    assert "License-Expression: MIT" in text and f"Version: {sb3_wildfire.__version__}" in text


def test_the_sdist_holds_the_zoo_configs_and_the_data(built):
    out, _ = built
    (sdist,) = out.glob("*.tar.gz")
    with tarfile.open(sdist) as archive:
        names = {name.split("/", 1)[1] for name in archive.getnames() if "/" in name}
    for file in (ROOT / "zoo_configs").rglob("*.yml"):
        assert str(file.relative_to(ROOT)) in names
    for file in (ROOT / "sb3_wildfire" / "data").rglob("*"):
        if file.is_file():
            assert str(file.relative_to(ROOT)) in names


def test_the_zoo_configs_are_found_from_the_package():
    from sb3_wildfire.zoo import config_file

    assert config_file("dqn").read_bytes() == (ROOT / "zoo_configs" / "dqn.yml").read_bytes()
    assert config_file("dqn", paper=True).read_bytes() == (ROOT / "zoo_configs" / "paper" / "dqn.yml").read_bytes()
    with pytest.raises(ValueError, match=r"`name` must be one of \[.*'dqn'.*\], got 'dqm'"):
        config_file("dqm")


def test_the_version_is_the_changelogs_latest_release_and_no_release_repeats_a_heading():
    text = (ROOT / "CHANGELOG.md").read_text()
    releases = re.split(r"^## ", text, flags=re.M)[1:]
    latest = re.match(r"\[([^\]]+)\]", releases[0]).group(1)
    assert latest == sb3_wildfire.__version__
    for release in releases:
        headings = re.findall(r"^### (.+)$", release, flags=re.M)
        assert len(headings) == len(set(headings)), (release.splitlines()[0], headings)
    citation = (ROOT / "CITATION.cff").read_text()
    assert f"version: {sb3_wildfire.__version__}" in citation


def test_no_file_of_the_package_is_ignored_by_git():
    """A file git ignores is missing from every clone (and from CI): none of the package's may be."""
    if not (ROOT / ".git").exists() or shutil.which("git") is None:
        pytest.skip("not a git checkout")
    folders = [ROOT / "sb3_wildfire", ROOT / "callbacks", ROOT / "zoo_configs", ROOT / "tests", ROOT / "docs"]
    files = [
        str(path.relative_to(ROOT))
        for folder in folders
        for path in folder.rglob("*")
        if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc"
    ]
    result = subprocess.run(
        ["git", "check-ignore", "--no-index", "--stdin"], input="\n".join(files), capture_output=True, text=True, cwd=ROOT
    )
    assert result.returncode in (0, 1), result.stderr
    assert result.stdout.split() == []
