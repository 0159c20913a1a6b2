"""Batch overheads (issue 17): what a batch spends outside simulation loops.

    python scripts/bench_batch.py [--scenario unicycle_m3] [--runs 20] [--duration 30]
                                  [--workers 2] [--rows 100 1000 10000] [--profile 5]
                                  [--per-run-s S] [--json FILE]

1. A real batch (``--runs`` runs of ``--scenario`` for ``--duration`` s on ``--workers`` local
   workers): its wall time, the summed simulation-loop wall time of its runs (each summary's
   ``wall_time_s``) and their share of the workers' time (``loop / (workers x wall)``), and the
   start-up cost per run (what the workers spend outside the loop, per run).
2. The results table's bookkeeping at ``--rows`` rows, driven directly with synthetic rows of the
   real schema (copies of the batch's rows): the writer before issue 17 (the whole table
   rewritten after every run, :func:`old_write_results`, timed at 8 table sizes up to N and
   summed over the N runs by a linear fit; at N <= 100 also timed run by run) against the
   journal (:class:`testbed.batch.table.ResultsTable`, every row added, on a simulated clock
   where each row takes the batch's wall time per run, snapshots as in a real batch, and the
   final compaction). The share is bookkeeping / (N x wall per run + bookkeeping).
3. ``--profile K``: K runs in this process, each phase timed (load and build the scenario,
   assemble the simulation: models, trim; the loop; summary and outputs), the first apart
   (imports, first model load), plus the start-up of a worker process (spawn, imports).

``--per-run-s`` skips the real batch (the table part then needs a template: a run of the
scenario is made in this process for its row).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("CI", "1")  # no Rerun analytics


# -- the writer before issue 17 (testbed.batch.runner.write_results at commit e4fbed4) ---------


def old_write_results(out_dir: Path, rows: list[dict[str, Any]]) -> None:
    """The whole table as parquet and CSV, as the batch wrote it after every run before."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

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
    for name, write in (("results.parquet", pq.write_table), ("results.csv", pacsv.write_csv)):
        tmp = Path(out_dir) / f".{name}.tmp-{os.getpid()}"
        write(table, tmp)
        tmp.replace(Path(out_dir) / name)


# -- 1. a real batch ---------------------------------------------------------------------------

_PATCHED: dict[str, list[float]] | None = None


def _phase_timers() -> dict[str, list[float]]:
    """Time the phases of a run in this process (once: wraps the functions run_job calls)."""
    global _PATCHED
    if _PATCHED is not None:
        return _PATCHED
    import testbed.build
    import testbed.run_dir
    import testbed.runner

    phases: dict[str, list[float]] = {}

    def timed(module: Any, name: str, label: str) -> None:
        inner = getattr(module, name)

        def wrapper(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                phases.setdefault(label, []).append(time.perf_counter() - t0)

        setattr(module, name, wrapper)

    timed(testbed.build, "load_and_build", "load+build scenario")
    timed(testbed.runner, "make_simulation", "assemble (models, trim)")
    timed(testbed.runner, "summarise", "summarise")
    timed(testbed.run_dir, "write_run_dir", "write run directory")
    _PATCHED = phases
    return phases


def timed_run_job(job: Any) -> dict[str, Any]:
    """``run_job`` in a worker, with its phases and start/end (CLOCK_MONOTONIC, comparable
    across processes) in the summary's ``_bench``."""
    start = time.monotonic()
    first = _PATCHED is None
    import_start = time.perf_counter()
    from testbed.batch.runner import run_job

    phases = _phase_timers()
    imports = time.perf_counter() - import_start
    for xs in phases.values():
        xs.clear()
    summary = run_job(job)
    end = time.monotonic()
    summary["_bench"] = {"pid": os.getpid(), "start": start, "end": end, "first": first,
                         "imports_s": imports if first else 0.0,
                         **{k: sum(v) for k, v in phases.items()}}  # fmt: skip
    return summary


def real_batch(scenario: str, runs: int, duration: float, workers: int) -> dict[str, Any]:
    from testbed.batch.executors import LocalExecutor
    from testbed.batch.runner import run_batch
    from testbed.batch.sweep import expand

    started = time.monotonic()
    specs = expand([scenario], None, runs, [f"duration_s={duration}"])
    expanded = time.monotonic() - started
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        executor = LocalExecutor(workers)
        t_exec = time.monotonic()
        try:
            outcome = run_batch(specs, Path(tmp) / "batch", executor, started=started,
                                job_fn=timed_run_job)  # fmt: skip
        finally:
            executor.close()
        ended = started + outcome.wall_time_s
    assert outcome.ran == runs, f"{outcome.ran} of {runs} runs ran, {outcome.failed} failed"
    bench = [{k.removeprefix("_bench."): v for k, v in r.items() if k.startswith("_bench.")}
             for r in outcome.rows]  # fmt: skip
    n, wall, loop = outcome.ran, outcome.wall_time_s, outcome.loop_time_s
    by_pid: dict[int, list[dict]] = {}
    for b in bench:
        by_pid.setdefault(b["pid"], []).append(b)
    for jobs in by_pid.values():
        jobs.sort(key=lambda b: b["start"])
    loops = [r["wall_time_s"] for r in outcome.rows]
    first_loops = [b_loop for b, b_loop in zip(bench, loops, strict=True) if b["first"]]
    warm_loops = [b_loop for b, b_loop in zip(bench, loops, strict=True) if not b["first"]]
    phase_names = ["load+build scenario", "assemble (models, trim)", "summarise",
                   "write run directory"]  # fmt: skip
    # where the workers' time (workers x wall) went
    starting = sum(jobs[0]["start"] - t_exec for jobs in by_pid.values())
    spent = {
        "loops": loop,
        "worker start (spawn, interpreter, first imports)": starting
        + sum(b["imports_s"] for b in bench),
        **{p: sum(b.get(p, 0.0) for b in bench) for p in phase_names},
    }
    in_jobs = sum(b["end"] - b["start"] for b in bench)
    spent["rest of run_job (lazy imports, glue)"] = (
        in_jobs - loop - sum(b["imports_s"] for b in bench) - sum(spent[p] for p in phase_names)
    )
    spent["between runs (result to parent, table, next job)"] = sum(
        later["start"] - earlier["end"]
        for jobs in by_pid.values()
        for earlier, later in itertools.pairwise(jobs)
    )
    spent["idle at the end (last runs, shut-down)"] = sum(
        ended - jobs[-1]["end"] for jobs in by_pid.values()
    )
    spent["before the workers (expand, lock, table)"] = workers * (t_exec - started)
    spent["unaccounted"] = workers * wall - sum(spent.values())
    return {
        "scenario": scenario, "runs": n, "duration_s": duration, "workers": workers,
        "failed": outcome.failed, "wall_time_s": wall, "expand_s": expanded,
        "loop_time_s": loop, "loop_share": outcome.loop_share,
        "loop_per_run_s": loop / n,
        "first_loop_s": _mean(first_loops), "warm_loop_s": _mean(warm_loops),
        "outside_loop_per_run_s": (workers * wall - loop) / n,
        "wall_per_run_s": wall / n, "table_s": outcome.table_s,
        "workers_time_s": spent,
        "rows": [{k: v for k, v in r.items() if not k.startswith("_bench.")}
                 for r in outcome.rows],
    }  # fmt: skip


# -- 2. the table's bookkeeping ------------------------------------------------------------------


def synthetic_rows(templates: list[dict[str, Any]], n: int, seed: int = 0) -> list[dict]:
    rng = random.Random(seed)
    rows = []
    for i in range(n):
        row = dict(templates[i % len(templates)])
        row.update(
            run_id=f"{rng.getrandbits(64):016x}",
            index=i,
            seed=i + 1,
            wall_time_s=row.get("wall_time_s", 1.0) * (0.9 + 0.2 * rng.random()),
        )
        row["run_dir"] = f"runs/{row['run_id']}"
        rows.append(row)  # fmt: skip
    return rows


def old_cost(rows: list[dict], exact_up_to: int = 100) -> dict[str, float]:
    """The old writer's bookkeeping for len(rows) runs: the table rewritten after each."""
    import numpy as np

    n = len(rows)
    with tempfile.TemporaryDirectory(prefix="bench-old-") as tmp:
        sizes = sorted({max(1, round(n * f / 8)) for f in range(1, 9)})
        cost = []
        for k in sizes:
            t0 = time.perf_counter()
            old_write_results(Path(tmp), rows[:k])
            cost.append(time.perf_counter() - t0)
        b, a = np.polyfit(sizes, cost, 1)
        fitted = n * a + b * n * (n + 1) / 2
        exact = None
        if n <= exact_up_to:
            t0 = time.perf_counter()
            for k in range(1, n + 1):
                old_write_results(Path(tmp), rows[:k])
            exact = time.perf_counter() - t0
    return {"total_s": exact if exact is not None else fitted, "fitted_s": fitted,
            "exact_s": exact, "last_write_s": cost[-1]}  # fmt: skip


def new_cost(rows: list[dict], per_run_s: float) -> dict[str, float]:
    """The journal's bookkeeping for len(rows) runs arriving ``per_run_s`` apart."""
    from testbed.batch.table import ResultsTable

    with tempfile.TemporaryDirectory(prefix="bench-new-") as tmp:
        sim = [0.0]
        table = ResultsTable(Path(tmp), clock=lambda: sim[0] + table.seconds)
        adds = []
        for row in rows:
            sim[0] += per_run_s
            t0 = time.perf_counter()
            table.add(row)
            adds.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        table.close()
        final = time.perf_counter() - t0
    return {"total_s": table.seconds, "snapshots": table.snapshots, "final_s": final,
            "append_median_s": statistics.median(adds), "max_add_s": max(adds)}  # fmt: skip


# -- 3. where a run's time goes ------------------------------------------------------------------


def profile(scenario: str, duration: float, k: int) -> dict[str, Any]:
    """Phases of :func:`testbed.batch.runner.run_job` for ``k`` runs in this process."""
    from testbed.batch.runner import Job, run_job
    from testbed.batch.sweep import expand

    phases = _phase_timers()  # the same phases a worker times (timed_run_job)
    phases.clear()
    specs = expand([scenario], None, k, [f"duration_s={duration}"])
    totals, loops = [], []
    with tempfile.TemporaryDirectory(prefix="bench-prof-") as tmp:
        for spec in specs:
            t0 = time.perf_counter()
            summary = run_job(Job(spec, str(Path(tmp) / spec.run_id), "none"))
            totals.append(time.perf_counter() - t0)
            loops.append(summary["wall_time_s"])
    phases["loop (summary wall_time_s)"] = loops
    start = time.perf_counter()
    code = ("import testbed.batch.runner, testbed.build, testbed.run_dir, "
            "testbed.telemetry.session, testbed.runner")  # fmt: skip
    subprocess.run([sys.executable, "-c", code], check=True)
    worker_start = time.perf_counter() - start
    out = {"runs": k, "first_run_s": totals[0], "warm_run_s": _mean(totals[1:]) or totals[0],
           "worker_start_s": worker_start, "phases": {}}  # fmt: skip
    for label, xs in phases.items():
        out["phases"][label] = {"first_s": xs[0], "warm_s": _mean(xs[1:]) or xs[0]}
    warm_known = sum(v["warm_s"] for v in out["phases"].values())
    out["phases"]["other (run_job glue, imports)"] = {
        "first_s": totals[0] - sum(v["first_s"] for v in out["phases"].values()),
        "warm_s": out["warm_run_s"] - warm_known,
    }
    return out


def _mean(xs: list[float]) -> float | None:
    return statistics.fmean(xs) if xs else None


# -- main ------------------------------------------------------------------------------------------


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="unicycle_m3")
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--rows", type=int, nargs="*", default=[100, 1000, 10000])
    parser.add_argument("--per-run-s", type=float, help="skip the real batch: wall time per run")
    parser.add_argument("--profile", type=int, default=0, metavar="K")
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args()
    report: dict[str, Any] = {}

    if args.per_run_s is None:
        batch = real_batch(args.scenario, args.runs, args.duration, args.workers)
        templates = batch.pop("rows")
        per_run = batch["wall_per_run_s"]
        report["batch"] = batch
        print(f"batch: {batch['runs']} x {args.scenario} {args.duration:g} s on "
              f"{args.workers} workers: wall {batch['wall_time_s']:.1f} s (expanding the "
              f"runs {batch['expand_s']:.1f} s), loops {batch['loop_time_s']:.1f} s, "
              f"share {batch['loop_share']:.1%} of {args.workers} x wall; per run: loop "
              f"{batch['loop_per_run_s']:.2f} s, outside the loop "
              f"{batch['outside_loop_per_run_s']:.2f} s, wall {per_run:.2f} s; table "
              f"{batch['table_s'] * 1000:.0f} ms")  # fmt: skip
        print(f"  loop of each worker's first run {batch['first_loop_s']:.2f} s, of the others "
              f"{batch['warm_loop_s'] or 0:.2f} s; the workers' time went to:")  # fmt: skip
        total = args.workers * batch["wall_time_s"]
        for label, secs in batch["workers_time_s"].items():
            print(f"  {label:<50} {secs:8.2f} s {secs / total:7.1%}")
    else:
        from testbed.batch.runner import Job, result_row, run_job
        from testbed.batch.sweep import expand

        per_run = args.per_run_s
        (spec,) = expand([args.scenario], None, None, [f"duration_s={min(args.duration, 2)}"])
        with tempfile.TemporaryDirectory() as tmp:
            job = Job(spec, str(Path(tmp) / spec.run_id), "none")
            summary = run_job(job)
        templates = [result_row(job, summary, None)]

    print(f"\ntable bookkeeping, {len(templates[0])} columns, {per_run:.2f} s of batch wall "
          "time per run:")  # fmt: skip
    print(f"{'rows':>7} {'old total s':>12} {'old/run ms':>11} {'old share':>10} "
          f"{'new total s':>12} {'new/run ms':>11} {'new share':>10} {'snapshots':>9} "
          f"{'final ms':>9}")  # fmt: skip
    report["table"] = []
    for n in args.rows:
        rows = synthetic_rows(templates, n)
        old = old_cost(rows)
        new = new_cost(rows, per_run)
        wall = n * per_run
        entry = {"rows": n, "per_run_s": per_run, "old": old, "new": new,
                 "old_share": old["total_s"] / (wall + old["total_s"]),
                 "new_share": new["total_s"] / (wall + new["total_s"])}  # fmt: skip
        report["table"].append(entry)
        print(f"{n:>7} {old['total_s']:>12.2f} {old['total_s'] / n * 1000:>11.2f} "
              f"{entry['old_share']:>10.2%} {new['total_s']:>12.3f} "
              f"{new['total_s'] / n * 1000:>11.3f} {entry['new_share']:>10.3%} "
              f"{new['snapshots']:>9} {new['final_s'] * 1000:>9.0f}")  # fmt: skip

    if args.profile:
        prof = profile(args.scenario, args.duration, args.profile)
        report["profile"] = prof
        print(f"\none run of {args.scenario} {args.duration:g} s in this process "
              f"({prof['runs']} runs): first {prof['first_run_s']:.2f} s, then "
              f"{prof['warm_run_s']:.2f} s; a worker process's start-up (spawn, imports) "
              f"{prof['worker_start_s']:.2f} s, once per worker and batch")  # fmt: skip
        for label, v in prof["phases"].items():
            print(f"  {label:<32} first {v['first_s'] * 1000:8.0f} ms   then "
                  f"{v['warm_s'] * 1000:8.0f} ms")  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
