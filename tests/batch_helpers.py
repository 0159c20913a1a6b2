"""Job functions for the batch tests (importable by spawned workers and Dask workers)."""

from __future__ import annotations

import os

from testbed.batch.runner import Job, run_job

# Run ids whose worker process dies (os._exit) instead of running: set per test through the
# environment, which spawned workers inherit.
DIE_ENV = "TESTBED_TEST_DIE_RUN_IDS"


def dying_run_job(job: Job):
    """``run_job``, except that the runs named in $TESTBED_TEST_DIE_RUN_IDS kill their worker."""
    if job.spec.run_id in os.environ.get(DIE_ENV, "").split(","):
        os._exit(7)
    return run_job(job)


def raising_run_job(job: Job):
    """``run_job``, except that the runs named in $TESTBED_TEST_DIE_RUN_IDS raise."""
    if job.spec.run_id in os.environ.get(DIE_ENV, "").split(","):
        raise RuntimeError("injected failure")
    return run_job(job)


# -- a batch without simulations: fake runs that write a run directory's summary.json ----------

# Run ids whose fake run raises (set per test through the environment, as DIE_ENV).
FAKE_RAISE_ENV = "TESTBED_TEST_FAKE_RAISE_RUN_IDS"


def fake_summary(job: Job) -> dict:
    """A summary like a run's (status, wall_time_s, agents, formation, network), made up from
    the spec: the agent count and the status vary with the seed, so rows differ in columns."""
    spec = job.spec
    n = 2 + spec.seed % 2
    agents = [{"id": f"uav{i + 1}", "rms_position_error_m": spec.seed / 7 + i,
               "converged_at_s": None if (spec.seed + i) % 3 == 0 else 10.0 * i + spec.seed,
               "speed_limit_violations": spec.seed * i, "speed_limits_mps": [15.0, 25.0]}
              for i in range(n)]  # fmt: skip
    return {
        "schema": "testbed.summary/1", "scenario": spec.scenario_name, "seed": spec.seed,
        "status": "crashed" if spec.seed % 5 == 4 else "completed", "n_agents": n,
        "wall_time_s": 0.1 + spec.index / 3, "agents": agents,
        "formation": {"rms_position_error_m": spec.seed / 3, "formed_at_s": None},
        "network": {"loss_fraction": float("nan") if spec.seed == 3 else 0.1 * spec.seed},
        "warnings": ["made up"],
    }  # fmt: skip


def fake_run_job(job: Job) -> dict:
    """Write ``job.run_dir/summary.json`` (atomically, as testbed.run_dir does) from
    :func:`fake_summary` and return it; the runs named in $TESTBED_TEST_FAKE_RAISE_RUN_IDS raise
    instead (no run directory)."""
    import json
    from pathlib import Path

    if job.spec.run_id in os.environ.get(FAKE_RAISE_ENV, "").split(","):
        raise RuntimeError("injected failure")
    summary = fake_summary(job)
    run_dir = Path(job.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    tmp = run_dir / ".summary.json.tmp"
    tmp.write_text(json.dumps(summary))
    tmp.replace(run_dir / "summary.json")
    return summary


class Inline:
    """An executor that runs the jobs in this process, in order (no workers); ``after`` jobs
    reported, it raises :class:`Killed` (``after`` None: never)."""

    workers = 1

    def __init__(self, after: int | None = None) -> None:
        self.after = after

    def run(self, fn, jobs, on_done, stop=None):
        from testbed.batch.executors import _error_text

        for count, job in enumerate(jobs):
            if self.after is not None and count >= self.after:
                raise Killed
            try:
                result, error = fn(job), None
            except Exception as exc:
                result, error = None, _error_text(exc)
            on_done(job, result, error)

    def close(self):
        pass


class Killed(BaseException):
    """Raised by :class:`Inline` to stop a batch as a kill would (see test_batch_journal)."""


# -- the table writer before the journal (issue 17), verbatim: the reference of the final table -


def old_write_results(out_dir, rows) -> None:
    """``testbed.batch.runner.write_results`` as it was when the table was rewritten after every
    run (commit e4fbed4): the table a batch of the same runs must still end with."""
    from pathlib import Path

    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    RESULTS, RESULTS_CSV = "results.parquet", "results.csv"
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
    for name, write in ((RESULTS, pq.write_table), (RESULTS_CSV, pacsv.write_csv)):
        tmp = out_dir / f".{name}.tmp-{os.getpid()}"
        write(table, tmp)
        tmp.replace(out_dir / name)
