"""The summary's safety figures (minimum separation between aircraft, per pair, time below the
separation threshold, follower-leader distance), the separation figure, and lost agents.

Every expected figure is computed here by brute force (explicit Python loops over the rows of
``timeseries.parquet``, or over a synthetic history, and over every pair with ``math.dist``),
independently of the vectorised code in testbed.metrics. The scenarios are built so that the
answer is also known analytically: q_i - q_j = R_g (d_i - d_j) + zeta_i - zeta_j, so
| ||q_i - q_j|| - ||d_i - d_j|| | <= ||zeta_i|| + ||zeta_j|| at every sample.
"""

from __future__ import annotations

import json
import math
import shutil
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from testbed import bus as keys
from testbed import metrics
from testbed.build import load_and_build
from testbed.cli import main
from testbed.formation import AgentStates
from testbed.recorder import Recorder
from testbed.runner import summarise
from testbed.sim import RunResult
from testbed.telemetry.plots import load_run, make_plots, separation_series

# Three planar unicycles behind a virtual leader on a straight line. uav1's and uav2's slots are
# 2 m apart (d_1 - d_2 = [0, -2]) and uav2 starts on the far side of uav1, so it crosses uav1's
# track on its way in; uav3's slot is far from both.
CLOSE = """\
name: close_pair
seed: 1
duration_s: 40
plant: unicycle
dimension: 2
rates_hz: {physics: 100, control: 10}
leader:
  kind: virtual
  path: {type: line, speed_mps: 15, start_m: [0, 0], direction: [1, 0]}
agents:
  - {id: uav1, offset_m: [-10, 10], alpha: 20,
     initial: {position_m: [-40, 25], speed_mps: 14, heading_deg: 10}}
  - {id: uav2, offset_m: [-10, 12], alpha: 20,
     initial: {position_m: [-55, -5], speed_mps: 16, heading_deg: -15}}
  - {id: uav3, offset_m: [-30, -15], alpha: 20,
     initial: {position_m: [-60, -40], speed_mps: 15, heading_deg: 20}}
formation:
  edges: [[uav1, uav2], [uav2, uav3], [uav1, uav3]]
  beta: 20
  gamma: 1.0
  eta: 0.003
  nu1: 2500
  nu2: 1
metrics: {convergence_threshold_m: 1, steady_after_s: 30}
"""
# The counterpart: uav2's slot 20 m from uav1's, and it starts on its own side.
APART = CLOSE.replace("name: close_pair", "name: apart_pair").replace(
    "offset_m: [-10, 12]", "offset_m: [-10, 30]").replace(
    "position_m: [-55, -5]", "position_m: [-55, 45]")  # fmt: skip
THRESHOLD_M = 5.0  # metrics.separation_threshold_m's default
CLOSE_PAIR_OFFSET_M = 2.0
APART_PAIR_OFFSET_M = 20.0


def _run(tmp: Path, name: str, text: str, *extra: str) -> Path:
    source = tmp / f"{name}.yaml"
    source.write_text(text)
    out = tmp / name
    code = main(["run", str(source), "--out", str(out), "--quiet", "--no-rrd", "--no-tlog",
                 *extra])  # fmt: skip
    assert code == 0
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("separation")
    return {"close": _run(tmp, "close", CLOSE), "apart": _run(tmp, "apart", APART)}


@pytest.fixture(scope="module")
def aircraft_run(tmp_path_factory):
    """5 s of the paper scenario: two X8 followers and the X8 leader."""
    tmp = tmp_path_factory.mktemp("separation_x8")
    out = tmp / "x8"
    code = main(["run", "paper_2019_rectangle", "--duration", "5", "--out", str(out), "--quiet",
                 "--no-rrd", "--no-tlog"])  # fmt: skip
    assert code == 0
    return out


# ---------------------------------------------------------------------------------------------
# The brute force


def _samples_from_parquet(run_dir: Path) -> tuple[list[float], list[dict[str, tuple]], list]:
    """(times, [{agent: position}] per time, [leader position] per time), row by row."""
    rows = pq.read_table(run_dir / "timeseries.parquet").to_pylist()
    m = sum(1 for k in rows[0] if k.startswith("q_") and k[2:-2].isdigit() and k.endswith("_m"))
    by_time: dict[float, dict[str, tuple]] = defaultdict(dict)
    leader: dict[float, tuple] = {}
    for row in rows:
        t = row["time_s"]
        by_time[t][row["agent"]] = tuple(row[f"q_{a + 1}_m"] for a in range(m))
        leader[t] = tuple(row[f"q_g_{a + 1}_m"] for a in range(m))
    times = sorted(by_time)
    return times, [by_time[t] for t in times], [leader[t] for t in times]


def _brute_force(times, positions, leader, ids, leader_aircraft, lost_at, threshold):
    """Every safety figure by explicit loops: a sample stands for the time to the next one."""
    pair_min: dict[tuple[str, str], tuple[float, float]] = {}
    pair_below: dict[tuple[str, str], float] = defaultdict(float)
    any_below = 0.0
    lead_min: dict[str, tuple[float, float]] = {}
    for k, t in enumerate(times):
        dt = times[k + 1] - t if k + 1 < len(times) else 0.0
        members = [(i, positions[k][i]) for i in ids if t <= lost_at.get(i, math.inf) + 1e-9]
        for i, p in members:
            d = math.dist(p, leader[k])
            if i not in lead_min or d < lead_min[i][0]:
                lead_min[i] = (d, t)
        if leader_aircraft:
            members.append(("leader", leader[k]))
        below_now = False
        for a in range(len(members)):
            for b in range(a + 1, len(members)):
                key = (members[a][0], members[b][0])
                d = math.dist(members[a][1], members[b][1])
                if key not in pair_min or d < pair_min[key][0]:
                    pair_min[key] = (d, t)
                if d < threshold:
                    pair_below[key] += dt
                    below_now = True
        if below_now:
            any_below += dt
    return pair_min, pair_below, any_below, lead_min


def _check_against(summary, pair_min, pair_below, any_below, lead_min):
    safety = summary["safety"]
    got = {tuple(p["pair"]): p for p in safety["pairs"]}
    assert set(got) == set(pair_min)
    for key, (d, t) in pair_min.items():
        assert got[key]["min_separation_m"] == pytest.approx(d, rel=1e-12, abs=1e-12)
        assert got[key]["at_s"] == pytest.approx(t)
        assert got[key]["time_below_separation_threshold_s"] == pytest.approx(
            pair_below.get(key, 0.0), abs=1e-9)  # fmt: skip
    closest = min(pair_min, key=lambda key: pair_min[key][0])
    assert safety["min_separation_m"] == pytest.approx(pair_min[closest][0], rel=1e-12)
    assert safety["min_separation_pair"] == list(closest)
    assert safety["min_separation_at_s"] == pytest.approx(pair_min[closest][1])
    assert safety["time_below_separation_threshold_s"] == pytest.approx(any_below, abs=1e-9)
    nearest = min(lead_min, key=lambda i: lead_min[i][0])
    assert safety["min_leader_distance_m"] == pytest.approx(lead_min[nearest][0], rel=1e-12)
    assert safety["min_leader_distance_agent"] == nearest
    assert safety["min_leader_distance_at_s"] == pytest.approx(lead_min[nearest][1])
    for row in summary["agents"]:
        mine = {k: v for k, v in pair_min.items() if row["id"] in k}
        if not mine:
            assert row["min_separation_m"] is None
            continue
        best = min(mine, key=lambda k: mine[k][0])
        assert row["min_separation_m"] == pytest.approx(mine[best][0], rel=1e-12)
        assert row["min_separation_to"] == next(i for i in best if i != row["id"])
        assert row["min_leader_distance_m"] == pytest.approx(lead_min[row["id"]][0], rel=1e-12)
        assert row["min_leader_distance_at_s"] == pytest.approx(lead_min[row["id"]][1])


def _summary(run_dir: Path) -> dict:
    return json.loads((run_dir / "summary.json").read_text())


# ---------------------------------------------------------------------------------------------
# Runs


@pytest.mark.parametrize("name", ["close", "apart"])
def test_unicycle_figures_match_brute_force_over_the_parquet(runs, name):
    summary = _summary(runs[name])
    ids = [a["id"] for a in summary["agents"]]
    times, positions, leader = _samples_from_parquet(runs[name])
    assert len(times) == 401  # 40 s at 10 Hz, both ends
    expected = _brute_force(times, positions, leader, ids, False, {}, THRESHOLD_M)
    _check_against(summary, *expected)
    # a virtual leader is a point, not an aircraft: no pair has it
    assert all("leader" not in p["pair"] for p in summary["safety"]["pairs"])
    assert summary["safety"]["separation_threshold_m"] == THRESHOLD_M


def test_two_followers_brought_within_3_m_are_reported(runs):
    summary = _summary(runs["close"])
    safety = summary["safety"]
    assert safety["min_separation_pair"] == ["uav1", "uav2"]
    assert 0.0 < safety["min_separation_m"] < 3.0
    # analytic: at the last sample ||q_1 - q_2|| <= ||d_1 - d_2|| + ||zeta_1|| + ||zeta_2||,
    # and the minimum is no larger than any sample
    z1, z2 = (a["final_position_error_m"] for a in summary["agents"][:2])
    assert z1 + z2 < 0.1  # converged (a straight-line leader: the error vanishes)
    assert safety["min_separation_m"] <= CLOSE_PAIR_OFFSET_M + z1 + z2
    # 2 m apart after convergence: below the 5 m threshold for most of the run; uav3 (slot 29 m
    # and 32 m away) never is, so the run's time below is uav1-uav2's
    pairs = {p["id"]: p for p in safety["pairs"]}
    assert pairs["uav1-uav2"]["time_below_separation_threshold_s"] > 20.0
    assert pairs["uav1-uav3"]["time_below_separation_threshold_s"] == 0.0
    assert safety["time_below_separation_threshold_s"] == pytest.approx(
        pairs["uav1-uav2"]["time_below_separation_threshold_s"])  # fmt: skip


def test_followers_that_stay_apart_report_about_their_offset_distance(runs):
    summary = _summary(runs["apart"])
    safety = summary["safety"]
    assert safety["min_separation_pair"] == ["uav1", "uav2"]
    z1, z2 = (a["final_position_error_m"] for a in summary["agents"][:2])
    assert safety["min_separation_m"] <= APART_PAIR_OFFSET_M + z1 + z2
    # lower bound: min over samples of ||d_1 - d_2|| - ||zeta_1|| - ||zeta_2|| (parquet norms)
    rows = pq.read_table(runs["apart"] / "timeseries.parquet").to_pylist()
    norms = defaultdict(dict)
    for row in rows:
        norms[row["time_s"]][row["agent"]] = row["zeta_norm_m"]
    bound = min(APART_PAIR_OFFSET_M - z["uav1"] - z["uav2"] for z in norms.values())
    assert safety["min_separation_m"] >= bound
    assert safety["min_separation_m"] == pytest.approx(APART_PAIR_OFFSET_M, abs=1.0)
    assert safety["time_below_separation_threshold_s"] == 0.0


def test_aircraft_leader_is_one_of_the_aircraft(aircraft_run):
    summary = _summary(aircraft_run)
    ids = [a["id"] for a in summary["agents"]]
    times, positions, leader = _samples_from_parquet(aircraft_run)
    expected = _brute_force(times, positions, leader, ids, True, {}, THRESHOLD_M)
    _check_against(summary, *expected)
    pairs = [tuple(p["pair"]) for p in summary["safety"]["pairs"]]
    assert pairs == [("uav1", "uav2"), ("uav1", "leader"), ("uav2", "leader")]
    # the follower-leader pair is the follower's leader distance
    by_id = {p["id"]: p for p in summary["safety"]["pairs"]}
    for row in summary["agents"]:
        assert by_id[f"{row['id']}-leader"]["min_separation_m"] == row["min_leader_distance_m"]


def test_the_separation_figure_shows_the_summary_figures(runs, aircraft_run):
    for run_dir in (runs["close"], aircraft_run):
        written = make_plots(run_dir, only=("separation.png",))
        assert written == [run_dir / "plots" / "separation.png"]
        assert written[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        series = separation_series(load_run(run_dir))
        safety = _summary(run_dir)["safety"]
        assert series.labels == [p["id"] for p in safety["pairs"]]
        assert float(np.nanmin(series.pairs)) == pytest.approx(safety["min_separation_m"],
                                                               rel=1e-12)  # fmt: skip
        assert float(np.nanmin(series.leader)) == pytest.approx(safety["min_leader_distance_m"],
                                                                rel=1e-12)  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Lost agents (a synthetic history fed through the recorder)

DT = 0.1
T = np.round(np.arange(0, 100.0 + DT / 2, DT), 10)
LEADER_AT = (0.0, -5.0)


def _history(t: float) -> dict[str, tuple[float, float]]:
    """uav1 and uav2 hold still 10 m apart on the e1 axis; uav3 comes down the e2 axis from
    50 m, at 0.4 m/s to 30 m by 50 s (when it is lost), then at 0.59 m/s to 0.5 m from uav1 at
    100 s (never nearer than 10 m to uav2)."""
    y3 = 50.0 - 0.4 * t if t <= 50.0 else 30.0 - 0.59 * (t - 50.0)
    return {"uav1": (0.0, 0.0), "uav2": (10.0, 0.0), "uav3": (0.0, y3)}


def _fed(tmp_path, lost: bool, threshold_m: float | None = None):
    data = yaml.safe_load(CLOSE)
    data["duration_s"] = 100
    if threshold_m is not None:
        data["metrics"]["separation_threshold_m"] = threshold_m
    path = tmp_path / "close.yaml"
    path.write_text(yaml.safe_dump(data))
    built = load_and_build(str(path))
    n, m = built.graph.n, 2
    rec = Recorder(built.d, 1, len(T), 100.0, keep_series=False)
    leader = (np.array(LEADER_AT), np.zeros(m), np.zeros(m), np.eye(m), np.zeros((m, m)),
              np.zeros((m, m)))  # fmt: skip
    for k, t in enumerate(T):
        q = np.array([_history(float(t))[i] for i in built.graph.ids])
        states = AgentStates(
            q,
            np.zeros((n, m)),
            np.full(n, 15.0),
            np.tile(np.eye(m), (n, 1, 1)),
            np.tile(np.eye(m)[0], (n, 1)),
        )
        bus = {keys.AGENTS: states, keys.LEADER: leader}
        if lost:  # as the fault block puts it: inf until the loss, then the time of the loss
            bus[keys.RECORD_LOST_AT] = np.array([np.inf, np.inf, 50.0 if t >= 50.0 else np.inf])
        rec.step(k, float(t), bus)
    return summarise(built, RunResult("completed", 10000, 100.0), rec, 1.0)


@pytest.mark.parametrize("lost", [False, True], ids=["all_fly", "uav3_lost_at_50s"])
def test_a_lost_agent_stops_counting_after_its_loss(tmp_path, lost):
    summary = _fed(tmp_path, lost)
    times = [float(t) for t in T]
    positions = [_history(t) for t in times]
    leader = [LEADER_AT] * len(times)
    lost_at = {"uav3": 50.0} if lost else {}
    expected = _brute_force(times, positions, leader, ["uav1", "uav2", "uav3"], False, lost_at,
                            THRESHOLD_M)  # fmt: skip
    _check_against(summary, *expected)
    safety = summary["safety"]
    uav3 = summary["agents"][2]
    if lost:
        # uav3's dive onto uav1 after its loss is in no figure: the closest pair is the 10 m
        # one, uav3's closest approach is to uav1 at its loss (30 m)
        assert safety["min_separation_m"] == pytest.approx(10.0)
        assert safety["min_separation_pair"] == ["uav1", "uav2"]
        assert safety["time_below_separation_threshold_s"] == 0.0
        assert uav3["min_separation_m"] == pytest.approx(30.0)
        assert uav3["min_separation_to"] == "uav1"
        assert uav3["min_separation_at_s"] == pytest.approx(50.0)
        assert uav3["min_leader_distance_m"] == pytest.approx(35.0)
    else:
        assert safety["min_separation_m"] == pytest.approx(0.5)
        assert safety["min_separation_pair"] == ["uav1", "uav3"]
        assert safety["min_separation_at_s"] == pytest.approx(100.0)
        # uav3 is within 5 m of uav1 from y3 = 5 m (t = 50 + 25 / 0.59 s) to the end, and no
        # other pair ever is
        assert safety["time_below_separation_threshold_s"] == pytest.approx(
            50.0 - 25.0 / 0.59, abs=2 * DT)  # fmt: skip
        assert uav3["min_leader_distance_m"] == pytest.approx(5.5)


# ---------------------------------------------------------------------------------------------
# The vectorised function against brute force, across its blocks of samples


def test_pairwise_separation_in_blocks_matches_brute_force(monkeypatch):
    rng = np.random.default_rng(7)
    k, n, m = 57, 5, 3
    t = np.cumsum(rng.uniform(0.05, 0.15, k))
    pos = rng.normal(0.0, 6.0, (k, n, m))
    pos[30, 2] = np.nan  # a diverged sample: left out, not a zero distance
    counted = np.ones((k, n), dtype=bool)
    counted[40:, 4] = False  # agent 4 lost
    # one block; blocks of 10 samples (N m = 15 floats a sample); one sample a block
    for block in (1 << 21, 150, 1):
        monkeypatch.setattr(metrics, "_BLOCK_ELEMENTS", block)
        got = metrics.pairwise_separation(t, pos, counted, 5.0)
        any_below = 0.0
        for p, (a, b) in enumerate(zip(got["i"], got["j"], strict=True)):
            best, at, below = math.inf, -1, 0.0
            for s in range(k):
                if not (counted[s, a] and counted[s, b]):
                    continue
                d = math.dist(pos[s, a], pos[s, b])
                if math.isnan(d):
                    continue
                if d < best:
                    best, at = d, s
                if d < 5.0 and s + 1 < k:
                    below += t[s + 1] - t[s]
            assert got["min_m"][p] == pytest.approx(best, rel=1e-12)
            assert got["at_k"][p] == at
            assert got["below_s"][p] == pytest.approx(below, abs=1e-12)
        for s in range(k - 1):
            alive = [a for a in range(n) if counted[s, a]]
            if any(math.dist(pos[s, a], pos[s, b]) < 5.0 for x, a in enumerate(alive)
                   for b in alive[x + 1:]):  # fmt: skip
                any_below += t[s + 1] - t[s]
        assert got["any_below_s"] == pytest.approx(any_below, abs=1e-12)


def test_one_follower_and_a_virtual_leader_have_no_separation():
    t = np.arange(5) * 0.1
    q = np.zeros((5, 1, 2))
    q_g = np.tile([3.0, 4.0], (5, 1))
    safety, agents = metrics.safety_metrics(t, q, q_g, np.ones((5, 1), bool), ["uav1"], False, 5.0)
    assert safety["min_separation_m"] is None and safety["pairs"] == []
    assert safety["time_below_separation_threshold_s"] is None
    assert safety["min_leader_distance_m"] == pytest.approx(5.0)
    assert agents[0]["min_separation_m"] is None
    # the same follower beside an aircraft leader: one pair, the leader's distance
    safety, agents = metrics.safety_metrics(t, q, q_g, np.ones((5, 1), bool), ["uav1"], True, 5.0)
    assert safety["min_separation_pair"] == ["uav1", "leader"]
    assert safety["min_separation_m"] == pytest.approx(5.0)
    assert agents[0]["min_separation_to"] == "leader"


def _write(tmp_path: Path, text: str) -> str:
    path = tmp_path / "default.yaml"
    path.write_text(text)
    return str(path)


def test_separation_threshold_is_a_scenario_field(tmp_path):
    data = yaml.safe_load(CLOSE)
    data["metrics"]["separation_threshold_m"] = 1.5
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    assert load_and_build(str(path)).scenario.metrics.separation_threshold_m == 1.5
    # dumps (scenario.yaml, batch run ids) carry it when set, and leave the default out
    assert (
        load_and_build(str(path)).scenario.model_dump()["metrics"]["separation_threshold_m"] == 1.5
    )
    default = load_and_build(_write(tmp_path, CLOSE))
    assert "separation_threshold_m" not in default.scenario.model_dump()["metrics"]
    # it reaches the summary: at 12 m the 10 m pair uav1-uav2 is below for the whole run
    summary = _fed(tmp_path, False, threshold_m=12.0)
    times = [float(t) for t in T]
    expected = _brute_force(times, [_history(t) for t in times], [LEADER_AT] * len(times),
                            ["uav1", "uav2", "uav3"], False, {}, 12.0)  # fmt: skip
    _check_against(summary, *expected)
    assert summary["safety"]["separation_threshold_m"] == 12.0
    assert summary["safety"]["time_below_separation_threshold_s"] == pytest.approx(100.0)
    for bad in (0, -1, "x"):
        data["metrics"]["separation_threshold_m"] = bad
        path.write_text(yaml.safe_dump(data))
        assert main(["validate", str(path)]) == 2


def test_the_figure_leaves_a_lost_agent_out_after_its_loss(runs, tmp_path):
    """The figure reads ``lost_at_s`` from the summary's agent rows (as an agent_lost fault
    writes it): here the close run's record with uav2 marked lost at 10 s."""
    copy = tmp_path / "lost"
    shutil.copytree(runs["close"], copy, ignore=shutil.ignore_patterns("plots"))
    summary = _summary(copy)
    summary["agents"][1]["lost_at_s"] = 10.0
    (copy / "summary.json").write_text(json.dumps(summary))
    run = load_run(copy)
    series = separation_series(run)
    after = run.t > 10.0
    assert after.any() and (~after).any()
    for k, label in enumerate(series.labels):
        gone = np.isnan(series.pairs[:, k])
        assert list(gone) == list(after if "uav2" in label else np.zeros_like(after))
    assert list(np.isnan(series.leader[:, 1])) == list(after)
    assert not np.isnan(series.leader[:, [0, 2]]).any()


def test_testbed_run_prints_the_minimum_separation(runs, capsys):
    from testbed.cli import _print_summary

    summary = _summary(runs["close"])
    _print_summary(summary, runs["close"])
    [line] = [x for x in capsys.readouterr().out.splitlines() if x.startswith("safety:")]
    s = summary["safety"]
    assert f"min separation {s['min_separation_m']:.2f} m (uav1-uav2 at " in line
    assert f"{s['time_below_separation_threshold_s']:.1f} s below 5 m" in line
    assert f"min leader distance {s['min_leader_distance_m']:.2f} m" in line
