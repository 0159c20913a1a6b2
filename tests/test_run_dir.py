"""The run directory records what it ran: ``scenario.yaml`` (the resolved scenario) and
``versions.json``; ``testbed run DIR/scenario.yaml`` repeats the run bit for bit; the reader
(``load_run``, ``testbed plot``) names the file when one is missing or damaged; writing never
replaces a directory that is not a run directory."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
import yaml

from testbed.build import load_and_build
from testbed.cli import main
from testbed.run_dir import (
    SCENARIO_FILE,
    VERSIONED,
    load_run,
    scenario_data,
    scenario_yaml,
    write_run_dir,
)
from testbed.runner import WALL_CLOCK_FIELDS, run_built
from testbed.scenario import read_scenario, shipped_scenarios


@pytest.fixture(autouse=True, scope="module")
def _no_rerun_analytics():
    mp = pytest.MonkeyPatch()
    mp.setenv("CI", os.environ.get("CI", "1"))
    yield
    mp.undo()


def _summary(run_dir: Path) -> dict:
    summary = json.loads((run_dir / "summary.json").read_text())
    for key in WALL_CLOCK_FIELDS:
        summary.pop(key)
    return summary


def _files(run_dir: Path) -> dict[str, bytes]:
    """Every file of a run directory but the summary (compared without its wall clock) and the
    Rerun recording (named after its run directory)."""
    return {
        str(p.relative_to(run_dir)): p.read_bytes()
        for p in sorted(run_dir.rglob("*"))
        if p.is_file() and p.name not in ("summary.json", "recording.rrd")
    }


CASES = {
    "unicycle": ("unicycle_m3", []),
    "unicycle_set_seed": ("unicycle_m3", ["--set", "formation.gamma=2", "--seed", "7"]),
    "jsbsim_set_seed": ("paper_2019_rectangle", ["--set", "formation.gamma=2", "--seed", "7"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_running_the_recorded_scenario_repeats_the_run(case, tmp_path):
    scenario, flags = CASES[case]
    first, again = tmp_path / "A", tmp_path / "B"
    common = ["--quiet", "--no-rrd"]
    assert main(["run", scenario, "--duration", "5", *flags, "--out", str(first), *common]) == 0
    assert main(["run", str(first / SCENARIO_FILE), "--out", str(again), *common]) == 0
    files = _files(first)
    assert {"timeseries.parquet", "scenario.yaml", "versions.json"} <= files.keys()
    if scenario == "paper_2019_rectangle":
        assert {"tlog/uav1.tlog", "tlog/uav2.tlog", "tlog/leader.tlog"} <= files.keys()
    assert _files(again) == files  # series, tlogs, the scenario itself: byte for byte
    assert _summary(again) == _summary(first)
    summary = _summary(first)
    assert summary["scenario"] == scenario and summary["duration_s"] == 5
    assert summary["seed"] == (7 if "--seed" in flags else 1)
    recorded = read_scenario(first / SCENARIO_FILE)[0]
    assert recorded.formation.gamma == (2.0 if "--set" in flags else 1.0)


@pytest.mark.parametrize(
    "path",
    sorted(shipped_scenarios().glob("*.yaml"))
    + sorted(shipped_scenarios().glob("regression/*.yaml")),
    ids=lambda p: p.stem,
)
def test_the_recorded_scenario_reads_back_equal(path, tmp_path):
    scenario = read_scenario(path)[0]
    text = scenario_yaml(scenario, str(path))
    assert scenario_yaml(scenario, str(path)) == text  # deterministic
    (tmp_path / SCENARIO_FILE).write_text(text, encoding="utf-8")
    assert read_scenario(tmp_path / SCENARIO_FILE)[0] == scenario


def test_relative_aircraft_dirs_become_absolute(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    scenario = read_scenario(shipped_scenarios() / "unicycle_m2.yaml", ["aircraft_dirs=[acs]"])[0]
    data = scenario_data(scenario, "sub/my.yaml")
    assert data["aircraft_dirs"] == [str(tmp_path / "sub" / "acs")]
    absolute = scenario.model_copy(update={"aircraft_dirs": [str(tmp_path / "x")]})
    assert scenario_data(absolute, "sub/my.yaml")["aircraft_dirs"] == [str(tmp_path / "x")]
    assert data["name"] == "unicycle_m2"


@pytest.fixture(scope="module")
def small_run(tmp_path_factory) -> Path:
    built = load_and_build("unicycle_m2", [], duration_s=2)
    return write_run_dir(built, run_built(built), tmp_path_factory.mktemp("small") / "run")


def test_scenario_and_versions_are_recorded(small_run):
    assert sorted(p.name for p in small_run.iterdir()) == [
        ".testbed-run", "scenario.yaml", "summary.json", "timeseries.parquet", "versions.json"
    ]  # fmt: skip
    versions = json.loads((small_run / "versions.json").read_text())
    assert versions["schema"] == "testbed.versions/1"
    assert {"testbed", "python", *VERSIONED} <= versions.keys()
    assert versions["jsbsim"] and versions["numpy"] and versions["pymavlink"]
    header = (small_run / SCENARIO_FILE).read_text().splitlines()[0]
    assert header.startswith("# ")
    assert isinstance(yaml.safe_load((small_run / SCENARIO_FILE).read_text()), dict)
    summary, scenario = load_run(small_run)
    assert summary["scenario"] == scenario.name == "unicycle_m2"
    assert scenario.duration_s == 2


def _broken(small_run: Path, target: Path, what: str) -> Path:
    shutil.copytree(small_run, target)
    if what == "no_scenario":
        (target / SCENARIO_FILE).unlink()
    elif what == "bad_yaml":
        (target / SCENARIO_FILE).write_text("name: [unclosed\n")
    elif what == "bad_field":
        text = (target / SCENARIO_FILE).read_text().replace("duration_s: 2.0", "duration_s: -1")
        (target / SCENARIO_FILE).write_text(text)
    elif what == "bad_summary":
        (target / "summary.json").write_text("{not json")
    return target


EXPECTED = {
    "no_scenario": "scenario.yaml is missing",
    "bad_yaml": "YAML syntax error",
    "bad_field": "duration_s",
    "bad_summary": "not a valid summary",
}


@pytest.mark.parametrize("what", list(EXPECTED))
def test_a_missing_or_damaged_record_is_one_error_line(small_run, tmp_path, capsys, what):
    target = _broken(small_run, tmp_path / "run", what)
    with pytest.raises(ValueError, match=EXPECTED[what]):
        load_run(target)
    capsys.readouterr()
    assert main(["plot", str(target)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert EXPECTED[what] in lines[0] and str(target) in lines[0]
    assert not (target / "plots").exists()


def test_write_never_replaces_a_directory_that_is_not_a_run(small_run, tmp_path):
    built = load_and_build("unicycle_m2", [], duration_s=1)
    out = run_built(built)
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "precious.txt").write_text("keep me")
    with pytest.raises(FileExistsError, match="not one"):
        write_run_dir(built, out, notes, force=True)
    assert (notes / "precious.txt").read_text() == "keep me"
    shutil.copytree(small_run, tmp_path / "old")
    with pytest.raises(FileExistsError, match="--force"):
        write_run_dir(built, out, tmp_path / "old")
    write_run_dir(built, out, tmp_path / "old", force=True)
    assert load_run(tmp_path / "old")[1].duration_s == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes", "old"]  # nothing left over


def test_a_publish_that_fails_after_the_run_keeps_every_file(tmp_path, monkeypatch):
    """The rename into place fails (a full disk, a vanished parent): the finished run's files,
    the staged recording among them, are kept and named, never removed (they used to be
    deleted with the temporary directory)."""
    import testbed.run_dir as rd

    built = load_and_build("unicycle_m2", [], duration_s=2)
    out = run_built(built)
    staged = tmp_path / "staged"
    staged.mkdir()
    (staged / "recording.rrd").write_bytes(b"a recording")

    def refuse(new, target):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(rd, "_replace_dir", refuse)
    with pytest.raises(rd.RunKeptError, match="files are kept in") as info:
        write_run_dir(built, out, tmp_path / "run", staged=staged)
    kept = [p for p in tmp_path.iterdir() if p.name.startswith(".run.tmp-")]
    assert len(kept) == 1 and str(kept[0]) in str(info.value)
    names = {p.name for p in kept[0].iterdir()}
    assert {"summary.json", "timeseries.parquet", "recording.rrd"} <= names
    assert rd.STAGING_MARKER not in names  # a later run does not take it for stale staging
    assert not (tmp_path / "run").exists()
