"""``testbed run``: exit codes, the run directory contract (summary.json, timeseries.parquet).

Runs go through :func:`testbed.cli.main` in-process (a 20 s run of a shipped scenario takes well
under a second); ``python -m testbed --help`` and the destructive ``--out .`` case use a real
process.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from testbed.cli import main
from testbed.scenario import shipped_scenarios

SCENARIO = shipped_scenarios() / "unicycle_m3.yaml"
DURATION_S = 20
CONTROL_HZ = 10  # rates_hz.control of unicycle_m3
N_AGENTS = 2

AGENT_FIELDS = {
    "id",
    "rms_position_error_m",
    "rms_position_error_steady_m",
    "final_position_error_m",
    "converged_at_s",
    "min_speed_mps",
    "max_speed_mps",
    "speed_limit_violations",
    "packets_sent",
    "packets_received",
}
FORMATION_FIELDS = {"rms_position_error_m", "rms_interagent_error_m"}

SMALL = """\
name: small
duration_s: 2
plant: unicycle
dimension: 2
rates_hz: {physics: 100, control: 10}
leader:
  path: {type: circle, radius_m: 300, speed_mps: 15}
agents:
  - {id: uav1, offset_m: [0, 20], alpha: 20, initial: {position_m: [-30, -330], speed_mps: 14}}
  - {id: uav2, offset_m: [-20, 40], initial: {position_m: [-80, -360], speed_mps: 16}}
formation:
  edges: [[uav1, uav2]]
"""


def run(*args: str) -> int:
    return main(["run", *args])


def error_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("error: ")]


# uav2 gets speed limits its law keeps it inside only by the barrier (10): without them it
# reaches 20.63 m/s in this run, while its desired speed s_d stays in 17.0-20.4 m/s, inside them
# ((A1) holds, checked below), so Theorem 1 iii) (O4) says its speed stays strictly inside.
UAV2_LIMITS = (12.0, 20.5)


@pytest.fixture(scope="module")
def first_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cli_run") / "run1"
    limits = "agents.uav2.speed_limits_mps=[{}, {}]".format(*UAV2_LIMITS)
    code = run(str(SCENARIO), "--duration", str(DURATION_S), "--set", limits, "--quiet",
               "--out", str(out))  # fmt: skip
    assert code == 0
    return out


def read_summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text(encoding="utf-8"))


def test_summary_contract(first_run: Path):
    summary = read_summary(first_run)
    assert summary["schema"] == "testbed.summary/1"
    assert summary["status"] == "completed"
    assert summary["scenario"] == "unicycle_m3"
    assert summary["seed"] == 1
    assert summary["duration_s"] == DURATION_S
    assert summary["sim_time_s"] == pytest.approx(DURATION_S)
    assert summary["n_agents"] == N_AGENTS
    agents = summary["agents"]
    assert [a["id"] for a in agents] == ["uav1", "uav2"]
    for agent in agents:
        assert AGENT_FIELDS <= agent.keys(), AGENT_FIELDS - agent.keys()
        assert agent["min_speed_mps"] <= agent["max_speed_mps"]
    assert FORMATION_FIELDS <= summary["formation"].keys()


def _per_agent(table: dict, column: str) -> np.ndarray:
    """(K, n) samples of a per-agent column, agents in the scenario's order."""
    agent = np.array(table["agent"])
    return np.stack([np.array(table[column])[agent == a] for a in ("uav1", "uav2")], axis=1)


def test_summary_figures_against_the_scenario_in_closed_form(first_run: Path):
    """unicycle_m3 for 20 s, in closed form: the leader starts at the south end of the
    rectangle's west side, (-L/2 + r, -W/2, -100) = (-320, -200, -100) m NED, heading north at
    18 m/s, and is on the 640 m straight for 35.6 s, so over the run R_g = I and every slot
    q_g + d_i moves at (18, 0, 0) m/s. That fixes each agent's initial error, and two bounds on
    its RMS: it cannot close on its slot faster than its speed plus the slot's (a lower bound),
    and the law must beat flying straight on at the initial velocity (an upper bound). The
    speeds: Theorem 1 (barrier (10), under (A1)) keeps uav2 strictly inside its limits."""
    summary = read_summary(first_run)
    table = pq.read_table(first_run / "timeseries.parquet").to_pydict()
    t = np.array(table["time_s"])[np.array(table["agent"]) == "uav1"]
    zeta = _per_agent(table, "zeta_norm_m")
    scenario = yaml.safe_load(SCENARIO.read_text(encoding="utf-8"))
    path = scenario["leader"]["path"]
    q_g0 = np.array([-path["length_m"] / 2 + path["corner_radius_m"], -path["width_m"] / 2,
                     -path["altitude_m"]])  # fmt: skip
    slot_velocity = np.array([path["speed_mps"], 0.0, 0.0])
    assert path["speed_mps"] * DURATION_S < path["length_m"] - 2 * path["corner_radius_m"]
    for i, (agent, spec) in enumerate(zip(summary["agents"], scenario["agents"], strict=True)):
        init = spec["initial"]
        zeta0 = np.array(init["position_m"]) - q_g0 - np.array(spec["offset_m"])
        heading = np.radians(init["heading_deg"])
        v0 = init["speed_mps"] * np.array([np.cos(heading), np.sin(heading), 0.0])
        assert zeta[0, i] == pytest.approx(np.linalg.norm(zeta0), rel=1e-12)  # 75.5, 38.1 m
        # the summary's figures are those of the time series
        rms = float(np.sqrt(np.mean(zeta[:, i] ** 2)))
        assert agent["rms_position_error_m"] == pytest.approx(rms, rel=1e-12)
        assert agent["final_position_error_m"] == zeta[-1, i]
        open_loop = np.linalg.norm(zeta0 + np.outer(t, v0 - slot_velocity), axis=1)
        closing = agent["max_speed_mps"] + path["speed_mps"]  # m/s, the fastest |zeta| falls
        fastest = np.maximum(np.linalg.norm(zeta0) - closing * t, 0.0)
        low, high = (float(np.sqrt(np.mean(x**2))) for x in (fastest, open_loop))
        assert low < agent["rms_position_error_m"] < high, (low, agent, high)  # 11.8 < 29.4 < 150
    n_samples = zeta.size
    whole = float(np.sqrt(np.sum(zeta**2) / n_samples))
    assert summary["formation"]["rms_position_error_m"] == pytest.approx(whole, rel=1e-12)

    # Theorem 1: (A1), s_d inside the limits with a margin, gives a speed strictly inside them
    lo, hi = UAV2_LIMITS
    uav2 = summary["agents"][1]
    s_d = _per_agent(table, "s_d_mps")[:, 1]
    assert lo < s_d.min() and s_d.max() < hi, (s_d.min(), s_d.max())
    assert lo < uav2["min_speed_mps"] <= uav2["max_speed_mps"] < hi, uav2
    assert uav2["speed_limit_violations"] == 0
    assert summary["agents"][0]["speed_limit_violations"] == 0  # uav1 has no limits
    speeds = _per_agent(table, "s_mps")
    assert uav2["max_speed_mps"] == speeds[:, 1].max()


def test_timeseries_one_row_per_agent_per_control_step(first_run: Path):
    table = pq.read_table(first_run / "timeseries.parquet")
    n_steps = DURATION_S * CONTROL_HZ + 1  # t = 0 and t = duration included
    assert table.num_rows == N_AGENTS * n_steps
    t = table.column("time_s").to_numpy()
    assert t[0] == 0.0
    assert t[-1] == pytest.approx(DURATION_S, abs=1e-9)
    times, counts = np.unique(t, return_counts=True)
    assert len(times) == n_steps
    assert np.all(counts == N_AGENTS)
    np.testing.assert_allclose(np.diff(times), 1 / CONTROL_HZ, rtol=1e-9)
    agents = table.column("agent").to_pylist()
    assert agents[:N_AGENTS] == ["uav1", "uav2"]
    assert sorted(set(agents)) == ["uav1", "uav2"]


def test_no_stray_temporary_directories(first_run: Path):
    hidden = [p.name for p in first_run.parent.iterdir() if p.name.startswith(".")]
    assert hidden == []
    expected = [  # a unicycle: no tlogs; .testbed-run: the writer's marker
        ".testbed-run", "recording.rrd", "scenario.yaml", "summary.json", "timeseries.parquet",
        "versions.json",
    ]  # fmt: skip
    assert sorted(p.name for p in first_run.iterdir()) == expected


def test_existing_out_without_force_is_refused(tmp_path: Path, capsys):
    out = tmp_path / "run"
    assert run(str(SCENARIO), "--duration", "2", "--quiet", "--out", str(out)) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    assert run(str(SCENARIO), "--duration", "4", "--quiet", "--out", str(out)) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    errors = error_lines(err)
    assert len(errors) == 1, err
    assert str(out) in errors[0]
    assert "--force" in errors[0]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert read_summary(out)["duration_s"] == 2
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_force_replaces_the_run(tmp_path: Path):
    out = tmp_path / "run"
    assert run(str(SCENARIO), "--duration", "2", "--quiet", "--out", str(out)) == 0
    (out / "stale.txt").write_text("from an older run")
    assert run(str(SCENARIO), "--duration", "4", "--quiet", "--out", str(out), "--force") == 0
    assert read_summary(out)["duration_s"] == 4
    assert not (out / "stale.txt").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no temporary directory left


def test_seed_shows_in_summary(tmp_path: Path):
    out = tmp_path / "seed7"
    assert run(str(SCENARIO), "--duration", "2", "--seed", "7", "--quiet", "--out", str(out)) == 0
    assert read_summary(out)["seed"] == 7


def test_set_is_accepted(tmp_path: Path):
    out = tmp_path / "gamma2"
    args = ["--duration", "2", "--set", "formation.gamma=2", "--quiet", "--out", str(out)]
    assert run(str(SCENARIO), *args) == 0
    assert read_summary(out)["status"] == "completed"


def test_shipped_name_and_default_out(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.chdir(tmp_path)
    assert run("unicycle_m3", "--duration", "1", "--quiet") == 0
    assert run("unicycle_m3", "--duration", "1", "--quiet") == 0
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["unicycle_m3", "unicycle_m3-1"]


def test_not_quiet_prints_a_summary(tmp_path: Path, capsys):
    out = tmp_path / "loud"
    capsys.readouterr()
    assert run(str(SCENARIO), "--duration", "1", "--out", str(out)) == 0
    stdout = capsys.readouterr().out
    assert "unicycle_m3: completed" in stdout
    assert f"run directory: {out}" in stdout


def test_module_help():
    proc = subprocess.run(
        [sys.executable, "-m", "testbed", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "run" in proc.stdout
    assert "validate" in proc.stdout


def test_run_help(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for option in ("--out", "--force", "--set", "--seed", "--duration", "--quiet"):
        assert option in out


# Bad --out: these are bad arguments, so exit 2 with one error line and no traceback ------------


@pytest.fixture
def small(tmp_path: Path) -> Path:
    path = tmp_path / "small.yaml"
    path.write_text(SMALL, encoding="utf-8")
    return path


def test_small_scenario_runs(small: Path, tmp_path: Path):
    assert run(str(small), "--quiet", "--out", str(tmp_path / "ok")) == 0


def test_out_is_an_existing_file(small: Path, tmp_path: Path, capsys):
    target = tmp_path / "a_file"
    target.write_text("not a run directory")
    for force in ([], ["--force"]):
        capsys.readouterr()
        assert run(str(small), "--quiet", "--out", str(target), *force) == 2
        errors = error_lines(capsys.readouterr().err)
        assert len(errors) == 1
        assert errors[0].startswith(f"error: --out {target}: ")
    assert target.read_text() == "not a run directory"


def test_out_below_a_file(small: Path, tmp_path: Path, capsys):
    (tmp_path / "a_file").write_text("")
    out = tmp_path / "a_file" / "run"
    assert run(str(small), "--quiet", "--out", str(out)) == 2
    errors = error_lines(capsys.readouterr().err)
    assert len(errors) == 1
    assert errors[0].startswith(f"error: --out {out}: ")


def test_force_keeps_a_directory_that_is_not_a_run(small: Path, tmp_path: Path, capsys):
    target = tmp_path / "notes"
    target.mkdir()
    (target / "precious.txt").write_text("keep me")
    assert run(str(small), "--quiet", "--out", str(target), "--force") == 2
    errors = error_lines(capsys.readouterr().err)
    assert len(errors) == 1
    assert errors[0].startswith(f"error: --out {target}: ")
    assert (target / "precious.txt").read_text() == "keep me"


def test_force_out_dot_keeps_the_current_directory(tmp_path: Path):
    """``--out . --force`` once ran shutil.rmtree('.'), emptying the working directory."""
    work = tmp_path / "work"
    work.mkdir()
    (work / "small.yaml").write_text(SMALL, encoding="utf-8")
    (work / "precious.txt").write_text("keep me")
    proc = subprocess.run(
        [sys.executable, "-m", "testbed", "run", "small.yaml", "--quiet", "--out", ".", "--force"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=work,
        check=False,
    )
    assert (work / "precious.txt").exists(), "the current directory was emptied"
    assert "Traceback" not in proc.stderr
    assert proc.returncode == 2, proc.stderr
    assert len(error_lines(proc.stderr)) == 1, proc.stderr
