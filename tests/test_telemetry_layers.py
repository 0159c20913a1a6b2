"""Layer rule: telemetry is a sink that knows nothing of how a run is assembled.

Each module of :mod:`testbed.telemetry` is imported alone in a fresh interpreter, and none of
the run wiring (build, runner, blocks, assembly), the front ends (cli, batch) or the models
(plants, autopilot) may have been imported with it. The sinks get plain data
(:class:`testbed.telemetry.info.RunInfo`, made by :func:`testbed.assembly.telemetry.run_info`)
and read the recorder through :class:`testbed.telemetry.info.Samples`.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys

import pytest

FORBIDDEN = (
    "testbed.build",
    "testbed.runner",
    "testbed.recorder",
    "testbed.assembly",
    "testbed.cli",
    "testbed.batch",
    "testbed.plants",
    "testbed.autopilot",
)

MODULES = (
    "testbed.telemetry",
    "testbed.telemetry.info",
    "testbed.telemetry.session",
    "testbed.telemetry.tlog",
    "testbed.telemetry.rerun_log",
    "testbed.telemetry.plots",
)

_PROBE = """
import importlib, json, sys
importlib.import_module(sys.argv[1])
print(json.dumps(sorted(sys.modules)))
"""


def _imported_with(module: str) -> list[str]:
    """Every module in ``sys.modules`` after importing ``module`` in a fresh interpreter."""
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, module],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def _forbidden(loaded: list[str]) -> list[str]:
    return [m for m in loaded if any(m == f or m.startswith(f + ".") for f in FORBIDDEN)]


@pytest.mark.parametrize("module", MODULES)
def test_telemetry_imports_no_run_wiring(module: str) -> None:
    if module.endswith("rerun_log") and importlib.util.find_spec("rerun") is None:
        pytest.skip("rerun-sdk is not installed")
    loaded = _imported_with(module)
    assert module in loaded
    bad = _forbidden(loaded)
    assert not bad, f"importing {module} imports {bad}: telemetry must not know the run wiring"


def test_probe_sees_a_forbidden_import() -> None:
    """The check itself can fail: the run wiring shows up when it is imported."""
    assert "testbed.assembly.telemetry" in _forbidden(_imported_with("testbed.assembly.telemetry"))
