"""``testbed bench`` runs end to end and writes the issue's JSON contract (not a timing test: the
figures are only checked to be positive and consistent with each other)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from testbed import bench
from testbed.cli import main


def test_bench_writes_the_json_contract(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--sizes", "1", "--duration", "1", "--repeats", "2",
                 "--scenario-duration", "1", "--no-startup", "--json", str(out)]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    assert "full/raw" in printed and "rec/full" in printed
    assert "paper_2019_rectangle" in printed and "x real time" in printed
    row, fbwa, scenario = json.loads(out.read_text())["rows"]
    assert fbwa["plant"] == "fbwa_system" and len(fbwa["samples"]) == 2
    assert 0 < fbwa["bare_us_per_step"] and 0 < fbwa["fbwa_us_per_step"]
    assert fbwa["ceiling_full_over_raw"] == pytest.approx(
        sum(sorted(s["bare"] / s["fbwa"] for s in fbwa["samples"])) / 2)  # fmt: skip
    assert row["n"] == 1 and row["aircraft"] == 2 and row["repeats"] == 2
    keys = ("raw_aircraft_s_per_s", "full_aircraft_s_per_s", "recorded_aircraft_s_per_s")
    assert all(row[k] > 0 for k in keys)
    assert len(row["samples"]) == 2
    ratios = sorted(s["full"] / s["raw"] for s in row["samples"])
    assert row["full_over_raw"] == pytest.approx(sum(ratios) / 2)  # the median of two
    # the default scenario beside raw JSBSim with as many aircraft (issue 17's row)
    assert scenario["scenario"] == "paper_2019_rectangle" and scenario["aircraft"] == 3
    assert scenario["duration_s"] == 1 and len(scenario["samples"]) == 2
    keys = ("raw_aircraft_s_per_s", "full_aircraft_s_per_s", "real_time_factor")
    assert all(scenario[k] > 0 for k in keys)
    assert scenario["full_aircraft_s_per_s"] == pytest.approx(3 * scenario["real_time_factor"])


def test_the_fbwa_cost_flies_the_fbwa_system():
    """(g) times the FBWA engaged (its airspeed output is the X8's, 18 m/s trimmed), not a bare
    aircraft twice."""
    bare, fbwa, airspeed = bench.fbwa_step_costs(n_aircraft=2, duration_s=0.5)
    assert bare > 0 and fbwa > 0
    assert 15.0 < airspeed < 21.0


def test_startup_rows_are_medians_of_whole_processes(monkeypatch, capsys):
    """The start-up rows' arithmetic and print-out, on stand-in commands (the real ones are
    launched by ``testbed bench``; what they import is tests/test_startup.py's)."""
    fake = {name: [sys.executable, "-c", "pass"] for name in bench.STARTUP}
    monkeypatch.setattr(bench, "startup_commands", lambda folder: fake)
    rows = bench.run_startup(repeats=3)
    assert [r["startup"] for r in rows] == ["run_1s", "run_1s_compiled", "python_c_jsbsim",
                                            "help", "validate"]  # fmt: skip
    assert all(len(r["samples_s"]) == 3 and r["wall_s"] > 0 for r in rows)
    run, base = rows[0]["samples_s"], rows[2]["samples_s"]
    ratios = sorted(r / b for r, b in zip(run, base, strict=True))
    assert rows[0]["over_python_c"] == pytest.approx(ratios[1])
    printed = capsys.readouterr().out
    assert "python -c" in printed and "testbed validate paper_2019_rectangle" in printed


def test_the_python_c_baseline_loads_and_flies_the_x8(tmp_path):
    cmd = bench.startup_commands(tmp_path)["python_c_jsbsim"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=120)
    assert proc.returncode == 0 and proc.stdout == "", proc.stderr[-2000:]


def test_a_failing_startup_command_is_an_error(monkeypatch):
    fake = {name: [sys.executable, "-c", "raise SystemExit(3)"] for name in bench.STARTUP}
    monkeypatch.setattr(bench, "startup_commands", lambda folder: fake)
    with pytest.raises(RuntimeError, match="run_1s exited 3"):
        bench.run_startup(repeats=1)


@pytest.mark.parametrize("args", [["--sizes", "0"], ["--duration", "0.5"], ["--repeats", "0"],
                                  ["--scenario-duration", "0.5"], ["--scenario-duration", "601"],
                                  ["--scenario-duration", "1.25"]])  # fmt: skip
def test_bench_rejects_bad_arguments(args, capsys):
    assert main(["bench", *args]) == 2
    assert "error: --" in capsys.readouterr().err
