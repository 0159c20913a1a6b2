"""`testbed run` recording flags: recording on, off or to a file leaves summary.json (but for its
wall-clock fields) and timeseries.parquet bit-identical; bad flags are exit 2; tlogs and the
recording land in the run directory."""

from __future__ import annotations

import json
import os

import pyarrow.parquet as pq
import pytest

from testbed.cli import main
from testbed.runner import WALL_CLOCK_FIELDS

ARGS = ["--duration", "20", "--quiet"]


@pytest.fixture(autouse=True, scope="module")
def _no_rerun_analytics():
    """Rerun's tools send anonymous usage analytics unless CI is set (or `rerun analytics
    disable` was run); the tests never send any."""
    mp = pytest.MonkeyPatch()
    mp.setenv("CI", os.environ.get("CI", "1"))
    yield
    mp.undo()


def _outputs(path):
    summary = json.loads((path / "summary.json").read_text())
    for key in WALL_CLOCK_FIELDS:
        summary.pop(key)
    return summary, pq.read_table(path / "timeseries.parquet")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("telemetry")
    variants = {
        "off": ["--no-rrd", "--no-tlog"],
        "default": [],
        "file": ["--rrd", str(base / "elsewhere.rrd")],
    }
    for name, flags in variants.items():
        assert main(["run", "--out", str(base / name), *ARGS, *flags]) == 0
    return base


def test_recording_leaves_the_outputs_bit_identical(runs):
    off_summary, off_table = _outputs(runs / "off")
    for name in ("default", "file"):
        summary, table = _outputs(runs / name)
        assert summary == off_summary, name
        assert table.equals(off_table), name


def test_recording_and_tlogs_land_where_asked(runs):
    assert sorted(p.name for p in (runs / "off").iterdir()) == [
        ".testbed-run", "scenario.yaml", "summary.json", "timeseries.parquet", "versions.json"
    ]  # fmt: skip
    default = runs / "default"
    assert (default / "recording.rrd").stat().st_size > 10_000
    assert sorted(p.name for p in (default / "tlog").iterdir()) == [
        "leader.tlog", "uav1.tlog", "uav2.tlog"
    ]  # fmt: skip
    assert (runs / "elsewhere.rrd").stat().st_size > 10_000
    assert not (runs / "file" / "recording.rrd").exists()
    leftovers = [p.name for p in runs.iterdir() if p.name.startswith(".")]
    assert leftovers == []  # no staging or temporary directories left behind


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--connect", "http://127.0.0.1:9876"], "--connect"),
        (["--mavlink-udp", "localhost"], "--mavlink-udp"),
        (["--rrd", "x.rrd", "--no-rrd"], "contradict"),
    ],
)
def test_bad_recording_flags_are_exit_2(tmp_path, capsys, flags, message):
    assert main(["run", "--out", str(tmp_path / "r"), *ARGS, *flags]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()
