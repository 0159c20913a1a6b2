"""Jobs handed out one at a time as workers free up: the ask-and-tell loop of a search on the
batch executors (:mod:`testbed.batch.executors`).

A batch knows its runs up front (``Executor.run(fn, jobs, ...)``); a search does not: the next
point is asked of the optimiser only when a worker is free, after the results that have come
in are told. :func:`stream` runs such a loop on an executor's own ``stream``
(:meth:`LocalExecutor.stream <testbed.batch.executors.LocalExecutor.stream>`: its worker
processes and their protocol, one job at a time each; :meth:`DaskExecutor.stream
<testbed.batch.executors.DaskExecutor.stream>`: one task per worker thread of the cluster), or
on any other executor one job at a time through its ``run``.

Stopping is the executors' own: when ``stop`` is set no job is handed out any more, the running
ones get the executor's ``grace_s`` (a second signal: none) and are then terminated or
cancelled; their jobs are not reported (a resume runs them again). A job whose worker died is
reported with an error, as a batch reports it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from testbed.batch.executors import NextJob, OnDone, Stop

__all__ = ["NextJob", "stream"]


def stream(
    executor: Any,
    fn: Callable[[Any], Any],
    next_job: NextJob,
    on_done: OnDone,
    stop: Stop | None = None,
) -> None:
    """Run ``fn(job)`` for each job ``next_job`` hands out, on ``executor``; ``on_done(job,
    result, error)`` is called in this process as each finishes, before the freed worker gets
    its next job. Returns when ``next_job`` gives None with nothing running, or on ``stop``."""
    own = getattr(executor, "stream", None)
    if own is not None:
        own(fn, next_job, on_done, stop)
        return
    while not (stop is not None and stop.requested):
        job = next_job()
        if job is None:
            return
        if stop is None:
            executor.run(fn, [job], on_done)
        else:
            executor.run(fn, [job], on_done, stop)
