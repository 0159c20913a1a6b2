"""Faults injected on purpose (scenario ``faults:``): each ends in defined behaviour.

Every case flies the shipped paper scenario (two X8 followers, X8 leader, every environment
model on) for 160 s with one fault, and checks either that the formation recovers (every agent
still flying within 10 m for 10 s, ``summary.faults[].recovery_s``) within a stated time of the
fault clearing, or that the run ends with a named status and the aircraft that caused it.

A GNSS outage, one link down and a silent agent cost the formation next to nothing here: the
fault-free twin (the same scenario and seed without the fault, one run shared by the module)
needs 28.7 s by the same measure from t = 80 s, because the leader is then turning a corner, and
these faults move that by tenths of a second. So their tests check the fault against the twin:
that it acted on the channel it cuts (the estimate dead-reckons, the packets stop), that it
cleared (the channel is the twin's again), and that the recovery is the twin's within the time a
sub-metre trace can move it. Faults draw no random numbers of their own, so before a fault and
on every channel it leaves alone a run is the twin bit for bit.

For the other kinds the bounds are the recovery times measured when the tests were written
(session 3 note) with margin: losing the leader's packets for 20 s costs about a minute (the
followers fly their dead-reckoned leader, which runs straight while the real one turns).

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
from testbed.faults import recovery_time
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


class Series:
    """A run's time series as (K, n) arrays per column (agents in the scenario's order)."""

    def __init__(self, out: Path) -> None:
        table = pq.read_table(out / "timeseries.parquet").to_pydict()
        agent = np.array(table["agent"])
        self.ids = list(dict.fromkeys(table["agent"]))
        rows = [agent == a for a in self.ids]
        self.t = np.array(table["time_s"])[rows[0]]
        self.cols = {
            name: np.stack([np.array(values, dtype=float)[r] for r in rows], axis=1)
            for name, values in table.items()
            if name not in ("time_s", "agent")
        }

    def __getitem__(self, name: str) -> np.ndarray:
        return self.cols[name]

    def position(self) -> np.ndarray:
        """(K, n, 3) true positions."""
        return np.stack([self[f"q_{k}_m"] for k in (1, 2, 3)], axis=2)


@pytest.fixture(scope="module")
def twin(tmp_path_factory) -> tuple[dict[str, Any], Series]:
    """The fault-free twin of the cases below: the same scenario, seed and duration, no fault."""
    tmp = tmp_path_factory.mktemp("twin")
    out = tmp / "run"
    path = _scenario(tmp, "twin", [])
    assert main(["run", str(path), "--out", str(out), "--no-rrd", "--no-tlog", "--quiet"]) == 0
    return json.loads((out / "summary.json").read_text()), Series(out)


PAPER = yaml.safe_load((shipped_scenarios() / "paper_2019_rectangle.yaml").read_text())
CONTROL_S = 1.0 / PAPER["rates_hz"]["control"]  # the recorder's sample period, 0.1 s
NETWORK_HZ = PAPER["rates_hz"]["network"]  # each node broadcasts its state at 10 Hz
GPS_LATENCY_S = PAPER["environment"]["gps"]["latency_ms"] / 1000.0  # a fix reaches the INS then
GPS_SIGMA_M = PAPER["environment"]["gps"]["position_sigma_m"]  # 1.5 m, horizontal

# How far (m) a cleared fault may leave the aircraft from where the twin's are, from 20 s after
# it clears: under the GNSS error the law already flies with (GPS_SIGMA_M), so nothing the
# formation's own sensing could tell from noise. 20 s is more than the slowest time constant of
# the law near the slot, sqrt(nu1) / alpha_down = 500 / 31.5 = 15.9 s (eq. (15) with
# rho(zeta) ~ zeta / sqrt(nu1)). Measured: under 0.5 m.
TRACE_M = 1.0
TRACE_FROM_S = 20.0


def _shift_bound_s(t: np.ndarray, zeta: np.ndarray, recovered_at: float) -> float:
    """How far a TRACE_M offset can move the twin's recovery: the offset over the rate at which
    the twin's worst error falls through the threshold there (over +-0.5 s; measured about
    0.5 m/s at the 108.7 s corner exit, so about 2 s)."""
    worst = zeta.max(axis=1)
    k0, k1 = np.searchsorted(t, [recovered_at - 0.5 - 1e-9, recovered_at + 0.5 - 1e-9])
    rate = (worst[k0] - worst[k1]) / (t[k1] - t[k0])
    assert rate > 0.1, rate  # the twin is coming inside there, not grazing the threshold
    return TRACE_M / rate


QUIET = [  # faults the formation rides through: each is checked against the twin
    ("gps_outage", {"kind": "gps_outage", "agents": ["uav1"], **W}),
    ("link_pair", {"kind": "link_blackout", "between": ["uav1", "uav2"], **W}),
    ("agent_silent", {"kind": "agent_silent", "agents": ["uav2"], **W}),
]


@pytest.mark.parametrize("name, fault", QUIET, ids=[c[0] for c in QUIET])
def test_fault_acts_clears_and_recovers_as_the_twin(tmp_path, capsys, twin, name, fault):
    code, summary, out = _run(tmp_path, _scenario(tmp_path, name, [fault]), capsys)
    assert code == 0 and summary["status"] == "completed", summary.get("failed")
    (report,) = summary["faults"]
    assert (report["kind"], report["start_s"], report["end_s"]) == (fault["kind"], 60.0, 80.0)
    twin_summary, w = twin
    s = Series(out)
    t, start, end = s.t, W["start_s"], W["end_s"]
    assert np.array_equal(t, w.t) and s.ids == w.ids == ["uav1", "uav2"]
    before, during = t < start, (t >= start) & (t < end)

    # Before the fault the run is its twin, bit for bit; in the window the aircraft fly
    # elsewhere (by more than round-off: the fault reached the law, not only a counter).
    q, q_twin = s.position(), w.position()
    assert np.array_equal(q[before], q_twin[before])
    offset = np.linalg.norm(q - q_twin, axis=2)  # (K, n) m from the twin's aircraft
    assert offset[during].max() > 0.01, offset[during].max()

    # The fault acted on its channel, and only on it, and the channel is the twin's once it
    # cleared.
    err, err_twin = s["estimate_error_m"], w["estimate_error_m"]
    received, received_twin = s["packets_received"], w["packets_received"]
    age, age_twin = s["neighbour_age_max_s"], w["neighbour_age_max_s"]
    np.testing.assert_array_equal(s["packets_sent_to"], w["packets_sent_to"])  # all still send
    if name == "gps_outage":
        # uav1's INS dead-reckons from its last fix (59.8 s, delivered 120 ms later): its error
        # is that fix's position error plus its velocity error times the age, a straight line
        # in t, so |error|^2 is a quadratic in t to round-off. The twin takes a fix every 0.2 s,
        # each with fresh white noise (0.3 m), which no quadratic fits.
        k = (t >= start) & (t <= end + GPS_LATENCY_S)  # still on the 59.8 s fix at 80.1 s
        x = t[k] - start

        def misfit(e):  # m^2, the worst residual of the best quadratic in t through |e|^2
            return np.abs(e**2 - np.polyval(np.polyfit(x, e**2, 2), x)).max()

        assert misfit(err[k, 0]) < 1e-6 and misfit(err_twin[k, 0]) > 1.0
        back = t >= np.ceil((end + GPS_LATENCY_S) / CONTROL_S - 1e-9) * CONTROL_S - 1e-9
        np.testing.assert_allclose(err[back], err_twin[back], rtol=0, atol=1e-9)  # 80.0 s fix
        np.testing.assert_allclose(err[:, 1], err_twin[:, 1], rtol=0, atol=1e-9)  # uav2's
        np.testing.assert_array_equal(received, received_twin)  # and the radio is untouched
        np.testing.assert_array_equal(age, age_twin)
    else:
        # uav1 hears uav2 (its one neighbour) and the leader. With uav2's packets gone it hears
        # the leader alone: at most its broadcasts in the window (10 Hz x 20 s, one in flight),
        # where the twin hears both; its newest neighbour data ages through the whole window.
        cut = [0, 1] if name == "link_pair" else [0]  # receivers that lose packets
        kept = [i for i in range(2) if i not in cut]
        k0, k1 = np.searchsorted(t, [start - 1e-9, end - 1e-9])
        leader_only = NETWORK_HZ * (end - start) + 1
        got = received[k1] - received[k0]
        got_twin = received_twin[k1] - received_twin[k0]
        assert (got[cut] <= leader_only).all() and (got_twin > leader_only).all(), (got, got_twin)
        assert (age[k1 - 1, cut] >= end - start - 2 * CONTROL_S).all(), age[k1 - 1]
        assert age_twin[during].max() < 1.0
        lost = received_twin - received  # packets the blackout dropped, to each receiver
        assert (lost[t <= start] == 0).all()
        assert (lost[t >= end + CONTROL_S] == lost[-1]).all()  # none dropped once it cleared
        assert (lost[-1, cut] > 0).all() and (lost[:, kept] == 0).all()
        back = t >= end + 0.5  # five broadcasts on (the loss bursts are 2 long)
        np.testing.assert_array_equal(age[back], age_twin[back])
        np.testing.assert_array_equal(age[:, kept], age_twin[:, kept])
        np.testing.assert_allclose(err, err_twin, rtol=0, atol=1e-9)  # the GNSS is untouched
        for a, b, n_lost in zip(summary["agents"], twin_summary["agents"], lost[-1], strict=True):
            assert a["packets_sent"] == b["packets_sent"]
            assert a["packets_received"] == b["packets_received"] - n_lost
    if name == "agent_silent":
        assert report["components"] == [{"agents": ["uav1", "uav2"], "informed": True}]

    # Once it cleared, the fault leaves a trace under the GNSS error, and the formation
    # recovers when the twin does, within the time such a trace can move the twin's recovery.
    assert offset[t >= end + TRACE_FROM_S].max() < TRACE_M, offset[t >= end + TRACE_FROM_S].max()
    metrics = PAPER["metrics"]
    threshold, hold = metrics["convergence_threshold_m"], metrics.get("recovery_hold_s", 10.0)
    twin_recovery = recovery_time(w.t, w["zeta_norm_m"], end, threshold, hold)
    assert twin_recovery is not None and report["recovery_s"] is not None, report
    margin = _shift_bound_s(w.t, w["zeta_norm_m"], end + twin_recovery)
    assert abs(report["recovery_s"] - twin_recovery) <= margin, (report, twin_recovery, margin)


# (name, faults, expected status, bound on recovery_s or None, extra check)
RECOVERING = [
    ("link_all", [{"kind": "link_blackout", **W}], 75.0),
    ("leader_link_loss", [{"kind": "leader_link_loss", **W}], 75.0),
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
