"""``testbed.telemetry.plots``: the figures of a run directory (a 60 s run of the paper scenario).

Every figure is written as a valid, non-trivial PNG, byte-identical from one call to the next;
the annotations (the offsets d_i, the convergence threshold) come from the run's recorded
``scenario.yaml``; figures whose columns are absent are skipped; bad run directories give
ValueError.
"""

from __future__ import annotations

import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest

from testbed.build import load_and_build
from testbed.run_dir import write_run_dir
from testbed.runner import run_built
from testbed.telemetry.plots import FIGURES, load_run, make_plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
OPTIONAL = {"attitude.png", "environment.png"}
OPTIONAL_COLUMNS = (
    "roll_rad",
    "pitch_rad",
    "yaw_rad",
    "airspeed_mps",
    "roll_cmd_rad",
    "pitch_cmd_rad",
    "throttle_cmd",
    "airspeed_demand_mps",
    "leader_age_s",
    "estimate_error_m",
    "wind_n_mps",
    "wind_e_mps",
    "wind_d_mps",
)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    built = load_and_build("paper_2019_rectangle", [], duration_s=60)
    out = run_built(built)
    return write_run_dir(built, out, tmp_path_factory.mktemp("plots") / "run")


@pytest.fixture(scope="module")
def plots(run_dir):
    return make_plots(run_dir)


def _assert_png(path):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, path
    assert len(data) > 20_000, path  # a real figure, not an empty canvas


def test_every_figure_is_a_png_in_the_default_folder(run_dir, plots):
    assert [p.name for p in plots] == list(FIGURES)
    for path in plots:
        assert path.parent == run_dir / "plots"
        _assert_png(path)


def test_output_is_deterministic(run_dir, plots, tmp_path):
    again = make_plots(run_dir, tmp_path / "again")
    assert [p.name for p in again] == [p.name for p in plots]
    for a, b in zip(plots, again, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_annotations_come_from_the_recorded_scenario(run_dir):
    run = load_run(run_dir)
    assert run.ids == ["uav1", "uav2"] and run.m == 3
    np.testing.assert_array_equal(run.offsets, [[-10, 10, 20], [-10, -10, -20]])
    assert run.threshold_m == 10.0
    assert run.steady_after_s == 60.0


def test_figures_without_their_columns_are_skipped(run_dir, tmp_path):
    bare = tmp_path / "bare"
    bare.mkdir()
    shutil.copy(run_dir / "summary.json", bare / "summary.json")
    shutil.copy(run_dir / "scenario.yaml", bare / "scenario.yaml")
    table = pq.read_table(run_dir / "timeseries.parquet")
    table = table.drop_columns([c for c in OPTIONAL_COLUMNS if c in table.column_names])
    pq.write_table(table, bare / "timeseries.parquet")
    written = make_plots(bare, tmp_path / "out")
    assert {p.name for p in written} == set(FIGURES) - OPTIONAL
    for path in written:
        _assert_png(path)


def test_missing_timeseries_is_a_value_error(run_dir, tmp_path):
    shutil.copy(run_dir / "summary.json", tmp_path / "summary.json")
    shutil.copy(run_dir / "scenario.yaml", tmp_path / "scenario.yaml")
    with pytest.raises(ValueError, match=r"timeseries\.parquet is missing") as info:
        make_plots(tmp_path)
    assert str(tmp_path) in str(info.value)
    assert not (tmp_path / "plots").exists()


@pytest.mark.parametrize(
    "what", ["directory", "summary", "summary_json", "scenario", "scenario_yaml", "columns"]
)
def test_bad_run_directories_are_value_errors(run_dir, tmp_path, what):
    target = tmp_path / "run"
    if what != "directory":
        shutil.copytree(run_dir, target, ignore=shutil.ignore_patterns("plots"))
    if what == "summary":
        (target / "summary.json").unlink()
    elif what == "summary_json":
        (target / "summary.json").write_text("{not json")
    elif what == "scenario":
        (target / "scenario.yaml").unlink()
    elif what == "scenario_yaml":
        (target / "scenario.yaml").write_text("agents: 3\n")
    elif what == "columns":
        table = pq.read_table(target / "timeseries.parquet").drop_columns(["zeta_norm_m"])
        pq.write_table(table, target / "timeseries.parquet")
    expected = {
        "directory": "no such directory",
        "summary": r"summary\.json is missing",
        "summary_json": "not a valid summary",
        "scenario": r"scenario\.yaml is missing \(the run directory was written by a testbed",
        "scenario_yaml": r"scenario\.yaml:1: .*the run's recorded scenario",
        "columns": "missing columns zeta_norm_m",
    }[what]
    with pytest.raises(ValueError, match=expected) as info:
        make_plots(target)
    assert str(target) in str(info.value)
