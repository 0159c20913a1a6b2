"""Assumption (A1) of Theorem 1 watched in flight: the first time an agent's desired speed s_d
leaves its speed limits S_i is in the summary (``agents[].a1_violated_at_s``) with a warning,
because from then on the barrier (10)-(13) bounds nothing (a run whose speeds run off to
-3.9e4 m/s used to end ``completed`` without a word)."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq

from testbed.cli import main
from testbed.metrics import a1_violated_at

T = np.arange(0.0, 1.0, 0.1)


def test_first_sample_outside_the_open_interval():
    s_d = np.array([15, 16, 17, 18, 19, 20, 19, 18, 17, 16.0])
    assert a1_violated_at(T, s_d, 12.0, 20.0) == T[5]  # s_d = 20 is outside the open (12, 20)
    assert a1_violated_at(T, s_d, 12.0, 20.5) is None
    assert a1_violated_at(T, s_d, 15.0, 21.0) == 0.0  # s_d = s_low at the start
    assert a1_violated_at(T, s_d, -np.inf, np.inf) is None
    assert a1_violated_at(T, np.full(10, np.nan), -np.inf, np.inf) == 0.0


def _run(tmp_path, capsys, *sets: str):
    out = tmp_path / "run"
    args = ["run", "unicycle_m3", "--duration", "5", "--no-rrd", "--out", str(out), "--force"]
    for s in sets:
        args += ["--set", s]
    code = main(args)
    err = capsys.readouterr().err
    return code, json.loads((out / "summary.json").read_text()), out, err


def test_a_desired_speed_beyond_the_limit_is_reported(tmp_path, capsys):
    """unicycle_m3 with S_i = (10, 40) m/s: uav1 starts 75 m from its slot, so (7) asks for
    more than 40 m/s at t = 0 (read from the time series, independently of the summary)."""
    code, s, out, err = _run(tmp_path, capsys, "agents.uav1.speed_limits_mps=[10,40]",
                             "agents.uav2.speed_limits_mps=[10,40]")  # fmt: skip
    assert code == 0 and s["status"] == "completed"
    table = pq.read_table(out / "timeseries.parquet").to_pydict()
    agent, s_d = (np.array(table[k]) for k in ("agent", "s_d_mps"))
    uav1, uav2 = s_d[agent == "uav1"], s_d[agent == "uav2"]
    assert uav1[0] >= 40.0 and np.all((uav2 > 10.0) & (uav2 < 40.0))
    rows = {a["id"]: a for a in s["agents"]}
    assert rows["uav1"]["a1_violated_at_s"] == 0.0
    assert rows["uav2"]["a1_violated_at_s"] is None
    [line] = [w for w in s["warnings"] if w.startswith("assumption (A1) violated")]
    assert "uav1 at 0 s" in line and "uav2" not in line
    assert "assumption (A1) violated" in err
    _, quiet, _, err = _run(tmp_path, capsys, "agents.uav1.speed_limits_mps=[10,40]",
                            "warnings.ignore=[a1_violated]")  # fmt: skip
    assert not any("(A1) violated" in w for w in quiet["warnings"])
    assert "(A1) violated" not in err
    assert quiet["agents"][0]["a1_violated_at_s"] == 0.0  # silenced, still in the figures


def test_no_report_while_a1_holds(tmp_path, capsys):
    code, s, _, _ = _run(tmp_path, capsys)  # no limits: (A1) holds trivially
    assert code == 0
    assert all(a["a1_violated_at_s"] is None for a in s["agents"])
    assert not any("(A1) violated" in w for w in s["warnings"])
