"""Specifications (testbed.specs): parsing, margins, the worst element, nulls, and the run and
batch commands that report them.

The hand-built summaries below have the shape of ``summary.json`` (testbed.runner.summarise);
every expected margin is worked out by hand from the definition in the module docstring
(``bound - value`` for <= and <, ``value - bound`` for >= and >, ``-|value - bound|`` for ==,
``|value - bound|`` for !=). The real runs use the unicycle plant for a few simulated seconds.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from testbed import specs as sp
from testbed.batch.runner import flatten
from testbed.cli import main
from testbed.errors import ScenarioError
from testbed.scenario import load_scenario, shipped_scenarios
from testbed.specs import (
    evaluate,
    known_field,
    parse_spec,
    parse_specs,
    scenario_problems,
    worst_margin,
)

M2 = shipped_scenarios() / "unicycle_m2.yaml"


def summary(**changes) -> dict:
    """A summary of three agents; ``changes`` replaces top-level entries."""
    base = {
        "status": "completed",
        "sim_time_s": 60.0,
        "agents": [
            {"id": "uav1", "rms_position_error_steady_m": 3.0, "converged_at_s": 20.0,
             "min_speed_mps": 15.5},
            {"id": "uav2", "rms_position_error_steady_m": 7.0, "converged_at_s": 41.0,
             "min_speed_mps": 14.0},
            {"id": "uav3", "rms_position_error_steady_m": 5.0, "converged_at_s": 33.0,
             "min_speed_mps": 16.0},
        ],
        "formation": {"rms_position_error_m": 8.0, "rms_position_error_steady_m": 5.2},
        "safety": {"min_separation_m": 12.5, "min_separation_pair": ["uav1", "uav3"],
                   "pairs": [{"pair": ["uav1", "uav2"], "min_separation_m": 20.0},
                             {"pair": ["uav1", "uav3"], "min_separation_m": 12.5}]},
        "faults": [{"kind": "gps_outage", "recovery_s": 12.0},
                   {"kind": "gust", "recovery_s": 31.5},
                   {"kind": "motor_failure", "recovery_s": 8.0}],
    }  # fmt: skip
    base.update(changes)
    return base


def one(text: str, data: dict | None = None) -> sp.SpecResult:
    return evaluate([parse_spec(text)], summary() if data is None else data)[0]


# ---------------------------------------------------------------------------------------------
# Parsing


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("rms_position_error_steady_m <= 6", "agents.*.rms_position_error_steady_m"),
        ("min_separation_m >= 5", "safety.min_separation_m"),
        ("min_leader_distance_m > 10", "safety.min_leader_distance_m"),
        ("status == completed", "status"),
        ("recovery_s <= 30", "faults.*.recovery_s"),
        ("loss_fraction < 0.1", "network.loss_fraction"),
        ("formed_at_s <= 60", "formation.formed_at_s"),
        ("rms_interagent_error_m <= 9", "formation.rms_interagent_error_m"),
        ("agents.uav2.rms_position_error_m<12.5", "agents.uav2.rms_position_error_m"),
        ("faults.1.recovery_s <= 30", "faults.1.recovery_s"),
        ("safety.pairs.*.min_separation_m >= 3", "safety.pairs.*.min_separation_m"),
        ("formation.rms_position_error_windows_m.late <= 4",
         "formation.rms_position_error_windows_m.late"),
        ("agents.*.rms_position_error_windows_m.late <= 4",
         "agents.*.rms_position_error_windows_m.late"),
    ],
)  # fmt: skip
def test_fields_resolve_to_full_summary_paths(text: str, field: str):
    spec = parse_spec(text)
    assert spec.field == field
    assert known_field(field)


def test_a_short_name_in_two_sections_is_refused_naming_both(monkeypatch):
    monkeypatch.setitem(sp.NETWORK, "formed_at_s", sp.NUM)  # formed_at_s now in two sections
    with pytest.raises(ScenarioError) as err:
        parse_spec("formed_at_s <= 60")
    assert "formation.formed_at_s or network.formed_at_s" in str(err.value)


def test_bounds_are_read_as_the_field_holds():
    assert parse_spec("speed_limit_violations == 0").bound == 0.0
    assert parse_spec("status != 'crashed'").bound == "crashed"
    assert parse_spec("min_separation_to == uav2").bound == "uav2"
    assert parse_spec("  rms_position_error_m   <=  -1.5e1 ").bound == -15.0
    assert parse_spec("  rms_position_error_m   <=  6 ").text == "rms_position_error_m <= 6"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("rms_eror <= 6", "not a summary field"),
        ("formation.rms_position_error_m_x <= 6", "not a summary field"),
        ("agents.*.kind == gust", "not a summary field"),
        ("faults.01.recovery_s <= 3", "not a summary field"),
        ("faults.uav1.recovery_s <= 3", "not a summary field"),
        ("formation.rms_position_error_windows_m.9x <= 3", "not a summary field"),
        ("safety.pairs <= 3", "not a summary field"),
        ("rms_position_error_m = 6", "not 'FIELD OP BOUND'"),
        ("rms_position_error_m 6", "not 'FIELD OP BOUND'"),
        ("rms_position_error_m <=", "no bound"),
        ("rms_position_error_m <= six", "needs a number"),
        ("rms_position_error_m == six", "holds a number"),
        ("rms_position_error_m <= inf", "needs a number"),
        ("rms_position_error_m <= 1e999", "finite"),
        ("status <= 3", "holds a word"),
        ("status == 3", "holds a word"),
        ("status == complete", "not a run status"),
        ("status == 'two words'", "not a run status"),
        ("kind == a b", "expected a number or a word"),
        ("x" * 400 + " <= 1", "at most"),
    ],
)
def test_bad_specs_are_one_scenario_error(text: str, message: str):
    with pytest.raises(ScenarioError) as err:
        parse_spec(text)
    line = str(err.value)
    assert line.startswith("--spec: ")
    assert message in line, line
    assert "\n" not in line
    assert not known_field(text.split()[0]) or message != "not a summary field"


def test_parse_specs_names_the_entry_of_a_file():
    with pytest.raises(ScenarioError) as err:
        parse_specs(["status == completed", "bogus <= 1"], "scen.yaml")
    assert (err.value.source, err.value.field) == ("scen.yaml", "specs[1]")
    with pytest.raises(ScenarioError, match="at most"):
        parse_specs(["status == completed"] * (sp.MAX_SPECS + 1), "--spec")


def test_safety_fields_helper_a_writes_are_known():
    for name in ("min_separation_m", "min_separation_at_s", "separation_threshold_m",
                 "time_below_separation_threshold_s", "min_leader_distance_m",
                 "min_leader_distance_at_s"):  # fmt: skip
        assert known_field(f"safety.{name}"), name
    for name in ("min_separation_m", "min_separation_to", "min_leader_distance_m",
                 "min_leader_distance_at_s"):  # fmt: skip
        assert known_field(f"agents.*.{name}"), name
    assert not known_field("safety.min_separation_pair")  # a list, not a bound's field


# ---------------------------------------------------------------------------------------------
# Margins


@pytest.mark.parametrize(
    ("op", "value", "passed", "margin"),
    [
        # formation.rms_position_error_m is 8.0; bound 6 and bound 8
        ("<= 6", 8.0, False, -2.0), ("< 6", 8.0, False, -2.0),
        (">= 6", 8.0, True, 2.0), ("> 6", 8.0, True, 2.0),
        ("== 6", 8.0, False, -2.0), ("!= 6", 8.0, True, 2.0),
        ("<= 8", 8.0, True, 0.0), ("< 8", 8.0, False, 0.0),
        (">= 8", 8.0, True, 0.0), ("> 8", 8.0, False, 0.0),
        ("== 8", 8.0, True, 0.0), ("!= 8", 8.0, False, 0.0),
        ("<= 11.5", 8.0, True, 3.5), (">= 11.5", 8.0, False, -3.5),
    ],
)  # fmt: skip
def test_margin_sign_and_size_for_each_op(op: str, value: float, passed: bool, margin: float):
    r = one(f"formation.rms_position_error_m {op}")
    assert (r.passed, r.margin, r.value, r.where) == (passed, margin, value, None)


def test_the_worst_agent_decides():
    # steady RMS 3, 7, 5 m: against <= 6 uav2 (7 m) is worst, 1 m outside
    r = one("rms_position_error_steady_m <= 6")
    assert (r.passed, r.margin, r.value, r.where) == (False, -1.0, 7.0, "uav2")
    # against <= 8 all pass; the smallest margin is still uav2's (1 m inside)
    r = one("rms_position_error_steady_m <= 8")
    assert (r.passed, r.margin, r.where) == (True, 1.0, "uav2")
    # a lower bound: the smallest value decides (min speed 14 m/s of uav2; 15.5, 16 inside)
    r = one("min_speed_mps >= 14.5")
    assert (r.passed, r.margin, r.value, r.where) == (False, -0.5, 14.0, "uav2")
    r = one("agents.uav3.min_speed_mps >= 14.5")
    assert (r.passed, r.margin, r.where) == (True, 1.5, "uav3")


def test_the_worst_fault_and_pair_decide():
    r = one("recovery_s <= 30")
    assert (r.passed, r.margin, r.value, r.where) == (False, -1.5, 31.5, "faults[1] gust")
    r = one("faults.2.recovery_s <= 30")
    assert (r.passed, r.margin, r.where) == (True, 22.0, "faults[2] motor_failure")
    r = one("safety.pairs.*.min_separation_m >= 15")
    assert (r.passed, r.margin, r.where) == (False, -2.5, "uav1-uav3")
    r = one("kind != gust")
    assert (r.passed, r.margin, r.where) == (False, None, "faults[1] gust")


def test_a_null_or_missing_value_fails_and_says_where():
    data = summary()
    data["agents"][2]["rms_position_error_steady_m"] = None  # a crashed run's null RMS
    r = one("rms_position_error_steady_m <= 100", data)
    assert (r.passed, r.margin, r.value, r.where) == (False, None, None, "uav3")
    assert worst_margin([r]) == -math.inf
    # null outranks a numeric failure: uav2 is 7 > 6 but uav3 has no value at all
    assert one("rms_position_error_steady_m <= 6", data).where == "uav3"
    del data["agents"][0]["converged_at_s"]  # missing, not null: the same
    r = one("converged_at_s <= 50", data)
    assert (r.passed, r.margin, r.where) == (False, None, "uav1")
    r = one("min_separation_m >= 5", summary(safety=None))
    assert (r.passed, r.margin, r.value) == (False, None, None)
    r = one(
        "formation.rms_position_error_m <= 6", summary(formation={"rms_position_error_m": math.nan})
    )
    assert (r.passed, r.margin, r.value) == (False, None, None)
    r = one("recovery_s <= 30", summary(faults=[]))
    assert (r.passed, r.margin, r.where) == (False, None, "no faults in the summary")
    r = one("agents.uav9.converged_at_s <= 30")
    assert (r.passed, r.where) == (False, "no agent uav9 in the summary")


def test_words_and_worst_margin():
    ok, bad = one("status == completed"), one("status == completed", summary(status="crashed"))
    assert (ok.passed, ok.margin, ok.value) == (True, None, "completed")
    assert (bad.passed, bad.margin, bad.value) == (False, None, "crashed")
    assert worst_margin([ok]) == math.inf
    assert worst_margin([ok, bad]) == -math.inf
    numeric = [one("formation.rms_position_error_m <= 11"), one("sim_time_s >= 59.5")]
    assert worst_margin([ok, *numeric]) == 0.5
    assert worst_margin([]) == math.inf


def test_numpy_numbers_count_as_numbers():
    import numpy as np

    r = one("formation.rms_position_error_m <= 9",
            summary(formation={"rms_position_error_m": np.float32(8.5)}))  # fmt: skip
    assert (r.passed, r.margin) == (True, 0.5)


def test_spec_columns_are_flat_and_parquet_safe():
    data = summary()
    sp.add_spec_results(data, ["status == completed", "rms_position_error_steady_m <= 6"])
    assert data["specs_passed"] is False
    assert data["specs"][1] == {"spec": "rms_position_error_steady_m <= 6",
                                "field": "agents.*.rms_position_error_steady_m",
                                "passed": False, "margin": -1.0, "value": 7.0,
                                "where": "uav2"}  # fmt: skip
    row = flatten(data)
    assert not [k for k in row if k.startswith("specs.")]
    assert row["specs_passed"] is False
    assert (row["spec.1.text"], row["spec.1.margin"], row["spec.1.where"]) == (
        "rms_position_error_steady_m <= 6", -1.0, "uav2")  # fmt: skip
    assert row["spec.0.passed"] is True and row["spec.0.margin"] is None
    empty = summary()
    sp.add_spec_results(empty, [])
    assert (empty["specs"], empty["specs_passed"]) == ([], None)


# ---------------------------------------------------------------------------------------------
# The scenario's specs: section


def scenario_file(tmp_path: Path, specs: list[str], **extra) -> Path:
    data = yaml.safe_load(M2.read_text())
    data.update(extra)
    data["specs"] = specs
    path = tmp_path / "with_specs.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_a_scenario_without_specs_dumps_as_before():
    sc = load_scenario(M2)
    assert sc.specs == []
    assert "specs" not in sc.model_dump()  # run ids and scenario.yaml stay those of old runs


def test_specs_are_checked_against_the_scenario(tmp_path: Path):
    sc = load_scenario(M2)
    specs = parse_specs(["agents.uav5.converged_at_s <= 9", "agents.uav6.converged_at_s <= 9",
                         "recovery_s <= 3", "formation.rms_position_error_windows_m.w <= 1",
                         "status == completed"], "--spec")  # fmt: skip
    problems = dict(scenario_problems(specs, sc))
    assert sorted(problems) == [1, 2, 3]
    assert "no agent 'uav6'" in problems[1]
    assert "no faults" in problems[2]
    assert "no window 'w'" in problems[3]
    path = scenario_file(tmp_path, ["status == completed", "agents.uav6.converged_at_s <= 9"])
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert err.value.field == "specs[1]" and err.value.line is not None
    assert "no agent 'uav6'" in err.value.message


# ---------------------------------------------------------------------------------------------
# Real runs: testbed run and testbed batch


def test_run_reports_each_spec_and_exits_1_when_one_fails(tmp_path: Path, capsys):
    out = tmp_path / "run"
    path = scenario_file(tmp_path, ["status == completed"])
    code = main(["run", str(path), "--duration", "6", "--out", str(out), "--no-rrd",
                 "--no-tlog", "--set", "metrics.steady_after_s=2",
                 "--spec", "rms_position_error_steady_m <= 1000",
                 "--spec", "formation.rms_position_error_m < 0.5"])  # fmt: skip
    printed = capsys.readouterr().out
    assert code == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "completed" and s["specs_passed"] is False
    assert [r["spec"] for r in s["specs"]] == [
        "status == completed",
        "rms_position_error_steady_m <= 1000",
        "formation.rms_position_error_m < 0.5",
    ]
    assert [r["passed"] for r in s["specs"]] == [True, True, False]
    # recomputed from the summary's own figures: the worst agent and the formation's RMS
    steady = {a["id"]: a["rms_position_error_steady_m"] for a in s["agents"]}
    worst = max(steady, key=steady.__getitem__)
    assert (s["specs"][1]["where"], s["specs"][1]["value"]) == (worst, steady[worst])
    assert s["specs"][1]["margin"] == pytest.approx(1000 - steady[worst], abs=1e-9)
    rms = s["formation"]["rms_position_error_m"]
    assert s["specs"][2]["margin"] == pytest.approx(0.5 - rms, abs=1e-9) and rms > 0.5
    lines = [line for line in printed.splitlines() if line.startswith("spec ")]
    assert len(lines) == 3
    assert lines[0].startswith("spec PASS  status == completed")
    assert (
        lines[1].startswith("spec PASS  rms_position_error_steady_m <= 1000") and worst in lines[1]
    )
    assert lines[2].startswith("spec FAIL  formation.rms_position_error_m < 0.5")
    assert f"{0.5 - rms:+.4g}" in lines[2]
    # the run directory's scenario.yaml carries the --spec too: running it checks them again
    assert yaml.safe_load((out / "scenario.yaml").read_text())["specs"] == [
        r["spec"] for r in s["specs"]]  # fmt: skip


def test_a_run_whose_specs_pass_or_that_has_none_exits_0(tmp_path: Path, capsys):
    args = ["--duration", "2", "--no-rrd", "--no-tlog", "--quiet"]
    assert main(["run", str(M2), "--out", str(tmp_path / "a"), *args,
                 "--spec", "status == completed", "--spec", "sim_time_s >= 2"]) == 0  # fmt: skip
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert s["specs_passed"] is True and s["specs"][1]["margin"] == 0.0
    assert main(["run", str(M2), "--out", str(tmp_path / "b"), *args]) == 0
    s = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert (s["specs"], s["specs_passed"]) == ([], None)
    assert "specs" not in yaml.safe_load((tmp_path / "b" / "scenario.yaml").read_text())


@pytest.mark.parametrize(
    ("command", "spec", "message"),
    [
        ("run", "rms_eror <= 1", "not a summary field"),
        ("run", "agents.uav9.converged_at_s <= 1", "no agent 'uav9'"),
        ("batch", "status <= 1", "holds a word"),
        ("batch", "recovery_s <= 30", "no faults"),
        ("validate", "min_separation_m >= five", "needs a number"),
    ],
)
def test_a_bad_spec_option_is_exit_2_and_runs_nothing(tmp_path, capsys, command, spec, message):
    out = tmp_path / "out"
    args = [command, str(M2), "--spec", spec]
    args += ["--out", str(out)] if command != "validate" else []
    assert main(args) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1 and lines[0].startswith("error: --spec: "), err
    assert message in lines[0]
    assert not out.exists()


def test_batch_rows_have_spec_columns_and_the_closing_lines_count_failures(tmp_path, capsys):
    path = scenario_file(tmp_path, ["status == completed"])
    sweep = tmp_path / "durations.yaml"
    sweep.write_text("name: durations\ngrid:\n  duration_s: [3, 4, 6]\n")
    out = tmp_path / "batch"
    code = main(["batch", str(path), "--sweep", str(sweep), "--workers", "1", "--out", str(out),
                 "--spec", "sim_time_s <= 4.5"])  # fmt: skip
    printed = capsys.readouterr().out
    assert code == 1  # one run fails a spec
    rows = sorted(pq.read_table(out / "results.parquet").to_pylist(), key=lambda r: r["index"])
    assert [r["status"] for r in rows] == ["completed"] * 3
    assert [r["spec.0.text"] for r in rows] == ["status == completed"] * 3
    assert [r["spec.1.text"] for r in rows] == ["sim_time_s <= 4.5"] * 3
    assert [r["spec.1.passed"] for r in rows] == [True, True, False]
    assert [r["spec.1.margin"] for r in rows] == [1.5, 0.5, -1.5]  # 4.5 - sim_time_s
    assert [r["specs_passed"] for r in rows] == [True, True, False]
    summary_6s = json.loads((Path(rows[2]["run_dir"]) / "summary.json").read_text())
    assert summary_6s["specs_passed"] is False
    table = printed[printed.index("spec ") :].splitlines()
    line = next(x for x in table if x.startswith("sim_time_s <= 4.5"))
    assert line.split()[3:6] == ["3", "1", "-1.5"] and rows[2]["run_id"] in line
    line = next(x for x in table if x.startswith("status == completed"))
    assert line.split()[3:5] == ["3", "0"]
    manifest = json.loads((out / "batch.json").read_text())
    assert manifest["specs"] == ["sim_time_s <= 4.5"]
    # the same batch with another --spec is refused: its rows hold the old spec's columns
    assert main(["batch", str(path), "--sweep", str(sweep), "--workers", "1", "--out", str(out),
                 "--spec", "sim_time_s <= 5"]) == 2  # fmt: skip
    assert "--spec" in capsys.readouterr().err


def test_the_batch_spec_lines_count_failures_and_find_the_smallest_margin():
    def row(run_id: str, margin: float | None, passed: bool, status_ok: bool = True) -> dict:
        return {"run_id": run_id, "specs_passed": passed and status_ok,
                "spec.0.text": "sim_time_s <= 5", "spec.0.passed": passed,
                "spec.0.margin": margin,
                "spec.1.text": "status == completed", "spec.1.passed": status_ok,
                "spec.1.margin": None}  # fmt: skip

    rows = [row("a", 0.5, True), row("b", -2.0, False), row("c", 1.0, True, status_ok=False),
            {"run_id": "d", "status": "error", "specs_passed": None}]  # fmt: skip
    lines = sp.spec_table(rows).splitlines()
    assert lines[1].split()[3:7] == ["3", "1", "-2", "(b)"]
    assert lines[2].split()[3:7] == ["3", "1", "-inf", "(c;"]
    assert lines[-1] == "specs: 2 of 3 run(s) failed at least one"
    # a null margin of a failing numeric spec is the worst, whatever the others' margins
    rows.append(row("e", None, False))
    assert sp.spec_table(rows).splitlines()[1].split()[3:7] == ["4", "2", "-inf", "(e;"]
    assert sp.spec_table([{"run_id": "x", "specs_passed": None}]) == ""


@settings(max_examples=150, deadline=None)
@given(
    st.text(alphabet=st.sampled_from("ab_.*<>=! 0123456789'\"-e"), max_size=40)
    | st.text(max_size=40)
)
def test_any_text_reads_as_a_spec_or_is_one_spec_error(text: str):
    try:
        spec = sp.read_spec(text)
    except sp.SpecError as exc:
        assert "\n" not in str(exc)
        return
    assert spec.op in sp.OPS and known_field(spec.field)
    r = evaluate([spec], summary())[0]  # and it evaluates without raising
    assert isinstance(r.passed, bool)
