"""``autopilot.params`` reaches the FBWA that flies, whichever it is, and changes the flight.

20 s of ``x8_virtual_circle``: both followers start 50-80 m from their slots and bank hard to
close (49 deg at the default ROLL_LIMIT_DEG = 50, the paper's phi_max). With ROLL_LIMIT_DEG = 30
full stick means 30 deg, and the flown bank stays near it (measured: 31.3 deg, the overshoot of
the attitude loop) on the Python FBWA and on the FBWA inside JSBSim alike. Setting the default
explicitly gives the run without it, bit for bit.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from testbed.build import load_and_build
from testbed.run_dir import write_run_dir
from testbed.runner import run_built

DURATION_S = 20.0


def _flight(tmp_path, fbwa: str, *overrides: str) -> pa.Table:
    built = load_and_build(
        "x8_virtual_circle", [f"autopilot.fbwa={fbwa}", *overrides], duration_s=DURATION_S
    )
    out = run_built(built)
    assert out.summary["status"] == "completed"
    name = "-".join([fbwa, *overrides]).replace("=", "_")
    return pq.read_table(write_run_dir(built, out, tmp_path / name) / "timeseries.parquet")


def _max_bank_deg(table: pa.Table) -> float:
    return float(np.degrees(np.max(np.abs(table.column("roll_rad").to_numpy()))))


@pytest.mark.parametrize("fbwa", ["python", "jsbsim"])
def test_roll_limit_reaches_the_fbwa_and_caps_the_bank(tmp_path, fbwa):
    default = _flight(tmp_path, fbwa)
    assert _max_bank_deg(default) > 45.0  # the catch-up turns use most of the 50 deg
    limited = _flight(tmp_path, fbwa, "autopilot.params.ROLL_LIMIT_DEG=30")
    assert 28.0 < _max_bank_deg(limited) < 32.5
    explicit = _flight(tmp_path, fbwa, "autopilot.params.ROLL_LIMIT_DEG=50")
    assert explicit.equals(default)
