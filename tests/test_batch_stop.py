"""A batch directory that loses nothing and mixes nothing: Ctrl-C (SIGINT to the process group)
and SIGTERM mid-batch record every finished run, leave no staging folder, no worker process and
no traceback, and the same command resumes; a resume with other flags, a second batch into the
same directory, a damaged results table and oversized batches are refused with one line (or the
table is recovered from its CSV copy)."""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pyarrow.parquet as pq
import pytest

from testbed.batch.executors import max_workers
from testbed.batch.runner import LOCK, MANIFEST, RESULTS, RESULTS_CSV, manifest_of, run_batch
from testbed.batch.sweep import expand
from testbed.batch.table import read_table_file
from testbed.cli import main

SCENARIO = "unicycle_m2"
TESTBED = [sys.executable, "-m", "testbed"]


def _rows(out: Path) -> list[str]:
    # one descriptor: the batch renames new tables over this one while it runs
    return sorted(read_table_file(out / RESULTS).column("run_id").to_pylist())


def _run_dirs(out: Path) -> list[str]:
    return sorted(p.name for p in (out / "runs").iterdir() if not p.name.startswith("."))


def _assert_clean(out: Path) -> None:
    """Every run directory is in the table, nothing hidden is left but the lock."""
    assert _rows(out) == _run_dirs(out)
    assert [p.name for p in (out / "runs").iterdir() if p.name.startswith(".")] == []
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [LOCK, MANIFEST, RESULTS, RESULTS_CSV, "runs"]
    )


def _wait_for(ready, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    end = time.monotonic() + timeout
    while not ready():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < end, "the batch never got there"
        time.sleep(0.05)


def _interrupt(args: list[str], out: Path, signum: int, times: int, capsys) -> tuple[int, str]:
    """Start ``testbed ARGS`` in its own process group, wait until a run lands in the table
    that was not there, send ``signum`` ``times`` times (SIGINT to the group, as Ctrl-C does);
    return (exit code, stderr) once it and every process it started are gone."""
    before = len(_rows(out)) if (out / RESULTS).exists() else 0
    proc = subprocess.Popen([*TESTBED, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)  # fmt: skip
    try:
        if before == 0:  # batch.json is written under the lock: a second batch is refused
            _wait_for((out / MANIFEST).exists, proc)
            assert main(args) == 2
            err = capsys.readouterr().err
            assert err.startswith("error: --out") and "another batch" in err
            assert err.count("\n") == 1
        _wait_for(lambda: (out / RESULTS).exists() and len(_rows(out)) > before, proc)
        kids = psutil.Process(proc.pid).children(recursive=True)
        assert kids
        for _ in range(times):
            if signum == signal.SIGINT:
                os.killpg(proc.pid, signum)
            else:
                os.kill(proc.pid, signum)
            time.sleep(0.05)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    _, alive = psutil.wait_procs(kids, timeout=10)
    assert alive == []  # no worker outlives the batch
    return proc.returncode, stderr


def test_an_interrupted_batch_keeps_what_finished_and_the_same_command_resumes(tmp_path, capsys):
    out = tmp_path / "batch"
    n = 8
    args = ["batch", SCENARIO, "--seeds", str(n), "--duration", "20", "--workers", "2",
            "--quiet", "--out", str(out)]  # fmt: skip
    done = 0
    # Ctrl-C once: the running runs finish (grace); SIGTERM twice: they are stopped at once
    for signum, times, code in ((signal.SIGINT, 1, 130), (signal.SIGTERM, 2, 143)):
        returncode, stderr = _interrupt(args, out, signum, times, capsys)
        assert returncode == code, stderr
        assert "Traceback" not in stderr
        lines = stderr.splitlines()
        assert len(lines) == 1, stderr
        now = len(_rows(out))
        assert done < now < n
        assert lines[0] == (f"interrupted: {now} run(s) done, {n - now} left; resume with the "
                            "same command")  # fmt: skip
        _assert_clean(out)
        done = now
    assert main([a for a in args if a != "--quiet"]) == 0  # the same command (and its table)
    assert f"{n - done} run(s) now, {done} already in the table" in capsys.readouterr().out
    assert len(_rows(out)) == n
    _assert_clean(out)


# -- one small finished batch, copied and damaged or resumed wrongly ---------------------------


class _Inline:
    """Runs the jobs in this process (the fixture needs a finished batch, not workers)."""

    workers = 1

    def run(self, fn, jobs, on_done, stop=None):
        for job in jobs:
            on_done(job, fn(job), None)

    def close(self):
        pass


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> tuple[Path, list[str]]:
    """A finished two-run batch of a scenario copied next to it, as ``testbed ARGS`` makes it
    (the same manifest and table), and ARGS."""
    base = tmp_path_factory.mktemp("small")
    scenario = base / "uni.yaml"
    shutil.copy(Path(__file__).parents[1] / "scenarios" / f"{SCENARIO}.yaml", scenario)
    out = base / "batch"
    args = ["batch", str(scenario), "--seeds", "2", "--duration", "2", "--out", str(out)]
    specs = expand([str(scenario)], None, 2, ["duration_s=2.0"])
    manifest = manifest_of([str(scenario)], None, 2, [], 2.0)
    assert run_batch(specs, out, _Inline(), manifest=manifest).ran == 2
    return out, args


def _copy(small, tmp_path: Path) -> tuple[Path, list[str]]:
    out, args = small
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    return copy, [*args[:-1], str(copy)]


def _one_error(capsys) -> str:
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), captured.err
    return lines[0]


def test_a_resume_with_other_flags_is_refused_naming_what_differs(small, tmp_path, capsys):
    out, args = _copy(small, tmp_path)
    before = _rows(out)
    other = list(args)
    other[other.index("--seeds") + 1] = "3"
    other[other.index("--duration") + 1] = "4"
    assert main([*other, "--set", "formation.gamma=2"]) == 2
    line = _one_error(capsys)
    assert "holds a different batch" in line
    assert "--seeds 3 now, 2 there" in line and "--duration 4 now, 2 there" in line
    assert "--set formation.gamma=2 now, none there" in line
    assert _rows(out) == before == _run_dirs(out)


def test_a_resume_after_the_scenario_changed_is_refused(small, tmp_path, capsys):
    _, args = _copy(small, tmp_path)
    scenario = tmp_path / "uni.yaml"
    scenario.write_text(Path(args[1]).read_text().replace("seed: 1", "seed: 7"))
    assert main([args[0], str(scenario), *args[2:]]) == 2
    assert "scenarios uni.yaml: the file's content changed" in _one_error(capsys)


def test_a_second_batch_into_a_locked_directory_is_refused(small, tmp_path, capsys):
    out, args = _copy(small, tmp_path)
    with open(out / LOCK, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        assert main(args) == 2
    assert "another batch is running into it" in _one_error(capsys)


def test_a_truncated_table_is_recovered_from_the_csv(small, tmp_path, capsys):
    out, args = _copy(small, tmp_path)
    rows = _rows(out)
    data = (out / RESULTS).read_bytes()
    (out / RESULTS).write_bytes(data[: len(data) // 2])
    assert main(args) == 0
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    assert "results.parquet" in captured.err and "recovered 2 row(s) from results.csv" in (
        captured.err
    )
    assert "0 run(s) now, 2 already in the table" in captured.out
    assert _rows(out) == rows


def test_a_table_without_run_id_is_recovered_from_the_csv(small, tmp_path, capsys):
    out, args = _copy(small, tmp_path)
    rows = _rows(out)
    pq.write_table(pq.read_table(out / RESULTS).drop(["run_id"]), out / RESULTS)
    assert main(args) == 0
    assert "no run_id column" in capsys.readouterr().err
    assert _rows(out) == rows


@pytest.mark.parametrize("damage", ["both-unreadable", "directory"])
def test_a_table_that_cannot_be_recovered_is_refused_with_one_line(small, tmp_path, capsys,
                                                                   damage):  # fmt: skip
    out, args = _copy(small, tmp_path)
    if damage == "directory":
        (out / RESULTS).unlink()
        (out / RESULTS).mkdir()
    else:
        (out / RESULTS).write_bytes(b"PAR1 nothing")
        (out / RESULTS_CSV).write_text("garbage\n")
    assert main(args) == 2
    line = _one_error(capsys)
    assert line.startswith(f"error: {out / RESULTS}: ")
    assert _run_dirs(out) == sorted(_rows(small[0]))  # nothing removed, nothing run


# -- limits: refused before anything is expanded, started or written ---------------------------


def test_oversized_batches_are_refused_before_expanding(tmp_path, capsys):
    out = tmp_path / "never"
    grid = Path(__file__).parent / "bad_sweeps" / "too_many_runs.yaml"  # 10^6 points
    start = time.monotonic()
    assert main(["batch", SCENARIO, "--sweep", str(grid), "--out", str(out)]) == 2
    line = _one_error(capsys)
    assert "1000000 runs" in line and "more than the 100000 a batch may have" in line
    assert main(["batch", SCENARIO, "--seeds", "1000000000", "--out", str(out)]) == 2
    assert "--seeds 1000000000: must be 1..100000" in _one_error(capsys)
    assert main(["batch", SCENARIO, "--workers", str(max_workers() + 1), "--out", str(out)]) == 2
    assert f"must be 1..{max_workers()}" in _one_error(capsys)
    assert time.monotonic() - start < 30
    assert not out.exists()


def test_the_closing_line_says_how_much_of_the_time_went_into_simulation_loops(tmp_path, capsys):
    """The share is the runs' loop wall times over the workers' wall time (issue 17's batch
    figure), as batch.json's ``sessions`` records it: the printed figure is that one, and the
    loop time is the sum of the runs' summaries' ``wall_time_s``."""
    scenario = tmp_path / "uni.yaml"
    shutil.copy(Path(__file__).parents[1] / "scenarios" / f"{SCENARIO}.yaml", scenario)
    out = tmp_path / "batch"
    args = ["batch", str(scenario), "--seeds", "2", "--duration", "2", "--workers", "1", "--out",
            str(out)]  # fmt: skip
    assert main(args) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    [session] = json.loads((out / "batch.json").read_text())["sessions"]
    loops = sum(json.loads(p.read_text())["wall_time_s"] for p in out.glob("runs/*/summary.json"))
    assert session["loop_time_s"] == pytest.approx(loops, abs=2e-3)
    share = session["loop_share"]
    assert share == pytest.approx(session["loop_time_s"] / session["wall_time_s"], abs=1e-3)
    assert 0.0 < share < 1.0
    assert last.endswith(f"{share:.0%} of 1 worker(s)' time in simulation loops"), last
