"""The shipped unicycle scenarios run, converge, and repeat bit for bit."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from testbed.build import load_and_build
from testbed.run_dir import write_run_dir
from testbed.runner import WALL_CLOCK_FIELDS, run_built
from testbed.scenario import shipped_scenarios


def test_shipped_scenarios_validate_without_errors():
    names = sorted(p.stem for p in shipped_scenarios().glob("*.yaml"))
    assert {"unicycle_m2", "unicycle_m3", "unicycle_m4"} <= set(names)
    for name in names:
        load_and_build(name)


@pytest.mark.parametrize(
    ("name", "final_m"),
    [("unicycle_m3", 1.0), ("unicycle_m2", 1e-4), ("unicycle_m4", 1e-6)],
)
def test_shipped_scenario_converges(name, final_m):
    built = load_and_build(name)
    out = run_built(built, keep_series=False)
    s = out.summary
    assert s["status"] == "completed"
    assert s["sim_time_s"] == built.scenario.duration_s
    for agent in s["agents"]:
        assert agent["converged_at_s"] is not None, agent
        assert agent["final_position_error_m"] < final_m, agent
        assert agent["speed_limit_violations"] == 0


def test_m2_only_uav1_measures_the_leader_and_all_reach_their_slots():
    built = load_and_build("unicycle_m2")
    alpha = built.gains.alpha
    assert np.count_nonzero(alpha.max(axis=1)) == 1 and alpha[0, 0] > 0
    assert built.graph.n == 5 and len(built.graph.edges) == 4  # a path graph


def test_same_seed_gives_bit_identical_outputs(tmp_path):
    built = load_and_build("unicycle_m3", duration_s=30.0)
    dirs = []
    for k in range(2):
        out = run_built(load_and_build("unicycle_m3", duration_s=30.0), keep_series=True)
        dirs.append(write_run_dir(built, out, tmp_path / f"r{k}"))
    a, b = (pq.read_table(d / "timeseries.parquet") for d in dirs)
    assert a.equals(b)
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in dirs)
    for field in WALL_CLOCK_FIELDS:
        sa.pop(field), sb.pop(field)
    assert sa == sb


def test_single_agent_without_edges_runs():
    """One agent, no neighbours, on the law's own plant with exact states: it starts 53.9 m from
    its slot (the leader's start (-320, -200, -100) m; it is at (-300, -150, -100) m, offset 0),
    inside the paper's 40-80 m, with alpha = 200 against the paper's 105 and nobody to wait for,
    so it is in its slot by the paper's 40 s (Sec. VII) and stays there (converged_at_s: inside
    the threshold from then to the end). What is left then is the 10 Hz sampling of the law,
    whose commands are at most one control period old: the error stays under the distance the
    slot moves in one period, 18 m/s x 0.1 s = 1.8 m (measured: steady RMS 0.26 m, final 0.40 m).
    """
    built = load_and_build(
        "unicycle_m3",
        overrides=[
            "agents=[{id: solo, offset_m: [0, 0, 0], alpha: 200, "
            "initial: {position_m: [-300, -150, -100], speed_mps: 15}}]",
            "formation.edges=[]",
        ],
        duration_s=120.0,
    )
    out = run_built(built, keep_series=False)
    s = out.summary
    assert s["status"] == "completed"
    assert out.recorder.zeta_norm[0, 0] == pytest.approx(np.hypot(20.0, 50.0), rel=1e-12)
    agent = s["agents"][0]
    assert agent["converged_at_s"] is not None and agent["converged_at_s"] <= 40.0, agent
    one_period_m = built.scenario.leader.path.speed_mps / built.scenario.rates_hz.control  # 1.8
    assert agent["rms_position_error_steady_m"] < one_period_m, agent
    assert agent["final_position_error_m"] < one_period_m, agent
    assert s["formation"]["rms_interagent_error_m"] is None
