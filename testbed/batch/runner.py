"""A batch: many runs (sweep points x seeds) over an executor, with a results table that loses
nothing.

Layout of the batch directory ``DIR``::

    DIR/batch.json        what the batch is (manifest_of): written at its first start; each
                          session that ends (not one killed) adds its timing to ``sessions``
                          (wall time, simulation-loop time, their share: BatchOutcome.timing)
    DIR/.lock             held (fcntl.flock) by the batch running into DIR
    DIR/results.parquet   one row per run (replaced atomically: at the first run of a session,
                          then at most every max(2 s, 500 x its write time), and at the end;
                          testbed.batch.table)
    DIR/results.csv       the same table as CSV (the fallback when the parquet is damaged)
    DIR/results.journal.jsonl  only while a batch runs or after one was killed: the rows not yet
                          in the table, one JSON line each (folded in by the next start)
    DIR/runs/<run_id>/    each run's directory (testbed.run_dir: summary.json,
                          timeseries.parquet, scenario.yaml, versions.json; and recording.rrd
                          with --record all, or failed runs' with --record failed)

A row: ``run_id``, ``index``, ``scenario``, ``seed``, the swept values (``swept.<path>``),
``status`` (the run's status, or ``error`` when it raised or its worker died), ``error`` (text),
``wall_time_s``, and every summary figure flattened with dots (``formation.rms_position_error_m``,
``agents.uav1.rms_position_error_m``, ``network.loss_fraction``, ...). Resume: running the same
batch into the same ``DIR`` skips the run ids already in the table (``retry_failed`` reruns the
failed ones) and records, without running them again, runs whose directory is complete
(``summary.json``) but which are not in the table (they finished as the batch was stopped).

Safety: one batch at a time per ``DIR`` (the lock; a second is refused); a ``DIR`` whose
``batch.json`` describes another batch (other scenarios or contents, sweep, seeds, ``--set``,
``--duration`` or testbed version) is refused, naming what differs; an unreadable
``results.parquet`` is replaced by ``results.csv`` when that reads, else refused; a journal
record cut short by a kill is dropped and its run recovered from its run directory. Stale staging
directories of this batch's own naming (``runs/.<run_id>.staging-*``, ``.tmp-*``, ``.old-*``, left
by killed workers) are removed at the start and end. Every refusal is a :class:`BatchError`,
one line.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import shutil
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from testbed import __version__
from testbed.batch.executors import Executor, Stop
from testbed.batch.table import (
    JOURNAL,
    RESULTS,
    RESULTS_CSV,
    TABLE_FILES,
    BatchError,
    ResultsTable,
    read_results,
    short_line,
    write_results,
)
from testbed.specs import spec_columns

try:
    import fcntl
except ImportError:  # not POSIX: no lock
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "JOURNAL", "LOCK", "MANIFEST", "RESULTS", "RESULTS_CSV", "BatchError", "BatchOutcome", "Job",
    "clean_staging", "closing_table", "finished_summary", "locked_dir", "manifest_of",
    "read_results", "result_row", "run_batch", "run_job", "write_results",
]  # fmt: skip
MANIFEST = "batch.json"
MANIFEST_SCHEMA = "testbed.batch/1"
LOCK = ".lock"
#: Staging names testbed.run_dir uses beside a run directory (``.<name>.staging-<pid>-<hex>``).
_STAGING = re.compile(r"\.([0-9a-f]{16})\.(staging|tmp|old)-(\d+)-[0-9a-f]{8}")
_RUN_LOCK = re.compile(r"\.[0-9a-f]{16}\.lock")
_TABLE_TMP = re.compile(r"\.(results\.parquet|results\.csv|batch\.json)\.tmp-(\d+)")
KEY_METRICS = (
    "formation.rms_position_error_m",
    "formation.rms_interagent_error_m",
    "safety.min_separation_m",
)


@dataclass(frozen=True)
class Job:
    """One run to execute: its spec, where its run directory goes, and what to record."""

    spec: Any  # testbed.batch.sweep.RunSpec
    run_dir: str
    record: str  # none | failed | all
    spec_texts: tuple[str, ...] = ()  # the batch's --spec, added to the scenario's specs:

    @property
    def key(self) -> str:
        return self.spec.run_id


def run_job(job: Job) -> dict[str, Any]:
    """Execute one run in this process (a worker) and write its run directory
    (:func:`testbed.run_dir.run_to_dir`); returns the summary dictionary. Runs that end badly
    (crashed, diverged) return normally with their status; exceptions propagate to the
    executor, which reports them as failed rows."""
    os.environ.setdefault("CI", "1")  # no Rerun analytics from batch workers
    from testbed.build import load_and_build
    from testbed.run_dir import run_to_dir
    from testbed.specs import with_specs
    from testbed.telemetry.session import TelemetryOptions

    spec = job.spec
    built = with_specs(load_and_build(spec.scenario, list(spec.overrides), spec.seed),
                       job.spec_texts)  # fmt: skip
    record = job.record in ("all", "failed") and built.scenario.dimension == 3
    return run_to_dir(
        built, Path(job.run_dir), TelemetryOptions(tlog=False) if record else None, force=True,
        rrd_in_run_dir=record, keep_recordings="failed" if job.record == "failed" else "all",
        run_name=spec.run_id,
    )  # fmt: skip


def flatten(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary's scalar figures as ``a.b.c`` columns (agents keyed by their id); the specs'
    results as ``spec.K.*`` columns (:func:`testbed.specs.spec_columns`)."""
    out: dict[str, Any] = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                walk(f"{prefix}.{k}" if prefix else str(k), v)
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for item in value:
                walk(f"{prefix}.{item.get('id', len(out))}", {k: v for k, v in item.items()
                                                              if k != "id"})  # fmt: skip
        elif isinstance(value, bool | int | float | str) or value is None:
            out[prefix] = value
        # lists of numbers (speed limits, warnings) stay in summary.json

    walk("", {k: v for k, v in summary.items()
              if k not in ("blocks", "warnings", "schema", "specs")})  # fmt: skip
    out.update(spec_columns(summary))
    return out


def result_row(job: Job, summary: dict[str, Any] | None, error: str | None,
               wall: float | None = None) -> dict[str, Any]:  # fmt: skip
    """The results-table row of one run (the module docstring's columns): ``summary`` is None
    when the run raised or its worker died (``error``: why); ``wall`` the run's wall time (s),
    by default its summary's ``wall_time_s`` (NaN when it has none)."""
    if wall is None:
        wall = _wall(summary)
    spec = job.spec
    row: dict[str, Any] = {
        "run_id": spec.run_id,
        "index": spec.index,
        "scenario": spec.scenario_name,
        "seed": spec.seed,
    }
    for path, value in spec.swept.items():
        row[f"swept.{path}"] = (
            value if isinstance(value, bool | int | float | str) else json.dumps(value)
        )
    row["status"] = "error" if summary is None else summary.get("status")
    row["error"] = error
    row["wall_time_s"] = wall
    row["run_dir"] = job.run_dir
    if summary is not None:
        for k, v in flatten(summary).items():
            row.setdefault(k, v)
    return row


# ---------------------------------------------------------------------------------------------
# The batch directory: what it holds (batch.json), who writes it (the lock), stale staging


def manifest_of(
    scenarios: Sequence[str],
    sweep: str | Path | None,
    seeds: int | None,
    overrides: Sequence[str],
    duration_s: float | None,
    spec_texts: Sequence[str] = (),
) -> dict[str, Any]:
    """``batch.json``: what a batch is, as given on the command line: each scenario's resolved
    path and the SHA-256 of its file, the sweep file's, ``--seeds``, ``--set``, ``--duration``,
    ``--spec`` (``specs``, only when given) and the testbed version. Two batches with equal
    manifests have the same runs."""
    from testbed.batch.sweep import resolve_sweep_path
    from testbed.scenario import resolve_scenario_path

    def file_of(path: Path) -> dict[str, str]:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        return {"path": str(path.resolve()), "sha256": digest}

    return {
        "schema": MANIFEST_SCHEMA,
        "testbed": __version__,
        "scenarios": [file_of(resolve_scenario_path(s)) for s in scenarios],
        "sweep": None if sweep is None else file_of(resolve_sweep_path(sweep)),
        "seeds": seeds,
        "overrides": list(overrides),
        "duration_s": duration_s,
        **({"specs": list(spec_texts)} if spec_texts else {}),
    }


def _manifest_differences(now: dict[str, Any], then: dict[str, Any]) -> list[str]:
    """What differs between two manifests, as ``what: X now, Y in batch.json`` texts."""

    def names(files: list[dict[str, str]] | None) -> str:
        return ", ".join(Path(f.get("path", "?")).name for f in files or []) or "none"

    out = []
    if now.get("testbed") != then.get("testbed"):
        out.append(f"testbed version {now.get('testbed')} now, {then.get('testbed')} there")
    for key, label in (("scenarios", "scenarios"), ("sweep", "--sweep")):
        a, b = now.get(key), then.get(key)
        a_list = a if isinstance(a, list) else [a] if a else []
        b_list = b if isinstance(b, list) else [b] if b else []
        if [f.get("sha256") for f in a_list] != [f.get("sha256") for f in b_list]:
            if names(a_list) == names(b_list):
                out.append(f"{label} {names(a_list)}: the file's content changed")
            else:
                out.append(f"{label} {names(a_list)} now, {names(b_list)} there")
    for key, label, default in (("seeds", "--seeds", "not given"),
                                ("overrides", "--set", "none"),
                                ("specs", "--spec", "none"),
                                ("duration_s", "--duration", "not given")):  # fmt: skip
        a, b = now.get(key), then.get(key)
        if a != b:
            shown = [default if v in (None, []) else " ".join(v) if isinstance(v, list) else
                     f"{v:g}" if isinstance(v, float) else str(v) for v in (a, b)]  # fmt: skip
            out.append(f"{label} {shown[0]} now, {shown[1]} there")
    return out


def _check_manifest(out_dir: Path, manifest: dict[str, Any] | None) -> None:
    """Refuse a ``DIR`` that holds another batch; record ``manifest`` in a new one."""
    path = out_dir / MANIFEST
    if path.exists() or path.is_symlink():
        try:
            then = json.loads(path.read_text(encoding="utf-8"))
            if not isinstance(then, dict) or then.get("schema") != MANIFEST_SCHEMA:
                raise ValueError(f"not a {MANIFEST_SCHEMA} manifest")
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise BatchError(f"{path}: cannot tell what batch --out holds ({short_line(exc)})"
                             ) from None  # fmt: skip
        if manifest is None:
            raise BatchError(f"{out_dir}: holds a testbed batch ({MANIFEST}); use another folder")
        differ = _manifest_differences(manifest, then)
        if differ:
            raise BatchError(
                f"--out {out_dir} holds a different batch ({path}): {'; '.join(differ)}; resume "
                "with the same command, or use another --out"
            )
        return
    if manifest is None:
        return
    if any((out_dir / name).exists() for name in TABLE_FILES):
        raise BatchError(
            f"--out {out_dir}: has a results table but no {MANIFEST} (written by testbed regress "
            "or an older testbed), so what it holds is unknown; use another --out"
        )
    tmp = out_dir / f".{MANIFEST}.tmp-{os.getpid()}"
    tmp.write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    tmp.replace(path)


@contextlib.contextmanager
def locked_dir(out_dir: Path, check_manifest: Callable[[Path], None]) -> Iterator[None]:
    """One session's hold on a batch directory: ``DIR/runs`` created (BatchError when it cannot
    be), ``DIR/.lock`` held while inside (BatchError when another process holds it), then
    ``check_manifest(DIR)`` (refuses a ``DIR`` that holds something else, records the manifest
    in a new one) and stale staging removed (:func:`clean_staging`) before the body runs."""
    try:
        (out_dir / "runs").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BatchError(f"--out {out_dir}: cannot create it ({exc.strerror or exc})") from None
    with _locked(out_dir):
        check_manifest(out_dir)
        clean_staging(out_dir)
        yield


@contextlib.contextmanager
def _locked(out_dir: Path) -> Iterator[None]:
    """Hold ``DIR/.lock`` (an exclusive ``flock``; released when the process ends, however it
    ends). BatchError when another process holds it."""
    path = out_dir / LOCK
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise BatchError(f"{path}: cannot open the batch lock ({exc.strerror or exc})") from None
    try:
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 32).decode(errors="replace").strip()
                by = f" by process {holder}" if holder.isdigit() else ""
                raise BatchError(
                    f"--out {out_dir}: another batch is running into it ({path} is held{by}); "
                    "wait for it to end or use another --out"
                ) from None
            except OSError as exc:
                raise BatchError(f"{path}: cannot lock it ({exc.strerror or exc})") from None
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)


def clean_staging(out_dir: Path) -> int:
    """Remove what killed workers and writers left in ``DIR``, only names of the batch's own
    patterns whose process (the pid in the name) is gone: ``runs/.<run_id>.staging-*`` and
    ``.tmp-*`` directories, ``runs/.<run_id>.lock`` files, the table's temporary files. An
    ``runs/.<run_id>.old-*`` goes back to ``runs/<run_id>`` when that is missing (a replacement
    cut short), else it is removed. Call with the lock held. Returns how many."""
    count = 0
    runs = out_dir / "runs"
    for item in sorted(runs.iterdir()) if runs.is_dir() else ():
        if item.is_symlink():
            continue
        match = _STAGING.fullmatch(item.name)
        if match is not None and item.is_dir() and not _alive(int(match.group(3))):
            target = runs / match.group(1)
            if match.group(2) == "old" and not target.exists():
                item.rename(target)
            else:
                shutil.rmtree(item, ignore_errors=True)
            count += 1
        elif _RUN_LOCK.fullmatch(item.name) and item.is_file():
            holder = item.read_text(errors="replace").strip()
            if not (holder.isdigit() and _alive(int(holder))):
                item.unlink(missing_ok=True)
                count += 1
    for item in out_dir.iterdir():
        match = _TABLE_TMP.fullmatch(item.name)
        if match and item.is_file() and not item.is_symlink() and not _alive(int(match.group(2))):
            item.unlink(missing_ok=True)
            count += 1
    return count


def _alive(pid: int) -> bool:
    """Whether process ``pid`` may still be running (this one counts as gone: what it left
    behind here is stale, since it holds the lock and runs nothing at that moment)."""
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (OSError, OverflowError):
        return True
    return True


def finished_summary(job: Job) -> dict[str, Any] | None:
    """The summary of a complete run directory of ``job`` (None when there is none)."""
    path = Path(job.run_dir) / "summary.json"
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return summary if isinstance(summary, dict) and "status" in summary else None


@dataclass
class BatchOutcome:
    """What a batch did: every row of the table, and how many ran now, skipped (already in the
    table), recovered (complete run directories not in the table), failed; when a stop was
    requested, ``interrupted`` is its signal and ``left`` the runs not done.

    Where this session's time went: ``wall_time_s`` from the call of :func:`run_batch` (or its
    ``started``) to its return, ``loop_time_s`` the sum of the simulation-loop wall times
    (``wall_time_s`` of each summary) of the runs it ran, on ``workers`` workers, and
    ``table_s`` the time spent recording rows (:class:`testbed.batch.table.ResultsTable`)."""

    rows: list[dict[str, Any]]
    ran: int
    skipped: int
    failed: int
    recovered: int = 0
    interrupted: int | None = None
    left: int = 0
    wall_time_s: float = 0.0
    loop_time_s: float = 0.0
    workers: int = 1
    table_s: float = 0.0

    @property
    def loop_share(self) -> float | None:
        """The share of the workers' wall time (``workers x wall_time_s``) spent inside
        simulation loops; None when nothing ran."""
        if self.ran == 0 or self.wall_time_s <= 0:
            return None
        return self.loop_time_s / (max(1, self.workers) * self.wall_time_s)

    def timing(self) -> dict[str, Any]:
        """This session's figures, as ``batch.json`` records them (``sessions``)."""
        share = self.loop_share
        return {
            "ran": self.ran, "workers": self.workers,
            "wall_time_s": round(self.wall_time_s, 3),
            "loop_time_s": round(self.loop_time_s, 3),
            "loop_share": None if share is None else round(share, 4),
            "table_s": round(self.table_s, 4),
            "interrupted": self.interrupted,
        }  # fmt: skip


def run_batch(
    specs: Sequence[Any],
    out_dir: Path,
    executor: Executor,
    record: str = "none",
    retry_failed: bool = False,
    progress: bool = False,
    job_fn: Callable[[Job], Any] = run_job,
    stop: Stop | None = None,
    manifest: dict[str, Any] | None = None,
    warn: Callable[[str], None] | None = None,
    started: float | None = None,
    spec_texts: Sequence[str] = (),
) -> BatchOutcome:
    """Run ``specs`` (RunSpecs) not yet in ``DIR``'s table; each finished run is appended to the
    table's journal (:class:`testbed.batch.table.ResultsTable`), the table written at the end.

    Holds ``DIR/.lock`` throughout. ``manifest`` (:func:`manifest_of`): recorded in a new
    ``DIR``, compared with an existing one; this session's timing is added to its ``sessions``
    (:meth:`BatchOutcome.timing`). ``stop``: set by the caller's signal handlers; the executor
    stops handing out runs, the runs that finish are recorded (also those whose result was cut
    off but whose run directory is complete), staging is cleaned, and the outcome says
    ``interrupted``. ``started``: a :func:`time.monotonic` reading the session's wall time
    counts from (default: now; the command line passes its own start, so the expansion of the
    sweep counts). ``spec_texts``: specs (``--spec``) every run checks besides its scenario's
    (:class:`Job`). Raises :class:`BatchError` (nothing run) for a ``DIR`` that cannot be used.
    """
    started = time.monotonic() if started is None else started
    out_dir = Path(out_dir)
    with locked_dir(out_dir, lambda folder: _check_manifest(folder, manifest)):
        outcome = _run_locked(specs, out_dir, executor, record, retry_failed, progress, job_fn,
                              stop, warn, tuple(spec_texts))  # fmt: skip
        outcome.wall_time_s = time.monotonic() - started
        if manifest is not None:
            _add_session(out_dir, outcome.timing(), warn)
        return outcome


def _add_session(out_dir: Path, timing: dict[str, Any], warn: Callable[[str], None] | None) -> None:
    """Append ``timing`` to ``batch.json``'s ``sessions`` (not part of what the batch is: the
    manifest comparison ignores it). A failure only warns: the results are in the table."""
    path = out_dir / MANIFEST
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        data.setdefault("sessions", []).append(timing)
        tmp = out_dir / f".{MANIFEST}.tmp-{os.getpid()}"
        tmp.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
        tmp.replace(path)
    except (OSError, ValueError, AttributeError) as exc:
        if warn is not None:
            warn(f"{path}: could not record this session's timing ({short_line(exc)})")


def _run_locked(
    specs: Sequence[Any],
    out_dir: Path,
    executor: Executor,
    record: str,
    retry_failed: bool,
    progress: bool,
    job_fn: Callable[[Job], Any],
    stop: Stop | None,
    warn: Callable[[str], None] | None,
    spec_texts: tuple[str, ...] = (),
) -> BatchOutcome:
    table = ResultsTable(out_dir, warn)
    rows = table.rows
    todo: list[Job] = []
    recovered = failed = 0
    loop_s = 0.0
    recorded: set[str] = set()
    bar = None

    def record_row(job: Job, summary: Any, error: str | None) -> None:
        nonlocal failed, loop_s
        row = result_row(job, summary, error)
        if row["status"] != "completed":
            failed += 1
        if math.isfinite(row["wall_time_s"]):
            loop_s += row["wall_time_s"]
        table.add(row)
        recorded.add(job.key)

    def on_done(job: Job, summary: Any, error: str | None) -> None:
        record_row(job, summary, error)
        if bar is not None:
            bar.set_postfix_str(f"{failed} failed", refresh=False)
            bar.update(1)

    try:
        for spec in specs:
            old = rows.get(spec.run_id)
            if old is not None and not (retry_failed and old.get("status") != "completed"):
                continue
            job = Job(spec, str(out_dir / "runs" / spec.run_id), record, spec_texts)
            summary = finished_summary(job) if old is None else None
            if summary is not None:  # finished, but the batch stopped before recording it
                table.add(result_row(job, summary, None))
                recovered += 1
                continue
            todo.append(job)
        if progress and todo:
            from tqdm import tqdm

            bar = tqdm(total=len(todo), unit="run", desc=out_dir.name, leave=False)
        if todo and not (stop is not None and stop.requested):
            if stop is None:
                executor.run(job_fn, todo, on_done)
            else:
                executor.run(job_fn, todo, on_done, stop)  # type: ignore[call-arg]
    finally:
        if bar is not None:
            bar.close()
        for job in todo:  # the result was cut off, but the run directory is complete
            if job.key not in recorded and (summary := finished_summary(job)) is not None:
                record_row(job, summary, None)
        clean_staging(out_dir)
        table.close(force=not todo and bool(rows))
    skipped = len(specs) - len(todo) - recovered
    ids = {spec.run_id for spec in specs}
    left = len(ids - rows.keys())
    interrupted = stop.signum if stop is not None and stop.requested else None
    return BatchOutcome(list(rows.values()), len(recorded), skipped, failed, recovered,
                        interrupted, left, loop_time_s=loop_s,
                        workers=int(getattr(executor, "workers", 1) or 1),
                        table_s=table.seconds)  # fmt: skip


def _wall(summary: dict[str, Any] | None) -> float:
    value = summary.get("wall_time_s") if summary else None
    return float(value) if isinstance(value, int | float) else math.nan


def closing_table(rows: list[dict[str, Any]], metrics: Sequence[str] = KEY_METRICS) -> str:
    """Median, interquartile range (q25-q75) and range [min, max] of the key metrics per value
    of each swept path, over the completed runs (the statistics of ``testbed plot``:
    :func:`testbed.telemetry.batch_series.spread`); a group with failed runs (status not
    ``completed``, left out of its statistics) ends with their statuses."""
    from testbed.telemetry.batch_series import is_failed, metric_value, spread

    swept = sorted({k for r in rows for k in r if k.startswith("swept.")})
    lines = []
    header = f"{'swept':<40} {'value':>12} {'runs':>5} {'failed':>6}"
    for m in metrics:
        header += f" {m.split('.')[-1][:18] + ' median (iqr) [min, max]':>42}"
    lines.append(header)
    groups = [("(all)", "", rows)] if not swept else []
    for path in swept:
        values = sorted({str(r.get(path)) for r in rows}, key=_natural)
        for v in values:
            groups.append((path.removeprefix("swept."), v,
                           [r for r in rows if str(r.get(path)) == v]))  # fmt: skip
    for path, value, group in groups:
        bad = sum(1 for r in group if r.get("status") != "completed")
        line = f"{path:<40} {value:>12} {len(group):>5} {bad:>6}"
        for m in metrics:
            p = spread(metric_value(r, m) for r in group if not is_failed(r))
            cell = "-" if p.n == 0 else (f"{p.median:.2f} ({p.q25:.2f}-{p.q75:.2f}) "
                                         f"[{p.min:.2f}, {p.max:.2f}]")  # fmt: skip
            line += f" {cell:>42}"
        if bad:
            statuses: dict[str, int] = {}
            for r in group:
                if is_failed(r):
                    statuses[str(r.get("status"))] = statuses.get(str(r.get("status")), 0) + 1
            line += "  failed (not in the statistics): " + ", ".join(
                f"{n} {k}" for k, n in sorted(statuses.items()))  # fmt: skip
        lines.append(line)
    return "\n".join(lines)


def _natural(text: str) -> tuple:
    try:
        return (0, float(text), text)
    except ValueError:
        return (1, 0.0, text)
