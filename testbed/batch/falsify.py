"""``testbed falsify``: search a space of scenario variants for runs that break a spec.

The search minimises the worst margin over the specs (:func:`testbed.specs.worst_margin`: in
each spec's unit, positive inside its bound, negative outside) with an Optuna sampler: TPE
(default; with the constant liar, so points asked while others run stay apart), CMA-ES, or
uniform random draws from the same space (``random``: the baseline a search is measured
against). Each point is a run on the batch executors (local worker processes, or a Dask
cluster), asked when a worker is free and told when it ends (:func:`testbed.batch.stream.stream`).

``OUT`` is a batch directory (:mod:`testbed.batch.runner`): ``batch.json`` (what the search is:
scenario, space file, ``--spec``, ``--set``, ``--duration``, and under ``search`` the sampler and
search seed), ``.lock``, ``results.parquet`` / ``results.csv`` with one row per evaluated point
(the batch columns plus :data:`COLUMNS`), ``runs/<run_id>/``, and::

    OUT/search.jsonl          the asks, one JSON line each, written before the run starts:
                              eval, run id, the sampler's parameters, the values, the sampler's
                              state for the trial (CMA-ES keeps its own there)
    OUT/falsify.json          what the search found (:func:`report`), rewritten at the end of
                              each session
    OUT/counterexamples/*.yaml  the violating points with the smallest margins, each a
                              standalone scenario (:func:`write_counterexamples`)

Rules of the search:

- the objective of a point is its worst margin; a run that did not complete (crashed, diverged,
  lost control, or raised: ``status`` error) or whose spec failed without a numeric margin (a
  ``status`` spec, a null figure) has margin -inf. It is *violated* when any spec fails or it did
  not complete. The sampler is told the margin clipped to [:data:`PENALTY`, -PENALTY]: -inf
  becomes PENALTY, finite and far below any real margin (TPE and CMA-ES use only the order of
  the values, so how far below does not matter);
- the whole budget is spent (the search keeps minimising after the first violation: the worst
  case is what a regression case should keep);
- a point the scenario refuses (a combination of axis values its checks reject; each axis's
  ends were checked before anything ran) is told as failed and asked again; a point that
  resolves to a run already evaluated (an integer or choice space) is told that run's margin
  without running it. Neither counts against the budget; after :data:`MAX_SKIPS` in a row the
  search stops asking (a small discrete space is exhausted);
- determinism: the sampler of evaluation k is seeded from (search seed, k) (a fresh sampler per
  ask, over the same history), so with one worker the same command asks the same points in the
  same order, and a resumed search asks what the uninterrupted one would have. With several
  workers the points after the first ``workers`` depend on which runs finish first (their
  results are told as they come), so they differ from one session to the next; ``random``
  depends on no result and asks the same points at any number of workers;
- resume: the same command into the same ``OUT`` reads the finished evaluations back (from the
  table, or the run directories of runs that finished as the search was killed) and tells them
  to the sampler without running them again; the evaluations that were asked but had not
  finished run first, with their own points; then the search asks on until the budget (a larger
  ``--budget`` extends a finished search). Another scenario, space file, spec, ``--set``,
  ``--duration``, sampler or search seed in the same ``OUT`` is refused.
"""

from __future__ import annotations

import copy
import json
import math
import os
import time
import warnings as _warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from testbed.batch.executors import Stop
from testbed.batch.runner import (
    MANIFEST,
    Job,
    clean_staging,
    finished_summary,
    locked_dir,
    manifest_of,
    result_row,
    run_job,
)
from testbed.batch.space import Space, check_space, load_space, point_spec, read_base
from testbed.batch.stream import stream
from testbed.batch.table import TABLE_FILES, BatchError, ResultsTable, short_line
from testbed.errors import ScenarioError
from testbed.specs import Spec, SpecResult, check_cli_specs, evaluate, parse_specs, worst_margin

SAMPLERS = ("tpe", "cmaes", "random")
#: What the sampler is told for a margin of -inf (and the most negative it is told): finite, and
#: far below any margin of a summary figure.
PENALTY = -1.0e6
#: Points in a row that are skipped (refused by the scenario, or already evaluated) before the
#: search stops asking.
MAX_SKIPS = 200
MAX_BUDGET = 100_000
LEDGER = "search.jsonl"
REPORT = "falsify.json"
REPORT_SCHEMA = "testbed.falsify/1"
COUNTEREXAMPLES = "counterexamples"
#: The search's columns of the results table (besides the batch's).
COLUMNS = (
    "search.eval",  # int: the order in which the point was asked, from 0
    "search.margin",  # float: the worst margin over the specs (-inf: see the module docstring)
    "search.violated",  # bool: a spec failed, or the run did not complete
    "search.sampler",  # str: tpe, cmaes or random
    "search.best_margin",  # float: the smallest search.margin of evaluations 0..this one
    "search.objective",  # float: what the sampler was told (the margin, clipped)
    "search.worst_spec",  # str: the spec with the smallest margin (or why the run failed)
    "search.params",  # str: the sampler's parameters of the point, as JSON
)


# ---------------------------------------------------------------------------------------------
# What the search is


@dataclass(frozen=True)
class Search:
    """A search as given on the command line."""

    scenario: str
    space: str
    specs: tuple[str, ...]
    budget: int
    sampler: str = "tpe"
    search_seed: int = 0
    overrides: tuple[str, ...] = ()
    duration_s: float | None = None
    record: str = "none"
    keep: int = 1


@dataclass
class Prepared:
    """A search checked against its scenario, nothing written: the space, the scenario read
    once (:class:`testbed.batch.sweep.BaseScenario`), every run's overrides (``--set``, then
    ``--duration``), the specs the runs are judged by (the scenario's own ``specs:`` first,
    then ``--spec``) and the manifest."""

    search: Search
    space: Space
    base: Any
    overrides: list[str]
    targets: tuple[Spec, ...]
    manifest: dict[str, Any]


def prepare(search: Search) -> Prepared:
    """Check everything before anything runs or is written; :class:`ScenarioError` (one line:
    the file or option, the field, the message) on bad input."""
    if search.sampler not in SAMPLERS:
        raise ScenarioError("--sampler", None, f"unknown sampler {search.sampler!r} (expected "
                            f"{', '.join(SAMPLERS)})")  # fmt: skip
    budget = search.budget
    if isinstance(budget, bool) or not isinstance(budget, int) or not 1 <= budget <= MAX_BUDGET:
        raise ScenarioError("--budget", None, f"must be 1..{MAX_BUDGET} evaluations, got "
                            f"{budget}")  # fmt: skip
    if not 0 <= search.search_seed <= 2**63 - 1:
        raise ScenarioError("--search-seed", None, f"must be 0..2^63-1, got {search.search_seed}")
    if not 1 <= search.keep <= 100:
        raise ScenarioError("--keep", None, f"must be 1..100, got {search.keep}")
    cli_specs = parse_specs(list(search.specs), "--spec")
    space = load_space(search.space)
    overrides = list(search.overrides)
    if search.duration_s is not None:
        overrides.append(f"duration_s={search.duration_s!r}")
    base = read_base(search.scenario, overrides)
    scenario = _scenario(base)
    if cli_specs:
        check_cli_specs(list(search.specs), scenario)
    own = parse_specs(list(scenario.specs), base.source) if scenario.specs else ()
    targets = (*own, *cli_specs)
    if not targets:
        raise ScenarioError(
            "--spec",
            None,
            f"give at least one spec to falsify, e.g. --spec "
            f"'rms_position_error_steady_m <= 10' ({base.given} has no specs:)",
        )
    check_space(space, base, overrides)
    manifest = manifest_of([search.scenario], space.source, None, list(search.overrides),
                           search.duration_s, spec_texts=list(search.specs))  # fmt: skip
    manifest["search"] = {"space": space.name, "sampler": search.sampler,
                          "search_seed": search.search_seed}  # fmt: skip
    return Prepared(search, space, base, overrides, targets, manifest)


def _scenario(base: Any) -> Any:
    """The validated scenario of the base data (its specs, agents and faults)."""
    from testbed.scenario import validate_data

    return validate_data(copy.deepcopy(base.data), base.source, base.node)


# ---------------------------------------------------------------------------------------------
# Judging a run


@dataclass(frozen=True)
class Verdict:
    """A run judged by the specs: ``margin`` (worst, may be -inf), ``violated``, ``objective``
    (what the sampler is told), ``worst`` (the deciding spec, or why the run failed) and the
    results."""

    margin: float
    violated: bool
    objective: float
    worst: str
    results: tuple[SpecResult, ...] = ()


def judge(targets: Sequence[Spec], summary: dict[str, Any] | None, error: str | None) -> Verdict:
    """The verdict of one run (its summary, or the error of a run that raised)."""
    if summary is None:
        why = f"the run raised: {error}" if error else "the run has no summary"
        return Verdict(-math.inf, True, PENALTY, short_line(why))
    results = tuple(evaluate(targets, summary))
    margin = worst_margin(results)
    status = summary.get("status")
    violated = not all(r.passed for r in results) or status != "completed"
    if status != "completed":
        margin, worst = -math.inf, f"status {status}"
    else:
        failing = [r for r in results if not r.passed]
        pool = failing or list(results)
        decide = min(pool, key=lambda r: -math.inf if r.margin is None else r.margin)
        worst = decide.spec.text
    objective = min(max(margin, PENALTY), -PENALTY) if not math.isnan(margin) else PENALTY
    return Verdict(float(margin), violated, float(objective), worst, results)


# ---------------------------------------------------------------------------------------------
# The sampler


def make_sampler(kind: str, search_seed: int, eval_index: int, attempt: int, budget: int) -> Any:
    """A fresh Optuna sampler for one ask, seeded from (search seed, evaluation, attempt)."""
    import optuna

    seed = int(np.random.SeedSequence([search_seed, eval_index, attempt]).generate_state(1)[0])
    if kind == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if kind == "cmaes":
        return optuna.samplers.CmaEsSampler(
            seed=seed, n_startup_trials=startup_trials(budget),
            independent_sampler=optuna.samplers.RandomSampler(seed=seed),
        )  # fmt: skip
    return optuna.samplers.TPESampler(
        seed=seed, n_startup_trials=startup_trials(budget), constant_liar=True, multivariate=True,
    )  # fmt: skip


def startup_trials(budget: int) -> int:
    """Random points before TPE / CMA-ES model the results: a fifth of the budget, 2 to 10
    (Optuna's TPE default is 10, meant for budgets of hundreds)."""
    return min(10, max(2, budget // 5))


def _new_study() -> Any:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.ERROR)
    _warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    return optuna.create_study(direction="minimize")


# ---------------------------------------------------------------------------------------------
# The ledger of asks


class Ledger:
    """``OUT/search.jsonl``: one line per ask, appended (one ``write``) before its run starts. A
    last line cut short by a kill is dropped (and cut off before the next append)."""

    def __init__(self, path: Path, warn: Callable[[str], None] | None) -> None:
        self.path = path
        self.records: dict[int, dict[str, Any]] = {}
        self._good = 0
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            data = b""
        except OSError as exc:
            raise BatchError(f"{path}: cannot read the search's ledger "
                             f"({exc.strerror or exc})") from None  # fmt: skip
        offset = 0
        for line in data.split(b"\n"):
            end = offset + len(line) + 1
            if end > len(data):  # no newline: cut short, or empty
                if line.strip() and warn is not None:
                    warn(f"{path}: its last ask was cut short (the search was killed while "
                         "writing it); dropped: that point is asked again")  # fmt: skip
                break
            record = _ledger_record(line)
            if record is not None:
                self.records[record["eval"]] = record
            elif line.strip() and warn is not None:
                warn(f"{path}: a damaged line skipped")
            offset = end
            self._good = end
        self._fd: int | None = None

    def append(self, record: dict[str, Any]) -> None:
        if self._fd is None:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            if os.fstat(self._fd).st_size > self._good:
                os.ftruncate(self._fd, self._good)
        data = json.dumps(record, separators=(",", ":")).encode() + b"\n"
        view = memoryview(data)
        while view:
            view = view[os.write(self._fd, view) :]
        self.records[record["eval"]] = record

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def _ledger_record(line: bytes) -> dict[str, Any] | None:
    try:
        record = json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        return None
    ok = (
        isinstance(record, dict)
        and isinstance(record.get("eval"), int)
        and isinstance(record.get("run_id"), str)
        and isinstance(record.get("params"), dict)
    )
    return record if ok else None  # fmt: skip


# ---------------------------------------------------------------------------------------------
# The search


@dataclass
class Outcome:
    """What the search has done (this session and those before): every evaluated row in eval
    order, how many ran now, and where it stopped."""

    rows: list[dict[str, Any]]
    ran: int
    budget: int
    interrupted: int | None = None
    exhausted: bool = False
    pending: int = 0
    wall_time_s: float = 0.0
    report: dict[str, Any] = field(default_factory=dict)

    @property
    def falsified(self) -> bool:
        return any(r.get("search.violated") for r in self.rows)


def run_search(
    prepared: Prepared,
    out_dir: Path,
    executor: Any,
    stop: Stop | None = None,
    progress: bool = False,
    warn: Callable[[str], None] | None = None,
    job_fn: Callable[[Job], Any] = run_job,
    workers: int | None = None,
) -> Outcome:
    """Run (or resume) the search into ``out_dir`` on ``executor``; BatchError (nothing run)
    for an ``out_dir`` that cannot be used."""
    started = time.monotonic()
    out_dir = Path(out_dir)
    with locked_dir(out_dir, lambda folder: _check_manifest(folder, prepared.manifest)):
        session = _Session(prepared, out_dir, executor, stop, progress, warn, job_fn)
        try:
            session.run()
        finally:
            session.close()
        outcome = session.outcome()
        outcome.wall_time_s = time.monotonic() - started
        outcome.report = report(prepared, outcome, out_dir, workers or
                                int(getattr(executor, "workers", 1) or 1))  # fmt: skip
        if outcome.rows:
            outcome.report["counterexamples"] = write_counterexamples(
                prepared, outcome.rows, out_dir, _old_counterexamples(out_dir)
            )
        _write_json(out_dir / REPORT, outcome.report)
        return outcome


class _Session:
    """One session of the search: replay what is done, then ask, run and tell."""

    def __init__(self, p: Prepared, out_dir: Path, executor: Any, stop: Stop | None,
                 progress: bool, warn: Callable[[str], None] | None,
                 job_fn: Callable[[Job], Any]) -> None:  # fmt: skip
        self.p, self.out_dir, self.executor, self.stop = p, out_dir, executor, stop
        self.warn, self.job_fn = warn, job_fn
        self.search = p.search
        self.table = ResultsTable(out_dir, warn)
        self.ledger = Ledger(out_dir / LEDGER, warn)
        self.records: dict[int, dict[str, Any]] = dict(self.ledger.records)  # eval -> its ask
        self.study = _new_study()
        self.distributions = p.space.distributions()
        self.done: dict[int, dict[str, Any]] = {}  # eval -> its row
        self.by_run: dict[str, int] = {}  # run id -> eval
        self.trials: dict[int, Any] = {}  # eval -> the live trial asked this session
        self.pending: list[dict[str, Any]] = []  # asked before, not finished
        self.ran = 0
        self.skips = 0
        self.exhausted = False
        self.bar: Any = None
        self.progress = progress

    # -- replay -----------------------------------------------------------------------------

    def replay(self) -> None:
        """Tell the sampler every finished evaluation (in eval order); recover the runs that
        finished as a session was killed; queue the rest."""
        records = self.records
        for row in self.table.rows.values():  # a ledger lost or cut: the table still knows
            k = row.get("search.eval")
            if isinstance(k, int | float) and not isinstance(k, bool) and int(k) not in records:
                try:
                    params = json.loads(row.get("search.params") or "")
                except ValueError:
                    continue
                records[int(k)] = {"eval": int(k), "run_id": row["run_id"], "params": params}
        for k in sorted(records):
            rec = records[k]
            self.by_run[rec["run_id"]] = k
            row = self.table.rows.get(rec["run_id"])
            if row is not None and row.get("search.eval") == k:
                self.done[k] = row
                self._add_trial(rec, float(row["search.objective"]))
                continue
            job = self._job(rec)
            summary = finished_summary(job) if job is not None else None
            if job is not None and summary is not None:  # finished as the search was stopped
                self._record(job, rec, summary, None)
                self._add_trial(rec, self.done[k]["search.objective"])
            elif k < self.search.budget:
                self.pending.append(rec)

    def _add_trial(self, rec: dict[str, Any], objective: float) -> None:
        import optuna

        params = {p: rec["params"][p] for p in self.distributions if p in rec["params"]}
        if set(params) != set(self.distributions):
            return  # a point of another space (refused by the manifest; never told)
        trial = optuna.trial.create_trial(
            params=params, distributions=self.distributions, value=objective,
            system_attrs=rec.get("system_attrs") or {},
        )  # fmt: skip
        self.study.add_trial(trial)

    # -- ask --------------------------------------------------------------------------------

    def _job(self, rec: dict[str, Any]) -> Job | None:
        """The job of a ledger record (None when its point no longer builds)."""
        values = self.p.space.values(rec["params"])
        try:
            spec = point_spec(self.p.base, values, self.p.overrides, rec["eval"])
        except (ScenarioError, KeyError, ValueError, IndexError):
            return None
        return Job(spec, str(self.out_dir / "runs" / spec.run_id), self.search.record,
                   spec_texts=tuple(self.search.specs))  # fmt: skip

    def next_job(self) -> Job | None:
        while self.pending:
            rec = self.pending.pop(0)
            job = self._job(rec)
            if job is not None:
                return job
        if self.exhausted:
            return None
        k = max(self.records, default=-1) + 1
        if k >= self.search.budget:
            return None
        import optuna

        attempt = 0
        while self.skips < MAX_SKIPS:
            self.study.sampler = make_sampler(self.search.sampler, self.search.search_seed, k,
                                              attempt, self.search.budget)  # fmt: skip
            attempt += 1
            trial = self.study.ask(self.distributions)
            params = dict(trial.params)
            values = self.p.space.values(params)
            try:
                spec = point_spec(self.p.base, values, self.p.overrides, k)
            except ScenarioError as exc:
                self.study.tell(trial, state=optuna.trial.TrialState.FAIL)
                self.skips += 1
                if self.warn is not None:
                    self.warn(f"a point the scenario refuses was skipped ({exc})")
                continue
            earlier = self.by_run.get(spec.run_id)
            if earlier is not None:  # the same run as an earlier evaluation
                row = self.done.get(earlier)
                if row is not None:
                    self.study.tell(trial, float(row["search.objective"]))
                else:
                    self.study.tell(trial, state=optuna.trial.TrialState.FAIL)
                self.skips += 1
                continue
            self.skips = 0
            attrs = _system_attrs(self.study, trial)
            rec = {"eval": k, "run_id": spec.run_id, "params": params,
                   "values": spec.swept, "system_attrs": _jsonable(attrs)}  # fmt: skip
            self.ledger.append(rec)
            self.records[k] = rec
            self.by_run[spec.run_id] = k
            self.trials[k] = trial
            return Job(spec, str(self.out_dir / "runs" / spec.run_id), self.search.record,
                       spec_texts=tuple(self.search.specs))  # fmt: skip
        self.exhausted = True
        if self.warn is not None:
            self.warn(f"the sampler asked {MAX_SKIPS} points in a row that were refused or "
                      "already evaluated: the space looks exhausted; stopped asking")  # fmt: skip
        return None

    # -- tell -------------------------------------------------------------------------------

    def on_done(self, job: Job, summary: Any, error: str | None) -> None:
        k = job.spec.index
        rec = self.records[k]
        self._record(job, rec, summary, error)
        self.ran += 1
        objective = self.done[k]["search.objective"]
        trial = self.trials.pop(k, None)
        if trial is not None:
            self.study.tell(trial, objective)
        else:  # asked in an earlier session
            self._add_trial(rec, objective)
        if self.bar is not None:
            best = min((r["search.margin"] for r in self.done.values()), default=math.nan)
            bad = sum(1 for r in self.done.values() if r["search.violated"])
            self.bar.set_postfix_str(f"best margin {best:+.4g}, {bad} violated", refresh=False)
            self.bar.update(1)

    def _record(self, job: Job, rec: dict[str, Any], summary: Any, error: str | None) -> None:
        k = rec["eval"]
        verdict = judge(self.p.targets, summary, error)
        row = result_row(job, summary, error)
        before = [r["search.margin"] for e, r in self.done.items() if e < k]
        row.update({
            "search.eval": k,
            "search.margin": verdict.margin,
            "search.violated": verdict.violated,
            "search.sampler": self.search.sampler,
            "search.best_margin": min([*before, verdict.margin]),
            "search.objective": verdict.objective,
            "search.worst_spec": verdict.worst,
            "search.params": json.dumps(rec["params"], sort_keys=True),
        })  # fmt: skip
        self.done[k] = row
        self.table.add(row)

    # -- the session ------------------------------------------------------------------------

    def run(self) -> None:
        self.replay()
        todo = max(0, self.search.budget - len(self.done))
        if self.progress and todo:
            from tqdm import tqdm

            self.bar = tqdm(total=self.search.budget, initial=len(self.done), unit="eval",
                            desc=self.out_dir.name, leave=False)  # fmt: skip
        if todo and not (self.stop is not None and self.stop.requested):
            stream(self.executor, self.job_fn, self.next_job, self.on_done, self.stop)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        self.ledger.close()
        try:
            self._fix_best()
        finally:
            clean_staging(self.out_dir)
            self.table.close(force=bool(self.done))

    def _fix_best(self) -> None:
        """``search.best_margin`` as the running minimum in eval order (rows that finished out
        of order were written with what had finished)."""
        best = math.inf
        for k in sorted(self.done):
            row = self.done[k]
            best = min(best, row["search.margin"])
            if row.get("search.best_margin") != best:
                row["search.best_margin"] = best
                self.table.add(row)

    def outcome(self) -> Outcome:
        rows = [self.done[k] for k in sorted(self.done)]
        interrupted = self.stop.signum if self.stop is not None and self.stop.requested else None
        left = 0 if self.exhausted else self.search.budget - sum(
            1 for k in self.done if k < self.search.budget)  # fmt: skip
        return Outcome(rows, self.ran, self.search.budget, interrupted, self.exhausted, left)


def _system_attrs(study: Any, trial: Any) -> dict[str, Any]:
    """The system attributes the sampler gave the trial just asked (``optuna.Trial`` has no
    public accessor for them; its frozen copy among the study's trials has: the newest, so the
    search from the end costs O(1) past the list's shallow copy). Not to be mutated."""
    frozen = study.get_trials(deepcopy=False)
    return next(t for t in reversed(frozen) if t.number == trial.number).system_attrs


def _jsonable(attrs: dict[str, Any]) -> dict[str, Any]:
    """The trial's system attributes that JSON keeps exactly (the rest are dropped)."""
    out = {}
    for key, value in attrs.items():
        try:
            if json.loads(json.dumps(value)) == value:
                out[key] = value
        except (TypeError, ValueError):
            continue
    return out


# ---------------------------------------------------------------------------------------------
# The manifest


def _check_manifest(out_dir: Path, manifest: dict[str, Any]) -> None:
    """Refuse an ``OUT`` that holds a batch or another search; record ``manifest`` in a new
    one."""
    path = out_dir / MANIFEST
    if path.exists() or path.is_symlink():
        try:
            then = json.loads(path.read_text(encoding="utf-8"))
            if not isinstance(then, dict) or then.get("schema") != manifest["schema"]:
                raise ValueError(f"not a {manifest['schema']} manifest")
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise BatchError(f"{path}: cannot tell what --out holds ({short_line(exc)})"
                             ) from None  # fmt: skip
        if not isinstance(then.get("search"), dict):
            raise BatchError(f"--out {out_dir}: holds a testbed batch ({MANIFEST}), not a "
                             "falsification search; use another --out")  # fmt: skip
        differ = manifest_differences(manifest, then)
        if differ:
            raise BatchError(f"--out {out_dir} holds a different search ({path}): "
                             f"{'; '.join(differ)}; resume with the same command, or use "
                             "another --out")  # fmt: skip
        return
    if any((out_dir / name).exists() for name in (*TABLE_FILES, LEDGER)):
        raise BatchError(f"--out {out_dir}: has a results table but no {MANIFEST}, so what it "
                         "holds is unknown; use another --out")  # fmt: skip
    _write_json(path, manifest)


def manifest_differences(now: dict[str, Any], then: dict[str, Any]) -> list[str]:
    """What differs between two search manifests (``what: X now, Y there``)."""

    def digest(entry: Any) -> list[Any]:
        items = entry if isinstance(entry, list) else [entry] if entry else []
        return [i.get("sha256") if isinstance(i, dict) else i for i in items]

    def name(entry: Any) -> str:
        items = entry if isinstance(entry, list) else [entry] if entry else []
        return ", ".join(Path(i.get("path", "?")).name for i in items if isinstance(i, dict))

    out = []
    if now.get("testbed") != then.get("testbed"):
        out.append(f"testbed version {now.get('testbed')} now, {then.get('testbed')} there")
    for key, label in (("scenarios", "scenario"), ("sweep", "--space")):
        if digest(now.get(key)) != digest(then.get(key)):
            a, b = name(now.get(key)), name(then.get(key))
            out.append(f"{label} {a}: the file's content changed" if a == b
                       else f"{label} {a or 'none'} now, {b or 'none'} there")  # fmt: skip
    for key, label in (("specs", "--spec"), ("overrides", "--set"), ("duration_s", "--duration")):
        if now.get(key) != then.get(key):
            out.append(f"{label} {_shown(now.get(key))} now, {_shown(then.get(key))} there")
    a, b = now.get("search", {}), then.get("search", {})
    for key, label in (("sampler", "--sampler"), ("search_seed", "--search-seed")):
        if a.get(key) != b.get(key):
            out.append(f"{label} {_shown(a.get(key))} now, {_shown(b.get(key))} there")
    return out


def _shown(value: Any) -> str:
    if value in (None, []):
        return "none"
    if isinstance(value, list):
        return " ".join(repr(v) if " " in str(v) else str(v) for v in value)
    return f"{value:g}" if isinstance(value, float) else str(value)


def _write_json(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(data, indent=2, default=str) + "\n", encoding="utf-8")
    tmp.replace(path)


# ---------------------------------------------------------------------------------------------
# What the search found


def first_violation(rows: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    """The violated row of the lowest eval."""
    return next((r for r in rows if r.get("search.violated")), None)


def best_row(rows: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    """The row of the smallest margin (the earliest of equals)."""
    return min(rows, key=lambda r: (r["search.margin"], r["search.eval"]), default=None)


def point_of(row: dict[str, Any], space: Space) -> dict[str, Any]:
    """The axis values of a row (as the search set them)."""
    params = json.loads(row["search.params"])
    return space.values(params)


def describe_point(values: dict[str, Any]) -> str:
    from testbed.batch.sweep import format_value

    return ", ".join(f"{p}={_short(v)}" if isinstance(v, float) else f"{p}={format_value(v)}"
                     for p, v in values.items())  # fmt: skip


def _short(value: float) -> str:
    return f"{value:.6g}"


def report(p: Prepared, outcome: Outcome, out_dir: Path, workers: int) -> dict[str, Any]:
    """``falsify.json``: what was searched and what was found."""
    rows = outcome.rows
    best = best_row(rows)
    first = first_violation(rows)

    def entry(row: dict[str, Any] | None) -> dict[str, Any] | None:
        if row is None:
            return None
        return {"eval": row["search.eval"], "run_id": row["run_id"],
                "margin": _json_float(row["search.margin"]), "violated": row["search.violated"],
                "worst_spec": row.get("search.worst_spec"), "status": row.get("status"),
                "values": point_of(row, p.space), "run_dir": row.get("run_dir")}  # fmt: skip

    return {
        "schema": REPORT_SCHEMA,
        "scenario": {
            "given": p.search.scenario,
            "path": p.base.source,
            "name": rows[0]["scenario"] if rows else None,
        },
        "space": {
            "path": p.space.source,
            "name": p.space.name,
            "axes": [a.as_dict() for a in p.space.axes],
        },
        "specs": [s.text for s in p.targets],
        "overrides": list(p.search.overrides),
        "duration_s": p.search.duration_s,
        "budget": p.search.budget,
        "sampler": p.search.sampler,
        "search_seed": p.search.search_seed,
        "startup_trials": startup_trials(p.search.budget) if p.search.sampler != "random" else 0,
        "workers": workers,
        "evaluations": len(rows),
        "violations": sum(1 for r in rows if r.get("search.violated")),
        "falsified": first is not None,
        "first_violation": entry(first),
        "best": entry(best),
        "exhausted": outcome.exhausted,
        "interrupted": outcome.interrupted,
        "table": str(out_dir / "results.parquet"),
        "counterexamples": [],
    }


def _json_float(value: Any) -> Any:
    """JSON has no infinities: -inf is written as the text ``-inf``."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def counterexample_name(scenario_name: str, run_id: str) -> str:
    """``<scenario>_falsified_<run id prefix>``: a scenario name (and a regression case's, whose
    baseline is ``NAME.json``) unique to the run."""
    return f"{scenario_name[:80]}_falsified_{run_id[:8]}"


def _old_counterexamples(out_dir: Path) -> list[str]:
    try:
        data = json.loads((out_dir / REPORT).read_text(encoding="utf-8"))
        return [str(x) for x in data.get("counterexamples", [])]
    except (OSError, ValueError, AttributeError):
        return []


def write_counterexamples(p: Prepared, rows: Sequence[dict[str, Any]], out_dir: Path,
                          old: Sequence[str] = ()) -> list[str]:  # fmt: skip
    """``OUT/counterexamples/NAME.yaml`` for the ``keep`` violating rows of the smallest margins
    (earliest first among equals): each the resolved scenario that ran (the run directory's
    ``scenario.yaml``: every field, the point's values and seed, the specs), renamed
    :func:`counterexample_name`, with a header saying what it breaks. Files of earlier sessions
    that are no longer among them are removed. Returns the paths written."""
    violated = sorted((r for r in rows if r.get("search.violated")),
                      key=lambda r: (r["search.margin"], r["search.eval"]))  # fmt: skip
    folder = out_dir / COUNTEREXAMPLES
    written: list[str] = []
    for row in violated[: p.search.keep]:
        folder.mkdir(exist_ok=True)
        name = counterexample_name(row["scenario"], row["run_id"])
        path = folder / f"{name}.yaml"
        path_tmp = folder / f".{name}.yaml.tmp-{os.getpid()}"
        path_tmp.write_text(counterexample_yaml(p, row, name), encoding="utf-8")
        path_tmp.replace(path)
        written.append(str(path))
    for item in old:  # only files this search wrote, by the names it gave them
        stale = Path(item)
        if item not in written and stale.parent == folder and stale.suffix == ".yaml":
            stale.unlink(missing_ok=True)
    return written


def counterexample_yaml(p: Prepared, row: dict[str, Any], name: str) -> str:
    """The text of one counterexample file."""
    import yaml

    from testbed.run_dir import SCENARIO_FILE, scenario_yaml
    from testbed.scenario import validate_data

    run_file = Path(row.get("run_dir") or "") / SCENARIO_FILE
    values = point_of(row, p.space)
    if run_file.is_file():
        data = yaml.safe_load(run_file.read_text(encoding="utf-8"))
        source = str(run_file)
    else:  # the run raised before writing its directory: the point applied to the scenario
        from testbed.batch.space import scenario_of

        scenario = scenario_of(p.base, values)
        data = copy.deepcopy(scenario.model_dump(mode="json"))
        data["specs"] = [*data.get("specs", []), *p.search.specs]
        source = p.base.source
    margin = row["search.margin"]
    shown = f"{margin:+.6g}" if math.isfinite(margin) else str(margin)
    data["name"] = name
    data["description"] = (f"Counterexample found by testbed falsify: {row['search.worst_spec']}"
                           f" (margin {shown}) at {describe_point(values)}")  # fmt: skip
    scenario = validate_data(data, source)
    body = scenario_yaml(scenario, source)
    body = "".join(line for line in body.splitlines(keepends=True) if not line.startswith("#"))
    k, n = row["search.eval"], p.search.budget
    header = [
        f"Counterexample found by testbed falsify (evaluation {k} of {n}, sampler "
        f"{p.search.sampler}, search seed {p.search.search_seed}).",
        f"Breaks: {row['search.worst_spec']} (worst margin {shown}; status "
        f"{row.get('status')}); specs checked: {'; '.join(s.text for s in p.targets)}.",
        f"Point: {describe_point(values)}.",
        f"Searched: {p.base.given} over {p.space.source}; the run: {row.get('run_dir')}.",
        "`testbed run THIS_FILE` repeats the run bit for bit (every field written out, the",
        "point's values and seed applied). As a regression case: copy it into",
        "scenarios/regression/ and store its baseline once with `testbed regress --update`.",
    ]
    return "".join(f"# {line}\n" for line in header) + body


def closing_lines(outcome: Outcome, p: Prepared) -> list[str]:
    """The closing summary: falsified (at which evaluation first, the worst case) or not."""
    rows = outcome.rows
    n = p.search.budget
    lines = []
    first = first_violation(rows)
    best = best_row(rows)
    if best is None:
        return ["no evaluation finished"]
    values = describe_point(point_of(best, p.space))
    margin = best["search.margin"]
    shown = f"{margin:+.4g}" if math.isfinite(margin) else str(margin)
    if first is not None:
        bad = sum(1 for r in rows if r.get("search.violated"))
        lines.append(f"falsified at evaluation {first['search.eval']} of {n} "
                     f"({first['search.worst_spec']}); {bad} of {len(rows)} evaluations "
                     "violated")  # fmt: skip
        lines.append(f"worst: margin {shown} at evaluation {best['search.eval']} "
                     f"({best['search.worst_spec']}; {values})")  # fmt: skip
        for path in outcome.report.get("counterexamples", []):
            lines.append(f"counterexample: {path} (testbed run {path})")
    else:
        lines.append(f"not falsified within {len(rows)} evaluations; smallest margin {shown} "
                     f"at evaluation {best['search.eval']} ({best['search.worst_spec']}; "
                     f"{values})")  # fmt: skip
    return lines


# ---------------------------------------------------------------------------------------------
# The command line


def command(args: Any, warn: Callable[[str], None]) -> int:
    """``testbed falsify`` (its options: testbed.cli): exit 0 not falsified, 1 falsified (or
    nothing finished), 2 bad input (nothing run, ``--out`` not created), 130 / 143 stopped by
    SIGINT / SIGTERM (the same command resumes)."""
    import sys

    from testbed.batch.executors import Stop, max_workers, stop_on_signals

    most = max_workers()
    workers = most // 2 if args.workers is None else args.workers
    if not 1 <= workers <= most:
        print(f"error: --workers {workers}: must be 1..{most} (twice the cores)", file=sys.stderr)
        return 2
    search = Search(scenario=args.scenario, space=str(args.space), specs=tuple(args.specs),
                    budget=args.budget, sampler=args.sampler, search_seed=args.search_seed,
                    overrides=tuple(args.overrides), duration_s=args.duration,
                    record=args.record, keep=args.keep)  # fmt: skip
    try:
        prepared = prepare(search)
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file gone since it was read
        print(f"error: {short_line(exc)}", file=sys.stderr)
        return 2
    if args.out.exists() and not args.out.is_dir():
        print(f"error: --out {args.out}: exists and is not a directory", file=sys.stderr)
        return 2
    if args.scheduler:
        from testbed.batch.executors import DaskExecutor

        try:
            executor: Any = DaskExecutor(args.scheduler)
        except (OSError, TimeoutError, ValueError) as exc:
            print(f"error: --scheduler {args.scheduler}: {exc}", file=sys.stderr)
            return 2
    else:
        from testbed.batch.executors import LocalExecutor

        executor = LocalExecutor(workers)
    stop = Stop()
    try:
        with stop_on_signals(stop):
            outcome = run_search(prepared, args.out, executor, stop=stop,
                                 progress=not args.quiet and sys.stderr.isatty(), warn=warn,
                                 workers=int(getattr(executor, "workers", workers)))  # fmt: skip
    except BatchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        executor.close()
    if outcome.interrupted is not None:
        print(f"interrupted: {len(outcome.rows)} evaluation(s) done, {outcome.pending} left; "
              "resume with the same command", file=sys.stderr)  # fmt: skip
        return 128 + outcome.interrupted
    if not args.quiet:
        ax = ", ".join(f"{a.path} {a.describe()}" for a in prepared.space.axes)
        print(f"{prepared.search.sampler} search of {prepared.base.given} over {ax}")
        for line in closing_lines(outcome, prepared):
            print(line)
        print(f"{outcome.ran} evaluation(s) now, {len(outcome.rows) - outcome.ran} from before; "
              f"wall {outcome.wall_time_s:.0f} s; table: {args.out / 'results.parquet'}; "
              f"report: {args.out / REPORT}")  # fmt: skip
    if not outcome.rows:
        return 1
    return 1 if outcome.falsified else 0
