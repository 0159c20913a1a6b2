"""PNG figures of a batch's results table (``testbed plot BATCH_DIR``).

:func:`make_batch_plots` takes the batch's rows (:func:`testbed.batch.table.read_results`; the
reading and the checks of the directory are :mod:`testbed.batch.figures`) and writes, into the
output folder:

* ``sweep_<axis>.png``, one per axis of the batch (each swept path, zipped paths merged into the
  first of their group, and ``scenario`` when the batch holds several scenarios): one panel per
  metric against the axis value. Grid and zip axes: the median over the completed runs at each
  value (a line on a numeric axis, a marker on a categorical one), a dark band (bar) for the
  interquartile range and a light one for the min-max range, and a dot for each run. When the
  other axes have at most six combinations each is its own line (colour), else the runs are
  pooled over them (the figure says so). Random parameters and search axes: a dot per run, not
  joined. Failed runs (status not ``completed``) are red crosses: at their value when they have
  one, on the bottom edge when they have none; never in a median or a band.
* ``histograms.png`` for a Monte Carlo batch (seeds only, or random parameters and no grid
  axis): a histogram of each metric over the completed runs, with the median (solid line) and
  the 5th and 95th percentiles (dashed); failed runs as red crosses on the bottom edge, counted
  in the panel, not in the histogram.
* ``falsification.png`` for a falsification search (rows with ``search.*`` columns): the margin
  of each evaluation against its number (one colour per sampler), the running best (smallest
  margin so far) as a step line, the zero line (the spec's bound), violations (margin < 0)
  filled and outlined in red, failed evaluations without a margin as red crosses on the bottom.

The metrics (:func:`testbed.telemetry.batch_series.metrics_of`): the formation's RMS figures,
``safety.min_separation_m`` and the spec margins, each when some run has a value of it (and the
search's margin in a falsification directory). The numbers drawn are those of
:mod:`testbed.telemetry.batch_series`, where the statistics are defined.

Rendering as :mod:`testbed.telemetry.plots`: matplotlib's object-oriented API on the Agg canvas,
no timestamp or version metadata, so the same table gives byte-identical PNGs.
"""

from __future__ import annotations

import math
import re
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib as mpl
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from testbed.telemetry.batch_series import (
    SEARCH_MARGIN,
    Axis,
    Group,
    SweepSeries,
    axes_of,
    falsification_series,
    histogram_series,
    metric_label,
    metrics_of,
    sweep_series,
)
from testbed.telemetry.plots import DPI, PNG_METADATA, STYLE

__all__ = [
    "FALSIFICATION", "HISTOGRAMS", "falsification_figure", "histogram_figure", "make_batch_plots",
    "sweep_figure", "sweep_file_name",
]  # fmt: skip

HISTOGRAMS = "histograms.png"
FALSIFICATION = "falsification.png"
FAILED_COLOUR = "tab:red"
STATISTICS = ("median of the completed runs; dark band: interquartile range (25th-75th "
              "percentile); light band: min-max\ndots: each run; red x: failed run (never in "
              "a median or band)")  # fmt: skip
PANEL_HEIGHT_IN = 2.3
CATEGORY_LABEL_CHARS = 28


def sweep_file_name(axis: Axis) -> str:
    """``sweep_<path>.png`` (characters other than letters, digits, ``._-`` as ``_``)."""
    return "sweep_" + re.sub(r"[^A-Za-z0-9._-]", "_", axis.name) + ".png"


def make_batch_plots(
    rows: Sequence[Mapping[str, Any]],
    out_dir: Path,
    *,
    name: str,
    sampled: Sequence[str] = (),
    monte_carlo: bool = False,
    falsification: bool = False,
    specs: Sequence[str] = (),
) -> list[Path]:
    """Write the figures of ``rows`` into ``out_dir`` (created); return the paths written:
    the sweep figures in axis order, then ``histograms.png`` (``monte_carlo``), then
    ``falsification.png`` (``falsification``). ``name`` titles the figures (and ``specs``, the
    searched specs' texts, the falsification figure); ``sampled``: the swept paths that are
    random parameters or search axes. ValueError when ``out_dir`` cannot be created."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"{out}: cannot create the output folder ({exc.strerror})") from None
    metrics = metrics_of(rows)
    if falsification:
        metrics = [SEARCH_MARGIN, *metrics]
    axes = axes_of(rows, sampled)
    figures: list[tuple[str, Figure]] = []
    with mpl.rc_context(STYLE):
        for axis in axes:
            figures.append((sweep_file_name(axis), sweep_figure(rows, axis, axes, metrics, name)))
        if monte_carlo:
            figures.append((HISTOGRAMS, histogram_figure(rows, metrics, name)))
        if falsification:
            figures.append((FALSIFICATION, falsification_figure(rows, name, specs)))
        written = []
        for file_name, fig in figures:
            path = out / file_name
            fig.savefig(path, dpi=DPI, metadata=PNG_METADATA)
            written.append(path)
    return written


def _counts(rows: Sequence[Mapping[str, Any]]) -> str:
    failed = sum(1 for r in rows if r.get("status") != "completed")
    return f"{len(rows)} run(s), {failed} failed"


def _bottom_crosses(ax: Axes, xs: Sequence[float], gid: str = "failed-no-value") -> None:
    """Failed runs at ``xs``: red crosses on the bottom edge of the panel."""
    if xs:
        ax.plot(xs, [0.03] * len(xs), "x", color=FAILED_COLOUR, ms=7, mew=1.5,
                transform=ax.get_xaxis_transform(), clip_on=False, zorder=5,
                gid=gid)  # fmt: skip


# ---------------------------------------------------------------------------------------------
# A metric against an axis


def _short(text: str) -> str:
    return text if len(text) <= CATEGORY_LABEL_CHARS else text[: CATEGORY_LABEL_CHARS - 3] + "..."


def sweep_figure(
    rows: Sequence[Mapping[str, Any]],
    axis: Axis,
    axes: Sequence[Axis],
    metrics: Sequence[str],
    name: str,
) -> Figure:
    """``metrics`` against ``axis``, one panel each (see the module docstring); ``axes``: all
    the batch's axes (the others make the lines or are pooled over). The artists carry gids:
    ``median``, ``iqr`` and ``range`` (bands or bars), ``run`` (dots), ``failed`` and
    ``failed-no-value`` (crosses)."""
    fig = Figure(figsize=(8.0, 1.4 + PANEL_HEIGHT_IN * len(metrics)), layout="constrained")
    panels = fig.subplots(len(metrics), 1, sharex=True, squeeze=False)[:, 0]
    pooled: tuple[str, ...] = ()
    handles: dict[str, Any] = {}
    for ax, metric in zip(panels, metrics, strict=True):
        series = sweep_series(rows, axis, metric, axes)
        pooled = series.pooled
        for li, line in enumerate(series.lines):
            colour = f"C{li % 10}"
            groups = series.line(line)
            _draw_line(ax, axis, groups, [_pos(series, g) for g in groups], colour)
            if line:
                handles.setdefault(line, Line2D([], [], color=colour, marker="o", label=line))
        fails = [(_pos(series, g), v) for g in series.groups for v in g.failed]
        finite = [(x, v) for x, v in fails if math.isfinite(v)]
        if finite:
            ax.plot(*zip(*finite, strict=True), "x", color=FAILED_COLOUR, ms=7, mew=1.5, zorder=5,
                    gid="failed")  # fmt: skip
        _bottom_crosses(ax, [x for x, v in fails if not math.isfinite(v)])
        if fails:
            label = "failed run (at the bottom: no value)"
            handles.setdefault("failed", Line2D([], [], color=FAILED_COLOUR, marker="x", ls="",
                                                label=label))  # fmt: skip
        ax.set_ylabel(_wrap(metric_label(rows, metric)), fontsize=8)
        if not axis.numeric:
            ax.set_xticks(range(len(series.categories)),
                          [_short(c) for c in series.categories])  # fmt: skip
            ax.set_xlim(-0.6, len(series.categories) - 0.4)
    panels[-1].set_xlabel(axis.label)
    if not axis.numeric and max((len(c) for c in _cats(rows, axis)), default=0) > 8:
        for label in panels[-1].get_xticklabels():
            label.set_rotation(20)
            label.set_ha("right")
    how = ("dots: each run (a random or searched value: not grouped); red x: failed run"
           if axis.sampled else STATISTICS)  # fmt: skip
    note = ("" if axis.sampled else f"; pooled over {', '.join(pooled)} and seeds" if pooled
            else "; over seeds")  # fmt: skip
    fig.suptitle(f"{name}: against {axis.name} ({_counts(rows)})\n{how}{note}", fontsize=9)
    if handles:
        fig.legend(handles=list(handles.values()), loc="outside lower center", fontsize=7,
                   ncols=min(3, len(handles)))  # fmt: skip
    return fig


def _wrap(label: str, width: int = 40) -> str:
    """A y label on lines of at most ``width`` characters (a spec's text can be long)."""
    return "\n".join(textwrap.wrap(label, width)) or label


def _cats(rows: Sequence[Mapping[str, Any]], axis: Axis) -> list[str]:
    return [str(r.get(axis.column)) for r in rows]


def _pos(series: SweepSeries, g: Group) -> float:
    """Where a group is drawn: its value on a numeric axis; on a categorical one, the index of
    its category, the lines side by side within +-0.25."""
    if series.axis.numeric:
        return float(g.x)
    n = len(series.lines)
    li = series.lines.index(g.line)
    shift = 0.0 if n == 1 else (li - (n - 1) / 2) * 0.5 / n
    return series.categories.index(str(g.x)) + shift


def _draw_line(ax: Axes, axis: Axis, groups: list[Group], xs: list[float], colour: str) -> None:
    """One line's medians, bands and runs."""
    for g, x in zip(groups, xs, strict=True):
        values = [v for v in g.values if math.isfinite(v)]
        if values:
            ax.plot([x] * len(values), values, ".", color=colour, ms=4, alpha=0.6, zorder=3,
                    gid="run")  # fmt: skip
    if axis.sampled:
        return
    s = [g.spread for g in groups]
    med = [p.median for p in s]
    if axis.numeric:
        ax.fill_between(xs, [p.min for p in s], [p.max for p in s], color=colour, alpha=0.12,
                        lw=0, gid="range")  # fmt: skip
        ax.fill_between(xs, [p.q25 for p in s], [p.q75 for p in s], color=colour, alpha=0.3,
                        lw=0, gid="iqr")  # fmt: skip
        ax.plot(xs, med, "-o", color=colour, ms=4, zorder=4, gid="median")
    else:
        for p, x in zip(s, xs, strict=True):
            if p.n:
                ax.plot([x, x], [p.min, p.max], "-", color=colour, lw=1.0, alpha=0.5,
                        gid="range")  # fmt: skip
                ax.plot([x, x], [p.q25, p.q75], "-", color=colour, lw=5.0, alpha=0.5, gid="iqr")
        ax.plot(xs, med, "o", color=colour, ms=6, mec="black", mew=0.6, zorder=4, gid="median")


# ---------------------------------------------------------------------------------------------
# Monte Carlo histograms


def histogram_figure(
    rows: Sequence[Mapping[str, Any]], metrics: Sequence[str], name: str
) -> Figure:
    """One histogram panel per metric (see the module docstring); the marker lines' gids are
    ``median``, ``p5`` and ``p95``, the crosses of failed runs with a value ``failed``."""
    fig = Figure(figsize=(8.0, 1.2 + PANEL_HEIGHT_IN * len(metrics)), layout="constrained")
    panels = fig.subplots(len(metrics), 1, squeeze=False)[:, 0]
    for ax, metric in zip(panels, metrics, strict=True):
        h = histogram_series(rows, metric)
        if h.values:
            ax.hist(h.values, bins="auto", color="C0", alpha=0.7, edgecolor="white")
            ax.axvline(h.median, color="black", lw=1.5, label=f"median {h.median:.3g}",
                       gid="median")  # fmt: skip
            ax.axvline(h.p5, color="black", ls="--", lw=1.0, label=f"5th pct {h.p5:.3g}",
                       gid="p5")  # fmt: skip
            ax.axvline(h.p95, color="black", ls=":", lw=1.2, label=f"95th pct {h.p95:.3g}",
                       gid="p95")  # fmt: skip
        else:
            ax.text(0.5, 0.5, "no completed run has a value", ha="center", va="center",
                    transform=ax.transAxes)  # fmt: skip
        crosses = [v for v in h.failed if math.isfinite(v)]
        if crosses:
            _bottom_crosses(ax, crosses, gid="failed")
        failed = f", {len(h.failed)} failed (red x, not counted)" if h.failed else ""
        missing = f", {h.missing} completed without a value" if h.missing else ""
        ax.set_title(f"{len(h.values)} completed run(s){failed}{missing}", fontsize=8)
        ax.set_xlabel(metric_label(rows, metric), fontsize=8)
        ax.set_ylabel("runs")
        if h.values:
            ax.legend(loc="best", fontsize=7)
    fig.suptitle(f"{name}: Monte Carlo histograms ({_counts(rows)})", fontsize=10)
    return fig


# ---------------------------------------------------------------------------------------------
# Falsification: margin against evaluation


def falsification_figure(
    rows: Sequence[Mapping[str, Any]], name: str, specs: Sequence[str] = ()
) -> Figure:
    """Margin against evaluation, per sampler (see the module docstring); ``specs``: the
    searched specs' texts, for the title. Artists' gids:
    ``evaluation`` (margin >= 0), ``violation``, ``best`` (running minimum), ``failed-no-value``
    (evaluations without a margin), in sampler order."""
    series = falsification_series(rows)
    fig = Figure(figsize=(8.0, 5.0 + 0.15 * len(series)), layout="constrained")
    ax = fig.subplots()
    ax.axhline(0.0, color="black", ls="--", lw=1.0, label="spec bound (margin 0)")
    violated_any = False
    lines = []
    for k, s in enumerate(series):
        colour = f"C{k % 10}"
        ok = [(e, m) for e, m, v in zip(s.evals, s.margins, s.violated, strict=True)
              if not v and math.isfinite(m)]  # fmt: skip
        bad = [(e, m) for e, m, v in zip(s.evals, s.margins, s.violated, strict=True)
               if v and math.isfinite(m)]  # fmt: skip
        if ok:
            ax.plot(*zip(*ok, strict=True), "o", mfc="none", mec=colour, ms=5, zorder=3,
                    gid="evaluation")  # fmt: skip
        if bad:
            violated_any = True
            ax.plot(*zip(*bad, strict=True), "o", color=colour, mec=FAILED_COLOUR, mew=1.5,
                    ms=7, zorder=4, gid="violation")  # fmt: skip
        ax.step(s.evals, s.best, where="post", color=colour, lw=1.8, zorder=2, gid="best")
        n_bad = sum(s.violated)
        at = f" at eval {s.best_eval}" if s.best_eval is not None else ""
        lines.append(Line2D([], [], color=colour, marker="o", mfc="none", lw=1.8,
                            label=f"{s.sampler}: best {s.best_margin:.3g}{at}, {n_bad} "
                            f"violation(s) in {len(s.evals)}"
                            + (f" ({s.unbounded} at -inf)" if s.unbounded else "")))  # fmt: skip
        _bottom_crosses(ax, [e for e, m in zip(s.evals, s.margins, strict=True)
                             if not math.isfinite(m)])  # fmt: skip
        if any(not math.isfinite(m) for m in s.margins):
            label = (f"{s.sampler}: margin -inf or none (did not complete, or a spec failed "
                     "without a number)")  # fmt: skip
            lines.append(Line2D([], [], color=FAILED_COLOUR, marker="x", ls="", label=label))
    extra = [Line2D([], [], color="black", ls="--", label="spec bound (margin 0)")]
    if violated_any:
        extra.append(Line2D([], [], color="grey", marker="o", mec=FAILED_COLOUR, mew=1.5,
                            ls="", label="violation (margin < 0)"))  # fmt: skip
    extra.append(Patch(color=FAILED_COLOUR, alpha=0.1, label="violated region"))
    fig.legend(handles=lines + extra, loc="outside lower center", ncols=2, fontsize=7)
    finite = [m for s in series for m in s.margins if math.isfinite(m)]
    lo, hi = (min(min(finite), 0.0), max(max(finite), 0.0)) if finite else (-1.0, 1.0)
    pad = 0.05 * (hi - lo) or 1.0
    ax.set_ylim(lo - pad, hi + pad)
    ax.axhspan(lo - pad, 0.0, color=FAILED_COLOUR, alpha=0.05, lw=0)
    ax.set_xlabel("evaluation (per sampler, in search.eval order)")
    ax.set_ylabel("margin (search.margin; < 0: spec violated)")
    ax.set_title("each evaluation a point; line: smallest margin so far", fontsize=8)
    if any(any(s.violated) for s in series):
        verdict = "falsified"
    else:
        best = min(finite) if finite else math.nan
        verdict = f"not falsified within the budget (smallest margin {best:.3g})"
    searched = f"\n{'; '.join(specs)}" if specs else ""
    fig.suptitle(f"{name}: falsification search, {verdict}{searched}", fontsize=10)
    return fig
