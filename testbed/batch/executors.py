"""Where the runs of a batch execute: local worker processes, or a Dask cluster.

Both take a picklable job function and a list of jobs (``run``), or a callable that hands out
the next job when a worker is free (``stream``: the ask-and-tell loop of a search, which knows
its next point only after the results that came in are told), and call ``on_done(job, result,
error)`` in the parent as each job finishes, in completion order: ``result`` is what the function
returned, or ``error`` (a one-line text) when the job raised or its worker process died. A dead
worker costs only the job it was running: the others carry on (the local pool starts a new
worker; Dask reschedules on its own). ``run`` is ``stream`` over the list (:func:`job_feed`).

- :class:`LocalExecutor`: ``workers`` processes (``spawn``: a clean interpreter each, no state
  copied from the parent), one job at a time each, fed over pipes. Its parent watches every
  worker's process sentinel, so a worker killed by ``os._exit``, a signal or a crash in JSBSim is
  seen at once and its job reported as failed.
- :class:`DaskExecutor`: a ``dask.distributed`` client on a scheduler address
  (``tcp://HOST:PORT``) or on a fresh ``LocalCluster`` of worker processes. A job whose workers
  keep dying ends as ``KilledWorker`` after Dask's retries (``distributed.scheduler.allowed-
  failures``), reported as failed.

Stopping (Ctrl-C, SIGTERM): both executors take a :class:`Stop`, which the batch's signal
handlers set (:func:`stop_on_signals`). Once it is set no more jobs are handed out; the running
ones get :attr:`LocalExecutor.grace_s` to finish (and are reported), a second signal ends the
grace at once; then the local workers still running are sent SIGTERM, which a worker turns into
an exception inside the run, so :func:`testbed.run_dir.run_to_dir` removes its staging
directory (what a stop still cuts short, the batch removes: ``runner.clean_staging``), and the
worker exits with :data:`STOPPED_EXIT` (SIGKILL after a further :data:`KILL_AFTER_S`). Their
jobs are not reported: they are left for a resume. Dask: the jobs still running are cancelled
and a LocalCluster the executor made is closed (a remote cluster's workers may finish what they
were running; a resume records those run directories). Local workers
ignore SIGINT (a Ctrl-C reaches the whole process group; the parent decides) and stop the same
way when the parent process dies (``PR_SET_PDEATHSIG`` on Linux, else a watchdog on
``os.getppid()``), so no worker outlives its batch.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from multiprocessing.connection import Connection, wait
from typing import Any, Protocol

from testbed.signals import handling

OnDone = Callable[[Any, Any, str | None], None]
NextJob = Callable[[], Any]
"""Called when a worker is free: the job to run there, or None when there is none to hand out
now (a stream ends once nothing runs and it still gives None)."""

#: Exit code of a local worker stopped by SIGTERM (from the batch, or because the batch died).
STOPPED_EXIT = 143
#: Seconds the running jobs get to finish once a stop is requested (LocalExecutor.grace_s).
GRACE_S = 5.0
#: Seconds a worker sent SIGTERM gets to clean up before SIGKILL.
KILL_AFTER_S = 5.0
_POLL_S = 0.2  # how often the parent looks at the stop flag while it waits for workers


def max_workers() -> int:
    """The most local workers a batch may start: twice the cores this process may use (a run is
    single-threaded, and each worker holds about 120 MB, so more only costs memory)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return 2 * max(1, cores)


class Stop:
    """A request to stop a batch, set from a signal handler (:meth:`request`) and read by the
    executors: ``signum`` is the first signal (None: not requested), ``urgent`` is set by a
    second one (no grace)."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.count = 0

    def request(self, signum: int = signal.SIGINT) -> None:
        """Ask the batch to stop (async-signal-safe: only sets attributes)."""
        self.count += 1
        if self.signum is None:
            self.signum = signum

    @property
    def requested(self) -> bool:
        return self.signum is not None

    @property
    def urgent(self) -> bool:
        return self.count >= 2


@contextlib.contextmanager
def stop_on_signals(stop: Stop) -> Iterator[Stop]:
    """While inside, SIGINT and SIGTERM set ``stop`` instead of raising or killing the process;
    the previous handlers are restored on exit. Main thread only (elsewhere: does nothing)."""
    with handling((signal.SIGINT, signal.SIGTERM), lambda num, _frame: stop.request(num)):
        yield stop


class Executor(Protocol):
    """Runs jobs somewhere and reports each as it finishes."""

    workers: int

    def run(
        self,
        fn: Callable[[Any], Any],
        jobs: Sequence[Any],
        on_done: OnDone,
        stop: Stop | None = None,
    ) -> None:
        """Run ``fn(job)`` for every job; call ``on_done`` in this process as each finishes.
        When ``stop`` is set, return early (within a grace period), the rest left undone."""

    def close(self) -> None:
        """Release the workers."""


def job_feed(jobs: Sequence[Any]) -> NextJob:
    """A job list as a stream: each call hands out the next job, then None (it never waits on a
    result). The jobs are not None."""
    it = iter(jobs)
    return lambda: next(it, None)


def _error_text(exc: BaseException) -> str:
    """One line naming the exception and where it was raised."""
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" (at {tb[-1].filename.rsplit('/', 1)[-1]}:{tb[-1].lineno})" if tb else ""
    return f"{type(exc).__name__}: {exc}{where}".replace("\n", " ")


class _Stopped(BaseException):
    """Raised in a local worker by SIGTERM: unwinds the run (its staging is removed)."""


def _on_sigterm(_signum: int, _frame: Any) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # once: let the clean-up run
    raise _Stopped


def _die_with_parent(parent_pid: int) -> None:
    """SIGTERM this process when the batch process dies (prctl on Linux, else a watchdog)."""
    if sys.platform.startswith("linux"):
        import ctypes

        pr_set_pdeathsig = 1
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(pr_set_pdeathsig, signal.SIGTERM, 0, 0, 0) == 0:
                if os.getppid() != parent_pid:  # it died before prctl took effect
                    os.kill(os.getpid(), signal.SIGTERM)
                return
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def _worker_main(conn: Connection, fn: Callable[[Any], Any], parent_pid: int = 0) -> None:
    """A local worker: run the jobs it is sent until it gets None (or SIGTERM: exit
    :data:`STOPPED_EXIT`, sending nothing)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a pending Ctrl-C is dropped here
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        if parent_pid:
            _die_with_parent(parent_pid)
        while True:
            try:
                job = conn.recv()
            except EOFError:
                return
            if job is None:
                return
            try:
                result = (fn(job), None)
            except _Stopped:
                raise
            except BaseException as exc:  # a run that raises is a failed row, never a dead batch
                result = (None, _error_text(exc))
            try:
                conn.send(result)
            except OSError:  # the parent is gone
                return
    except _Stopped:
        raise SystemExit(STOPPED_EXIT) from None


class LocalExecutor:
    """``workers`` local processes, each running one job at a time; ``grace_s``: how long the
    running jobs may take to finish after a stop is requested."""

    def __init__(self, workers: int, grace_s: float = GRACE_S) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = int(workers)
        self.grace_s = float(grace_s)
        self._ctx = mp.get_context("spawn")

    def _start(self, fn: Callable[[Any], Any]) -> tuple[Any, Connection]:
        """A new worker. SIGINT is blocked while it starts, so a Ctrl-C during its start-up
        is not raised in it (it ignores SIGINT from :func:`_worker_main` on; the parent gets
        the blocked signal when it unblocks)."""
        from multiprocessing import resource_tracker

        resource_tracker.ensure_running()  # it unblocks signals itself when it starts
        parent, child = self._ctx.Pipe()
        proc = self._ctx.Process(target=_worker_main, args=(child, fn, os.getpid()), daemon=True)
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            proc.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        child.close()
        return proc, parent

    def run(
        self,
        fn: Callable[[Any], Any],
        jobs: Sequence[Any],
        on_done: OnDone,
        stop: Stop | None = None,
    ) -> None:
        """Run every job (see the module docstring): :meth:`stream` over the list; returns early
        when ``stop`` is set, with the jobs not reported left undone."""
        self.stream(fn, job_feed(jobs), on_done, stop)

    def stream(
        self,
        fn: Callable[[Any], Any],
        next_job: NextJob,
        on_done: OnDone,
        stop: Stop | None = None,
    ) -> None:
        """Run ``fn(job)`` for each job ``next_job`` hands out, one at a time per worker (started
        as jobs come, up to ``workers``); ``on_done`` is called in this process as each finishes,
        before the freed worker gets its next job. Returns when ``next_job`` gives None with
        nothing running, or early when ``stop`` is set, the jobs not reported left undone."""
        pool: list[tuple[Any, Connection]] = []
        busy: dict[int, Any] = {}  # worker slot -> its job
        deadline: float | None = None

        def stopping() -> bool:
            return stop is not None and stop.requested

        def fill() -> None:
            """A job for every free worker, the workers it needs started before any job is sent
            (so they start up side by side)."""
            handed = []
            while not stopping() and len(busy) < self.workers:
                job = next_job()
                if job is None:
                    break
                slot = next((s for s in range(len(pool)) if s not in busy), len(pool))
                if slot == len(pool):
                    pool.append(self._start(fn))
                busy[slot] = job
                handed.append(slot)
            for slot in handed:
                pool[slot][1].send(busy[slot])

        try:
            fill()
            while busy:
                if stopping():
                    assert stop is not None
                    if deadline is None:
                        deadline = time.monotonic() + self.grace_s
                    if stop.urgent or time.monotonic() >= deadline:
                        break
                waiting = {pool[s][1]: s for s in busy} | {pool[s][0].sentinel: s for s in busy}
                for ready in wait(list(waiting), timeout=_POLL_S):
                    slot = waiting[ready]
                    if slot not in busy:
                        continue  # both its pipe and its sentinel fired
                    proc, conn = pool[slot]
                    job = busy.pop(slot)
                    try:
                        result, error = conn.recv()
                    except (EOFError, OSError):  # the worker died mid-job
                        proc.join(timeout=KILL_AFTER_S)
                        code = proc.exitcode
                        conn.close()
                        if stopping():
                            continue  # stopped with the batch: left for a resume
                        result, error = None, f"worker process died (exit code {code})"
                        pool[slot] = self._start(fn)
                    on_done(job, result, error)
                fill()
            if busy:  # stopped: terminate the rest, keep any result that raced in
                self._terminate([pool[s][0] for s in busy])
                for slot, job in list(busy.items()):
                    conn = pool[slot][1]
                    try:
                        if not conn.poll():
                            continue
                        result, error = conn.recv()
                    except (EOFError, OSError):
                        continue
                    if error is not None:  # cut short by the stop itself: left for a resume
                        continue
                    del busy[slot]
                    on_done(job, result, error)
        finally:
            self._terminate([pool[s][0] for s in busy])
            for _proc, conn in pool:
                try:
                    conn.send(None)
                except OSError:
                    pass
                conn.close()
            for proc, _ in pool:
                proc.join(timeout=10)
            self._terminate([proc for proc, _ in pool])

    @staticmethod
    def _terminate(procs: list[Any]) -> None:
        """SIGTERM the live ones, wait up to :data:`KILL_AFTER_S`, then SIGKILL what is left."""
        live = [p for p in procs if p.is_alive()]
        for proc in live:
            proc.terminate()
        end = time.monotonic() + KILL_AFTER_S
        for proc in live:
            proc.join(timeout=max(0.0, end - time.monotonic()))
        for proc in live:
            if proc.is_alive():
                proc.kill()
                proc.join(timeout=KILL_AFTER_S)

    def close(self) -> None:
        """Nothing held between batches (workers live for one :meth:`run`)."""


class DaskExecutor:
    """Jobs as tasks on a ``dask.distributed`` cluster (``address``) or a new LocalCluster."""

    def __init__(
        self, address: str | None = None, workers: int = 2, grace_s: float = GRACE_S
    ) -> None:
        from dask.distributed import Client, LocalCluster

        self.grace_s = float(grace_s)
        self._closed = False
        self._cluster = None
        if address is None:
            self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                         processes=True, dashboard_address=None)  # fmt: skip
            self.client = Client(self._cluster)
        else:
            self.client = Client(address, timeout="20s")
        self.workers = len(self.client.scheduler_info().get("workers", {})) or workers

    def run(
        self,
        fn: Callable[[Any], Any],
        jobs: Sequence[Any],
        on_done: OnDone,
        stop: Stop | None = None,
    ) -> None:
        """Every job of the list (:meth:`stream` over it), each task keyed ``testbed-run-<the
        job's key>``."""
        last = len(jobs) - 1
        self._loop(fn, job_feed(jobs), on_done, stop,
                   lambda job, k: f"testbed-run-{getattr(job, 'key', last - k)}")  # fmt: skip

    def stream(
        self,
        fn: Callable[[Any], Any],
        next_job: NextJob,
        on_done: OnDone,
        stop: Stop | None = None,
    ) -> None:
        """Keep one job per worker thread of the cluster submitted (a stop has no queue to drain),
        each asked of ``next_job`` as a task ends and after ``on_done`` was called for it; each
        task keyed ``testbed-search-<the job's key>-<jobs handed out before it>`` (a job handed
        out again is a new task). Returns when ``next_job`` gives None with nothing running. On
        ``stop``: submit no more, wait up to ``grace_s`` for the running ones, cancel the rest
        and close a LocalCluster this executor made (its worker processes end; tasks already
        executing on a remote cluster's workers may still finish and write their run
        directories, which a resume records)."""
        self._loop(fn, next_job, on_done, stop,
                   lambda job, k: f"testbed-search-{getattr(job, 'key', k)}-{k}")  # fmt: skip

    def _loop(
        self,
        fn: Callable[[Any], Any],
        next_job: NextJob,
        on_done: OnDone,
        stop: Stop | None,
        task_key: Callable[[Any, int], str],
    ) -> None:
        """:meth:`stream`, the k-th job handed out (from 0) submitted as ``task_key(job, k)``."""
        from dask.distributed import wait as wait_futures

        futures: dict[Any, Any] = {}
        deadline: float | None = None
        asked = 0

        def stopping() -> bool:
            return stop is not None and stop.requested

        try:
            while True:
                while len(futures) < self._slots() and not stopping():
                    job = next_job()
                    if job is None:
                        break
                    key = task_key(job, asked)
                    asked += 1
                    futures[self.client.submit(fn, job, key=key, pure=False)] = job
                if not futures:
                    return
                if stopping():
                    assert stop is not None
                    if deadline is None:
                        deadline = time.monotonic() + self.grace_s
                    if stop.urgent or time.monotonic() >= deadline:
                        break
                try:
                    done, _ = wait_futures(list(futures), timeout=_POLL_S,
                                           return_when="FIRST_COMPLETED")  # fmt: skip
                except TimeoutError:
                    continue
                for future in done:
                    job = futures.pop(future)
                    try:
                        result, error = future.result(), None
                    except BaseException as exc:  # KilledWorker, or what the job raised
                        if stopping():
                            continue  # stopped with the batch: left for a resume
                        result, error = None, _error_text(exc)
                    on_done(job, result, error)
                    future.release()
        finally:
            if futures:
                self.client.cancel(list(futures))
                if self._cluster is not None:  # its workers still run what was cancelled
                    self.close()

    def _slots(self) -> int:
        """Tasks the cluster runs at once now: its workers' threads (at least one)."""
        workers = self.client.scheduler_info().get("workers", {})
        threads = sum(int(w.get("nthreads", 1) or 1) for w in workers.values())
        return max(1, threads or self.workers)

    def close(self) -> None:
        """Close the client, and the LocalCluster if this executor made one (again: no-op)."""
        if self._closed:
            return
        self._closed = True
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()
