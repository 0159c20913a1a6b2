"""Log a formation run to Rerun (live viewer, gRPC server or ``.rrd`` file).

Usage::

    stream = open_stream(APPLICATION_ID, spawn=False, connect=None, rrd_path=Path("run.rrd"),
                         recording_id=recording_id_for(info, "run-name"))
    log = RerunLogger(stream, info)       # info: testbed.assembly.telemetry.run_info(built)
    log.log_static()                      # once: blueprint, scenario text, shapes, styles
    log.log_samples(rec, k0, k1)          # samples k0..k1-1 of the recorder (coalesced)
    log.log_summary(summary)              # at the end
    log.close()                           # flush and close the sinks (writes the .rrd footer)

Everything temporal is sent with ``send_columns`` on the ``sim_time`` timeline (a duration
timeline, seconds of simulated time; one row per recorded sample, i.e. per control step plus the
final sample): one call per entity per batch, never one per sample. Rerun's cost is per call, so
``log_samples`` coalesces consecutive ranges into batches of ``batch_s`` (10 s) of sim time.

Frames and units: the world is E = NED (north, east, down; m), declared with
``rr.ViewCoordinates.FRD`` on ``world`` (x "forward" = north, y "right" = east, z down; the viewer
then shows -z as up). Note that Rerun's ``RIGHT_HAND_Z_DOWN`` is RBD, not NED. Aircraft bodies are
FRD (forward, right, down) posed by roll/pitch/yaw (3-2-1). B_g is the leader frame (its columns
in E are forward, right, down). Speeds m/s, angles degrees in the plots, ages s.

Entity tree (``<id>`` = agent id of ``info.agent_ids``)::

    world                            ViewCoordinates FRD (NED world), static
    world/leader/aircraft            Transform3D pose of the leader (q_g; leader roll/pitch/yaw,
                                     else R_g) + static LineStrips3D outline (body FRD)
    world/leader/trail               LineStrips3D, one segment q_g(k-1) -> q_g(k) per sample
                                     (the 3D view shows the last ``trail_s`` seconds)
    world/leader/frame               Arrows3D from q_g along the B_g axes (forward red, right
                                     green, down blue), ``frame_arrow_m`` long
    world/agents/<id>/aircraft       Transform3D pose of agent i (q_i; roll/pitch/yaw when
                                     recorded, else the velocity direction) + static outline
    world/agents/<id>/trail          LineStrips3D trail segments, as for the leader
    world/agents/<id>/desired        Points3D at the desired position q_g + R_g d_i
    world/links/graph                LineStrips3D: per directed edge (receiver i, neighbour j)
                                     the half segment from q_i to the midpoint of q_i q_j,
                                     coloured by the age of i's newest data from j (green fresh
                                     -> red stale/never; grey when the run has no ages)
    world/links/leader               LineStrips3D: q_i -> q_g per agent coloured by
                                     ``leader_age_s`` (only when recorded)
    plots/error_norm                 Scalars |zeta_i| (m), one series per agent
    plots/error_body                 Scalars zeta_g,i = R_g^T zeta_i: forward, right, down (m)
    plots/speed                      Scalars s_d,i, s_i (m/s)
    plots/speed/limits               Scalars s_low,i, s_high,i (m/s; only the finite ones)
    plots/airspeed                   Scalars airspeed demand, airspeed (m/s)      [if recorded]
    plots/roll                       Scalars roll command, roll (deg)             [if recorded]
    plots/pitch                      Scalars pitch command, pitch (deg)           [if recorded]
    plots/throttle                   Scalars throttle command (0..1)              [if recorded]
    plots/packet_age                 Scalars age of the newest leader data and of the data from
                                     each graph neighbour (s; never received -> NaN)
    plots/wind                       Scalars wind north, east, down at agent i (m/s) [if rec.]
    plots/estimate_error             Scalars |estimate - truth| of agent i (m)    [if recorded]
    docs/scenario                    TextDocument (markdown): the scenario, static
    docs/summary                     TextDocument (markdown): the run summary, static

Each plot entity holds the series of every agent, agent after agent (``uav1 fwd``, ``uav1
right``, ..., ``uav2 fwd``, ...), so its cost is one call per batch however many agents fly; its
static ``SeriesLines`` names them and gives each agent its colour (lighter shades for its first
series). Non-finite scalars are logged as
NaN (a gap in the plot). Series of ``rec.extra`` appear when the recorder has them.
"""

from __future__ import annotations

import math
import os
import socket
import sys
import uuid
import warnings
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray

from testbed.telemetry.info import RunInfo, Samples
from testbed.units import DEG

Array = NDArray[np.float64]

APPLICATION_ID = "formation_testbed"
TIMELINE = "sim_time"
DEFAULT_PORT = 9876

# Agent colours (sRGB); the leader is drawn in LEADER_COLOR.
PALETTE = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (23, 190, 207),
    (188, 189, 34),
)
LEADER_COLOR = (220, 30, 30)
FRESH_COLOR = np.array([40, 200, 60], dtype=float)
STALE_COLOR = np.array([230, 30, 30], dtype=float)
NO_AGE_COLOR = (150, 150, 150)

# Flying-wing outline (Skywalker X8-like, span 2.1 m) in the body frame FRD (m), as strips.
_WING = np.array(
    [
        [0.45, 0.0, 0.0],
        [-0.15, 1.06, 0.0],
        [-0.42, 1.06, 0.0],
        [-0.32, 0.18, 0.0],
        [-0.28, 0.0, 0.0],
        [-0.32, -0.18, 0.0],
        [-0.42, -1.06, 0.0],
        [-0.15, -1.06, 0.0],
        [0.45, 0.0, 0.0],
    ]
)
_WINGLETS = [
    np.array([[-0.15, 1.06, 0.0], [-0.38, 1.06, -0.2], [-0.42, 1.06, 0.0]]),
    np.array([[-0.15, -1.06, 0.0], [-0.38, -1.06, -0.2], [-0.42, -1.06, 0.0]]),
]
_SPINE = np.array([[0.45, 0.0, 0.0], [-0.28, 0.0, 0.0], [-0.3, 0.0, -0.15]])  # keel + top fin


def aircraft_outline(scale: float = 1.0) -> list[Array]:
    """Line strips of a flying-wing outline in the body frame FRD (m), times ``scale``.

    Winglets and the small fin point up (-z), so the roll is readable.
    """
    return [scale * s for s in (_WING, *_WINGLETS, _SPINE)]


def euler_to_quat_xyzw(roll: Array, pitch: Array, yaw: Array) -> Array:
    """Quaternions (..., 4) in Rerun's order (x, y, z, w) of the 3-2-1 rotation body -> E.

    R = Rz(yaw) Ry(pitch) Rx(roll) maps body FRD to NED (angles in rad).
    """
    cr, sr = np.cos(0.5 * roll), np.sin(0.5 * roll)
    cp, sp = np.cos(0.5 * pitch), np.sin(0.5 * pitch)
    cy, sy = np.cos(0.5 * yaw), np.sin(0.5 * yaw)
    return np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=-1,
    )


def matrix_to_quat_xyzw(R: Array) -> Array:
    """Quaternions (k, 4), order (x, y, z, w), of rotation matrices R (k, 3, 3) (columns = axes)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat()


def age_colors(age: Array, fresh_s: float, stale_s: float) -> NDArray[np.uint8]:
    """RGB (…, 3) for data ages (s): green up to ``fresh_s``, red from ``stale_s`` and for inf
    (never received), linear in between; grey for NaN (unknown)."""
    a = np.asarray(age, dtype=float)
    known = ~np.isnan(a)
    frac = np.zeros_like(a)
    np.divide(a - fresh_s, stale_s - fresh_s, out=frac, where=known & np.isfinite(a))
    frac = np.where(np.isposinf(a), 1.0, np.clip(frac, 0.0, 1.0))
    rgb = FRESH_COLOR + frac[..., None] * (STALE_COLOR - FRESH_COLOR)
    rgb = np.where(known[..., None], rgb, np.array(NO_AGE_COLOR, dtype=float))
    return np.rint(rgb).astype(np.uint8)


def sim_time_ns(t_s: Array) -> NDArray[np.timedelta64]:
    """Times (s) as ``timedelta64[ns]``, rounded to the nearest ns.

    Rerun converts a float array with ``(t * 1e9).astype("timedelta64[ns]")``, which truncates
    (0.3 s -> 299 999 999 ns); rounding here keeps the control steps on whole nanoseconds.
    """
    return np.rint(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64).astype("m8[ns]")


def recording_id_for(info: RunInfo, run_name: str = "") -> str:
    """A deterministic recording id (UUID v5 string) of a scenario and a run name.

    The same scenario (including its seed) and run name always give the same id, so an ``.rrd``
    file is reproducible. Two streams with the same id sent to one viewer are merged into one
    recording: give repeated runs distinct run names (e.g. their run directory).
    """
    key = f"{APPLICATION_ID}\n{run_name}\n{info.scenario_json}"
    return str(uuid.uuid5(uuid.NAMESPACE_URL, key))


def viewer_url(port: int = DEFAULT_PORT, host: str = "127.0.0.1") -> str:
    """gRPC URL of a Rerun viewer's proxy: ``rerun+http://host:port/proxy`` (Rerun >= 0.23)."""
    return f"rerun+http://{host}:{port}/proxy"


def open_stream(
    application_id: str,
    spawn: bool,
    connect: str | None,
    rrd_path: Path | None,
    *,
    recording_id: str | None = None,
    port: int = DEFAULT_PORT,
    warn: Callable[[str], None] | None = None,
) -> rr.RecordingStream | None:
    """A new (non-global) recording stream with the requested sinks, all active at once.

    ``spawn``: start a native viewer listening on ``port`` (``rerun`` from PATH) and stream to
    it. ``connect``: stream to a running viewer or server at this gRPC URL (scheme
    ``rerun://``, ``rerun+http://`` or ``rerun+https://``, path ``/proxy``; e.g.
    :func:`viewer_url`). ``rrd_path``: write an ``.rrd`` file (overwritten; complete, with its
    footer, once the stream is closed). ``recording_id``: e.g. :func:`recording_id_for`; random
    when None. At least one sink is needed (else the data would pile up in memory). The
    environment variable ``RERUN=off`` turns the stream into a no-op (Rerun's switch).

    A viewer is only a window on the run: one that cannot be had (:func:`spawn_problem`,
    :func:`viewer_problem`) is left out with a message to ``warn``, and None is returned when
    nothing else was asked for. Without ``warn`` it raises ConnectionError with the message.
    """
    stream = rr.RecordingStream(
        application_id, recording_id=recording_id or str(uuid.uuid4()), default_enabled=True
    )
    sinks: list[Any] = []
    urls: list[str] = []
    missing: list[str] = []
    if spawn:
        problem = spawn_problem(stream, port)
        if problem is None:
            urls.append(viewer_url(port))
        else:
            missing.append(f"cannot spawn a Rerun viewer: {problem}")
    if connect is not None and connect not in urls:
        problem = viewer_problem(connect)
        if problem is None:
            urls.append(connect)
        else:
            missing.append(f"no Rerun viewer at {connect}: {problem}")
    for message in missing:
        if warn is None:
            raise ConnectionError(message)
        warn(f"{message}; the run goes on without it")
    sinks.extend(rr.GrpcSink(url) for url in urls)
    if rrd_path is not None:
        Path(rrd_path).parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(rrd_path)))
    if not sinks:
        if missing:
            return None
        raise ValueError("open_stream: give at least one sink (spawn, connect or rrd_path)")
    stream.set_sinks(*sinks)
    return stream


def viewer_problem(url: str, timeout_s: float = 2.0) -> str | None:
    """Why nothing takes connections at the host and port of the gRPC ``url`` (refused, no such
    host, timed out), or None when something does (or the URL names no port: not probed)."""
    try:
        parts = urlsplit(url)
        host, port = parts.hostname, parts.port
    except ValueError as exc:
        return f"not a URL with a valid port ({exc})"
    if not host or port is None:
        return None
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return None
    except OSError as exc:
        return exc.strerror or str(exc) or type(exc).__name__


def spawn_problem(stream: rr.RecordingStream, port: int = DEFAULT_PORT) -> str | None:
    """Start a native viewer listening on ``port`` for ``stream`` (none when one already
    listens there, as Rerun does), or say why there is none: no display (Linux without
    ``DISPLAY`` or ``WAYLAND_DISPLAY``: the viewer would exit at once), no ``rerun`` on PATH,
    or a viewer that does not listen once started."""
    if viewer_problem(viewer_url(port), timeout_s=0.5) is None:
        return None
    display = ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")
    if sys.platform.startswith("linux") and not any(os.environ.get(v) for v in display):
        return "no display (DISPLAY and WAYLAND_DISPLAY are unset)"
    try:
        rr.spawn(port=port, connect=False, recording=stream)
    except Exception as exc:  # e.g. no viewer executable on PATH
        return (str(exc).strip().splitlines() or [type(exc).__name__])[0].rstrip(".")
    problem = viewer_problem(viewer_url(port))
    if problem is not None:
        return f"the viewer started does not listen on port {port} ({problem})"
    return None


def verify_rrd(path: str | os.PathLike[str]) -> str | None:
    """Why the ``.rrd`` at ``path`` is not a complete recording, or None when it is.

    Opens it with :class:`rerun.chunk.RrdReader` and reads its footer and the recording's
    manifest (about 20 ms for the default 600 s run's 7 MB; ``rerun rrd verify``, which decodes
    every chunk, takes 0.8 s). A recording whose writer stopped early (disk full, file-size
    limit) or was never closed has no footer.
    """
    from rerun.chunk import RrdReader

    path = Path(path)
    if not path.is_file():
        return "missing"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            reader = RrdReader(path)
            if not reader.recordings():
                return "holds no recording"
            reader.store()  # reads the manifest from the footer
            return None
        except Exception as exc:
            text = " ".join(str(exc).split())
        finally:
            footerless = any("no footer" in str(w.message) for w in caught)
    text = text.replace(f"Failed to read RRD file at {path}: ", "")
    if "without footer" in text:
        return "no RRD footer: cut short or never closed"
    if footerless:
        return f"no RRD footer: cut short or never closed ({text})"
    return f"not a readable recording ({text})"


def _fmt(value: Any) -> str:
    """A summary value as markdown table text."""
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, float):
        return "–" if math.isnan(value) else f"{value:.6g}"
    if isinstance(value, list | tuple):
        if len(value) > 12:
            return f"[{len(value)} values]"
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return ", ".join(f"{k}: {_fmt(v)}" for k, v in value.items())
    return str(value).replace("|", "\\|").replace("\n", " ")


def summary_markdown(summary: Mapping[str, Any], title: str = "Run summary") -> str:
    """Markdown of a summary dictionary: scalar fields in a table, nested dictionaries as
    sections, lists of dictionaries (e.g. per-agent metrics) as tables, one row per item."""
    lines = [f"# {title}", ""]

    def section(name: str, data: Mapping[str, Any], level: int) -> None:
        scalars = {k: v for k, v in data.items() if not _is_table(v) and not isinstance(v, Mapping)}
        if name:
            lines.extend([f"{'#' * level} {name}", ""])
        if scalars:
            lines.extend(["| field | value |", "|---|---|"])
            lines.extend(f"| {k} | {_fmt(v)} |" for k, v in scalars.items())
            lines.append("")
        for key, value in data.items():
            if isinstance(value, Mapping):
                section(str(key), value, min(level + 1, 6))
            elif _is_table(value):
                cols: list[str] = []
                for row in value:
                    cols.extend(c for c in row if c not in cols)
                lines.extend([f"{'#' * min(level + 1, 6)} {key}", ""])
                lines.append("| " + " | ".join(cols) + " |")
                lines.append("|" + "---|" * len(cols))
                lines.extend(
                    "| " + " | ".join(_fmt(r.get(c, "")) for c in cols) + " |" for r in value
                )
                lines.append("")

    section("", summary, 1)
    return "\n".join(lines)


def _is_table(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, Mapping) for v in value)


def _finite_or_nan(values: Array) -> Array:
    """Float64 copy with ±inf replaced by NaN (a gap in a plot)."""
    out = np.array(values, dtype=np.float64)
    out[~np.isfinite(out)] = np.nan
    return out


class RerunLogger:
    """Logs one run (its :class:`~testbed.telemetry.info.RunInfo` and its recorder, read as
    :class:`~testbed.telemetry.info.Samples`)
    to an explicit recording stream; see the module docstring for the entity tree.

    ``trail_s``: trail length shown in the 3D view (s of sim time). ``aircraft_scale``: the
    outlines are drawn this many times their true size (a 2.1 m wing is invisible at formation
    scale). ``frame_arrow_m``: length of the B_g axis arrows (m). ``age_fresh_s`` /
    ``age_stale_s``: packet ages drawn green / red. ``strict``: raise on data Rerun cannot log
    (None: Rerun's global default, warnings). ``batch_s``: :meth:`log_samples` coalesces
    consecutive ranges until they span this much sim time (s) before sending them (0: send at
    once); at 10 s the viewer lags well under a second of wall time behind a JSBSim run.

    The logger only reads the recorder: logging never changes the simulation.
    """

    def __init__(
        self,
        stream: rr.RecordingStream,
        info: RunInfo,
        *,
        trail_s: float = 30.0,
        aircraft_scale: float = 4.0,
        frame_arrow_m: float = 10.0,
        age_fresh_s: float = 0.2,
        age_stale_s: float = 1.0,
        strict: bool | None = None,
        batch_s: float = 10.0,
    ) -> None:
        if not isinstance(stream, rr.RecordingStream):
            raise TypeError("RerunLogger needs an explicit rr.RecordingStream")
        if info.dimension != 3:
            raise ValueError(f"Rerun logging needs dimension 3 (NED), not {info.dimension}")
        self.stream = stream
        self.info = info
        self.trail_s = float(trail_s)
        self.aircraft_scale = float(aircraft_scale)
        self.frame_arrow_m = float(frame_arrow_m)
        self.age_fresh_s = float(age_fresh_s)
        self.age_stale_s = float(age_stale_s)
        self.strict = strict
        self.batch_s = float(batch_s)
        self._pending: tuple[Samples, int, int] | None = None
        self.ids: list[str] = list(info.agent_ids)
        self.n = len(self.ids)
        self.receiver = np.asarray(info.edge_receiver, dtype=int)
        self.neighbour = np.asarray(info.edge_neighbour, dtype=int)
        self._styled: set[str] = set()

    # ------------------------------------------------------------------ paths and styles

    def agent_path(self, i: int) -> str:
        """Entity path of agent i's subtree in the 3D world."""
        return f"world/agents/{rr.escape_entity_path_part(self.ids[i])}"

    def plot_path(self, quantity: str) -> str:
        """Entity path of the series of ``quantity`` (e.g. ``error_norm``) of every agent."""
        return f"plots/{quantity}"

    def color(self, i: int) -> tuple[int, int, int]:
        """The colour of agent i (sRGB)."""
        return PALETTE[i % len(PALETTE)]

    def _shade(self, i: int, k: int, of: int) -> list[int]:
        """Series k of ``of`` for agent i: the agent's colour, lighter for lower k."""
        base = np.array(self.color(i), dtype=float)
        mix = 0.55 * (of - 1 - k) / max(of - 1, 1)
        return [int(v) for v in np.rint(base + mix * (255.0 - base))]

    def _style(self, path: str, names: list[str], colors: list[list[int]]) -> None:
        """Static SeriesLines (one name and colour per series) for a plot entity, once."""
        if path in self._styled:
            return
        self._styled.add(path)
        self.stream.log(
            path, rr.SeriesLines(names=names, colors=colors), static=True, strict=self.strict
        )

    # ------------------------------------------------------------------ static content

    def blueprint(self) -> rrb.Blueprint:
        """The viewer layout: the 3D world beside tabs of time-series grids and the documents."""
        info = self.info
        trail = rrb.VisibleTimeRanges(
            timeline=TIMELINE,
            start=rrb.TimeRangeBoundary.cursor_relative(seconds=-self.trail_s),
            end=rrb.TimeRangeBoundary.cursor_relative(),
        )
        trails = ["/world/leader/trail"] + [f"/{self.agent_path(i)}/trail" for i in range(self.n)]
        world = rrb.Spatial3DView(
            origin="world", name="World (NED)", overrides=dict.fromkeys(trails, trail)
        )

        def series(quantity: str, name: str) -> rrb.TimeSeriesView:
            return rrb.TimeSeriesView(origin=f"plots/{quantity}", name=name)

        formation = rrb.Grid(
            series("error_norm", "|ζ_i| (m)"),
            series("error_body", "ζ_g,i in B_g: fwd, right, down (m)"),
            series("speed", "s_i, s_d,i, limits (m/s)"),
            name="Formation",
        )
        tabs: list[rrb.Container | rrb.View] = [formation]
        if info.aircraft:
            tabs.append(
                rrb.Grid(
                    series("roll", "roll cmd vs actual (deg)"),
                    series("pitch", "pitch cmd vs actual (deg)"),
                    series("throttle", "throttle cmd"),
                    series("airspeed", "airspeed vs demand (m/s)"),
                    name="Aircraft",
                )
            )
        env_views = []
        if info.packet_ages:
            env_views.append(series("packet_age", "packet age (s)"))
        if info.gps:
            env_views.append(series("estimate_error", "estimate error (m)"))
        if info.wind:
            env_views.append(series("wind", "wind at agent: N, E, D (m/s)"))
        if env_views:
            tabs.append(rrb.Grid(*env_views, name="Environment"))
        docs = rrb.Tabs(
            rrb.TextDocumentView(origin="docs/scenario", name="Scenario"),
            rrb.TextDocumentView(origin="docs/summary", name="Summary"),
        )
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Vertical(world, docs, row_shares=[3, 1]),
                rrb.Tabs(*tabs),
                column_shares=[1, 1],
            ),
            rrb.TimePanel(timeline=TIMELINE),
        )

    def scenario_markdown(self) -> str:
        """The scenario as markdown: name, description, agents and the scenario YAML."""
        info = self.info
        source = Path(info.source) if info.source else None
        text = None
        if source is not None and source.is_file():
            text = source.read_text(encoding="utf-8")
        lines = [f"# Scenario `{info.scenario_name}`", "", info.description, ""]
        lines.append(
            f"plant {info.plant}, m = {info.dimension}, duration {info.duration_s:g} s, "
            f"seed {info.seed}"
        )
        lines.extend(["", "| agent | offset d_i (m, B_g) | speed limits (m/s) |", "|---|---|---|"])
        lo, hi = info.speed_low_mps, info.speed_high_mps
        for i, name in enumerate(self.ids):
            d = ", ".join(f"{v:g}" for v in info.offsets_m[i])
            lines.append(f"| {name} | [{d}] | [{lo[i]:g}, {hi[i]:g}] |")
        lines.append("")
        if text is not None:
            lines.extend([f"Source: `{source}` (overrides not shown)", "", "```yaml", text, "```"])
        lines.extend(["", "Resolved (JSON):", "", "```json"])
        lines.extend([info.scenario_json_indented, "```"])
        return "\n".join(lines)

    def log_static(self) -> None:
        """Log everything that does not change, once, before the samples: the blueprint, the
        recording name, the world's view coordinates, the aircraft outlines and the scenario
        document. (The series styles are logged with each plot entity's first samples.)"""
        s, strict = self.stream, self.strict
        s.send_blueprint(self.blueprint())
        s.send_recording_name(self.info.scenario_name)
        s.log("world", rr.ViewCoordinates.FRD, static=True, strict=strict)
        outline = aircraft_outline(self.aircraft_scale)
        s.log(
            "world/leader/aircraft",
            rr.LineStrips3D(outline, colors=LEADER_COLOR, radii=rr.Radius.ui_points(1.5)),
            static=True,
            strict=strict,
        )
        for i in range(self.n):
            s.log(
                f"{self.agent_path(i)}/aircraft",
                rr.LineStrips3D(outline, colors=self.color(i), radii=rr.Radius.ui_points(1.5)),
                static=True,
                strict=strict,
            )
        s.log(
            "docs/scenario",
            rr.TextDocument(self.scenario_markdown(), media_type=rr.MediaType.MARKDOWN),
            static=True,
            strict=strict,
        )

    def log_summary(self, summary: Mapping[str, Any]) -> None:
        """The run summary (``summary.json`` contents) as a markdown document, static."""
        self.stream.log(
            "docs/summary",
            rr.TextDocument(summary_markdown(summary), media_type=rr.MediaType.MARKDOWN),
            static=True,
            strict=self.strict,
        )

    def close(self) -> None:
        """Send held-back samples, then flush and close every sink of the stream (an ``.rrd``
        file is complete after this)."""
        self.flush()
        self.stream.flush()
        self.stream.disconnect()

    # ------------------------------------------------------------------ temporal content

    def _send(self, path: str, time: rr.TimeColumn, columns: Iterable[Any]) -> None:
        self.stream.send_columns(path, indexes=[time], columns=columns, strict=self.strict)

    def _scalars(self, path: str, time: rr.TimeColumn, values: Array) -> None:
        """One row per sample of ``values`` (k, c): c series on one entity."""
        k, c = values.shape
        cols = rr.Scalars.columns(scalars=_finite_or_nan(values).reshape(-1))
        self._send(path, time, cols.partition(np.full(k, c)) if c > 1 else cols)

    def _pose(self, path: str, time: rr.TimeColumn, q: Array, quat: Array) -> None:
        self._send(path, time, rr.Transform3D.columns(translation=q, quaternion=quat))

    def _trail(self, path: str, time: rr.TimeColumn, prev: Array, q: Array) -> None:
        """Segments prev[k] -> q[k] (k, 3), one per row."""
        strips = np.stack([prev, q], axis=1)
        self._send(
            path,
            time,
            rr.LineStrips3D.columns(strips=strips).partition(np.ones(len(q), dtype=np.int64)),
        )

    def _agent_quats(self, rec: Samples, ks: NDArray[np.int64]) -> Array:
        """Attitude quaternions (k, n, 4) of the agents at samples ``ks``: recorded roll/pitch/yaw
        where finite, else the direction of motion between samples (zero roll)."""
        prev = np.maximum(ks - 1, 0)
        nxt = np.where(ks == 0, min(1, rec.count - 1), ks)
        dq = rec.q[nxt] - rec.q[prev]  # (k, n, 3)
        yaw_v = np.arctan2(dq[..., 1], dq[..., 0])
        pitch_v = np.arctan2(-dq[..., 2], np.hypot(dq[..., 0], dq[..., 1]))
        quat = euler_to_quat_xyzw(np.zeros_like(yaw_v), pitch_v, yaw_v)
        ex = rec.extra
        if all(name in ex for name in ("roll_rad", "pitch_rad", "yaw_rad")):
            r, p, y = ex["roll_rad"][ks], ex["pitch_rad"][ks], ex["yaw_rad"][ks]
            ok = np.isfinite(r) & np.isfinite(p) & np.isfinite(y)
            att = euler_to_quat_xyzw(
                np.where(ok, r, 0.0), np.where(ok, p, 0.0), np.where(ok, y, 0.0)
            )
            quat = np.where(ok[..., None], att, quat)
        return quat

    def _leader_quats(self, rec: Samples, ks: NDArray[np.int64]) -> Array:
        """Quaternions (k, 4) of the leader: its roll/pitch/yaw where recorded, else R_g."""
        quat = matrix_to_quat_xyzw(rec.R_g[ks])
        e = rec.leader_euler[ks]
        ok = np.all(np.isfinite(e), axis=1)
        if ok.any():
            att = euler_to_quat_xyzw(*np.where(ok[:, None], e, 0.0).T)
            quat = np.where(ok[:, None], att, quat)
        return quat

    def log_samples(self, rec: Samples, k0: int, k1: int) -> None:
        """Log the recorder's samples k0..k1-1 (clipped to ``rec.count``).

        Consecutive ranges are coalesced and sent once they span ``batch_s`` of sim time (and by
        :meth:`flush` / :meth:`close`): Rerun's cost is per call and entity (about 8 ms for the
        whole tree), not per row. Rows already recorded never change, so sending them later is
        exact. Needs a recorder with ``keep_series``. Safe to call while the run goes on.
        """
        if not rec.keep_series:
            raise ValueError("RerunLogger.log_samples needs a recorder with keep_series=True")
        k0, k1 = max(int(k0), 0), min(int(k1), rec.count)
        if k1 <= k0:
            return
        if self._pending is not None and (self._pending[0] is not rec or self._pending[2] != k0):
            self.flush()
        if self._pending is None:
            self._pending = (rec, k0, k1)
        else:
            self._pending = (rec, self._pending[1], k1)
        _, p0, p1 = self._pending
        if rec.t[p1 - 1] - rec.t[p0] + self._dt(rec) >= self.batch_s - 1e-9:
            self.flush()

    @staticmethod
    def _dt(rec: Samples) -> float:
        """The sample spacing (s): the control period."""
        return rec.period_ticks / rec.physics_hz

    def flush(self) -> None:
        """Send the samples :meth:`log_samples` holds back (no-op when there are none)."""
        if self._pending is not None:
            rec, k0, k1 = self._pending
            self._pending = None
            self._send_samples(rec, k0, k1)

    def _send_samples(self, rec: Samples, k0: int, k1: int) -> None:
        """Send samples k0..k1-1 now: a few ``send_columns`` calls per entity."""
        ks = np.arange(k0, k1)
        m = k1 - k0
        n = self.n
        time = rr.TimeColumn(TIMELINE, duration=sim_time_ns(rec.t[k0:k1]))
        prev = np.maximum(ks - 1, 0)

        # --- the leader
        q_g = rec.q_g[k0:k1]
        R_g = rec.R_g[k0:k1]
        self._pose("world/leader/aircraft", time, q_g, self._leader_quats(rec, ks))
        self._trail("world/leader/trail", time, rec.q_g[prev], q_g)
        origins = np.repeat(q_g, 3, axis=0)
        vectors = self.frame_arrow_m * np.swapaxes(R_g, 1, 2).reshape(-1, 3)  # columns of R_g
        axis_colors = np.tile(
            np.array([[230, 40, 40], [40, 200, 40], [40, 90, 230]], np.uint8), (m, 1)
        )
        self._send(
            "world/leader/frame",
            time,
            rr.Arrows3D.columns(origins=origins, vectors=vectors, colors=axis_colors).partition(
                np.full(m, 3)
            ),
        )

        # --- the agents in the world
        q = rec.q[k0:k1]
        quats = self._agent_quats(rec, ks)
        for i in range(n):
            base = self.agent_path(i)
            self._pose(f"{base}/aircraft", time, q[:, i], quats[:, i])
            self._trail(f"{base}/trail", time, rec.q[prev, i], q[:, i])
            self._send(
                f"{base}/desired",
                time,
                rr.Points3D.columns(positions=rec.q_des[k0:k1, i]),
            )

        # --- graph links, coloured by the receiver's data age
        n_edges = len(self.receiver)
        if n_edges:
            a, b = q[:, self.receiver], q[:, self.neighbour]  # (m, E, 3)
            strips = np.stack([a, 0.5 * (a + b)], axis=2).reshape(-1, 2, 3)
            if rec.edge_age is not None:
                colors = age_colors(rec.edge_age[k0:k1], self.age_fresh_s, self.age_stale_s)
            else:
                colors = np.tile(np.array(NO_AGE_COLOR, np.uint8), (m, n_edges, 1))
            self._send(
                "world/links/graph",
                time,
                rr.LineStrips3D.columns(strips=strips, colors=colors.reshape(-1, 3)).partition(
                    np.full(m, n_edges)
                ),
            )
        ex = rec.extra
        if "leader_age_s" in ex:
            strips = np.stack([q, np.broadcast_to(q_g[:, None, :], q.shape)], axis=2)
            colors = age_colors(ex["leader_age_s"][k0:k1], self.age_fresh_s, self.age_stale_s)
            self._send(
                "world/links/leader",
                time,
                rr.LineStrips3D.columns(
                    strips=strips.reshape(-1, 2, 3), colors=colors.reshape(-1, 3)
                ).partition(np.full(m, n)),
            )

        # --- time series: one entity per quantity, the series of every agent side by side (one
        # send_columns call per quantity and batch, however many agents fly)
        lo, hi = self.info.speed_low_mps, self.info.speed_high_mps
        deg = DEG
        plots: dict[str, tuple[list[str], list[list[int]], list[Array]]] = {}

        def add(quantity: str, i: int, labels: list[str], values: Array) -> None:
            names, colors, columns = plots.setdefault(quantity, ([], [], []))
            names += [f"{self.ids[i]} {label}" for label in labels]
            colors += [self._shade(i, k, len(labels)) for k in range(len(labels))]
            columns.append(values.reshape(m, -1))

        for i in range(n):
            add("error_norm", i, ["|ζ|"], rec.zeta_norm[k0:k1, i])
            add("error_body", i, ["fwd", "right", "down"], rec.zeta_g[k0:k1, i])
            add("speed", i, ["s_d", "s"], np.column_stack([rec.s_d[k0:k1, i], rec.s[k0:k1, i]]))
            limits = [(label, v) for label, v in (("s_low", lo[i]), ("s_high", hi[i]))
                      if math.isfinite(v)]  # fmt: skip
            if limits:
                values = np.tile(np.array([v for _, v in limits], dtype=float), (m, 1))
                add("speed/limits", i, [label for label, _ in limits], values)
            for quantity, names, keys, scale in (
                ("airspeed", ["demand", "airspeed"], ["airspeed_demand_mps", "airspeed_mps"], 1),
                ("roll", ["cmd", "roll"], ["roll_cmd_rad", "roll_rad"], deg),
                ("pitch", ["cmd", "pitch"], ["pitch_cmd_rad", "pitch_rad"], deg),
                ("throttle", ["cmd"], ["throttle_cmd"], 1),
                ("wind", ["N", "E", "D"], ["wind_n_mps", "wind_e_mps", "wind_d_mps"], 1),
                ("estimate_error", ["error"], ["estimate_error_m"], 1),
            ):
                present = [
                    (label, key) for label, key in zip(names, keys, strict=True) if key in ex
                ]
                if present:
                    values = np.column_stack([ex[key][k0:k1, i] for _, key in present]) * scale
                    add(quantity, i, [label for label, _ in present], values)
            ages, labels = [], []
            if "leader_age_s" in ex:
                ages.append(ex["leader_age_s"][k0:k1, i])
                labels.append("← leader")
            if rec.edge_age is not None:
                for e in np.flatnonzero(self.receiver == i):
                    ages.append(rec.edge_age[k0:k1, e])
                    labels.append(f"← {self.ids[self.neighbour[e]]}")
            if ages:
                add("packet_age", i, labels, np.column_stack(ages))
        for quantity, (names, colors, columns) in plots.items():
            path = self.plot_path(quantity)
            self._style(path, names, colors)
            self._scalars(path, time, np.concatenate(columns, axis=1))
