"""Batches: the same metrics whichever executor and however many workers; a worker that dies or
a run that raises becomes a failed row and the batch carries on; a rerun skips what is in the
table; a bad sweep is exit 2 with nothing run."""

from __future__ import annotations

import pytest
from batch_helpers import DIE_ENV, dying_run_job, raising_run_job

from testbed.batch.executors import DaskExecutor, LocalExecutor
from testbed.batch.runner import read_results, run_batch
from testbed.batch.sweep import expand, load_sweep
from testbed.cli import main
from testbed.run_dir import load_run

SWEEP = """\
grid:
  environment.network.latency_ms: [0, 200]
"""
BASE = ["duration_s=10"]
METRICS = ("formation.rms_position_error_m", "agents.uav1.rms_position_error_m",
           "agents.uav2.final_position_error_m", "network.link_packets_lost")  # fmt: skip


@pytest.fixture(scope="module")
def specs(tmp_path_factory):
    path = tmp_path_factory.mktemp("sweep") / "lat.yaml"
    path.write_text(SWEEP)
    return expand(["paper_2019_rectangle"], load_sweep(path), 2, BASE)  # 2 points x 2 seeds


def _metrics(rows):
    return {r["run_id"]: (*(r[m] for m in METRICS), r["status"]) for r in rows}


@pytest.fixture(scope="module")
def local_two(specs, tmp_path_factory):
    out = tmp_path_factory.mktemp("local2")
    outcome = run_batch(specs, out, LocalExecutor(2))
    return out, outcome


def test_a_batch_runs_every_point_and_seed(specs, local_two):
    out, outcome = local_two
    assert len(specs) == 4 and outcome.ran == 4 and outcome.failed == 0
    rows = read_results(out)
    assert sorted(r["run_id"] for r in rows) == sorted(s.run_id for s in specs)
    assert {r["seed"] for r in rows} == {1, 2}
    assert {r["swept.environment.network.latency_ms"] for r in rows} == {0, 200}
    assert (out / "results.csv").read_text().count("\n") == 5
    for r in rows:
        summary, scenario = load_run(out / "runs" / r["run_id"])  # scenario.yaml recorded
        assert summary["seed"] == scenario.seed == r["seed"]
        latency = scenario.environment.network.latency_ms
        assert latency == r["swept.environment.network.latency_ms"]


def test_same_metrics_whatever_the_executor_and_worker_count(specs, local_two, tmp_path):
    base = _metrics(read_results(local_two[0]))
    one = tmp_path / "local1"
    run_batch(specs, one, LocalExecutor(1))
    assert _metrics(read_results(one)) == base
    dask = DaskExecutor(None, workers=2)
    try:
        run_batch(specs, tmp_path / "dask", dask)
    finally:
        dask.close()
    assert _metrics(read_results(tmp_path / "dask")) == base


def test_a_dead_worker_is_a_failed_row_and_a_rerun_fills_only_what_is_missing(
    specs, tmp_path, monkeypatch
):
    victim = specs[1].run_id
    monkeypatch.setenv(DIE_ENV, victim)
    out = tmp_path / "dying"
    outcome = run_batch(specs, out, LocalExecutor(2), job_fn=dying_run_job)
    rows = {r["run_id"]: r for r in read_results(out)}
    assert outcome.ran == 4 and outcome.failed == 1 and len(rows) == 4
    assert rows[victim]["status"] == "error"
    assert "worker process died (exit code 7)" in rows[victim]["error"]
    assert all(r["status"] == "completed" for k, r in rows.items() if k != victim)
    # the same batch again: everything is in the table, nothing runs
    again = run_batch(specs, out, LocalExecutor(2), job_fn=dying_run_job)
    assert again.ran == 0 and again.skipped == 4
    # retrying the failed row runs exactly that one (now it lives)
    monkeypatch.setenv(DIE_ENV, "")
    retry = run_batch(specs, out, LocalExecutor(2), retry_failed=True)
    assert retry.ran == 1 and retry.failed == 0
    assert all(r["status"] == "completed" for r in read_results(out))


def test_a_run_that_raises_is_a_failed_row(specs, tmp_path, monkeypatch):
    monkeypatch.setenv(DIE_ENV, specs[0].run_id)
    out = tmp_path / "raising"
    outcome = run_batch(specs[:2], out, LocalExecutor(1), job_fn=raising_run_job)
    rows = {r["run_id"]: r for r in read_results(out)}
    assert outcome.failed == 1
    assert rows[specs[0].run_id]["error"].startswith("RuntimeError: injected failure")
    assert rows[specs[1].run_id]["status"] == "completed"


def test_a_bad_sweep_is_exit_2_and_runs_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("grid:\n  environment.network.lattency_ms: [0, 50]\n")
    out = tmp_path / "batch"
    assert main(["batch", "paper_2019_rectangle", "--sweep", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml" in err and "lattency_ms" in err and "Traceback" not in err
    assert not out.exists()
