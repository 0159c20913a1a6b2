"""Two JSBSim X8s in the paper's formation behind a virtual rectangle leader (plant: jsbsim).

Ideal sensing and instant links: the paper's whole controller stack (law, Sec. VI middle loop,
FBWA over RC override frames) on the flight-identified airframe. Targets from the issue tracker
for the paper's experiment: converged (10 m) within 60 s, RMS |zeta| <= 12 m over the run and
<= 5 m after 60 s (the paper's flight: 8.80 m and 8.87 m, in wind and with real sensors).
"""

from __future__ import annotations

import pyarrow.parquet as pq

from testbed.build import load_and_build
from testbed.run_dir import write_run_dir
from testbed.runner import run_built


def test_x8_formation_converges_behind_a_virtual_leader():
    built = load_and_build("x8_virtual_rectangle")
    s = run_built(built, keep_series=False).summary
    assert s["status"] == "completed"
    for agent in s["agents"]:
        assert agent["converged_at_s"] is not None and agent["converged_at_s"] <= 60.0, agent
        assert agent["rms_position_error_m"] <= 12.0, agent
        assert agent["rms_position_error_steady_m"] <= 5.0, agent
    # every block fired duration x rate times (the recorder and state blocks once more, at the end)
    blocks = s["blocks"]
    assert blocks["control"] == blocks["middle_loop"] == 300 * 10
    # the FBWA flies inside the FDMs (autopilot.fbwa: jsbsim); its Python block decodes the RC
    # frames at the rate they come (tests/test_fbwa_jsbsim.py counts the Python FBWA's 60 Hz)
    assert blocks["fbwa"] == 300 * 10
    assert blocks["recorder"] == 300 * 10 + 1


def test_x8_run_repeats_bit_for_bit(tmp_path):
    tables = []
    for k in range(2):
        built = load_and_build("x8_virtual_rectangle", duration_s=20.0)
        out = run_built(built)
        tables.append(
            pq.read_table(write_run_dir(built, out, tmp_path / f"r{k}") / "timeseries.parquet")
        )
    assert tables[0].equals(tables[1])
    assert tables[0].column("time_s").to_pylist()[-1] == 20.0


def test_a_crash_is_reported_with_the_aircraft_that_crashed():
    # give uav2 a slot 5 m below the ground (the leader flies 100 m up): it flies into it
    built = load_and_build(
        "x8_virtual_rectangle", overrides=["agents.uav2.offset_m=[-10, -10, 105]"], duration_s=60.0
    )
    out = run_built(built, keep_series=False)
    s = out.summary
    assert s["status"] in ("landed", "crashed", "lost_control")  # a shallow contact is landed
    assert s["failed"]["aircraft"] == "uav2" and s["sim_time_s"] < 60.0
