"""The layer contracts of pyproject.toml ([tool.importlinter], checked by import-linter) hold on
the tree, and fail when a layer is crossed: a plant that imports the autopilot breaks
"plants import no controller..." (the rule session 4's FBWA system broke in jsbsim_aircraft.py).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")


def _lint(tree: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    return subprocess.run(
        [str(LINT), str(ROOT / "pyproject.toml"), "--no-cache"],
        cwd=tree, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip


def test_the_tree_keeps_every_layer_contract():
    out = _lint(ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    assert " 0 broken" in out.stdout


def test_a_plant_importing_the_autopilot_breaks_its_contract(tmp_path):
    shutil.copytree(ROOT / "testbed", tmp_path / "testbed",
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    unicycle = tmp_path / "testbed" / "plants" / "unicycle.py"
    unicycle.write_text(unicycle.read_text() + "\nfrom testbed.autopilot import fbwa  # noqa\n")
    out = _lint(tmp_path)
    assert out.returncode != 0
    assert "plants import no controller" in out.stdout
    assert "testbed.plants.unicycle -> testbed.autopilot.fbwa" in out.stdout
