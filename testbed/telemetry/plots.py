"""Paper-style PNG figures of a run directory (Heintz & Hoagg, Sec. VII, Figs. 1-3, and more).

:func:`make_plots` reads ``summary.json`` and ``timeseries.parquet`` of a run directory and writes

* ``trajectories_3d.png``: ground tracks (east, north) with time as the vertical axis (Fig. 1);
* ``first_lap_overhead.png``: overhead view of the leader's first lap, north up (Fig. 2);
* ``relative_position.png``: each follower's position relative to the leader in the leader
  frame, R_g^T (q_i - q_g) = d_i + zeta_g,i, per axis, with the desired offset d_i and the RMS of
  ||zeta_i|| (Fig. 3);
* ``speeds.png``: speed s_i and desired speed s_d,i per agent;
* ``error_norms.png``: ||zeta_i|| against time with the steady-state RMS;
* ``separation.png``: the distance between each pair of aircraft (the followers, and the leader
  when it is an aircraft) against time with ``metrics.separation_threshold_m`` and the minimum
  marked, and each follower's distance to the leader (:func:`separation_series`);
* ``attitude.png`` and ``environment.png`` when the run recorded those columns.

Everything the figures annotate comes from the run directory: the summary, the series, and the
scenario the run recorded (``scenario.yaml``, :func:`testbed.run_dir.load_run`), which gives the
offsets d_i, the convergence threshold and the start of the steady-state window. A run directory
without ``scenario.yaml`` (written before runs recorded their scenario) is a ValueError that says
so; nothing is looked up by name and nothing is guessed.

Rendering uses matplotlib's object-oriented API (``Figure``, the Agg canvas; pyplot is never
imported, so no GUI backend is touched) and writes no timestamp or version metadata, so the same
run directory gives byte-identical PNGs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib as mpl
import mpl_toolkits.mplot3d  # noqa: F401  (registers the "3d" projection)
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from matplotlib import ticker
from matplotlib.figure import Figure
from numpy.typing import NDArray

from testbed import metrics
from testbed.run_dir import load_run as read_run_dir
from testbed.units import DEG

Array = NDArray[np.float64]

__all__ = ["FIGURES", "RunData", "load_run", "make_plots"]

#: Every figure :func:`make_plots` can write; the last two only when their columns exist.
FIGURES = (
    "trajectories_3d.png",
    "first_lap_overhead.png",
    "relative_position.png",
    "speeds.png",
    "error_norms.png",
    "separation.png",
    "attitude.png",
    "environment.png",
)

DPI = 150
LEADER_COLOUR = "black"
STYLE = {
    "font.size": 10,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 9,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "figure.titlesize": 12,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.2,
    "savefig.facecolor": "white",
}
PNG_METADATA = {"Software": None}  # no version string (and Agg writes no timestamp)
LOG_RANGE = 30.0  # error norms on a log scale when max/min exceeds this
FIRST_LAP_FRACTION = 0.25  # of the run, when the leader's lap cannot be found
# What the paper's flight measured (Sec. VII, Fig. 3), quoted in that scenario's Fig. 3 title.
PAPER_RMS = {"paper_2019_rectangle": "8.80 m and 8.87 m"}

REQUIRED = ("time_s", "agent", "zeta_norm_m", "s_mps", "s_d_mps")


@dataclass
class RunData:
    """A run directory's series as (K,) times and (K, n) or (K, n, m) arrays per agent.

    ``cols`` maps the per-agent scalar column names to (K, n) arrays; ``vec`` maps the vector stems
    (``q``, ``q_des``, ``zeta``, ``zeta_g``) to (K, n, m); ``q_g`` is the leader's (K, m).
    Non-finite values are NaN.
    """

    run_dir: Path
    summary: dict[str, Any]
    t: Array
    ids: list[str]
    m: int
    cols: dict[str, Array]
    vec: dict[str, Array]
    q_g: Array
    threshold_m: float | None = None
    steady_after_s: float | None = None
    offsets: Array | None = None  # (n, m) d_i from the run's scenario
    leader_aircraft: bool = False  # the leader flies (jsbsim plant, leader.kind aircraft)
    separation_threshold_m: float | None = None
    colours: list[str] = field(default_factory=list)

    @property
    def n(self) -> int:
        return len(self.ids)

    @property
    def scenario(self) -> str:
        return str(self.summary.get("scenario") or self.run_dir.name)

    def agent_row(self, i: int) -> dict[str, Any]:
        for row in self.summary.get("agents") or []:
            if isinstance(row, dict) and row.get("id") == self.ids[i]:
                return row
        return {}

    def has(self, *names: str) -> bool:
        return all(name in self.cols and np.isfinite(self.cols[name]).any() for name in names)


def make_plots(
    run_dir: Path, out_dir: Path | None = None, only: tuple[str, ...] | None = None
) -> list[Path]:
    """Write the run's figures as PNG files into ``out_dir`` (default ``run_dir / "plots"``).

    Returns the paths written, in the order of :data:`FIGURES`; ``only`` (names of
    :data:`FIGURES`) writes those alone. Raises ValueError naming the path and what is missing
    when ``run_dir`` is not a readable run directory with series.
    """
    run = load_run(Path(run_dir))
    out = Path(out_dir) if out_dir is not None else run.run_dir / "plots"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"{out}: cannot create the output folder ({exc.strerror})") from None
    makers = [
        ("trajectories_3d.png", _trajectories_3d),
        ("first_lap_overhead.png", _first_lap_overhead),
        ("relative_position.png", _relative_position),
        ("speeds.png", _speeds),
        ("error_norms.png", _error_norms),
        ("separation.png", _separation),
        ("attitude.png", _attitude),
        ("environment.png", _environment),
    ]
    written = []
    for name, maker in makers:
        if only is not None and name not in only:
            continue
        with mpl.rc_context(STYLE):
            fig = maker(run)
            if fig is None:
                continue
            path = out / name
            fig.savefig(path, dpi=DPI, metadata=PNG_METADATA)
        written.append(path)
    return written


# --------------------------------------------------------------------------------------------
# Reading the run directory


def load_run(run_dir: Path) -> RunData:
    """Read and check a run directory; ValueError naming the path and what is missing."""
    run_dir = Path(run_dir)
    summary, scenario = read_run_dir(run_dir)
    series_path = run_dir / "timeseries.parquet"
    if not series_path.is_file():
        raise ValueError(
            f"{run_dir}: timeseries.parquet is missing (the run kept no series), nothing to plot"
        )
    try:
        table = pq.read_table(series_path)
    except (OSError, pa.ArrowException) as exc:
        raise ValueError(f"{series_path}: not a readable Parquet file ({exc})") from None
    names = set(table.column_names)
    m = 0
    while {f"q_{m + 1}_m", f"q_g_{m + 1}_m", f"zeta_g_{m + 1}_m"} <= names:
        m += 1
    missing = [c for c in REQUIRED if c not in names]
    if m == 0:
        missing.append("q_1_m, q_g_1_m, zeta_g_1_m")
    if missing:
        raise ValueError(f"{series_path}: missing columns {', '.join(missing)}")
    if table.num_rows == 0:
        raise ValueError(f"{series_path}: no rows")

    agent = np.asarray(table.column("agent").to_pylist(), dtype=object)
    ids: list[str] = list(dict.fromkeys(str(a) for a in agent))
    masks = [agent == a for a in ids]
    k = min(int(mask.sum()) for mask in masks)
    rows = [np.flatnonzero(mask)[:k] for mask in masks]

    def per_agent(name: str) -> Array:
        x = table.column(name).to_numpy(zero_copy_only=False).astype(np.float64)
        x = np.where(np.isfinite(x), x, np.nan)
        return np.stack([x[r] for r in rows], axis=1)  # (K, n)

    t = per_agent("time_s")[:, 0]
    if not np.isfinite(t).all():
        raise ValueError(f"{series_path}: time_s has non-finite values")
    skip = {"time_s", "agent"}
    stems = ("q_des", "zeta_g", "zeta", "q_g", "q")
    vector_cols = {f"{s}_{a + 1}_m" for s in stems for a in range(m)}
    cols = {}
    for name in table.column_names:
        if name in skip or name in vector_cols:
            continue
        if pa.types.is_floating(table.schema.field(name).type) or pa.types.is_integer(
            table.schema.field(name).type
        ):
            cols[name] = per_agent(name)
    vec = {}
    for stem in ("q", "q_des", "zeta", "zeta_g"):
        if all(f"{stem}_{a + 1}_m" in names for a in range(m)):
            vec[stem] = np.stack([per_agent(f"{stem}_{a + 1}_m") for a in range(m)], axis=2)
    q_g = np.stack([per_agent(f"q_g_{a + 1}_m")[:, 0] for a in range(m)], axis=1)
    offsets = {a.id: a.offset_m for a in scenario.agents}
    if scenario.dimension != m or any(i not in offsets for i in ids):
        raise ValueError(
            f"{series_path}: does not match the run's scenario.yaml (agents "
            f"{', '.join(ids)} in {m} dimensions; the scenario has "
            f"{', '.join(offsets)} in {scenario.dimension})"
        )
    run = RunData(run_dir, summary, t, ids, m, cols, vec, q_g)
    run.colours = [f"C{i % 10}" for i in range(run.n)]
    run.threshold_m = scenario.metrics.convergence_threshold_m
    run.steady_after_s = scenario.metrics.steady_after_s
    run.offsets = np.array([offsets[i] for i in ids], dtype=np.float64)
    run.leader_aircraft = scenario.plant == "jsbsim" and scenario.leader.kind == "aircraft"
    run.separation_threshold_m = scenario.metrics.separation_threshold_m
    return run


# --------------------------------------------------------------------------------------------
# Helpers


FAULT_COLOUR = "#d62728"


def _shade_faults(ax, run: RunData) -> None:
    """The summary's fault windows as red bands (a fault that lasts: to the end), each named at
    its top, and a dotted line where the formation recovered."""
    banded = recovered = False
    for fault in run.summary.get("faults") or []:
        start = _finite_or_none(fault.get("start_s"))
        if start is None:
            continue
        end = _finite_or_none(fault.get("end_s"))
        end = run.t[-1] if end is None else end
        ax.axvspan(start, max(end, start + 1e-6), color=FAULT_COLOUR, alpha=0.15, lw=0,
                   label=None if banded else "fault window")  # fmt: skip
        banded = True
        who = ", ".join(fault.get("agents") or fault.get("between") or [])
        ax.text(start, 0.98, f" {fault.get('kind')}" + (f" ({who})" if who else ""),
                transform=ax.get_xaxis_transform(), rotation=90, va="top", ha="right",
                fontsize=7, color=FAULT_COLOUR)  # fmt: skip
        recovery = _finite_or_none(fault.get("recovery_s"))
        if recovery is not None and fault.get("end_s") is not None and recovery > 0:
            ax.axvline(end + recovery, color=FAULT_COLOUR, ls=":", lw=1.2,
                       label=None if recovered else "formation recovered")  # fmt: skip
            recovered = True


def _title(run: RunData, what: str) -> str:
    status = run.summary.get("status")
    tail = f" [{status}]" if status and status != "completed" else ""
    return f"{run.scenario}: {what}{tail}"


def _ne(run: RunData, x: Array) -> tuple[Array, Array]:
    """(e2, e1) of (..., m) positions: (east, north) in NED, so that north is up in a plan view."""
    return x[..., 1], x[..., 0]


def _plane_names(run: RunData) -> tuple[str, str]:
    """Names of the plan view's x and y axes: east and north in NED (m = 3), else e2 and e1."""
    return ("east", "north") if run.m == 3 else ("$e_2$", "$e_1$")


def _finite_or_none(value: Any) -> float | None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if np.isfinite(v) else None


def _fmt_s(value: Any) -> str:
    v = _finite_or_none(value)
    return "-" if v is None else f"{v:.0f} s"


def _rms_text(run: RunData) -> str:
    parts = []
    for i, agent_id in enumerate(run.ids):
        v = _finite_or_none(run.agent_row(i).get("rms_position_error_m"))
        if v is None:
            v = float(metrics.rms(run.cols["zeta_norm_m"][:, i]))
        parts.append(f"{agent_id} {v:.2f} m")
    return ", ".join(parts)


def _speed_limits(row: dict[str, Any]) -> tuple[float | None, float | None]:
    """Speed limits of an agent row (``speed_limits_mps: [low, high]``) when a summary has them."""
    limits = row.get("speed_limits_mps")
    if isinstance(limits, list | tuple) and len(limits) == 2:
        return _finite_or_none(limits[0]), _finite_or_none(limits[1])
    return None, None


def _lap_end(run: RunData) -> tuple[float, bool]:
    """End time of the leader's first lap, and whether it was found (else a quarter of the run).

    The lap ends where the leader, having gone at least half its largest distance from its start,
    comes back within a tenth of that distance heading the same way (cosine > 0.7); the end is
    the closest approach of that pass.
    """
    t = run.t
    fallback = float(t[0] + FIRST_LAP_FRACTION * (t[-1] - t[0]))
    horiz = run.q_g[:, :2]
    if len(t) < 5 or not np.isfinite(horiz).all():
        return fallback, False
    dist = np.linalg.norm(horiz - horiz[0], axis=1)
    far = float(dist.max())
    if far < 1.0:
        return fallback, False
    vel = np.gradient(horiz, t, axis=0)
    speed = np.linalg.norm(vel, axis=1)
    v0 = vel[min(2, len(t) - 1)]
    cos = vel @ v0 / np.maximum(speed * np.linalg.norm(v0), 1e-12)
    gone = np.flatnonzero(dist > 0.5 * far)
    if len(gone) == 0:
        return fallback, False
    after = np.arange(len(t)) > gone[0]
    near = after & (dist < 0.1 * far) & (cos > 0.7)
    first = np.flatnonzero(near)
    if len(first) == 0:
        return fallback, False
    j = first[0]
    stop = j
    while stop + 1 < len(t) and near[stop + 1]:
        stop += 1
    best = j + int(np.argmin(dist[j : stop + 1]))
    return float(t[best]), True


def _legend_outside(fig: Figure, ax: Any, ncol: int) -> None:
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="lower center", ncol=ncol, frameon=False)


# --------------------------------------------------------------------------------------------
# The figures


def _trajectories_3d(run: RunData) -> Figure:
    fig = Figure(figsize=(8.5, 7.5))
    ax = fig.add_subplot(projection="3d")
    e, n = _ne(run, run.q_g)
    ax.plot(e, n, run.t, color=LEADER_COLOUR, lw=1.6, label="leader")
    if "q" in run.vec:
        for i, agent_id in enumerate(run.ids):
            e, n = _ne(run, run.vec["q"][:, i, :])
            ax.plot(e, n, run.t, color=run.colours[i], label=agent_id)
            ax.scatter([e[0]], [n[0]], [run.t[0]], color=run.colours[i], s=25, depthshade=False)
    e, n = _ne(run, run.q_g)
    ax.scatter([e[0]], [n[0]], [run.t[0]], color=LEADER_COLOUR, s=25, depthshade=False)
    x_name, y_name = _plane_names(run)
    ax.set_xlabel(f"{x_name} (m)", labelpad=8)
    ax.set_ylabel(f"{y_name} (m)", labelpad=8)
    ax.set_zlabel("time (s)", labelpad=6)
    ax.view_init(elev=22, azim=-60)
    ax.set_box_aspect((1.0, 1.0, 1.1))
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, 0.95))
    ax.set_title(_title(run, "trajectories, time as the vertical axis"), pad=0)
    fig.subplots_adjust(left=0.02, right=0.95, bottom=0.04, top=0.95)
    return fig


def _first_lap_overhead(run: RunData) -> Figure:
    end, found = _lap_end(run)
    sel = run.t <= end
    tracks = [("leader", LEADER_COLOUR, run.q_g[sel])]
    if "q" in run.vec:
        tracks += [(a, run.colours[i], run.vec["q"][sel, i, :]) for i, a in enumerate(run.ids)]
    east = np.concatenate([_ne(run, x)[0] for _, _, x in tracks])
    north = np.concatenate([_ne(run, x)[1] for _, _, x in tracks])
    width = max(float(np.nanmax(east) - np.nanmin(east)), 1.0)
    height = max(float(np.nanmax(north) - np.nanmin(north)), 1.0)
    ratio = min(max(height / width, 0.4), 2.5)
    axes_w, axes_h = (max(8.0 / ratio, 4.5), 8.0) if ratio >= 1.0 else (9.0, max(9.0 * ratio, 4.5))
    fig = Figure(figsize=(axes_w + 1.6, axes_h + 1.4))
    ax = fig.add_subplot()
    for label, colour, x in tracks:
        e, n = _ne(run, x)
        ax.plot(e, n, color=colour, lw=1.6 if label == "leader" else 1.2, label=label)
        ax.plot(e[-1], n[-1], "s", color=colour, ms=9, mfc="none", mew=1.5, zorder=4)
        ax.plot(e[0], n[0], "o", color=colour, ms=7, mec="white", mew=1.0, zorder=5)
    ax.plot([], [], "o", color="grey", ms=7, mec="white", label="start")
    ax.plot([], [], "s", color="grey", ms=9, mfc="none", mew=1.5, label=f"t = {end:.0f} s")
    ax.set_aspect("equal", adjustable="datalim")
    x_name, y_name = _plane_names(run)
    ax.set_xlabel(f"{x_name} (m)")
    ax.set_ylabel(f"{y_name} (m)")
    what = (
        f"the leader's first lap, t = {run.t[0]:.0f}-{end:.0f} s"
        if found
        else f"the first {FIRST_LAP_FRACTION:.0%} of the run, t = {run.t[0]:.0f}-{end:.0f} s"
    )
    view = "overhead view (north up)" if run.m == 3 else "view of the $e_1$-$e_2$ plane"
    ax.set_title(_title(run, f"{view}\n{what}"))
    ax.legend(loc="best")
    fig.tight_layout()
    return fig


def _relative_position(run: RunData) -> Figure:
    m = run.m
    d = run.offsets
    names = ("forward", "right", "down") if m == 3 else tuple(f"$b_{a + 1}$" for a in range(m))
    fig = Figure(figsize=(10.0, 2.3 * m + 1.4))
    axes = fig.subplots(m, 1, sharex=True, squeeze=False)[:, 0]
    zeta_g = run.vec["zeta_g"]
    for a, ax in enumerate(axes):
        for i, agent_id in enumerate(run.ids):
            c = run.colours[i]
            if d is not None:
                ax.plot(run.t, d[i, a] + zeta_g[:, i, a], color=c, label=agent_id)
                ax.axhline(d[i, a], color=c, ls="--", lw=1.0, alpha=0.8, label=f"{agent_id} d")
            else:
                ax.plot(run.t, zeta_g[:, i, a], color=c, label=agent_id)
            reach = _finite_or_none(run.agent_row(i).get("first_within_threshold_s"))
            if reach is not None and run.threshold_m is not None:
                ax.axvline(reach, color=c, ls=":", lw=1.2)
        if d is None:
            ax.axhline(0.0, color="grey", lw=0.8)
        unit = f"{names[a]} (m)"
        ax.set_ylabel(unit)
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(run.t[0], run.t[-1])
    what = (
        "position relative to the leader in the leader frame"
        if d is not None
        else r"position error $\zeta_{g,i}$ in the leader frame"
    )
    lines = [_title(run, what)]
    rms = rf"RMS of $\|\zeta_i\|$: {_rms_text(run)}"
    if run.scenario in PAPER_RMS:
        rms += f" (flight: {PAPER_RMS[run.scenario]})"
    lines.append(rms)
    notes = []
    if d is not None:
        notes.append(r"solid $R_g^{\mathsf{T}}(q_i - q_g)$, dashed desired $d_i$")
    if run.threshold_m is not None:
        notes.append(rf"dotted: first $\|\zeta_i\| < {run.threshold_m:g}$ m")
    if notes:
        lines.append("; ".join(notes))
    fig.suptitle("\n".join(lines))
    handles, labels = axes[0].get_legend_handles_labels()
    keep = [(h, lab) for h, lab in zip(handles, labels, strict=True) if not lab.endswith(" d")]
    fig.legend(*zip(*keep, strict=True), loc="lower center", ncol=min(run.n, 6), frameon=False)
    rows = math.ceil(run.n / 6)
    fig.tight_layout(rect=(0, 0.3 * rows / fig.get_figheight(), 1, 1))
    return fig


def _speeds(run: RunData) -> Figure:
    n = run.n
    fig = Figure(figsize=(10.0, 1.9 * n + 1.2))
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    s, s_d = run.cols["s_mps"], run.cols["s_d_mps"]
    airspeed = run.cols.get("airspeed_mps") if run.has("airspeed_mps") else None
    for i, ax in enumerate(axes):
        ax.plot(run.t, s_d[:, i], color="grey", lw=1.0, label="desired $s_{d,i}$")
        if airspeed is not None:
            ax.plot(run.t, airspeed[:, i], color=run.colours[i], lw=0.7, alpha=0.45,
                    label="airspeed")  # fmt: skip
        ax.plot(run.t, s[:, i], color=run.colours[i], label="speed $s_i$")
        low, high = _speed_limits(run.agent_row(i))
        for value, label in ((low, "limits"), (high, None)):
            if value is not None:
                ax.axhline(value, color="red", ls="--", lw=1.0, label=label)
        ax.set_ylabel("speed (m/s)")
        ax.set_title(f"{run.ids[i]}", loc="left", fontsize=10, pad=3)
    axes[0].legend(loc="upper right", ncol=4)
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(run.t[0], run.t[-1])
    limited = any(v is not None for i in range(n) for v in _speed_limits(run.agent_row(i)))
    note = "" if limited else " (no speed limits in the summary)"
    fig.suptitle(_title(run, f"speed and desired speed{note}"))
    fig.tight_layout()
    return fig


def _error_norms(run: RunData) -> Figure:
    fig = Figure(figsize=(10.0, 5.5))
    ax = fig.add_subplot()
    err = run.cols["zeta_norm_m"]
    positive = err[np.isfinite(err) & (err > 0)]
    floor = float(positive.min()) if len(positive) else 1e-3
    window = "" if run.steady_after_s is None else f" (t ≥ {run.steady_after_s:g} s)"
    for i, agent_id in enumerate(run.ids):
        c = run.colours[i]
        ax.plot(run.t, np.maximum(err[:, i], floor), color=c, label=agent_id)
        steady = _finite_or_none(run.agent_row(i).get("rms_position_error_steady_m"))
        if steady is not None:
            ax.axhline(steady, color=c, ls="--", lw=1.2,
                       label=f"{agent_id} steady RMS {steady:.2f} m{window}")  # fmt: skip
    if run.threshold_m is not None:
        ax.axhline(run.threshold_m, color="black", ls=":", lw=1.2,
                   label=f"threshold {run.threshold_m:g} m")  # fmt: skip
    if run.steady_after_s is not None and run.t[0] < run.steady_after_s < run.t[-1]:
        ax.axvspan(run.t[0], run.steady_after_s, color="grey", alpha=0.12, lw=0,
                   label="before the steady-state window")  # fmt: skip
    _shade_faults(ax, run)
    if len(positive) and positive.max() > LOG_RANGE * floor:  # log scale for a wide range
        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_formatter(ticker.NullFormatter())
    else:
        ax.set_ylim(bottom=0.0)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(r"$\|\zeta_i\|$ (m)")
    ax.set_xlim(run.t[0], run.t[-1])
    if run.summary.get("faults"):  # the band labels sit at the top: the legend goes below
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.11), ncol=3, fontsize=8)
    else:
        ax.legend(loc="upper right", ncol=2)
    ax.set_title(_title(run, f"position error norms; RMS {_rms_text(run)}"))
    fig.tight_layout()
    return fig


@dataclass
class SeparationSeries:
    """Distances of a run from its series: ``pairs`` (K, P) between the aircraft ``names[i[p]]``
    and ``names[j[p]]`` (the followers, then the leader when it is an aircraft), ``leader`` (K, n)
    each follower to the leader (the virtual leader's point for a virtual one); NaN where an
    agent no longer counts (after its ``lost_at_s``) or the position is not finite."""

    names: list[str]
    i: NDArray[np.intp]
    j: NDArray[np.intp]
    pairs: Array
    leader: Array

    @property
    def labels(self) -> list[str]:
        return [f"{self.names[a]}-{self.names[b]}" for a, b in zip(self.i, self.j, strict=True)]


def separation_series(run: RunData) -> SeparationSeries:
    """The pairwise and follower-leader distances (m) of a run directory's series (true
    positions q_i and q_g at the recorded samples), with the summary's rule for lost agents: an
    agent with ``lost_at_s`` in its summary row stops counting after it."""
    lost = np.array([_finite_or_none(run.agent_row(i).get("lost_at_s")) or np.inf
                     for i in range(run.n)])  # fmt: skip
    counted = run.t[:, None] <= lost[None, :] + 1e-9
    q = run.vec["q"]
    names = list(run.ids)
    positions, alive = q, counted
    if run.leader_aircraft:
        names.append(metrics.leader_id(run.ids))
        positions = np.concatenate([q, run.q_g[:, None, :]], axis=1)
        alive = np.concatenate([counted, np.ones((len(run.t), 1), dtype=bool)], axis=1)
    i, j = np.triu_indices(len(names), 1)
    pairs = metrics.pair_distances(positions, i, j)
    pairs = np.where(alive[:, i] & alive[:, j] & np.isfinite(pairs), pairs, np.nan)
    lead = np.linalg.norm(q - run.q_g[:, None, :], axis=2)
    lead = np.where(counted & np.isfinite(lead), lead, np.nan)
    return SeparationSeries(names, i, j, pairs, lead)


MAX_PAIRS_SHOWN = 10
"""More pairs than this: every pair drawn thin and grey, the closest ones in colour."""


def _log_if_wide(ax: Any, values: Array) -> None:
    positive = values[np.isfinite(values) & (values > 0)]
    if len(positive) and positive.max() > LOG_RANGE * positive.min():
        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_formatter(ticker.NullFormatter())
    else:
        ax.set_ylim(bottom=0.0)


def _mark_min(
    ax: Any, t: Array, x: Array, label: str | None, colour: str, marker: str = "*"
) -> str:
    """Mark the smallest finite value of ``x`` (K,) at its first time; its text ("0.94 m at
    2.9 s", "" when there is none), in the legend after ``label`` unless that is None."""
    if not np.isfinite(x).any():
        return ""
    k = int(np.nanargmin(x))
    text = f"{x[k]:.2f} m at {t[k]:.1f} s"
    ax.plot([t[k]], [x[k]], marker, color=colour, ms=12, mec="black", mew=0.8, zorder=6,
            label=None if label is None else f"{label} {text}")  # fmt: skip
    return text


def _separation(run: RunData) -> Figure:
    series = separation_series(run)
    fig = Figure(figsize=(10.0, 8.0))
    top, bottom = fig.subplots(2, 1, sharex=True)
    p = series.pairs.shape[1]
    thr = run.separation_threshold_m
    labels = series.labels
    if p:
        finite = np.where(np.isfinite(series.pairs), series.pairs, np.inf)
        pair_min = finite.min(axis=0)  # (P,) each pair's minimum, inf when never counted
        shown = p if p <= MAX_PAIRS_SHOWN else 5
        coloured = {int(k): c for c, k in enumerate(np.argsort(pair_min, kind="stable")[:shown])}
        for k in range(p):
            if k in coloured:
                top.plot(run.t, series.pairs[:, k], color=f"C{coloured[k] % 10}",
                         label=labels[k])  # fmt: skip
            else:
                top.plot(run.t, series.pairs[:, k], color="grey", lw=0.5, alpha=0.5)
        if np.isfinite(pair_min).any():
            best = int(np.argmin(pair_min))
            _mark_min(top, run.t, series.pairs[:, best], f"min ({labels[best]})", "gold")
        if thr is not None:
            top.axhline(thr, color="red", ls="--", lw=1.2, label=f"threshold {thr:g} m")
        _log_if_wide(top, np.append(series.pairs.ravel(), thr or np.nan))
        top.legend(loc="upper right", ncol=2, fontsize=8)
    else:
        top.text(0.5, 0.5, "fewer than two aircraft: no separation", ha="center", va="center",
                 transform=top.transAxes)  # fmt: skip
    top.set_ylabel("distance between aircraft (m)")
    who = "the leader (aircraft)" if run.leader_aircraft else "the virtual leader"
    for i, agent_id in enumerate(run.ids):
        x = series.leader[:, i]
        text = _mark_min(bottom, run.t, x, None, run.colours[i])
        bottom.plot(run.t, x, color=run.colours[i],
                    label=f"{agent_id}, min {text}" if text else agent_id)  # fmt: skip
    if run.offsets is not None:  # after convergence the distance tends to ||d_i||
        for i in range(run.n):
            bottom.axhline(float(np.linalg.norm(run.offsets[i])), color=run.colours[i], ls=":",
                           lw=1.0)  # fmt: skip
    _log_if_wide(bottom, series.leader.ravel())
    bottom.set_ylabel(f"distance to {who} (m)")
    bottom.legend(loc="upper right", ncol=2, fontsize=8)
    bottom.set_xlabel("time (s)")
    bottom.set_xlim(run.t[0], run.t[-1])
    for ax in (top, bottom):
        _shade_faults(ax, run)
    aircraft = "followers and leader" if run.leader_aircraft else "followers"
    fig.suptitle(
        _title(
            run,
            f"separation ({aircraft}; true positions at the recorded samples)"
            "\n"
            r"dotted: $\|d_i\|$, the distance to the leader the formation "
            "tends to",
        )
    )
    fig.tight_layout()
    return fig


def _attitude(run: RunData) -> Figure | None:
    rows = []
    for actual, cmd, label, scale in (
        ("roll_rad", "roll_cmd_rad", "roll (deg)", DEG),
        ("pitch_rad", "pitch_cmd_rad", "pitch (deg)", DEG),
        (None, "throttle_cmd", "throttle (0-1)", 1.0),
    ):
        have_a = actual is not None and run.has(actual)
        have_c = run.has(cmd)
        if have_a or have_c:
            rows.append((actual if have_a else None, cmd if have_c else None, label, scale))
    if not rows:
        return None
    n = run.n
    fig = Figure(figsize=(min(5.5 * n, 22.0), 2.4 * len(rows) + 1.2))
    axes = fig.subplots(len(rows), n, sharex=True, sharey="row", squeeze=False)
    for r, (actual, cmd, label, scale) in enumerate(rows):
        for i in range(n):
            ax = axes[r, i]
            c = run.colours[i]
            if cmd is not None:
                ax.plot(run.t, scale * run.cols[cmd][:, i], color="grey", lw=0.8,
                        label="commanded")  # fmt: skip
            if actual is not None:
                ax.plot(run.t, scale * run.cols[actual][:, i], color=c, lw=1.0, label="actual")
            if r == 0:
                ax.set_title(run.ids[i])
            if i == 0:
                ax.set_ylabel(label)
            if r == len(rows) - 1:
                ax.set_xlabel("time (s)")
                ax.set_xlim(run.t[0], run.t[-1])
    _legend_outside(fig, axes[0, 0], 2)
    fig.suptitle(_title(run, "attitude and throttle, commanded vs actual"))
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return fig


def _environment(run: RunData) -> Figure | None:
    rows = []
    if run.has("leader_age_s"):
        rows.append(("leader_age_s", "leader packet\nage (ms)", 1000.0))
    if run.has("estimate_error_m"):
        rows.append(("estimate_error_m", "position estimate\nerror (m)", 1.0))
    for comp in ("n", "e", "d"):
        if run.has(f"wind_{comp}_mps"):
            name = {"n": "north", "e": "east", "d": "down"}[comp]
            rows.append((f"wind_{comp}_mps", f"wind {name}\n(m/s)", 1.0))
    if not rows:
        return None
    fig = Figure(figsize=(10.0, 1.8 * len(rows) + 1.3))
    axes = fig.subplots(len(rows), 1, sharex=True, squeeze=False)[:, 0]
    for ax, (name, label, scale) in zip(axes, rows, strict=True):
        for i, agent_id in enumerate(run.ids):
            ax.plot(run.t, scale * run.cols[name][:, i], color=run.colours[i], lw=0.8,
                    alpha=0.85, label=agent_id)  # fmt: skip
        ax.set_ylabel(label)
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(run.t[0], run.t[-1])
    axes[0].legend(loc="upper right", ncol=min(run.n, 5))
    fig.suptitle(_title(run, "environment seen by each follower"))
    fig.tight_layout()
    return fig
