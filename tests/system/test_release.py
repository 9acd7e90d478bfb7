"""The release's metadata: one version everywhere, the licence and the changelog."""

import re
from pathlib import Path

import grinding

ROOT = Path(__file__).resolve().parents[2]


def _PyprojectVersion() -> str:
    text = (ROOT / "pyproject.toml").read_text()
    match = re.search(r'^version\s*=\s*"([^"]+)"', text, re.MULTILINE)
    assert match, "pyproject.toml has no [project] version"
    return match.group(1)


def test_the_package_version_is_the_pyprojects():
    assert grinding.__version__ == _PyprojectVersion()


def test_the_changelog_has_a_section_for_this_version():
    text = (ROOT / "CHANGELOG.md").read_text()
    assert re.search(rf"^## \[{re.escape(grinding.__version__)}\] - \d{{4}}-\d\d-\d\d$", text,
                     re.MULTILINE), f"CHANGELOG.md has no section for {grinding.__version__}"


def test_the_licence_is_the_one_pyproject_points_at():
    assert 'license = { file = "LICENSE" }' in (ROOT / "pyproject.toml").read_text()
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("BSD 3-Clause License")
    assert "Copyright (c) 2026, The grinding authors" in text
