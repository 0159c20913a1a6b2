"""A batch: many runs (sweep points x seeds) over an executor, with a results table that loses
nothing.

Layout of the batch directory ``DIR``::

    DIR/results.parquet   one row per run (written atomically after every finished run)
    DIR/results.csv       the same table as CSV
    DIR/runs/<run_id>/    each run's directory (testbed.run_dir: summary.json,
                          timeseries.parquet, scenario.yaml, versions.json; and recording.rrd
                          with --record all, or failed runs' with --record failed)

A row: ``run_id``, ``index``, ``scenario``, ``seed``, the swept values (``swept.<path>``),
``status`` (the run's status, or ``error`` when it raised or its worker died), ``error`` (text),
``wall_time_s``, and every summary figure flattened with dots (``formation.rms_position_error_m``,
``agents.uav1.rms_position_error_m``, ``network.loss_fraction``, ...). Resume: running the same
batch into the same ``DIR`` skips the run ids already in the table (``retry_failed`` reruns the
failed ones).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from testbed.batch.executors import Executor

RESULTS = "results.parquet"
KEY_METRICS = (
    "formation.rms_position_error_m",
    "formation.rms_interagent_error_m",
)


@dataclass(frozen=True)
class Job:
    """One run to execute: its spec, where its run directory goes, and what to record."""

    spec: Any  # testbed.batch.sweep.RunSpec
    run_dir: str
    record: str  # none | failed | all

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
    from testbed.telemetry.session import TelemetryOptions

    spec = job.spec
    built = load_and_build(spec.scenario, list(spec.overrides), spec.seed)
    record = job.record in ("all", "failed") and built.scenario.dimension == 3
    return run_to_dir(
        built, Path(job.run_dir), TelemetryOptions(tlog=False) if record else None, force=True,
        rrd_in_run_dir=record, keep_recordings="failed" if job.record == "failed" else "all",
        run_name=spec.run_id,
    )  # fmt: skip


def flatten(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary's scalar figures as ``a.b.c`` columns (agents keyed by their id)."""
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

    walk("", {k: v for k, v in summary.items() if k not in ("blocks", "warnings", "schema")})
    return out


def _row(job: Job, summary: dict[str, Any] | None, error: str | None, wall: float) -> dict:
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


def read_results(out_dir: Path) -> list[dict[str, Any]]:
    """The rows of ``DIR/results.parquet`` (none when it does not exist yet)."""
    path = Path(out_dir) / RESULTS
    if not path.exists():
        return []
    return pq.read_table(path).to_pylist()


def write_results(out_dir: Path, rows: list[dict[str, Any]]) -> None:
    """Write the table as parquet and CSV, each to a temporary file renamed into place, so an
    interrupted batch always leaves a valid table. Rows are sorted by batch index."""
    out_dir = Path(out_dir)
    rows = sorted(rows, key=lambda r: (r.get("index") is None, r.get("index"), r["run_id"]))
    names: list[str] = []
    for r in rows:
        names.extend(k for k in r if k not in names)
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
    for name, write in ((RESULTS, pq.write_table), ("results.csv", pacsv.write_csv)):
        tmp = out_dir / f".{name}.tmp-{os.getpid()}"
        write(table, tmp)
        tmp.replace(out_dir / name)


@dataclass
class BatchOutcome:
    """What a batch did: every row of the table, and how many ran now, skipped, failed."""

    rows: list[dict[str, Any]]
    ran: int
    skipped: int
    failed: int


def run_batch(
    specs: Sequence[Any],
    out_dir: Path,
    executor: Executor,
    record: str = "none",
    retry_failed: bool = False,
    progress: bool = False,
    job_fn: Callable[[Job], Any] = run_job,
) -> BatchOutcome:
    """Run ``specs`` (RunSpecs) not yet in ``DIR``'s table; the table is rewritten after each."""
    out_dir = Path(out_dir)
    (out_dir / "runs").mkdir(parents=True, exist_ok=True)
    rows = {r["run_id"]: r for r in read_results(out_dir)}
    todo = []
    for spec in specs:
        old = rows.get(spec.run_id)
        if old is not None and not (retry_failed and old.get("status") != "completed"):
            continue
        todo.append(Job(spec, str(out_dir / "runs" / spec.run_id), record))
    skipped = len(specs) - len(todo)
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), unit="run", desc=out_dir.name, leave=False)
    failed = 0

    def on_done(job: Job, summary: Any, error: str | None) -> None:
        nonlocal failed
        wall = float(summary.get("wall_time_s", math.nan)) if summary else math.nan
        row = _row(job, summary, error, wall)
        if row["status"] != "completed":
            failed += 1
        rows[job.spec.run_id] = row
        write_results(out_dir, list(rows.values()))
        if bar is not None:
            bar.set_postfix_str(f"{failed} failed", refresh=False)
            bar.update(1)

    try:
        if todo:
            executor.run(job_fn, todo, on_done)
    finally:
        if bar is not None:
            bar.close()
    if not todo and rows:
        write_results(out_dir, list(rows.values()))
    return BatchOutcome(list(rows.values()), len(todo), skipped, failed)


def closing_table(rows: list[dict[str, Any]], metrics: Sequence[str] = KEY_METRICS) -> str:
    """Median and spread (min-max) of the key metrics per value of each swept path."""
    swept = sorted({k for r in rows for k in r if k.startswith("swept.")})
    lines = []
    header = f"{'swept':<40} {'value':>12} {'runs':>5} {'failed':>6}"
    for m in metrics:
        header += f" {m.split('.')[-1][:22] + ' median [min, max]':>38}"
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
            xs = np.array([r[m] for r in group if isinstance(r.get(m), int | float)], float)
            xs = xs[np.isfinite(xs)]
            cell = (
                "-" if len(xs) == 0 else (f"{np.median(xs):.2f} [{xs.min():.2f}, {xs.max():.2f}]")
            )
            line += f" {cell:>38}"
        lines.append(line)
    return "\n".join(lines)


def _natural(text: str) -> tuple:
    try:
        return (0, float(text), text)
    except ValueError:
        return (1, 0.0, text)
