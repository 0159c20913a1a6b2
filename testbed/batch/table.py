"""The results table of a batch: an append-only journal while the batch runs, compacted into
``results.parquet`` and ``results.csv``.

Files in the batch directory ``DIR``::

    DIR/results.parquet        the table (one row per run, sorted by batch index)
    DIR/results.csv            the same table as CSV (the fallback when the parquet is damaged)
    DIR/results.journal.jsonl  only while a batch runs, or after one was killed (SIGKILL, power,
                               a crash): the rows recorded since the table was last written, one
                               JSON object per line (a row exactly as the table gets it; NaN
                               and infinities as Python's ``json`` writes them)

Why: rewriting the whole table after every run costs O(rows) per run, O(N^2) a batch (about
1 s a run at 10^4 rows). Here a finished run costs one ``write`` of one line to the journal
(about 0.1 ms); the table is rewritten from memory (a *snapshot*, after which the journal is
emptied) only when the time since the last snapshot is at least ``max(SNAPSHOT_MIN_S, last
snapshot's cost / SNAPSHOT_SHARE)``, so snapshots take at most ~0.2 % of a batch's wall time
whatever its size, and the table others read mid-batch is never far behind (the first run of
each session is written at once). When the batch ends (completed, stopped by a signal, or
raising) the table is written once more and the journal removed: a finished batch directory
holds the two table files and no journal, as before.

Atomicity (a kill at any instant loses no finished run and duplicates no row):

- the table files are only ever replaced whole (written to ``.NAME.tmp-PID``, renamed in);
- a journal record is one ``write(2)`` of one line on an ``O_APPEND`` descriptor: after a kill
  the journal is whole records, possibly followed by one record cut short, with no newline;
- the journal is emptied (or removed) only *after* both table files holding its rows are in
  place, so every recorded row is in the table, in the journal, or both;
- reading merges the table and the journal by ``run_id``, the journal winning (its rows are
  never older than the table's: a snapshot is written from memory that holds them all), so a
  row in both is one row; a record cut short is dropped with a warning and cut off the journal
  before the next append, and the run it described is recorded again from its run directory
  (``summary.json`` is in place before the worker reports, so a finished run always has one)
  or, if it had none (an error row), run again.

Nothing is fsynced (as before): the kill of the process at any instant is covered, a power cut
loses what the OS had not yet written (and the runs whose directories it had written are
recovered as above). Damage that no kill makes (a record in the middle that does not read) is
skipped with a warning; a journal that cannot be read at all is refused in one line.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

RESULTS = "results.parquet"
RESULTS_CSV = "results.csv"
JOURNAL = "results.journal.jsonl"
TABLE_FILES = (RESULTS, RESULTS_CSV, JOURNAL)
#: Snapshots of the table mid-batch take at most this share of the batch's wall time.
SNAPSHOT_SHARE = 0.002
#: ... and come at most this often (s); the first finished run of a session is written at once.
SNAPSHOT_MIN_S = 2.0
_STRING_COLUMNS = ("run_id", "scenario", "status", "error", "run_dir")

Warn = Callable[[str], None]


class BatchError(ValueError):
    """A batch directory that cannot be used as asked (one line, naming the file)."""


def short_line(exc: BaseException | str) -> str:
    """An error (or its text) for a message: one line, at most 200 characters."""
    text = " ".join(str(exc).split())
    return text if len(text) <= 200 else text[:197] + "..."


# ---------------------------------------------------------------------------------------------
# Reading


def read_results(out_dir: Path, warn: Warn | None = None) -> list[dict[str, Any]]:
    """The rows of ``DIR``'s table: ``results.parquet`` (or ``results.csv``) merged with the
    journal a running or killed batch leaves (none when there is neither).

    A parquet that cannot be read, or is not a results table (no ``run_id``), is replaced by
    ``results.csv`` when that reads (``warn`` is told); else :class:`BatchError`. A directory
    in place of any of the files is a BatchError too (it is never removed). Journal records
    that do not read are skipped (``warn`` is told; see the module docstring).
    """
    return _load(Path(out_dir), warn)[0]


def _load(out_dir: Path, warn: Warn | None) -> tuple[list[dict[str, Any]], _JournalState]:
    """(merged rows, the journal's state). The journal is read before the table: a snapshot
    written in between (by a batch running now) moves rows from the journal into the table, so
    this order sees every row either way."""
    for name in TABLE_FILES:
        if (out_dir / name).is_dir():
            raise BatchError(f"{out_dir / name}: is a directory, not a results table; move it "
                             "aside")  # fmt: skip
    journal = _read_journal(out_dir / JOURNAL, warn)
    rows = {r["run_id"]: r for r in _read_table(out_dir, warn)}
    for row in journal.rows:
        rows[row["run_id"]] = row
    return list(rows.values()), journal


def read_table_file(path: Path) -> pa.Table:
    """The parquet file at ``path``, read through one open descriptor.

    A running batch replaces its table by renaming a new file over it. ``pq.read_table(path)``
    opens the path more than once (the footer, then the pages), so a replacement in between
    mixes the old file's footer with the new file's pages ("Couldn't deserialize thrift").
    One descriptor keeps reading the file it opened, whatever is renamed over the name.
    """
    with open(path, "rb") as f:
        return pq.read_table(f)


def _read_table(out_dir: Path, warn: Warn | None) -> list[dict[str, Any]]:
    path, csv_path = out_dir / RESULTS, out_dir / RESULTS_CSV
    if not path.exists() and not csv_path.exists():
        return []
    problem = "is missing"
    if path.exists():
        try:
            return _table_rows(read_table_file(path))
        except (OSError, ValueError, pa.ArrowException) as exc:
            problem = f"is not a readable results table ({short_line(exc)})"
    try:
        options = pacsv.ConvertOptions(column_types=dict.fromkeys(_STRING_COLUMNS, pa.string()),
                                       strings_can_be_null=True)  # fmt: skip
        with open(csv_path, "rb") as f:
            rows = _table_rows(pacsv.read_csv(f, convert_options=options))
    except (OSError, ValueError, pa.ArrowException) as exc:
        why = "is missing" if not csv_path.exists() else f"cannot replace it ({short_line(exc)})"
        raise BatchError(
            f"{path}: {problem} and {csv_path.name} {why}; move them aside to start the table "
            "again (the run directories stay)"
        ) from None
    if warn is not None:
        warn(f"{path}: {problem}; recovered {len(rows)} row(s) from {csv_path.name}")
    return rows


def _table_rows(table: pa.Table) -> list[dict[str, Any]]:
    """The rows of a results table; ValueError when it has no usable ``run_id`` column."""
    if "run_id" not in table.column_names:
        raise ValueError("no run_id column")
    rows = table.to_pylist()
    if any(not isinstance(r["run_id"], str) or not r["run_id"] for r in rows):
        raise ValueError("a row without a run_id")
    return rows


class _JournalState:
    """What reading the journal found: its rows, the bytes that are whole records (None: no
    journal), and whether the last whole record lacks its newline."""

    def __init__(self, rows: list[dict[str, Any]], good: int | None, newline: bool) -> None:
        self.rows = rows
        self.good = good
        self.needs_newline = newline


def _record(line: bytes) -> dict[str, Any] | None:
    """A journal line as a row, or None when it is not one."""
    try:
        row = json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        return None
    if not isinstance(row, dict) or not isinstance(row.get("run_id"), str) or not row["run_id"]:
        return None
    return row


def _read_journal(path: Path, warn: Warn | None) -> _JournalState:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return _JournalState([], None, False)
    except OSError as exc:
        raise BatchError(f"{path}: cannot read the batch's journal ({exc.strerror or exc}); "
                         "move it aside (its runs are recovered from their run directories)"
                         ) from None  # fmt: skip
    lines = data.split(b"\n")
    tail = lines.pop()  # what follows the last newline: b"" unless the last record was cut
    rows, bad = [], []
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        row = _record(line)
        if row is None:
            bad.append(number)
        else:
            rows.append(row)
    good, newline = len(data) - len(tail), False
    if tail:
        row = _record(tail)
        if row is not None:  # whole, only its newline missing
            rows.append(row)
            good, newline = len(data), True
        elif warn is not None:
            warn(f"{path}: its last record was cut short (the batch was killed while writing "
                 "it); dropped: that run is recorded again from its run directory, or run "
                 "again")  # fmt: skip
    if bad and warn is not None:
        shown = ", ".join(map(str, bad[:5])) + (", ..." if len(bad) > 5 else "")
        warn(f"{path}: {len(bad)} damaged record(s) (line {shown}) skipped: those runs are "
             "recorded again from their run directories, or run again")  # fmt: skip
    return _JournalState(rows, good, newline)


# ---------------------------------------------------------------------------------------------
# Writing


def write_results(out_dir: Path, rows: list[dict[str, Any]]) -> None:
    """Write the table as parquet and CSV, each to a temporary file renamed into place, so an
    interrupted batch always leaves a valid table. Rows are sorted by batch index; columns come
    in the order they first appear in the sorted rows; a column of ints and floats is float, a
    column of other mixed types is text."""
    out_dir = Path(out_dir)
    rows = sorted(rows, key=lambda r: (r.get("index") is None, r.get("index"), r["run_id"]))
    names: dict[str, None] = {}
    for r in rows:
        for k in r:
            if k not in names:
                names[k] = None
    columns = {}
    for name in names:
        values = [r.get(name) for r in rows]
        kinds = {type(v) for v in values if v is not None}
        if kinds <= {int, float} and float in kinds:
            values = [None if v is None else float(v) for v in values]
        elif len(kinds) > 1:
            values = [None if v is None else str(v) for v in values]
        columns[name] = values
    table = pa.table(columns)
    for name, write in ((RESULTS, pq.write_table), (RESULTS_CSV, pacsv.write_csv)):
        tmp = out_dir / f".{name}.tmp-{os.getpid()}"
        write(table, tmp)
        tmp.replace(out_dir / name)


class ResultsTable:
    """``DIR``'s table while a batch records into it (hold the batch lock: one writer).

    ``rows``: every row by run id (what :func:`read_results` gives, then every :meth:`add`).
    :meth:`add` appends a row to the journal and may snapshot the table; :meth:`close` writes
    the table and removes the journal. ``clock`` (s), ``share`` and ``min_interval_s`` (default
    :data:`SNAPSHOT_SHARE`, :data:`SNAPSHOT_MIN_S`) decide when to snapshot (a benchmark passes
    a simulated clock). ``seconds``: time spent in :meth:`add` and :meth:`close`.
    """

    def __init__(
        self,
        out_dir: Path,
        warn: Warn | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
        share: float | None = None,
        min_interval_s: float | None = None,
    ) -> None:
        self.out_dir = Path(out_dir)
        self.path = self.out_dir / JOURNAL
        rows, self._journal = _load(self.out_dir, warn)
        self.rows: dict[str, dict[str, Any]] = {r["run_id"]: r for r in rows}
        self._clock = clock
        self._share = float(SNAPSHOT_SHARE if share is None else share)
        self._min_s = float(SNAPSHOT_MIN_S if min_interval_s is None else min_interval_s)
        self._fd: int | None = None
        self._dirty = self._journal.good is not None  # a journal to fold into the table
        self._last_at = -math.inf
        self._last_cost = 0.0
        self.seconds = 0.0
        self.snapshots = 0
        self.appended = 0

    def _open(self) -> int:
        """The journal, opened for appending; a record cut short by a kill is cut off first."""
        if self._fd is None:
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            try:
                good = self._journal.good
                if good is not None and os.fstat(fd).st_size > good:
                    os.ftruncate(fd, good)
                if self._journal.needs_newline:
                    _write_all(fd, b"\n")
            except BaseException:
                os.close(fd)
                raise
            self._journal.needs_newline = False
            self._fd = fd
        return self._fd

    def add(self, row: dict[str, Any]) -> None:
        """Record ``row`` (replacing the row of its run id): one line on the journal, then a
        snapshot of the table when one is due."""
        start = time.perf_counter()
        line = json.dumps(row, separators=(",", ":")).encode() + b"\n"
        _write_all(self._open(), line)
        self.rows[row["run_id"]] = row
        self.appended += 1
        self._dirty = True
        if self._clock() - self._last_at >= max(self._min_s, self._last_cost / self._share):
            self.snapshot()
        self.seconds += time.perf_counter() - start

    def snapshot(self) -> None:
        """Write the table from memory, then empty the journal (its rows are in the table)."""
        start = time.perf_counter()
        write_results(self.out_dir, list(self.rows.values()))
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
        self._dirty = False
        self._last_cost = time.perf_counter() - start
        self._last_at = self._clock()
        self.snapshots += 1

    def close(self, force: bool = False) -> None:
        """End of the batch: write the table (when anything was recorded, a journal was found,
        or ``force``) and remove the journal. When writing fails the journal stays (nothing is
        lost) and the error propagates."""
        start = time.perf_counter()
        try:
            if self._dirty or force:
                write_results(self.out_dir, list(self.rows.values()))
                self._dirty = False
            if self._fd is not None or self._journal.good is not None:
                self.path.unlink(missing_ok=True)  # its rows are in the table now
        finally:
            if self._fd is not None:
                os.close(self._fd)
                self._fd = None
            self.seconds += time.perf_counter() - start


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]
