"""Faults injected on purpose (scenario ``faults:``): each ends in defined behaviour.

Every case flies the shipped paper scenario (two X8 followers, X8 leader, every environment
model on) for 160 s with one fault, and checks either that the formation recovers (every agent
still flying within 10 m for 10 s, ``summary.faults[].recovery_s``) within a stated time of the
fault clearing, or that the run ends with a named status and the aircraft that caused it.

The bounds are the recovery times measured when the tests were written (session 3 note) with
margin; for reference the fault-free formation takes, by the same measure, 28.6 s from t = 80 s
(the leader is turning a corner), 0.4 s from 63 s and 0 s from 65 s and 66 s. So GNSS outages,
one link down and a silent agent cost nothing measurable here, while losing the leader's packets
for 20 s costs about a minute (the followers fly their dead-reckoned leader, which runs straight
while the real one turns).

The numerical faults (``kind: nan``) corrupt each block's outputs in turn: the run must end
``diverged`` on that very tick, name the block, and keep its data up to that moment.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from testbed.cli import main
from testbed.scenario import NAN_BLOCKS, shipped_scenarios
from testbed.sim import all_finite, nan_like

DURATION_S = 160
W = {"start_s": 60, "end_s": 80}


def _scenario(tmp_path: Path, name: str, faults: list[dict[str, Any]], **changes: Any) -> Path:
    data = yaml.safe_load((shipped_scenarios() / "paper_2019_rectangle.yaml").read_text())
    data.update({"name": name, "duration_s": DURATION_S, "faults": faults, **changes})
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _run(tmp_path: Path, path: Path, capsys) -> tuple[int, dict[str, Any], Path]:
    out = tmp_path / "run"
    code = main(["run", str(path), "--out", str(out), "--no-rrd", "--no-tlog", "--quiet"])
    capsys.readouterr()
    return code, json.loads((out / "summary.json").read_text()), out


# (name, faults, expected status, bound on recovery_s or None, extra check)
RECOVERING = [
    ("gps_outage", [{"kind": "gps_outage", "agents": ["uav1"], **W}], 40.0),
    ("link_pair", [{"kind": "link_blackout", "between": ["uav1", "uav2"], **W}], 40.0),
    ("link_all", [{"kind": "link_blackout", **W}], 75.0),
    ("leader_link_loss", [{"kind": "leader_link_loss", **W}], 75.0),
    ("agent_silent", [{"kind": "agent_silent", "agents": ["uav2"], **W}], 40.0),
    ("agent_lost", [{"kind": "agent_lost", "agents": ["uav2"], "start_s": 60}], 15.0),
    (
        "elevon_stuck_3s",
        [{"kind": "elevon_stuck", "agents": ["uav1"], "start_s": 60, "end_s": 63}],
        15.0,
    ),
    (
        "motor_failure_5s",
        [{"kind": "motor_failure", "agents": ["uav1"], "start_s": 60, "end_s": 65}],
        70.0,
    ),
    (
        "severe_gust",
        [
            {
                "kind": "gust",
                "speed_mps": 10,
                "from_deg": 270,
                "down_mps": -4,
                "start_s": 60,
                "end_s": 66,
            }
        ],
        10.0,
    ),
]


@pytest.mark.parametrize("name, faults, bound_s", RECOVERING, ids=[c[0] for c in RECOVERING])
def test_formation_recovers_after_the_fault(tmp_path, capsys, name, faults, bound_s):
    code, summary, out = _run(tmp_path, _scenario(tmp_path, name, faults), capsys)
    assert code == 0 and summary["status"] == "completed", summary.get("failed")
    (report,) = summary["faults"]
    assert report["kind"] == faults[0]["kind"]
    assert report["recovery_s"] is not None, report
    assert 0.0 <= report["recovery_s"] <= bound_s, report
    ids = [a["id"] for a in summary["agents"]]
    if name in ("link_all", "leader_link_loss"):
        # the fault did bite: without the leader's packets the followers fly a straight-line
        # extrapolation of it while it turns, and end up far from their slots
        assert report["peak_error_m"] > 100.0, report
        table = pq.read_table(out / "timeseries.parquet").to_pydict()
        t, age = np.array(table["time_s"]), np.array(table["leader_age_s"])
        assert age[(t > 79.0) & (t < 80.0)].min() > 19.0  # no leader packet in the window
        assert age[(t > 85.0) & (t < 90.0)].max() < 1.0  # and fresh ones after it
    if name == "agent_lost":
        lost = summary["agents"][ids.index("uav2")]
        assert lost["lost_at_s"] == 60.0
        assert report["components"] == [{"agents": ["uav1"], "informed": True}]
    if name == "agent_silent":
        assert report["components"] == [{"agents": ["uav1", "uav2"], "informed": True}]
    if name in ("elevon_stuck_3s", "motor_failure_5s", "severe_gust"):
        assert report["peak_error_m"] > 12.0, report  # a real upset (fault-free: under 11 m)


ENDING = [
    ("elevon_stuck_20s", [{"kind": "elevon_stuck", "agents": ["uav1"], **W}], "crashed"),
    (
        "motor_failure_for_good",
        [{"kind": "motor_failure", "agents": ["uav1"], "start_s": 60}],
        "crashed",
    ),
]


@pytest.mark.parametrize("name, faults, status", ENDING, ids=[c[0] for c in ENDING])
def test_fault_that_downs_the_aircraft_ends_with_a_named_status(
    tmp_path, capsys, name, faults, status
):
    code, summary, out = _run(tmp_path, _scenario(tmp_path, name, faults), capsys)
    assert code == 1
    assert summary["status"] == status
    assert summary["failed"]["aircraft"] == "uav1"
    assert 60.0 < summary["failed"]["at_s"] < 80.0
    assert summary["faults"][0]["recovery_s"] is None
    table = pq.read_table(out / "timeseries.parquet").to_pydict()
    assert max(table["time_s"]) == pytest.approx(summary["sim_time_s"], abs=0.1)
    # the plots of a run that ended badly, with its fault window shaded
    assert main(["plot", str(out)]) == 0
    assert (out / "plots" / "error_norms.png").stat().st_size > 10_000


def _nan_cases() -> list[tuple[str, str]]:
    return [("jsbsim", b) for b in (*NAN_BLOCKS["jsbsim"], "leader_guidance")] + [
        ("unicycle", b) for b in NAN_BLOCKS["unicycle"]
    ]


@pytest.mark.parametrize("plant, block", _nan_cases(), ids=lambda x: str(x))
def test_nan_from_any_block_ends_the_run_on_that_tick(tmp_path, capsys, plant, block):
    faults = [{"kind": "nan", "block": block, "start_s": 3.0}]
    if plant == "jsbsim":
        path = _scenario(tmp_path, f"nan_{block}", faults, duration_s=5)
    else:
        data = yaml.safe_load((shipped_scenarios() / "unicycle_m2.yaml").read_text())
        data.update({"name": f"nan_{block}", "duration_s": 5, "faults": faults})
        path = tmp_path / "nan.yaml"
        path.write_text(yaml.safe_dump(data))
    code, summary, out = _run(tmp_path, path, capsys)
    assert code == 1
    assert summary["status"] == "diverged"
    assert summary["failed"] == {"block": block, "status": "diverged", "at_s": 3.0}
    assert summary["sim_time_s"] == 3.0
    table = pq.read_table(out / "timeseries.parquet").to_pydict()
    t = np.array(table["time_s"])
    assert t.max() == 3.0 and 0.0 in t  # the data up to that moment are kept
    before = np.array(table["zeta_norm_m"])[t < 3.0]
    assert np.isfinite(before).all()
    if plant == "jsbsim":  # the packet statistics survive the wrapped (faulty) block
        assert summary["agents"][0]["packets_sent"] > 0


def test_finite_check_and_nan_like_cover_nested_values():
    from testbed.formation import AgentStates

    states = AgentStates(
        q=np.zeros((2, 3)), q_dot=np.ones((2, 3)), s=np.ones(2), R=np.tile(np.eye(3), (2, 1, 1)),
        v=np.zeros((2, 3)),
    )  # fmt: skip
    value = (states, [1.0, np.arange(3.0)], {"x": 2.0}, b"frame", 3)
    assert all_finite(value)
    bad = nan_like(value)
    assert not all_finite(bad)
    assert np.isnan(bad[0].R).all() and bad[3] == b"frame" and bad[4] == 3
    for k in range(3):
        one = list(value)
        one[k] = nan_like(value[k])
        assert not all_finite(tuple(one)), k
    assert not all_finite(np.array([1.0, np.inf]))


def test_recovery_time_on_a_known_signal():
    """recovery_time: the first sample from which every agent stays inside for hold_s."""
    from testbed.faults import recovery_time

    t = np.arange(0.0, 50.0, 0.5)
    z = np.full((len(t), 2), 5.0)
    z[(t >= 10) & (t < 20), 0] = 30.0  # agent 0 out from 10 to 20 s
    z[(t >= 24) & (t < 26), 1] = 12.0  # agent 1 briefly out (shorter than the hold) at 24 s
    assert recovery_time(t, z, 15.0, 10.0, 3.0) == 5.0  # inside from 20 s, held to 24 s
    assert recovery_time(t, z, 15.0, 10.0, 6.0) == 11.0  # only from 26 s on
    assert recovery_time(t, z, 0.0, 10.0, 3.0) == 0.0
    z[-1, 0] = 30.0
    assert recovery_time(t, z, 30.0, 10.0, 100.0) is None  # never inside to the end


def test_losing_agents_can_cut_the_graph(tmp_path, capsys):
    """Four followers on a ring where only uav1 measures the leader: losing uav2 and uav3 (uav1's
    two neighbours) leaves uav4 in a component with no informed agent. The summary says so;
    uav1 keeps its slot; uav4 has nothing pulling it to its slot: it flies the leader's motion
    open loop, so its error is not corrected and wanders (measured: RMS 6.9 m from 80 s on, peak
    11.6 m, against uav1's 2.2 m and 4.4 m)."""
    data = yaml.safe_load((shipped_scenarios() / "x8_four_follower_v.yaml").read_text())
    data.update({
        "name": "ring_cut", "duration_s": 160,
        "environment": {"network": {"latency_ms": 20, "jitter_ms": 5}},
        "faults": [{"kind": "agent_lost", "agents": ["uav2", "uav3"], "start_s": 60}],
    })  # fmt: skip
    path = tmp_path / "ring_cut.yaml"
    path.write_text(yaml.safe_dump(data))
    code, summary, out = _run(tmp_path, path, capsys)
    assert code == 0 and summary["status"] == "completed"
    (report,) = summary["faults"]
    components = sorted(report["components"], key=lambda c: c["agents"])
    assert components == [
        {"agents": ["uav1"], "informed": True},
        {"agents": ["uav4"], "informed": False},
    ]
    table = pq.read_table(out / "timeseries.parquet").to_pydict()
    t, agent = np.array(table["time_s"]), np.array(table["agent"])
    err = np.array(table["zeta_norm_m"])
    after = t >= 80.0
    rms1 = float(np.sqrt(np.mean(err[after & (agent == "uav1")] ** 2)))
    rms4 = float(np.sqrt(np.mean(err[after & (agent == "uav4")] ** 2)))
    assert err[after & (agent == "uav1")].max() < 10.0, rms1  # uav1 still holds its slot
    assert rms4 > 1.5 * rms1, (rms1, rms4)  # uav4's error is left uncorrected
    assert summary["agents"][1]["lost_at_s"] == summary["agents"][2]["lost_at_s"] == 60.0
