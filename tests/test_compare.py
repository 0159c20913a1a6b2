"""``testbed compare RUN_A RUN_B``: the differences listed with the right B - A, no differences
between two runs of the same scenario, agents only one run has, the figures, and bad input.

The runs are 20 s of a small planar unicycle scenario through :func:`testbed.cli.main`; the
expected differences are computed here from the two ``summary.json`` files directly.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import yaml

from testbed import runner
from testbed.cli import main
from testbed.telemetry import compare

BASE = """\
name: pair
seed: 1
duration_s: 20
plant: unicycle
dimension: 2
rates_hz: {physics: 100, control: 10}
leader:
  kind: virtual
  path: {type: circle, radius_m: 300, speed_mps: 15}
agents:
  - {id: uav1, offset_m: [0, 20], alpha: 20,
     initial: {position_m: [-30, -330], speed_mps: 14, heading_deg: 10}}
  - {id: uav2, offset_m: [-20, 40], alpha: 20,
     initial: {position_m: [-80, -360], speed_mps: 16, heading_deg: -15}}
formation:
  edges: [[uav1, uav2]]
  beta: 20
  eta: 0.003
  nu1: 2500
"""
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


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
    tmp = tmp_path_factory.mktemp("compare")
    three = yaml.safe_load(BASE)
    three["agents"].append({"id": "uav3", "offset_m": [-20, -40], "alpha": 20,
                            "initial": {"position_m": [-60, -300], "speed_mps": 15}})  # fmt: skip
    three["formation"]["edges"].append(["uav2", "uav3"])
    return {
        "a": _run(tmp, "a", BASE),
        "again": _run(tmp, "again", BASE),  # the same scenario and seed, run again
        "gain": _run(tmp, "gain", BASE, "--set", "agents.uav1.alpha=5"),
        "three": _run(tmp, "three", yaml.safe_dump(three)),
    }


def _compare(capsys, *args: str) -> tuple[int, str, str]:
    code = main(["compare", *args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _numbers(summary: dict, prefix: str = "") -> dict[str, float]:
    """The numeric fields of the agent rows, formation and safety (brute force, by hand)."""
    out = {}
    for row in summary["agents"]:
        for k, v in row.items():
            if isinstance(v, int | float) and not isinstance(v, bool):
                out[f"agents.{row['id']}.{k}"] = v
    for section in ("formation", "safety"):
        for k, v in summary[section].items():
            if isinstance(v, int | float) and not isinstance(v, bool):
                out[f"{section}.{k}"] = v
    return out


def test_a_changed_gain_lists_every_difference_with_b_minus_a(runs, capsys, tmp_path):
    out_dir = tmp_path / "cmp"
    code, text, err = _compare(capsys, str(runs["a"]), str(runs["gain"]), "--out", str(out_dir))
    assert code == 0, err
    a = json.loads((runs["a"] / "summary.json").read_text())
    b = json.loads((runs["gain"] / "summary.json").read_text())
    data = json.loads((out_dir / "differences.json").read_text())
    listed = {d["field"]: d for d in data["numeric"]}
    na, nb = _numbers(a), _numbers(b)
    changed = {k for k in na if k in nb and na[k] != nb[k]}
    assert "agents.uav1.rms_position_error_m" in changed  # the gain did change the flight
    assert changed <= set(listed)
    for key in changed:
        d = listed[key]
        assert (d["a"], d["b"]) == (na[key], nb[key])
        assert d["b_minus_a"] == nb[key] - na[key]
        if na[key] != 0:
            assert d["relative"] == pytest.approx((nb[key] - na[key]) / abs(na[key]))
    for key in set(na) & set(nb) - changed:
        assert key not in listed  # equal fields are not listed
    # and the printed table carries the same figures
    key = "formation.rms_position_error_m"
    line = next(x for x in text.splitlines() if x.split() and x.split()[0] == key)
    va, vb, delta, change = line.split()[1:]
    assert float(va) == pytest.approx(na[key], rel=1e-5)
    assert float(vb) == pytest.approx(nb[key], rel=1e-5)
    assert float(delta) == pytest.approx(nb[key] - na[key], rel=1e-5)
    assert float(change.rstrip("%")) == pytest.approx(100 * (nb[key] / na[key] - 1), abs=0.05)
    # the warnings differ (Proposition 1's bound with alpha_1 = 5 instead of 20)
    assert data["warnings_only_in_a"] != data["warnings_only_in_b"]
    for name in ("error_norms.png", "separation.png"):
        assert (out_dir / name).read_bytes()[:8] == PNG_MAGIC
        assert str(out_dir / name) in text


def test_two_runs_of_the_same_scenario_have_no_differences(runs, capsys, tmp_path):
    code, text, _ = _compare(capsys, str(runs["a"]), str(runs["again"]), "--out",
                             str(tmp_path / "c"))  # fmt: skip
    assert code == 0
    assert "no differences" in text
    assert json.loads((tmp_path / "c" / "differences.json").read_text())["same"] is True
    # ... though their wall-clock fields differ: those are not compared
    assert set(compare.NOT_COMPARED) >= set(runner.WALL_CLOCK_FIELDS)


def test_agents_only_one_run_has_are_named_and_left_out(runs, capsys, tmp_path):
    code, text, _ = _compare(capsys, str(runs["three"]), str(runs["a"]), "--out",
                             str(tmp_path / "c"))  # fmt: skip
    assert code == 0
    assert "agents only in A: uav3 (left out of the comparison)" in text
    data = json.loads((tmp_path / "c" / "differences.json").read_text())
    assert data["agents_only_in_a"] == ["uav3"] and data["agents_only_in_b"] == []
    fields = [d["field"] for d in data["numeric"] + data["other"]]
    fields += data["fields_only_in_a"] + data["fields_only_in_b"]
    assert fields and not [f for f in fields if "uav3" in f]
    assert "agents.uav1.rms_position_error_m" in fields  # the common agents are compared


def test_the_default_output_folder_is_new_and_beside_not_inside_the_runs(
    runs, capsys, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    before = {p: sorted(x.name for x in p.iterdir()) for p in (runs["a"], runs["gain"])}
    for expected in ("compare-a-vs-gain", "compare-a-vs-gain-2"):
        code, _, _ = _compare(capsys, str(runs["a"]), str(runs["gain"]))
        assert code == 0
        assert (tmp_path / expected / "differences.json").is_file()
    after = {p: sorted(x.name for x in p.iterdir()) for p in (runs["a"], runs["gain"])}
    assert before == after  # nothing written into the run directories


@pytest.mark.parametrize(
    "what", ["missing_dir", "no_summary", "bad_json", "wrong_schema", "not_a_dir", "out_is_file"]
)
def test_bad_input_is_one_line_and_exit_2(runs, capsys, tmp_path, monkeypatch, what):
    monkeypatch.chdir(tmp_path)
    bad = tmp_path / "bad"
    args = [str(runs["a"]), str(bad)]
    if what == "no_summary":
        bad.mkdir()
        (bad / "timeseries.parquet").write_bytes(b"")
    elif what == "bad_json":
        bad.mkdir()
        (bad / "summary.json").write_text("{not json")
    elif what == "wrong_schema":
        bad.mkdir()
        (bad / "summary.json").write_text(json.dumps({"schema": "other/1", "agents": []}))
    elif what == "not_a_dir":
        bad.write_text("x")
    elif what == "out_is_file":
        (tmp_path / "taken").write_text("x")
        args = [str(runs["a"]), str(runs["gain"]), "--out", str(tmp_path / "taken")]
    listing = sorted(p.name for p in tmp_path.iterdir())
    code, out, err = _compare(capsys, *args)
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == listing  # nothing written


def test_relative_change_and_null_values():
    a = {"schema": compare.SUMMARY_SCHEMA, "status": "completed", "agents": [
        {"id": "uav1", "converged_at_s": 10.0, "rms_position_error_m": 0.0}]}  # fmt: skip
    b = {"schema": compare.SUMMARY_SCHEMA, "status": "crashed", "agents": [
        {"id": "uav1", "converged_at_s": None, "rms_position_error_m": 2.0}]}  # fmt: skip
    c = compare.compare_summaries(a, b, ("a", "b"))
    rows = {d["field"]: d for d in c.as_data()["numeric"]}
    assert rows["agents.uav1.converged_at_s"]["b_minus_a"] is None  # a number against null
    assert rows["agents.uav1.rms_position_error_m"]["relative"] is None  # from 0: no ratio
    assert rows["agents.uav1.rms_position_error_m"]["b_minus_a"] == 2.0
    assert c.other == [("status", "completed", "crashed")]
    assert compare.SUMMARY_SCHEMA == runner.SUMMARY_SCHEMA
    assert math.isclose(compare._rel(4.0, 5.0), 0.25)
