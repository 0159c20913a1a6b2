"""The summary's RMS windows (whole run, from when the formation first formed, the steady window,
named ``metrics.windows``) and lost agents leaving the formation's figures.

Every expected figure is computed here by brute force (explicit loops over samples, agents and
pairs) from synthetic error histories with a known shape, independently of the vectorised code
in testbed.metrics / testbed.runner.summarise.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from testbed import bus as keys
from testbed.build import load_and_build
from testbed.formation import AgentStates
from testbed.metrics import agent_metrics, formed_at, named_windows
from testbed.recorder import Recorder
from testbed.runner import summarise
from testbed.scenario import shipped_scenarios
from testbed.sim import RunResult

DT = 0.1
T = np.round(np.arange(0, 100.0 + DT / 2, DT), 10)  # 1001 samples, 0..100 s


def _brute_rms(values: list[float]) -> float:
    return math.sqrt(sum(v * v for v in values) / len(values))


def test_named_windows_are_inclusive_and_match_brute_force():
    err = 50.0 * np.exp(-T / 10.0) + 1.0  # a convergence transient onto 1 m
    windows = {"from_40s": (40.0, None), "first_20s": (0.0, 20.0), "tail": (99.5, 100.0)}
    row = agent_metrics(T, err, np.full_like(T, 15.0), 10, 20, 10.0, 60.0, 30.0, windows)
    got = row["rms_position_error_windows_m"]
    assert got["from_40s"] == pytest.approx(
        _brute_rms([e for t, e in zip(T, err, strict=True) if t >= 40.0]), rel=1e-12
    )
    first = [e for t, e in zip(T, err, strict=True) if t <= 20.0]
    assert len(first) == 201  # both ends count: [0, 20] holds 0.0 and 20.0
    assert got["first_20s"] == pytest.approx(_brute_rms(first), rel=1e-12)
    assert got["tail"] is None  # 6 samples over 0.5 s: too short, as the steady window
    assert row["rms_position_error_formed_m"] == pytest.approx(
        _brute_rms([e for t, e in zip(T, err, strict=True) if t >= 30.0]), rel=1e-12
    )
    # the transient dominates the whole-run figure: the windows tell the two apart
    assert row["rms_position_error_m"] > 2 * got["from_40s"]
    _, problems = named_windows(T, windows)
    [problem] = problems
    assert problem.startswith("metrics.windows.tail = [99.5, 100] s leaves 6 samples")


def test_formed_at_is_the_first_sample_with_every_counted_agent_within():
    err = np.stack([30.0 - 0.5 * T, 40.0 - 0.5 * T], axis=1)  # below 10 m at 40.1 s and 60.1 s
    counted = np.ones_like(err, dtype=bool)
    assert formed_at(T, err, counted, 10.0) == pytest.approx(60.1)
    counted[T > 45.0, 1] = False  # agent 2 lost at 45 s: the rest is formed once it is gone
    assert formed_at(T, err, counted, 10.0) == pytest.approx(45.1)
    assert formed_at(T, err + 100.0, np.ones_like(counted), 10.0) is None


def _built_three_agents(tmp_path, windows=None):
    data = yaml.safe_load((shipped_scenarios() / "unicycle_m4.yaml").read_text())
    data["duration_s"] = 100
    data["metrics"] = {"convergence_threshold_m": 10, "steady_after_s": 60}
    if windows is not None:
        data["metrics"]["windows"] = windows
    path = tmp_path / "three.yaml"
    path.write_text(yaml.safe_dump(data))
    return load_and_build(str(path))


def _fed_recorder(built, zeta_of, lost_at):
    """A recorder fed through its step with agents at q_des + zeta_of(t) (n, m), leader at rest
    at the origin with R_g = I; ``lost_at`` (n,) goes on the bus as the fault block puts it."""
    n, m = built.graph.n, built.scenario.dimension
    d = built.d
    rec = Recorder(d, 1, len(T), 10.0, keep_series=False)
    leader = (np.zeros(m), np.zeros(m), np.zeros(m), np.eye(m), np.zeros((m, m)),
              np.zeros((m, m)))  # fmt: skip
    for k, t in enumerate(T):
        q = d + zeta_of(t)
        states = AgentStates(q, np.zeros((n, m)), np.full(n, 15.0), np.tile(np.eye(m), (n, 1, 1)),
                             np.tile(np.eye(m)[0], (n, 1)))  # fmt: skip
        bus = {keys.AGENTS: states, keys.LEADER: leader}
        if lost_at is not None:
            bus[keys.RECORD_LOST_AT] = np.where(t >= lost_at, lost_at, np.inf)
        rec.step(k, float(t), bus)
    return rec


def _zeta(t: float) -> np.ndarray:
    """Three agents' errors (m) in R^4 (unicycle_m4): two converge, the third (lost at 50 s)
    drifts off linearly."""
    return np.array([
        [20.0 * math.exp(-t / 8.0) + 1.0, 0.5, 0.0, 0.0],
        [-2.0, 15.0 * math.exp(-t / 12.0), 1.0, 0.0],
        [3.0 + max(0.0, t - 50.0) * 20.0, 0.0, -1.0, 0.0],
    ])  # fmt: skip


@pytest.mark.parametrize("lost", [False, True], ids=["all_fly", "uav3_lost_at_50s"])
def test_a_lost_agent_leaves_the_formation_figures_after_its_loss(tmp_path, lost):
    built = _built_three_agents(tmp_path, windows={"from_40s": [40, None]})
    lost_at = np.array([np.inf, np.inf, 50.0]) if lost else None
    rec = _fed_recorder(built, _zeta, lost_at)
    summary = summarise(built, RunResult("completed", 1000, 100.0), rec, 1.0)
    f = summary["formation"]

    until = [np.inf, np.inf, 50.0] if lost else [np.inf] * 3
    counted = [[t <= until[i] for i in range(3)] for t in T]
    norms = [[float(np.linalg.norm(_zeta(t)[i])) for i in range(3)] for t in T]
    every = [norms[k][i] for k in range(len(T)) for i in range(3) if counted[k][i]]
    assert f["rms_position_error_m"] == pytest.approx(_brute_rms(every), rel=1e-12)
    late = [norms[k][i] for k in range(len(T)) for i in range(3) if counted[k][i] and T[k] >= 40]
    assert f["rms_position_error_windows_m"]["from_40s"] == pytest.approx(_brute_rms(late),
                                                                          rel=1e-12)  # fmt: skip
    pairs = []  # ||zeta_i - zeta_j|| over the pairs of agents counted at each sample
    for k, t in enumerate(T):
        z = _zeta(t)
        alive = [i for i in range(3) if counted[k][i]]
        pairs += [float(np.linalg.norm(z[i] - z[j])) for a, i in enumerate(alive)
                  for j in alive[a + 1:]]  # fmt: skip
    assert f["rms_interagent_error_m"] == pytest.approx(_brute_rms(pairs), rel=1e-9)
    uav3 = summary["agents"][2]
    if lost:
        # the drift after the loss (up to 1000 m) is in no figure: 3.2 m is the worst before it
        assert uav3["final_position_error_m"] == pytest.approx(math.hypot(3.0, 1.0))
        assert f["rms_position_error_m"] < 20.0
    else:
        assert uav3["final_position_error_m"] > 900.0
        # the drift 20 (t - 50) m over the last half: sqrt(1000^2 / 3 / 2 / 3 agents) = 236 m
        assert f["rms_position_error_m"] > 200.0
    # formed: the first sample with all three within 10 m (uav1's 20 exp(-t/8) + 1 m reaches
    # 10 m at t = 8 ln(20/9) = 6.39 s; uav2 and uav3 are within by then), lost or not
    assert f["formed_at_s"] == pytest.approx(6.4)


def test_windows_field_reaches_the_summary_and_a_short_one_warns(tmp_path):
    built = _built_three_agents(tmp_path, windows={"from_40s": [40, None], "late": [99.9, None]})
    rec = _fed_recorder(built, _zeta, None)
    summary = summarise(built, RunResult("completed", 1000, 100.0), rec, 1.0)
    for row in summary["agents"]:
        assert set(row["rms_position_error_windows_m"]) == {"from_40s", "late"}
        assert row["rms_position_error_windows_m"]["late"] is None
    assert any(w.startswith("metrics.windows.late = [99.9, end] s") for w in summary["warnings"])
    data = yaml.safe_load((tmp_path / "three.yaml").read_text())
    data["warnings"] = {"ignore": ["rms_window"]}
    (tmp_path / "three.yaml").write_text(yaml.safe_dump(data))
    quiet = summarise(load_and_build(str(tmp_path / "three.yaml")),
                      RunResult("completed", 1000, 100.0), rec, 1.0)  # fmt: skip
    assert not any(w.startswith("metrics.windows") for w in quiet["warnings"])
