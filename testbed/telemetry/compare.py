"""``testbed compare RUN_A RUN_B``: what changed from one run directory to another.

:func:`compare_runs` reads both ``summary.json`` files and lists every summary field that
differs: numbers with A, B, B - A and the relative change (B - A) / |A|; text and flags (status,
plant, ...) as A -> B; warnings only in A or only in B. Per-agent fields are compared for the
agents both runs have (keyed by id; the others are named and left out), the safety section's
pairs likewise (keyed by the pair's id). The wall-clock fields (``wall_time_s``,
``real_time_factor``) and the testbed's version are not compared: they differ between two runs
of the same scenario, which are otherwise bit for bit the same.

It then writes into the output folder (default ``compare-<A>-vs-<B>`` in the current directory,
``-2``, ``-3``, ... when taken; never a run directory unless ``--out`` names one):

* ``differences.json``: the differences as data;
* ``error_norms.png``: ||zeta_i|| against time per agent, A solid and B dashed;
* ``separation.png``: the distance between each pair of aircraft (or, with many pairs, the
  closest pair at each sample), A solid and B dashed, with each run's separation threshold and
  minimum marked, and each follower's distance to the leader.

The figures need both runs' ``timeseries.parquet`` and ``scenario.yaml``; a run without them
(a batch run that kept no series) gets the text comparison and a note instead of figures.
Rendering follows :mod:`testbed.telemetry.plots` (object-oriented matplotlib, no metadata: the
same inputs give byte-identical PNGs).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from testbed.run_dir import load_run_summary
from testbed.telemetry import plots
from testbed.telemetry.plots import DPI, PNG_METADATA, STYLE, RunData

__all__ = ["Comparison", "compare_runs", "compare_summaries", "flatten_summary", "format_text"]

SUMMARY_SCHEMA = "testbed.summary/1"
"""testbed.runner.SUMMARY_SCHEMA (telemetry does not import the runner; a test checks the two
agree)."""
NOT_COMPARED = ("wall_time_s", "real_time_factor", "testbed_version")
"""Top-level fields left out: testbed.runner.WALL_CLOCK_FIELDS and the testbed's version."""
FIGURES = ("error_norms.png", "separation.png")
DIFFERENCES_FILE = "differences.json"
MAX_PAIRS_OVERLAID = 6
"""More pairs than this in either run: the separation figure shows the closest pair at each
sample instead of every pair."""

Scalar = bool | int | float | str | None


# --------------------------------------------------------------------------------------------
# Reading and flattening


def read_summary(run_dir: Path) -> dict[str, Any]:
    """A run directory's summary; ValueError (one line naming the path) when ``run_dir`` is not
    a directory, has no ``summary.json``, or its summary is not a ``testbed.summary/1`` one."""
    summary = load_run_summary(Path(run_dir))
    if summary.get("schema") != SUMMARY_SCHEMA:
        raise ValueError(
            f"{Path(run_dir) / 'summary.json'}: schema: expected {SUMMARY_SCHEMA!r}, found "
            f"{summary.get('schema')!r} (not a testbed run summary)"
        )
    if not isinstance(summary.get("agents"), list):
        raise ValueError(f"{Path(run_dir) / 'summary.json'}: agents: missing or not a list")
    return summary


def flatten_summary(summary: dict[str, Any]) -> dict[str, Scalar]:
    """The summary's values as ``a.b.c`` keys: sections by name, list entries that carry an
    ``id`` (agents, safety pairs) by that id, other list entries by ``[k]`` (faults, speed
    limits, the closest pair's ids). ``warnings`` and :data:`NOT_COMPARED` are left out."""
    out: dict[str, Scalar] = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                walk(f"{prefix}.{k}" if prefix else str(k), v)
        elif isinstance(value, list):
            for k, item in enumerate(value):
                if isinstance(item, dict) and isinstance(item.get("id"), str):
                    walk(f"{prefix}.{item['id']}", {a: b for a, b in item.items() if a != "id"})
                else:
                    walk(f"{prefix}[{k}]", item)
        else:
            out[prefix] = value if isinstance(value, Scalar) else str(value)

    walk("", {k: v for k, v in summary.items() if k not in ("warnings", *NOT_COMPARED)})
    return out


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


@dataclass
class Comparison:
    """What differs from run A to run B (see :func:`compare_summaries`)."""

    names: tuple[str, str]
    agents_only: tuple[list[str], list[str]]
    numeric: list[tuple[str, float | None, float | None]] = field(default_factory=list)
    other: list[tuple[str, Scalar, Scalar]] = field(default_factory=list)
    fields_only: tuple[list[str], list[str]] = ([], [])
    warnings_only: tuple[list[str], list[str]] = ([], [])

    @property
    def same(self) -> bool:
        """No field, warning or agent differs."""
        return not (
            self.numeric
            or self.other
            or any(self.fields_only)
            or any(self.warnings_only)
            or any(self.agents_only)
        )

    def as_data(self) -> dict[str, Any]:
        """The comparison as JSON-ready data (``differences.json``)."""
        return {
            "a": self.names[0],
            "b": self.names[1],
            "same": self.same,
            "agents_only_in_a": self.agents_only[0],
            "agents_only_in_b": self.agents_only[1],
            "numeric": [
                {"field": k, "a": a, "b": b, "b_minus_a": _delta(a, b), "relative": _rel(a, b)}
                for k, a, b in self.numeric
            ],
            "other": [{"field": k, "a": a, "b": b} for k, a, b in self.other],
            "fields_only_in_a": self.fields_only[0],
            "fields_only_in_b": self.fields_only[1],
            "warnings_only_in_a": self.warnings_only[0],
            "warnings_only_in_b": self.warnings_only[1],
        }


def _ids(summary: dict[str, Any]) -> list[str]:
    return [str(a.get("id")) for a in summary.get("agents") or [] if isinstance(a, dict)]


def _common_only(summary: dict[str, Any], leave_out: set[str]) -> dict[str, Any]:
    """``summary`` without the agent rows of ``leave_out`` and the safety pairs with one of
    them in."""
    if not leave_out:
        return summary
    out = dict(summary)
    out["agents"] = [
        r
        for r in summary.get("agents") or []
        if not (isinstance(r, dict) and str(r.get("id")) in leave_out)
    ]
    safety = summary.get("safety")
    if isinstance(safety, dict) and isinstance(safety.get("pairs"), list):
        out["safety"] = {
            **safety,
            "pairs": [
                p
                for p in safety["pairs"]
                if not (isinstance(p, dict) and set(map(str, p.get("pair") or [])) & leave_out)
            ],
        }
    return out


def _equal(a: Scalar, b: Scalar) -> bool:
    if _is_number(a) and _is_number(b):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b and type(a) is type(b)


def compare_summaries(a: dict[str, Any], b: dict[str, Any], names: tuple[str, str]) -> Comparison:
    """Every difference between summaries ``a`` and ``b``: numbers (a number on one side and
    null on the other is a numeric difference too), other values, fields only one has, and
    warnings only one has. Fields of agents only one run has are left out (and the agents
    named): the comparison is over what both runs have. Numbers are compared exactly: two runs
    of the same scenario and seed are bit for bit equal."""
    ids_a, ids_b = _ids(a), _ids(b)
    only_a = [i for i in ids_a if i not in ids_b]
    only_b = [i for i in ids_b if i not in ids_a]
    flat_a = flatten_summary(_common_only(a, set(only_a)))
    flat_b = flatten_summary(_common_only(b, set(only_b)))
    out = Comparison(names, (only_a, only_b))
    for key, va in flat_a.items():
        if key not in flat_b:
            continue
        vb = flat_b[key]
        if _equal(va, vb):
            continue
        numeric_a = _is_number(va) or va is None
        numeric_b = _is_number(vb) or vb is None
        if numeric_a and numeric_b and (_is_number(va) or _is_number(vb)):
            out.numeric.append((key, va, vb))  # type: ignore[arg-type]
        else:
            out.other.append((key, va, vb))
    out.fields_only = (
        [k for k in flat_a if k not in flat_b],
        [k for k in flat_b if k not in flat_a],
    )
    warn_a = [str(w) for w in a.get("warnings") or []]
    warn_b = [str(w) for w in b.get("warnings") or []]
    out.warnings_only = (
        [w for w in warn_a if w not in warn_b],
        [w for w in warn_b if w not in warn_a],
    )
    return out


def _delta(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else b - a


def _rel(a: float | None, b: float | None) -> float | None:
    """(b - a) / |a|, None when either is null or a is 0."""
    if a is None or b is None or a == 0 or not math.isfinite(a):
        return None
    return (b - a) / abs(a)


def _num_text(x: float | None) -> str:
    if x is None:
        return "null"
    if isinstance(x, int):
        return str(x)
    return f"{x:.6g}"


def format_text(
    c: Comparison, a: dict[str, Any], b: dict[str, Any], paths: tuple[Path, Path]
) -> str:
    """The comparison as the lines ``testbed compare`` prints."""
    lines = []
    for tag, s, path in (("A", a, paths[0]), ("B", b, paths[1])):
        lines.append(
            f"{tag}: {path} ({s.get('scenario')}, seed {s.get('seed')}, "
            f"{s.get('status')}, {_num_text(s.get('sim_time_s'))} s simulated)"
        )
    for tag, only in (("A", c.agents_only[0]), ("B", c.agents_only[1])):
        if only:
            lines.append(f"agents only in {tag}: {', '.join(only)} (left out of the comparison)")
    if c.same:
        lines.append(
            "no differences (wall-clock fields wall_time_s, real_time_factor and "
            "testbed_version not compared)"
        )
        return "\n".join(lines)
    if c.numeric:
        width = max(len("field"), *(len(k) for k, _, _ in c.numeric))
        lines.append(f"{len(c.numeric)} numeric field{'s' if len(c.numeric) != 1 else ''} differ:")
        lines.append(f"  {'field':<{width}} {'A':>14} {'B':>14} {'B-A':>14} {'change':>9}")
        for key, va, vb in c.numeric:
            rel = _rel(va, vb)
            change = "-" if rel is None else f"{100 * rel:+.1f}%"
            delta = _delta(va, vb)
            lines.append(
                f"  {key:<{width}} {_num_text(va):>14} {_num_text(vb):>14} "
                f"{'-' if delta is None else _num_text(delta):>14} {change:>9}"
            )
    if c.other:
        lines.append("other fields that differ:")
        lines.extend(f"  {key}: {va!r} -> {vb!r}" for key, va, vb in c.other)
    for tag, keys in (("A", c.fields_only[0]), ("B", c.fields_only[1])):
        if keys:
            lines.append(f"fields only in {tag}: {', '.join(keys)}")
    for tag, warns in (("A", c.warnings_only[0]), ("B", c.warnings_only[1])):
        for w in warns:
            lines.append(f"warning only in {tag}: {w}")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# The output folder


def default_out(name_a: str, name_b: str, parent: Path | None = None) -> Path:
    """``compare-<A>-vs-<B>`` in ``parent`` (default the current directory), or with ``-2``,
    ``-3``, ... the first name nothing has (not even a dangling link)."""
    parent = Path.cwd() if parent is None else Path(parent)
    stem = f"compare-{name_a}-vs-{name_b}"
    candidate, k = parent / stem, 1
    while os.path.lexists(candidate):
        k += 1
        candidate = parent / f"{stem}-{k}"
    return candidate


def _run_name(path: Path) -> str:
    name = Path(os.path.abspath(path)).name
    return name or "run"


def _make_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: --out: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"{out}: --out: cannot create the folder ({exc.strerror})") from None


# --------------------------------------------------------------------------------------------
# Figures


def _colours(ids_a: list[str], ids_b: list[str]) -> dict[str, str]:
    union = list(dict.fromkeys([*ids_a, *ids_b]))
    return {a: f"C{k % 10}" for k, a in enumerate(union)}


def _style_legend(names: tuple[str, str]) -> list[Line2D]:
    return [
        Line2D([], [], color="black", ls="-", label=f"A: {names[0]}"),
        Line2D([], [], color="black", ls="--", label=f"B: {names[1]}"),
    ]


def _error_norms(runs: tuple[RunData, RunData], names: tuple[str, str]) -> Figure:
    fig = Figure(figsize=(10.0, 5.5))
    ax = fig.add_subplot()
    colours = _colours(runs[0].ids, runs[1].ids)
    handles = []
    for style, run in zip(("-", "--"), runs, strict=True):
        err = run.cols["zeta_norm_m"]
        for i, agent_id in enumerate(run.ids):
            (line,) = ax.plot(run.t, err[:, i], color=colours[agent_id], ls=style, label=agent_id)
            if style == "-" or agent_id not in runs[0].ids:
                handles.append(line)
    values = np.concatenate([r.cols["zeta_norm_m"].ravel() for r in runs])
    plots._log_if_wide(ax, values)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(r"$\|\zeta_i\|$ (m)")
    ax.legend(handles=handles + _style_legend(names), loc="upper right", ncol=2)
    ax.set_title(f"position error norms: A {names[0]} (solid) vs B {names[1]} (dashed)")
    fig.tight_layout()
    return fig


def _separation(runs: tuple[RunData, RunData], names: tuple[str, str]) -> Figure:
    fig = Figure(figsize=(10.0, 8.0))
    top, bottom = fig.subplots(2, 1, sharex=True)
    series = [plots.separation_series(r) for r in runs]
    many = any(s.pairs.shape[1] > MAX_PAIRS_OVERLAID for s in series)
    labels = list(dict.fromkeys(lab for s in series for lab in s.labels))
    pair_colour = {lab: f"C{k % 10}" for k, lab in enumerate(labels)}
    handles: list[Any] = []
    marks = ("*", "X")
    for r, (style, run, s) in enumerate(zip(("-", "--"), runs, series, strict=True)):
        if s.pairs.shape[1] == 0:
            continue
        finite = np.where(np.isfinite(s.pairs), s.pairs, np.inf)
        closest = finite.min(axis=1)
        closest = np.where(np.isfinite(closest), closest, np.nan)
        if many:
            (line,) = top.plot(
                run.t, closest, color="C0", ls=style, label="closest pair" if r == 0 else None
            )
            if r == 0:
                handles.append(line)
        else:
            for k, lab in enumerate(s.labels):
                (line,) = top.plot(
                    run.t, s.pairs[:, k], color=pair_colour[lab], ls=style, label=lab
                )
                if r == 0 or lab not in series[0].labels:
                    handles.append(line)
        if np.isfinite(closest).any():
            k = int(np.nanargmin(closest))
            (mark,) = top.plot(
                [run.t[k]],
                [closest[k]],
                marks[r],
                color="gold",
                ms=11,
                mec="black",
                mew=0.8,
                zorder=6,
                ls="none",
                label=f"{'AB'[r]} min {closest[k]:.2f} m at {run.t[k]:.1f} s",
            )
            handles.append(mark)
    thresholds = {r.separation_threshold_m for r in runs if r.separation_threshold_m is not None}
    for thr in sorted(thresholds):
        handles.append(top.axhline(thr, color="red", ls=":", lw=1.2, label=f"threshold {thr:g} m"))
    if handles:
        every = np.concatenate([s.pairs.ravel() for s in series] + [np.array(sorted(thresholds))])
        plots._log_if_wide(top, every)
        top.legend(handles=handles + _style_legend(names), loc="upper right", ncol=2, fontsize=8)
    else:
        top.text(
            0.5,
            0.5,
            "fewer than two aircraft in both runs: no separation",
            ha="center",
            va="center",
            transform=top.transAxes,
        )
    top.set_ylabel("closest pair (m)" if many else "distance between aircraft (m)")
    colours = _colours(runs[0].ids, runs[1].ids)
    lead_handles = []
    for style, run, s in zip(("-", "--"), runs, series, strict=True):
        for i, agent_id in enumerate(run.ids):
            (line,) = bottom.plot(
                run.t, s.leader[:, i], color=colours[agent_id], ls=style, label=agent_id
            )
            if style == "-" or agent_id not in runs[0].ids:
                lead_handles.append(line)
    plots._log_if_wide(bottom, np.concatenate([s.leader.ravel() for s in series]))
    bottom.set_ylabel("distance to the leader (m)")
    bottom.set_xlabel("time (s)")
    bottom.legend(
        handles=lead_handles + _style_legend(names), loc="upper right", ncol=2, fontsize=8
    )
    fig.suptitle(f"separation: A {names[0]} (solid) vs B {names[1]} (dashed)")
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------------------------
# The command


def _finite(value: Any) -> Any:
    """``value`` with non-finite floats as None (JSON has no NaN or infinity)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


@dataclass
class CompareOutput:
    """What :func:`compare_runs` found and wrote."""

    comparison: Comparison
    text: str
    out_dir: Path
    written: list[Path]
    notes: list[str]


def compare_runs(run_a: Path, run_b: Path, out_dir: Path | None = None) -> CompareOutput:
    """Compare two run directories and write the differences and overlaid figures.

    Raises ValueError (one line naming the path and the problem) for a path that is not a run
    directory, a missing or damaged ``summary.json``, or an output folder that cannot be made;
    nothing is written then. A run without series gives a note (``notes``) and no figures.
    """
    run_a, run_b = Path(run_a), Path(run_b)
    a, b = read_summary(run_a), read_summary(run_b)
    names = (_run_name(run_a), _run_name(run_b))
    comparison = compare_summaries(a, b, names)
    text = format_text(comparison, a, b, (run_a, run_b))
    notes: list[str] = []
    data: list[RunData] = []
    for path in (run_a, run_b):
        try:
            data.append(plots.load_run(path))
        except ValueError as exc:
            notes.append(f"no figures: {exc}")
            break
    out = default_out(*names) if out_dir is None else Path(out_dir)
    _make_out(out)
    written = []
    path = out / DIFFERENCES_FILE
    path.write_text(
        json.dumps(_finite(comparison.as_data()), indent=2, allow_nan=False) + "\n",
        encoding="utf-8",
    )
    written.append(path)
    if len(data) == 2:
        pair = (data[0], data[1])
        for name, maker in (("error_norms.png", _error_norms), ("separation.png", _separation)):
            with mpl.rc_context(STYLE):
                fig = maker(pair, names)
                fig.savefig(out / name, dpi=DPI, metadata=PNG_METADATA)
            written.append(out / name)
    return CompareOutput(comparison, text, out, written, notes)
