"""Every package of the source tree is installed: pyproject.toml lists packages by hand, and a new
subpackage left out of the list installs without it (an editable install hides that; the
README's `pip install .` does not). This caught testbed.assembly, missing from the list."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_source_package_is_in_the_installed_list():
    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for p in (ROOT / "testbed").rglob("__init__.py")
        if "__pycache__" not in p.parts
    }
    assert found - listed == set(), f"not installed: {sorted(found - listed)}"
