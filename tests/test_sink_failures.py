"""A sink that fails never passes for a complete run, and never loses one.

Disk full is reproduced with a file-size limit (``RLIMIT_FSIZE``, SIGXFSZ ignored, so writes
fail with EFBIG the way they fail with ENOSPC on a full disk) on a ``testbed run`` subprocess:
the run exits 1 with one ``error:`` line naming each damaged file, no traceback, and the run
directory is published with every other output (the damage recorded in ``summary.json`` under
``sinks``). A viewer that is not there (``--spawn`` without a display or a viewer binary,
``--connect`` to a dead loopback address) is a warning: exit 0 and every file written.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from testbed.cli import main
from testbed.run_dir import verify_outputs
from testbed.telemetry.rerun_log import verify_rrd
from testbed.telemetry.tlog import verify_tlog

DURATION = ["--duration", "20", "--quiet"]
DEAD_URL = "rerun+http://127.0.0.1:9/proxy"  # the discard port: nothing listens on loopback


@pytest.fixture(autouse=True)
def _no_rerun_analytics(monkeypatch):
    monkeypatch.setenv("CI", "1")


def _limited_run(tmp_path: Path, kib: int, *args: str) -> tuple[subprocess.CompletedProcess, Path]:
    """``testbed run ARGS --out tmp_path/run`` in a subprocess whose files may not grow beyond
    ``kib`` KiB (``ulimit -f``)."""

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (kib * 1024, kib * 1024))

    out = tmp_path / "run"
    env = dict(os.environ, CI="1", TMPDIR=str(tmp_path))
    proc = subprocess.run(
        [sys.executable, "-m", "testbed", "run", *args, "--out", str(out)],
        capture_output=True, text=True, env=env, preexec_fn=limit, timeout=600,
    )  # fmt: skip
    return proc, out


def _errors(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("error:")]


def _check_published(proc: subprocess.CompletedProcess, out: Path, bad: set[str]) -> dict:
    """Exit 1, no traceback, one error line per damaged file, and the run directory holds
    every output, the damaged ones recorded in the summary. Returns the summary."""
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert proc.returncode == 1, proc.stderr[-3000:]
    errors = _errors(proc.stderr)
    named = {name for name in bad if any(f"{out / name}:" in line for line in errors)}
    assert named == bad, errors
    assert len(errors) == len(bad), errors
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["sinks"]) == bad
    assert all(v.startswith("error: ") for v in summary["sinks"].values())
    problems = {line.split(":", 1)[0] for line in verify_outputs(out)}
    assert problems <= bad, problems
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no staging left
    return summary


def test_rrd_cut_by_a_full_disk_is_an_error_not_a_complete_run(tmp_path):
    """400 KiB: the Rerun file writer fails quietly and the recording has no footer (the run
    used to exit 0 with a complete-looking directory)."""
    proc, out = _limited_run(tmp_path, 400, "paper_2019_rectangle", *DURATION)
    _check_published(proc, out, {"recording.rrd"})
    assert verify_rrd(out / "recording.rrd") is not None
    for name in ("uav1", "uav2", "leader"):
        assert verify_tlog(out / "tlog" / f"{name}.tlog") is None
    assert pq.read_metadata(out / "timeseries.parquet").num_rows == 201 * 2


def test_rrd_writer_dying_mid_run_is_an_error_not_a_traceback(tmp_path):
    """100 KiB: the writer thread dies and closing the stream raises (it used to be a
    traceback and no run directory at all)."""
    proc, out = _limited_run(tmp_path, 100, "unicycle_m3", *DURATION)
    _check_published(proc, out, {"recording.rrd"})
    assert pq.read_metadata(out / "timeseries.parquet").num_rows == 201 * 2


def test_a_recording_written_elsewhere_is_verified_too(tmp_path):
    rrd = tmp_path / "elsewhere.rrd"
    proc, out = _limited_run(tmp_path, 100, "unicycle_m3", *DURATION, "--rrd", str(rrd))
    _check_published(proc, out, {str(rrd)})
    assert verify_rrd(rrd) is not None and not (out / "recording.rrd").exists()


def test_series_that_cannot_be_written_is_an_error_the_rest_stays(tmp_path):
    proc, out = _limited_run(tmp_path, 50, "unicycle_m2", *DURATION)
    _check_published(proc, out, {"timeseries.parquet"})
    assert (out / "scenario.yaml").is_file() and (out / "versions.json").is_file()


def test_tlogs_that_cannot_be_written_are_errors_the_run_goes_on(tmp_path):
    """The tlog writers fail during the run (it used to stop the run with a traceback)."""
    proc, out = _limited_run(tmp_path, 96, "paper_2019_rectangle", "--duration", "60",
                             "--quiet", "--no-rrd")  # fmt: skip
    tlogs = {f"tlog/{name}.tlog" for name in ("uav1", "uav2", "leader")}
    summary = _check_published(proc, out, tlogs | {"timeseries.parquet"})
    assert summary["status"] == "completed" and summary["sim_time_s"] == 60.0
    assert "File too large" in summary["sinks"]["tlog/uav1.tlog"]


def test_a_summary_that_cannot_be_written_is_one_line_and_exit_1(tmp_path):
    proc, out = _limited_run(tmp_path, 1, "unicycle_m2", *DURATION)
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert proc.returncode == 1
    summary_lines = [line for line in _errors(proc.stderr) if "summary.json" in line]
    assert len(summary_lines) == 1 and str(out / "summary.json") in summary_lines[0]
    assert (out / "versions.json").is_file()  # what could be written stays


# --- the viewer is a sink: warn, keep every output, exit 0


def _viewer_run(tmp_path, capsys, flags):
    out = tmp_path / "run"
    code = main(["run", "unicycle_m3", *DURATION, "--out", str(out), *flags])
    err = capsys.readouterr().err
    assert code == 0, err
    assert not _errors(err), err
    warnings = [line for line in err.splitlines() if "viewer" in line.lower()]
    assert warnings and all(line.startswith("warning:") for line in warnings), err
    assert verify_outputs(out) == []
    assert verify_rrd(out / "recording.rrd") is None
    return warnings


def test_connect_to_a_dead_address_warns_and_keeps_every_output(tmp_path, capsys):
    warnings = _viewer_run(tmp_path, capsys, ["--connect", DEAD_URL])
    assert any(DEAD_URL in line for line in warnings)


@pytest.mark.parametrize(
    ("display", "viewer_binary"),
    [(None, False), (None, True), (":99", False)],  # never a display with a viewer: none starts
)
def test_spawn_without_a_display_or_viewer_warns_and_keeps_every_output(
    tmp_path, capsys, monkeypatch, display, viewer_binary
):
    for name in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"):
        monkeypatch.delenv(name, raising=False)
    if display is not None:
        monkeypatch.setenv("DISPLAY", display)
    if not viewer_binary:
        bin_dir = tmp_path / "bin"  # a PATH without the `rerun` viewer
        bin_dir.mkdir()
        monkeypatch.setenv("PATH", str(bin_dir))
    elif shutil.which("rerun") is None:
        pytest.skip("no rerun viewer binary on PATH")
    _viewer_run(tmp_path, capsys, ["--spawn"])


# --- the verifiers themselves


def test_verifiers_name_a_cut_file(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "paper_2019_rectangle", *DURATION, "--out", str(out)]) == 0
    assert "error:" not in capsys.readouterr().err
    assert verify_outputs(out) == []
    summary = json.loads((out / "summary.json").read_text())
    assert "sinks" not in summary  # a clean run's summary is unchanged
    for name in ("recording.rrd", "tlog/uav1.tlog", "timeseries.parquet", "summary.json"):
        path = out / name
        data = path.read_bytes()
        path.write_bytes(data[: len(data) - 7])
        problems = verify_outputs(out)
        assert [p.split(":", 1)[0] for p in problems] == [name], problems
        path.write_bytes(data)
    assert verify_outputs(out) == []
    (out / "tlog" / "uav2.tlog").write_bytes(b"")  # a log starts with a heartbeat
    assert verify_outputs(out) == ["tlog/uav2.tlog: empty (no record)"]


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
@pytest.mark.parametrize("buffer_bytes", [0, 1 << 16])
def test_a_tlog_writer_on_a_full_disk_keeps_the_error_and_never_raises(buffer_bytes):
    """/dev/full fails every write with ENOSPC, as a full disk does."""
    from testbed.geodesy import Origin
    from testbed.telemetry.tlog import TlogWriter

    writer = TlogWriter("/dev/full", 1, Origin(), buffer_bytes=buffer_bytes)
    frames = [writer.heartbeat(0.1 * k) for k in range(50)]
    writer.flush()
    writer.close()
    assert len(set(frames)) == 50  # still encoded, e.g. for a live output
    assert writer.records == 50 and writer.closed
    assert writer.error is not None and "No space left on device" in writer.error
