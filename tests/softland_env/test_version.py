"""One version number: pyproject reads ``softland_env.__version__`` (setuptools' dynamic version),
so the installed distribution's metadata and the package agree."""

import importlib.metadata
import re
import sys
from pathlib import Path

import pytest

import softland_env

ROOT = Path(__file__).resolve().parents[2]


def test_installed_metadata_matches_the_package() -> None:
    assert re.fullmatch(r"\d+\.\d+\.\d+", softland_env.__version__)
    assert importlib.metadata.version("softland") == softland_env.__version__


@pytest.mark.skipif(sys.version_info < (3, 11), reason="tomllib is Python 3.11+")
def test_pyproject_declares_no_second_version() -> None:
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"]
    assert "version" in project["project"]["dynamic"]
    dynamic = project["tool"]["setuptools"]["dynamic"]["version"]
    assert dynamic == {"attr": "softland_env.__version__"}


def test_changelog_has_a_section_for_the_version() -> None:
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert f"## [{softland_env.__version__}]" in changelog
