"""The numbers behind the batch figures (:mod:`testbed.telemetry.batch_plots`) and the batch's
closing table (:func:`testbed.batch.runner.closing_table`): medians and spreads of a metric per
swept value, histograms of Monte Carlo batches, and a falsification search's margins.

Everything here works on a batch's rows as :func:`testbed.batch.table.read_results` gives them
(one dict per run; the columns are described in :mod:`testbed.batch.runner`), so the figures,
the closing table and the tests compute from one place. Pure numpy, no matplotlib.

Statistics (the same in every figure and table):

* a run is *failed* when its ``status`` is not ``completed`` (crashed, diverged, ``error``:
  raised or its worker died, ...). Failed runs are never part of a median or a spread (a crashed
  run's RMS is over a cut-short flight); they are counted and drawn apart, never dropped;
* of the completed runs, the finite values of the metric give the median, the interquartile
  range (25th to 75th percentile, numpy's default linear interpolation: the "inclusive" method
  of Python's ``statistics.quantiles``) and the range (min to max);
* a histogram marks the median and the 5th and 95th percentiles (same interpolation).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "FORMATION_METRICS", "SAFETY_METRICS", "Axis", "Group", "Histogram", "SamplerSeries",
    "Spread", "SweepSeries", "axes_of", "falsification_series", "histogram_series", "is_failed",
    "metric_label", "metric_value", "metrics_of", "spread", "sweep_series",
]  # fmt: skip

#: The formation's RMS figures of a summary (``summary["formation"]``), m, in this order.
FORMATION_METRICS = (
    "formation.rms_position_error_m",
    "formation.rms_position_error_formed_m",
    "formation.rms_position_error_steady_m",
    "formation.rms_interagent_error_m",
)
#: Safety figures of a summary (``summary["safety"]``), m.
SAFETY_METRICS = ("safety.min_separation_m",)
#: Spec margin columns: ``spec.K.margin`` (:func:`testbed.specs.spec_columns`; any ``spec.`` or
#: ``specs.`` column whose name holds ``margin``): positive inside the bound, negative outside.
SPEC_MARGIN = re.compile(r"^specs?\..*margin")
#: At most this many spec margins are plotted (the first in column order).
MAX_SPEC_METRICS = 8
#: Other axes with at most this many combinations are drawn as one line each; more are pooled.
MAX_LINES = 6
#: The column that names the scenario; an axis of its own when a batch holds several.
SCENARIO = "scenario"
NONE_LABEL = "none"


def is_failed(row: Mapping[str, Any]) -> bool:
    """Whether a run did not complete (``status`` other than ``completed``)."""
    return row.get("status") != "completed"


def metric_value(row: Mapping[str, Any], metric: str) -> float:
    """``row[metric]`` as a float; NaN when absent, null, not a number or not finite."""
    value = row.get(metric)
    if isinstance(value, bool) or not isinstance(value, int | float):
        return math.nan
    value = float(value)
    return value if math.isfinite(value) else math.nan


@dataclass(frozen=True)
class Spread:
    """Median and spread of ``n`` finite values (NaN everywhere when ``n`` is 0)."""

    n: int
    median: float
    q25: float
    q75: float
    min: float
    max: float

    @property
    def iqr(self) -> float:
        return self.q75 - self.q25


def spread(values: Iterable[float]) -> Spread:
    """Median, 25th/75th percentiles (linear interpolation), min and max of the finite
    ``values``; NaN values are left out."""
    xs = np.asarray([v for v in values if math.isfinite(v)], dtype=np.float64)
    if xs.size == 0:
        return Spread(0, *(math.nan,) * 5)
    q25, median, q75 = np.percentile(xs, [25.0, 50.0, 75.0])
    return Spread(int(xs.size), float(median), float(q25), float(q75), float(xs.min()),
                  float(xs.max()))  # fmt: skip


def metrics_of(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The metrics the figures show: :data:`FORMATION_METRICS`, :data:`SAFETY_METRICS` and the
    spec margins (:data:`SPEC_MARGIN`, at most :data:`MAX_SPEC_METRICS`), each only when some
    run has a finite value of it. When none has, ``formation.rms_position_error_m`` alone (its
    figures then show the failed runs)."""
    columns: dict[str, None] = {}
    for row in rows:
        columns.update(dict.fromkeys(row))
    margins = [c for c in columns if SPEC_MARGIN.match(c)][:MAX_SPEC_METRICS]
    found = [
        m
        for m in (*FORMATION_METRICS, *SAFETY_METRICS, *margins)
        if any(math.isfinite(metric_value(r, m)) for r in rows)
    ]
    return found or [FORMATION_METRICS[0]]


def metric_label(rows: Sequence[Mapping[str, Any]], metric: str) -> str:
    """How a figure names ``metric``: its column, and for a spec margin ``spec.K.margin`` the
    spec's text (``spec.K.text``) when every run that has one agrees on it."""
    head, _, tail = metric.rpartition(".")
    if not SPEC_MARGIN.match(metric) or tail != "margin":
        return metric
    texts = {r.get(f"{head}.text") for r in rows} - {None}
    return f"{metric}: {texts.pop()}" if len(texts) == 1 else metric


# ---------------------------------------------------------------------------------------------
# Axes: the swept columns (and the scenario), zipped columns merged


@dataclass(frozen=True)
class Axis:
    """One axis of a batch: ``column`` (``swept.<path>`` or ``scenario``), with the columns
    zipped to it (``tied``: their values follow ``column``'s one for one in every row).

    ``numeric``: every value is a number (int or float, not bool), drawn on a numeric x axis;
    else the values are categories (text, booleans, JSON lists, ``none``) in natural order.
    ``sampled``: a random parameter (or a search axis): runs are drawn as points, not joined."""

    column: str
    tied: tuple[str, ...] = ()
    numeric: bool = False
    sampled: bool = False

    @property
    def name(self) -> str:
        return self.column.removeprefix("swept.")

    @property
    def label(self) -> str:
        """The axis title: its path, and the paths zipped to it."""
        tied = ", ".join(c.removeprefix("swept.") for c in self.tied)
        return self.name + (f" (zipped with {tied})" if tied else "")


def _key(value: Any) -> Any:
    """A hashable grouping key of a cell: numbers as floats, everything else as text."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int | float):
        return float(value)
    if value is None:
        return NONE_LABEL
    return value if isinstance(value, str) else json.dumps(value)


def _natural(key: Any) -> tuple:
    if isinstance(key, float):
        return (0, key, "")
    try:
        return (0, float(key), key)
    except ValueError:
        return (1, 0.0, key)


def axes_of(rows: Sequence[Mapping[str, Any]], sampled: Iterable[str] = ()) -> list[Axis]:
    """The batch's axes: every ``swept.*`` column in column order, then ``scenario`` when the
    rows hold more than one scenario. A column whose values follow an earlier one's one for one
    (a ``zip`` group) is merged into it (:attr:`Axis.tied`); random parameters are never merged
    (their draws are all distinct, so any two map one to one). ``sampled``: swept paths
    (without ``swept.``) that are random parameters or search axes."""
    columns: dict[str, None] = {}
    for row in rows:
        columns.update((c, None) for c in row if c.startswith("swept."))
    names = list(columns)
    if len({str(r.get(SCENARIO)) for r in rows}) > 1:
        names.append(SCENARIO)
    sampled = set(sampled)
    keys = {c: [_key(r.get(c)) for r in rows] for c in names}
    axes: list[Axis] = []
    merged: dict[str, list[str]] = {}
    for c in names:
        free = c != SCENARIO and c.removeprefix("swept.") not in sampled
        lead = next((a for a in merged if free and a.removeprefix("swept.") not in sampled
                     and a != SCENARIO and _tied(keys[a], keys[c])), None)  # fmt: skip
        if lead is not None:
            merged[lead].append(c)
        else:
            merged[c] = []
    for c, tied in merged.items():
        values = [r.get(c) for r in rows]
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        axes.append(Axis(c, tuple(tied), numeric and bool(values),
                         c.removeprefix("swept.") in sampled))  # fmt: skip
    return axes


def _tied(a: list[Any], b: list[Any]) -> bool:
    """Whether the two columns' values map one to one over the rows."""
    ab: dict[Any, Any] = {}
    ba: dict[Any, Any] = {}
    for x, y in zip(a, b, strict=True):
        if ab.setdefault(x, y) != y or ba.setdefault(y, x) != x:
            return False
    return True


# ---------------------------------------------------------------------------------------------
# A metric against one axis


@dataclass(frozen=True)
class Group:
    """The runs at one value ``x`` of the axis (and one combination ``line`` of the other axes,
    ``""`` when there is one line): the spread of the completed runs' values, those values
    (NaN for a completed run without one), and the failed runs' values (NaN when the run has
    none)."""

    x: float | str
    line: str
    spread: Spread
    values: tuple[float, ...]
    failed: tuple[float, ...]


@dataclass(frozen=True)
class SweepSeries:
    """A metric against an axis: one :class:`Group` per (line, value), lines in ``lines``
    order, values in natural order (``categories`` for a categorical axis). ``pooled``: the
    other axes the groups pool over (they had more than :data:`MAX_LINES` combinations); the
    seeds are always pooled."""

    axis: Axis
    metric: str
    groups: tuple[Group, ...]
    lines: tuple[str, ...]
    categories: tuple[str, ...]
    pooled: tuple[str, ...]

    def line(self, label: str) -> list[Group]:
        return [g for g in self.groups if g.line == label]

    @property
    def failed(self) -> int:
        return sum(len(g.failed) for g in self.groups)


def sweep_series(
    rows: Sequence[Mapping[str, Any]],
    axis: Axis,
    metric: str,
    axes: Sequence[Axis] = (),
    max_lines: int = MAX_LINES,
) -> SweepSeries:
    """``metric`` against ``axis``: the runs grouped by the axis value and, when the other
    ``axes`` (sampled ones aside) have at most ``max_lines`` combinations, by that combination
    (one line each); else pooled over them."""
    others = [a for a in axes if a.column != axis.column and not a.sampled]
    combos = {tuple(_key(r.get(a.column)) for a in others) for r in rows}
    split = bool(others) and len(combos) <= max_lines
    pooled = () if split or not others else tuple(a.name for a in others)

    def line_of(row: Mapping[str, Any]) -> str:
        if not split:
            return ""
        return ", ".join(f"{a.name.rsplit('.', 1)[-1]}={_label(_key(row.get(a.column)))}"
                         for a in others)  # fmt: skip

    buckets: dict[tuple[str, Any], tuple[list[float], list[float]]] = {}
    order: dict[str, tuple] = {}
    for row in rows:
        line = line_of(row)
        order.setdefault(line, tuple(_natural(_key(row.get(a.column))) for a in others))
        x = _key(row.get(axis.column))
        if axis.numeric:
            x = float(x)
        done, failed = buckets.setdefault((line, x), ([], []))
        (failed if is_failed(row) else done).append(metric_value(row, metric))
    lines = tuple(sorted(order, key=lambda k: order[k]))
    groups = []
    for line in lines:
        for x in sorted((k[1] for k in buckets if k[0] == line), key=_natural):
            done, failed = buckets[(line, x)]
            groups.append(Group(x, line, spread(done), tuple(done), tuple(failed)))
    categories = () if axis.numeric else tuple(
        sorted({str(g.x) for g in groups}, key=_natural))  # fmt: skip
    return SweepSeries(axis, metric, tuple(groups), lines, categories, pooled)


def _label(key: Any) -> str:
    return f"{key:g}" if isinstance(key, float) else str(key)


# ---------------------------------------------------------------------------------------------
# Monte Carlo: a histogram per metric


@dataclass(frozen=True)
class Histogram:
    """A metric over a Monte Carlo batch: the completed runs' finite ``values`` (in row order),
    their median and 5th/95th percentiles (NaN without values), and the failed runs' values
    (NaN when a run has none), which are not in the histogram."""

    metric: str
    values: tuple[float, ...]
    p5: float
    median: float
    p95: float
    failed: tuple[float, ...]
    missing: int  # completed runs without a finite value


def histogram_series(rows: Sequence[Mapping[str, Any]], metric: str) -> Histogram:
    """The histogram of ``metric`` over ``rows`` (see :class:`Histogram`)."""
    done = [metric_value(r, metric) for r in rows if not is_failed(r)]
    values = tuple(v for v in done if math.isfinite(v))
    failed = tuple(metric_value(r, metric) for r in rows if is_failed(r))
    if values:
        p5, median, p95 = (float(v) for v in np.percentile(values, [5.0, 50.0, 95.0]))
    else:
        p5 = median = p95 = math.nan
    return Histogram(metric, values, p5, median, p95, failed, len(done) - len(values))


# ---------------------------------------------------------------------------------------------
# A falsification search: margin against evaluation

SEARCH_EVAL = "search.eval"
SEARCH_MARGIN = "search.margin"
SEARCH_VIOLATED = "search.violated"
SEARCH_SAMPLER = "search.sampler"


@dataclass(frozen=True)
class SamplerSeries:
    """One sampler's evaluations in ``search.eval`` order: ``evals`` numbers them 1..n within
    the sampler (so samplers of one budget share an x axis), ``margins`` the objective
    (``search.margin``: finite, -inf for a run that did not complete or whose spec failed
    without a number, as ``testbed falsify`` writes it; NaN when missing), ``best`` the running
    minimum of the finite margins so far (NaN until the first one; a -inf is marked apart, as
    it cannot be drawn), ``violated`` (``search.violated``, or margin < 0 where that is
    missing) and ``failed`` (status not completed)."""

    sampler: str
    evals: tuple[int, ...]
    margins: tuple[float, ...]
    best: tuple[float, ...]
    violated: tuple[bool, ...]
    failed: tuple[bool, ...]
    run_ids: tuple[str, ...]

    @property
    def best_margin(self) -> float:
        """The smallest finite margin (NaN when there is none)."""
        return self.best[-1] if self.best else math.nan

    @property
    def unbounded(self) -> int:
        """Evaluations with margin -inf (they violate, with no number to draw)."""
        return sum(1 for m in self.margins if m == -math.inf)

    @property
    def best_eval(self) -> int | None:
        """The evaluation (1-based) that first reached the smallest margin."""
        finite = [m for m in self.margins if math.isfinite(m)]
        if not finite:
            return None
        return self.evals[self.margins.index(min(finite))]


def _margin(row: Mapping[str, Any]) -> float:
    """``search.margin`` as a float: finite or -inf as written; NaN when absent or not a
    number (+inf, which a margin never is, too)."""
    value = row.get(SEARCH_MARGIN)
    if isinstance(value, bool) or not isinstance(value, int | float):
        return math.nan
    value = float(value)
    return value if math.isfinite(value) or value == -math.inf else math.nan


def is_falsification(rows: Sequence[Mapping[str, Any]]) -> bool:
    """Whether the rows are a falsification search's (they have ``search.margin``)."""
    return any(SEARCH_MARGIN in r for r in rows)


def falsification_series(rows: Sequence[Mapping[str, Any]]) -> list[SamplerSeries]:
    """One :class:`SamplerSeries` per ``search.sampler`` value (in order of first evaluation;
    ``search`` when the column is missing). Rows without ``search.eval`` come last, in row
    order."""
    by: dict[str, list[Mapping[str, Any]]] = {}
    evaluated = [r for r in rows if SEARCH_MARGIN in r or SEARCH_EVAL in r]

    def order(row: Mapping[str, Any]) -> tuple[int, float]:
        e = metric_value(row, SEARCH_EVAL)
        return (0, e) if math.isfinite(e) else (1, 0.0)

    for row in sorted(evaluated, key=order):
        sampler = row.get(SEARCH_SAMPLER)
        by.setdefault(str(sampler) if sampler not in (None, "") else "search", []).append(row)
    out = []
    for sampler, group in by.items():
        margins = np.array([_margin(r) for r in group], dtype=np.float64)
        finite = np.where(np.isfinite(margins), margins, np.nan)
        best = np.fmin.accumulate(finite) if finite.size else finite
        violated = []
        for r, m in zip(group, margins, strict=True):
            v = r.get(SEARCH_VIOLATED)
            violated.append(bool(v) if isinstance(v, bool | int) else bool(m < 0))
        out.append(SamplerSeries(
            sampler, tuple(range(1, len(group) + 1)), tuple(float(m) for m in margins),
            tuple(float(b) for b in best), tuple(violated), tuple(is_failed(r) for r in group),
            tuple(str(r.get("run_id")) for r in group),
        ))  # fmt: skip
    return out
