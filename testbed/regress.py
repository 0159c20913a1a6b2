"""The regression gate: run a suite of scenarios and compare each follower's formation figures with
stored baselines.

A suite is a folder of scenario files (default: the shipped ``scenarios/regression/``); its
baselines are ``BASELINES/<scenario name>.json`` (default: the suite's ``baselines/`` folder),
each with the run's status and, per agent, the three figures below. ``testbed regress`` runs the
suite with the batch executor, prints one row per scenario, agent and figure, and exits 1 when
any figure got worse beyond its tolerance, a status changed, or a baseline is missing.
``--update`` rewrites the baselines on purpose (and says which changed); nothing else writes them.
Before anything runs, every case must have its own ``name`` and every stored baseline must pass
:func:`load_baseline` (schema, scenario name, types, finite figures): bad input exits 2.

Tolerances (:data:`TOLERANCES`): a change counts when it exceeds ``abs + rel * |baseline|``.
Same-machine reruns are bit-identical (every random stream is seeded), so the tolerances only
absorb cross-platform floating-point differences, which the closed loop amplifies over a 600 s
run: 3 % + 0.05 m on the RMS errors, 3 s on the convergence time.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from testbed.data_files import data_folder
from testbed.errors import ScenarioError, clip, show
from testbed.limits import MAX_SCENARIO_BYTES, read_regular_file
from testbed.run_dir import load_run

METRICS = ("rms_position_error_m", "rms_position_error_steady_m", "converged_at_s")
TOLERANCES: dict[str, tuple[float, float]] = {  # metric -> (relative, absolute)
    "rms_position_error_m": (0.03, 0.05),
    "rms_position_error_steady_m": (0.03, 0.05),
    "converged_at_s": (0.0, 3.0),
}
BASELINE_SCHEMA = "testbed.baseline/1"


def default_suite() -> Path:
    """The shipped regression suite."""
    return data_folder("scenarios") / "regression"


def baseline_of(summary: dict[str, Any]) -> dict[str, Any]:
    """What a baseline keeps of a run summary."""
    return {
        "schema": BASELINE_SCHEMA,
        "scenario": summary["scenario"],
        "status": summary["status"],
        "agents": {a["id"]: {m: a.get(m) for m in METRICS} for a in summary.get("agents", [])},
    }


class _Constant(str):
    """JSON's NaN, Infinity or -Infinity as read from a baseline: kept as the word, so the check
    names the field that holds it."""

    def __repr__(self) -> str:
        return str(self)


def load_baseline(file: Path, name: str, strict: bool = True) -> dict[str, Any] | None:
    """The stored baseline of the suite case ``name``, checked; None when there is none.

    A baseline is a JSON object (a regular file of at most 1 MiB) with exactly ``schema``
    (:data:`BASELINE_SCHEMA`), ``scenario`` (``name``), ``status`` (a string) and ``agents``
    (agent id -> an object with every metric of :data:`METRICS`, each a finite number or null;
    NaN and Infinity are refused, they would compare as within tolerance). Raises ScenarioError
    naming the file and the field; with ``strict`` False (``--update``, which rewrites it) a
    baseline that fails a check is taken as none.
    """
    source = str(file)
    try:
        if not os.path.lexists(file):
            return None
        text = read_regular_file(file, MAX_SCENARIO_BYTES).decode("utf-8")
        data = json.loads(text, parse_constant=_Constant)
        _check_baseline(data, source, name)
    except ScenarioError:
        if strict:
            raise
        return None
    except (OSError, ValueError, RecursionError) as exc:  # InputLimitError, JSON, UTF-8 errors
        if strict:
            raise ScenarioError(source, None, f"not a readable baseline: {exc}") from None
        return None
    return data


def _check_baseline(data: Any, source: str, name: str) -> None:
    def fail(field: str | None, message: str) -> NoReturn:
        raise ScenarioError(source, field, message)

    if not isinstance(data, dict):
        fail(None, f"a baseline is a JSON object, got {type(data).__name__}")
    unknown = sorted(set(data) - {"schema", "scenario", "status", "agents"})
    if unknown:
        fail(show(unknown[0]), "unknown field (a baseline has schema, scenario, status, agents)")
    if data.get("schema") != BASELINE_SCHEMA:
        fail("schema", f"expected {BASELINE_SCHEMA!r}, got {show(data.get('schema'))}")
    if data.get("scenario") != name:
        fail("scenario", f"expected {name!r} (the suite case this file is the baseline of), got "
             f"{show(data.get('scenario'))}")  # fmt: skip
    if not isinstance(data.get("status"), str) or not data["status"]:
        fail("status", f"expected a run status (completed, ...), got {show(data.get('status'))}")
    agents = data.get("agents")
    if not isinstance(agents, dict):
        fail("agents", f"expected an object of agent id -> figures, got {show(agents)}")
    for agent, figures in agents.items():
        where = f"agents.{clip(agent, 40)}"
        if not isinstance(figures, dict):
            fail(where, f"expected an object of figures, got {show(figures)}")
        if set(figures) != set(METRICS):
            fail(where, f"expected exactly the figures {', '.join(METRICS)}")
        for metric in METRICS:
            value = figures[metric]
            ok = value is None or (not isinstance(value, bool) and isinstance(value, int | float)
                                   and math.isfinite(value))  # fmt: skip
            if not ok:
                fail(f"{where}.{metric}", f"expected a finite number or null, got {show(value)}")


@dataclass(frozen=True)
class Row:
    """One comparison: scenario, agent, metric, baseline, now, change, verdict."""

    scenario: str
    agent: str
    metric: str
    baseline: Any
    now: Any
    verdict: str  # ok | better | WORSE | STATUS | NEW | MISSING

    @property
    def failed(self) -> bool:
        return self.verdict in ("WORSE", "STATUS", "NEW", "MISSING")

    @property
    def change(self) -> str:
        b, n = self.baseline, self.now
        if isinstance(b, int | float) and isinstance(n, int | float):
            d = n - b
            rel = f" ({100 * d / b:+.1f} %)" if b else ""
            return f"{d:+.3g}{rel}"
        return "" if b == n else "changed"


def _verdict(metric: str, base: Any, now: Any) -> str:
    if base is None and now is None:
        return "ok"
    if base is None:  # it converges now and did not before
        return "better"
    if not math.isfinite(float(base)):  # never stored by --update (load_baseline refuses it)
        return "WORSE"
    if now is None or not math.isfinite(float(now)):
        return "WORSE"
    rel, abs_ = TOLERANCES[metric]
    limit = abs_ + rel * abs(float(base))
    delta = float(now) - float(base)  # every metric here is better when smaller
    if delta > limit:
        return "WORSE"
    if delta < -limit:
        return "better"
    return "ok"


def compare(
    name: str, baseline: dict[str, Any] | None, summary: dict[str, Any] | None
) -> list[Row]:
    """Rows for one scenario: its status, then every agent's figures."""
    if baseline is None:
        return [Row(name, "-", "baseline", None, "none stored", "NEW")]
    if summary is None:
        return [Row(name, "-", "status", baseline["status"], "did not run", "STATUS")]
    rows = [Row(name, "-", "status", baseline["status"], summary["status"],
                "ok" if baseline["status"] == summary["status"] else "STATUS")]  # fmt: skip
    now_agents = {a["id"]: a for a in summary.get("agents", [])}
    for agent, figures in baseline["agents"].items():
        now = now_agents.get(agent)
        if now is None:
            rows.append(Row(name, agent, "agent", "present", "missing", "MISSING"))
            continue
        for metric in METRICS:
            rows.append(Row(name, agent, metric, figures.get(metric), now.get(metric),
                            _verdict(metric, figures.get(metric), now.get(metric))))  # fmt: skip
    for agent in now_agents.keys() - baseline["agents"].keys():
        rows.append(Row(name, agent, "agent", "absent", "present", "NEW"))
    return rows


def table(rows: list[Row]) -> str:
    """The comparison as an aligned text table."""

    def fmt(v: Any) -> str:
        return f"{v:.3f}" if isinstance(v, float) else str(v)

    head = ("scenario", "agent", "metric", "baseline", "now", "change", "verdict")
    cells = [head] + [(r.scenario, r.agent, r.metric, fmt(r.baseline), fmt(r.now), r.change,
                       r.verdict) for r in rows]  # fmt: skip
    widths = [max(len(str(c[k])) for c in cells) for k in range(len(head))]
    return "\n".join("  ".join(str(c[k]).ljust(widths[k]) for k in range(len(head)))
                     for c in cells)  # fmt: skip


@dataclass
class Outcome:
    """A regression run: its rows, and what ``--update`` rewrote."""

    rows: list[Row]
    updated: list[str]

    @property
    def failed(self) -> bool:
        return any(r.failed for r in self.rows)


def run_suite(
    suite: Path,
    baselines: Path,
    workers: int,
    update: bool = False,
    overrides: list[str] | None = None,
    out: Path | None = None,
    progress: bool = False,
    executor: Any = None,
) -> Outcome:
    """Run every scenario of ``suite`` and compare (or, with ``update``, rewrite baselines).

    Each case is compared by what its run directory recorded (:func:`testbed.run_dir.load_run`:
    the summary, and the scenario's name from the run's ``scenario.yaml``). Raises ScenarioError
    (bad scenario or override: nothing runs) or ValueError (empty suite, or a run directory
    whose summary or scenario cannot be read).
    """
    from testbed.batch.executors import LocalExecutor
    from testbed.batch.runner import run_batch
    from testbed.batch.sweep import expand

    files = sorted(Path(suite).glob("*.yaml"))
    if not files:
        raise ValueError(f"{suite}: no scenario files (*.yaml) in the suite")
    specs = expand([str(f) for f in files], None, None, list(overrides or []))
    # every baseline is checked before anything runs: a broken one must not cost a suite's run
    baselines = Path(baselines)
    first_file: dict[str, str] = {}
    for spec in specs:
        other = first_file.setdefault(spec.scenario_name, spec.scenario)
        if other != spec.scenario:
            raise ScenarioError(
                spec.scenario, "name", f"'{spec.scenario_name}' is also the name of {other}: "
                "each case of a suite needs its own name (its baseline is NAME.json)",
            )  # fmt: skip
    stored = {name: load_baseline(baselines / f"{name}.json", name, strict=not update)
              for name in first_file}  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="testbed-regress-") as tmp:
        batch_dir = Path(out) if out is not None else Path(tmp)
        executor = executor or LocalExecutor(workers)
        try:
            outcome = run_batch(specs, batch_dir, executor, progress=progress)
        finally:
            executor.close()
        done = {r["run_id"]: r for r in outcome.rows}
        summaries: dict[str, dict[str, Any] | None] = {}
        for spec in specs:
            row = done.get(spec.run_id)
            run_dir = Path(row["run_dir"]) if row and row.get("run_dir") else None
            if run_dir is None or not run_dir.is_dir():  # the run raised or its worker died
                summaries[spec.scenario_name] = None
                continue
            summary, scenario = load_run(run_dir)  # what the run recorded, not the suite file
            summaries[scenario.name] = summary
    rows: list[Row] = []
    updated: list[str] = []
    for name, summary in summaries.items():
        file = baselines / f"{name}.json"
        before = stored[name] if name in stored else load_baseline(file, name, not update)
        rows.extend(compare(name, before, summary))
        if update and summary is not None:
            fresh = baseline_of(summary)
            if fresh != before:
                baselines.mkdir(parents=True, exist_ok=True)
                tmp_file = file.with_suffix(".json.tmp")
                tmp_file.write_text(json.dumps(fresh, indent=2, sort_keys=True) + "\n")
                tmp_file.replace(file)
                updated.append(name)
    return Outcome(rows, updated)
