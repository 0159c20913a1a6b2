"""The results table is appended to (a journal) and compacted at the end, and still loses
nothing: a batch killed at any instant (SIGKILL of ``testbed batch``; in process: a journal cut
mid-record, a snapshot or a compaction cut short) resumes with the same command into a table
with every finished run once; the final table is the one the old writer (the whole table
rewritten after each run) writes for the same runs: same columns, order, types and values."""

from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import pyarrow.parquet as pq
import pytest
from batch_helpers import FAKE_RAISE_ENV, Inline, Killed, fake_run_job, old_write_results

import testbed.batch.table as table_mod
from testbed.batch.executors import _error_text
from testbed.batch.runner import (
    JOURNAL,
    LOCK,
    MANIFEST,
    RESULTS,
    RESULTS_CSV,
    BatchError,
    Job,
    manifest_of,
    read_results,
    result_row,
    run_batch,
)
from testbed.batch.sweep import expand
from testbed.batch.table import ResultsTable, read_table_file, write_results

SCENARIO = "unicycle_m2"
N = 12


@pytest.fixture(scope="module")
def specs():
    return expand([SCENARIO], None, N, ["duration_s=2.0"])


@pytest.fixture
def here(tmp_path, monkeypatch):
    """Work in ``tmp_path`` (run_dir columns are relative: batches in two folders compare)."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _reference(specs, out: str, raising: frozenset[str] = frozenset()) -> Path:
    """The old algorithm on the same runs: every row as the batch makes it (the same job, in the
    same order), the whole table written by the old writer; into ``ref/`` beside ``out``."""
    rows = {}
    for spec in specs:
        job = Job(spec, str(Path(out) / "runs" / spec.run_id), "none")
        if spec.run_id in raising:  # raised in the batch: raise it again for its error text
            with pytest.raises(RuntimeError) as err:
                fake_run_job(job)
            summary, error = None, _error_text(err.value)
        else:
            summary = json.loads((Path(job.run_dir) / "summary.json").read_text())
            error = None
        rows[spec.run_id] = result_row(job, summary, error)
    ref = Path("ref")
    ref.mkdir(exist_ok=True)
    old_write_results(ref, list(rows.values()))
    return ref


def _same_table(out: Path, ref: Path) -> None:
    a, b = pq.read_table(out / RESULTS), pq.read_table(ref / RESULTS)
    assert a.schema.names == b.schema.names
    assert a.schema == b.schema
    _exact(a, b)
    assert (out / RESULTS_CSV).read_bytes() == (ref / RESULTS_CSV).read_bytes()


def _exact(a, b) -> None:
    """Value for value and type for type, NaN equal to NaN."""
    for x, y in zip(a.to_pylist(), b.to_pylist(), strict=True):
        for k in x:
            u, v = x[k], y[k]
            if isinstance(u, float) and math.isnan(u):
                assert isinstance(v, float) and math.isnan(v), k
            else:
                assert u == v and type(u) is type(v), (k, u, v)


def _ids(out: Path) -> list[str]:
    return read_table_file(out / RESULTS).column("run_id").to_pylist()


def _killed_batch(specs, out: str, monkeypatch, after: int, every_run: bool) -> None:
    """A batch of ``specs`` stopped after ``after`` runs as a kill stops it: no compaction at
    the end (the journal stays as it was after the last append). Snapshots: after every run,
    or only after the first."""
    saved = table_mod.SNAPSHOT_MIN_S, table_mod.SNAPSHOT_SHARE, ResultsTable.close
    monkeypatch.setattr(table_mod, "SNAPSHOT_MIN_S", 0.0 if every_run else 1e9)
    monkeypatch.setattr(table_mod, "SNAPSHOT_SHARE", 1e9)

    def no_compaction(self, force=False):
        os.close(self._fd)
        self._fd = None

    monkeypatch.setattr(ResultsTable, "close", no_compaction)
    with pytest.raises(Killed):
        run_batch(specs, Path(out), Inline(after), job_fn=fake_run_job)
    for name, value in zip(("SNAPSHOT_MIN_S", "SNAPSHOT_SHARE"), saved[:2], strict=True):
        monkeypatch.setattr(table_mod, name, value)
    monkeypatch.setattr(ResultsTable, "close", saved[2])


def test_the_final_table_is_the_one_the_old_writer_writes(specs, here, monkeypatch):
    raising = frozenset({specs[2].run_id, specs[7].run_id})
    monkeypatch.setenv(FAKE_RAISE_ENV, ",".join(raising))
    manifest = manifest_of([SCENARIO], None, N, [], 2.0)
    outcome = run_batch(specs, Path("batch"), Inline(), job_fn=fake_run_job, manifest=manifest)
    assert outcome.ran == N and outcome.failed == 2 + 2  # two raised, seeds 4 and 9 crashed
    _same_table(Path("batch"), _reference(specs, "batch", raising))
    assert sorted(p.name for p in Path("batch").iterdir()) == sorted(
        [LOCK, MANIFEST, RESULTS, RESULTS_CSV, "runs"]
    )
    # the session's timing is in batch.json; what the batch is did not change
    data = json.loads(Path("batch/batch.json").read_text())
    (session,) = data.pop("sessions")
    assert data == manifest
    assert session["ran"] == N and session["workers"] == 1 and 0 < session["loop_share"]
    assert session["loop_time_s"] == pytest.approx(
        sum(0.1 + i / 3 for i in range(N) if specs[i].run_id not in raising)
    )
    assert outcome.loop_share == pytest.approx(outcome.loop_time_s / outcome.wall_time_s)
    # a resume runs nothing and leaves the same table (and one more session)
    again = run_batch(specs, Path("batch"), Inline(), job_fn=fake_run_job, manifest=manifest)
    assert again.ran == 0 and again.skipped == N and again.loop_share is None
    _same_table(Path("batch"), Path("ref"))
    assert len(json.loads(Path("batch/batch.json").read_text())["sessions"]) == 2


@pytest.mark.parametrize("snapshots", ["first-only", "every-run"])
@pytest.mark.parametrize("cut", ["whole", "newline-missing", "mid-record", "one-byte", "empty"])
def test_a_journal_cut_by_a_kill_resumes_without_loss_or_duplicates(
    specs, here, monkeypatch, capsys, cut, snapshots
):
    k = 7
    _killed_batch(specs, "batch", monkeypatch, k, every_run=snapshots == "every-run")
    out = Path("batch")
    journal = out / JOURNAL
    data = journal.read_bytes()
    records = data.splitlines(keepends=True)
    assert len(records) == (k - 1 if snapshots == "first-only" else 0)
    if snapshots == "first-only":
        assert _ids(out) == [specs[0].run_id]  # the first run was written at once
        last = records[-1]
        keep = {"whole": len(last), "newline-missing": len(last) - 1, "empty": 0,
                "mid-record": len(last) // 2, "one-byte": 1}[cut]  # fmt: skip
        journal.write_bytes(data[: len(data) - len(last) + keep])
        # what the table reads now: every whole record, none twice
        rows = read_results(out)
        whole = cut in ("whole", "newline-missing")
        assert len(rows) == (k if whole else k - 1)
    else:
        assert _ids(out) == [s.run_id for s in specs[:k]]  # the journal was emptied each time
    outcome = run_batch(specs, out, Inline(), job_fn=fake_run_job, warn=print)
    warned = capsys.readouterr().out
    lost = snapshots == "first-only" and cut in ("mid-record", "one-byte", "empty")
    assert ("cut short" in warned) == (lost and cut != "empty")
    assert outcome.recovered == (1 if lost else 0)  # its run directory is complete
    assert outcome.ran == N - k and outcome.skipped == k - outcome.recovered
    assert _ids(out) == [s.run_id for s in specs]  # each run once, in batch order
    assert not journal.exists()
    _same_table(out, _reference(specs, "batch"))


def test_a_compaction_cut_short_leaves_rows_in_both_files_counted_once(specs, here):
    out = Path("batch")
    run_batch(specs, out, Inline(), job_fn=fake_run_job)
    ref = _reference(specs, "batch")
    # killed after the table was written, before the journal was removed: all rows in both
    lines = [json.dumps(r) for r in read_results(out)]
    (out / JOURNAL).write_text("\n".join(lines[3:] + lines[:5]) + "\n")
    rows = read_results(out)
    assert len(rows) == N and len({r["run_id"] for r in rows}) == N
    outcome = run_batch(specs, out, Inline(), job_fn=fake_run_job)
    assert outcome.ran == 0 and outcome.skipped == N
    assert not (out / JOURNAL).exists()
    _same_table(out, ref)


def test_a_damaged_record_inside_the_journal_is_skipped_and_its_run_recovered(
    specs, here, monkeypatch, capsys
):
    _killed_batch(specs, "batch", monkeypatch, 6, every_run=False)
    journal = Path("batch") / JOURNAL
    lines = journal.read_bytes().splitlines(keepends=True)
    lines[1] = b'{"run_id": "\xff garbage\n'
    journal.write_bytes(b"".join(lines))
    outcome = run_batch(specs, Path("batch"), Inline(), job_fn=fake_run_job, warn=print)
    assert "1 damaged record(s) (line 2) skipped" in capsys.readouterr().out
    assert outcome.recovered == 1 and outcome.ran == N - 6
    _same_table(Path("batch"), _reference(specs, "batch"))


def test_a_journal_that_is_a_directory_is_refused_with_one_line(specs, here):
    out = Path("batch")
    (out / JOURNAL).mkdir(parents=True)
    with pytest.raises(BatchError) as err:
        run_batch(specs, out, Inline(), job_fn=fake_run_job)
    assert str(err.value) == (f"{out / JOURNAL}: is a directory, not a results table; move it "
                              "aside")  # fmt: skip
    assert not (out / RESULTS).exists()


def test_snapshots_keep_the_table_fresh_at_a_bounded_cost(specs, here):
    """With a clock where each run takes 1 s and a snapshot is due every 2 s at least: the
    table is written at the first run and then every other run; the journal holds the rest."""
    now = [0.0]
    table = ResultsTable(Path("."), clock=lambda: now[0], share=1.0, min_interval_s=2.0)
    for i, spec in enumerate(specs[:5]):
        now[0] = float(i)
        table.add({"run_id": spec.run_id, "index": i, "wall_time_s": 1.0})
    assert table.snapshots == 3  # t = 0, 2, 4
    assert len(_ids(Path("."))) == 5 and Path(JOURNAL).read_bytes() == b""
    now[0] = 5.0
    table.add({"run_id": specs[5].run_id, "index": 5, "wall_time_s": 1.0})
    assert len(_ids(Path("."))) == 5 and len(Path(JOURNAL).read_bytes().splitlines()) == 1
    table.close()
    assert len(_ids(Path("."))) == 6 and not Path(JOURNAL).exists()


# -- the real thing: testbed batch killed with SIGKILL at random instants ----------------------


def _journal_rows(out: Path) -> int:
    try:
        return len(read_results(out))
    except (OSError, BatchError, ValueError):
        return 0


def test_a_batch_killed_at_random_instants_resumes_with_every_run_once(tmp_path):
    out = tmp_path / "batch"
    n = 8
    args = [sys.executable, "-m", "testbed", "batch", SCENARIO, "--seeds", str(n), "--duration",
            "2", "--workers", "2", "--quiet", "--out", str(out)]  # fmt: skip
    rng = random.Random(17)
    kills = 0
    for _ in range(2):
        before = _journal_rows(out)
        if before >= n - 2:
            break
        proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                start_new_session=True)  # fmt: skip
        try:
            end = time.monotonic() + 120
            while _journal_rows(out) <= before:  # a run recorded in this session
                assert proc.poll() is None, proc.communicate()
                assert time.monotonic() < end
                time.sleep(0.02)
            time.sleep(rng.uniform(0.0, 0.6))  # then anywhere: mid-append, mid-snapshot, ...
            kids = psutil.Process(proc.pid).children(recursive=True)
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=30)
            kills += 1
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
        psutil.wait_procs(kids, timeout=20)  # the workers die with the batch (PDEATHSIG)
    assert kills >= 1
    same = [a for a in args if a != "--quiet"]  # the same command, with its closing lines
    done = subprocess.run(same, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    specs = expand([SCENARIO], None, n, ["duration_s=2.0"])
    assert _ids(out) == [s.run_id for s in specs]  # every run once, in batch order
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [LOCK, MANIFEST, RESULTS, RESULTS_CSV, "runs"]
    )
    assert [p.name for p in (out / "runs").iterdir() if p.name.startswith(".")] == []
    # the table is the old writer's for the same runs (rows rebuilt from the run directories)
    rows = []
    for spec in specs:
        job = Job(spec, str(out / "runs" / spec.run_id), "none")
        summary = json.loads((Path(job.run_dir) / "summary.json").read_text())
        rows.append(result_row(job, summary, None))
    ref = tmp_path / "ref"
    ref.mkdir()
    old_write_results(ref, rows)
    _same_table(out, ref)
    sessions = json.loads((out / MANIFEST).read_text())["sessions"]  # killed ones add none
    assert sessions[-1]["interrupted"] is None and sessions[-1]["workers"] == 2


def test_a_table_read_while_a_batch_replaces_it_reads_whole(tmp_path):
    """A reader mid-batch (``testbed batch-figures``, a resume check, a user's script) meets the
    table being renamed over again and again: every read gets one whole table, never the old
    file's footer with the new file's pages (``pq.read_table(path)`` opens the path twice and
    fails about a third of the time here), and never falls back to the CSV copy."""
    sizes = (3, 40)

    def rows(n: int) -> list[dict]:
        return [{"run_id": f"r{i:03d}", "index": i, "rms_m": 0.5 * i} for i in range(n)]

    write_results(tmp_path, rows(sizes[0]))
    stop = threading.Event()

    def writer() -> None:
        k = 0
        while not stop.is_set():
            k += 1
            write_results(tmp_path, rows(sizes[k % 2]))

    thread = threading.Thread(target=writer)
    thread.start()
    warnings: list[str] = []
    seen: set[int] = set()
    try:
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            got = read_results(tmp_path, warnings.append)
            n = len(got)
            assert n in sizes and [r["run_id"] for r in got] == [f"r{i:03d}" for i in range(n)]
            seen.add(n)
            assert len(read_table_file(tmp_path / RESULTS)) in sizes
    finally:
        stop.set()
        thread.join()
    assert warnings == []
    assert seen == set(sizes)  # the race was met: both tables were read
