"""``testbed vehicles SCENARIO``: the scenario's JSBSim X8s served as ArduPlane-like MAVLink
vehicles, paced to the wall clock, and the flight written as a run directory.

The loop is the lockstep run's (:mod:`testbed.sim`, the aircraft assembler's plant, leader,
wind, GNSS and recorder), with the in-process sensing, law and middle loop taken out: the
followers' RC input is whatever RC_CHANNELS_OVERRIDE arrives (:mod:`.vehicle_blocks`), so the
controllers now run outside (``testbed companion``, or anything that speaks MAVLink). The
leader flies its path under its own guidance as in the lockstep run (ArduPlane in AUTO in the
paper) and is served too, in AUTO.

Endpoints: vehicle k (the leader k = 0, then the followers in scenario order) listens on UDP
``--bind`` (127.0.0.1) port ``--base-port`` + 10 k (14550, 14560, ...), as SITL instance k
does; ``--base-port 0`` lets the system choose free ports (printed). System ids as in the
tlogs (:mod:`testbed.telemetry.tlog`): follower i -> i + 1, the leader n + 1.

Every vehicle flies the Python FBWA (:class:`testbed.autopilot.fbwa.FBWA`, the reference of the
JSBSim-system one, which bakes its parameters into the FDM and could not take a PARAM_SET), one
per aircraft with its own parameters. The run directory (``--out``, default
``runs/NAME-vehicles[-k]``): summary.json (the true states' formation figures, as ``testbed
run``, plus a ``vehicles`` section: endpoints, message counts, pacing), timeseries.parquet,
scenario.yaml and ``tlog/<id>.tlog`` (every frame each vehicle sent and every valid one it
received, stamped with simulated time). It is written when the run ends: at ``--duration``,
the scenario's end, a crash, or Ctrl-C / SIGTERM (status ``stopped``).
"""

from __future__ import annotations

import math
import shutil
import signal
import socket
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from testbed.errors import ScenarioError
from testbed.signals import handling

DEFAULT_BASE_PORT = 14550  # ArduPilot SITL's first MAVLink UDP output
PORT_STEP = 10  # SITL instance k uses 14550 + 10 k
DEFAULT_BIND = "127.0.0.1"
OPTION = "testbed vehicles"


@dataclass
class ServeOptions:
    """The command line of ``testbed vehicles`` (see ``testbed vehicles --help``)."""

    scenario: str | None
    overrides: list[str] = field(default_factory=list)
    seed: int | None = None
    duration_s: float | None = None
    speed: float = 1.0
    base_port: int = DEFAULT_BASE_PORT
    bind: str = DEFAULT_BIND
    out_udp: str | None = None
    companion_sysid: int = 255
    out_dir: Path | None = None
    force: bool = False
    quiet: bool = False


def _bad(option: str, message: str) -> ScenarioError:
    return ScenarioError(option, None, message)


def _check_options(o: ServeOptions) -> tuple[str, int] | None:
    """Raise ScenarioError for a bad option; the ``--out-udp`` address or None."""
    if not (math.isfinite(o.speed) and o.speed > 0):
        raise _bad("--speed", f"{o.speed:g} must be a positive number (K x real time)")
    if not 0 <= o.base_port <= 65535:
        raise _bad("--base-port", f"{o.base_port} is not a UDP port (0..65535; 0: free ports)")
    if not 1 <= o.companion_sysid <= 255:
        raise _bad("--companion-sysid", f"{o.companion_sysid} is not a MAVLink system id (1..255)")
    if o.duration_s is not None and not (math.isfinite(o.duration_s) and o.duration_s > 0):
        raise _bad("--duration", f"{o.duration_s:g} must be a positive number of seconds")
    if o.out_udp is None:
        return None
    host, _, port = o.out_udp.rpartition(":")
    try:
        number = int(port)
        if not host or not 1 <= number <= 65535:
            raise ValueError
        addr = socket.getaddrinfo(host, number, socket.AF_INET, socket.SOCK_DGRAM)[0][4]
    except (ValueError, OSError):
        message = f"{o.out_udp!r} is not HOST:PORT of a reachable IPv4 host"
        raise _bad("--out-udp", message) from None
    return (addr[0], addr[1])


def bind_sockets(bind: str, base_port: int, names: list[str]) -> list[socket.socket]:
    """One non-blocking UDP socket per vehicle on ``bind``:``base_port`` + 10 k (port 0: any
    free port). ScenarioError (``--base-port`` / ``--bind``) for a port in use or a bad
    address; the sockets already bound are closed first."""
    socks: list[socket.socket] = []
    try:
        for k, name in enumerate(names):
            port = 0 if base_port == 0 else base_port + PORT_STEP * k
            if port > 65535:
                raise _bad("--base-port", f"{base_port} + {PORT_STEP} x {k} for {name} is beyond "
                           "port 65535")  # fmt: skip
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(s)
            try:
                s.bind((bind, port))
            except OSError as exc:
                if exc.errno in (98, 48):  # EADDRINUSE (Linux, BSD)
                    raise _bad("--base-port", f"UDP port {port} ({name}, vehicle {k}) on {bind} "
                               "is in use (another SITL or testbed vehicles?); choose another "
                               "--base-port") from None  # fmt: skip
                raise _bad("--bind", f"cannot bind {bind}:{port}: {exc.strerror or exc}") from None
            s.setblocking(False)
    except BaseException:
        for s in socks:
            s.close()
        raise
    return socks


@contextmanager
def _stop_signals(request_stop: Callable[[], None]) -> Iterator[None]:
    """SIGINT, SIGTERM, SIGHUP ask the loop to stop at its next I/O tick (the run directory is
    then written); a second SIGINT raises KeyboardInterrupt. Outside the main thread nothing
    changes."""
    names = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    asked = []

    def handler(signum: int, _frame: object) -> None:
        if asked and signum == signal.SIGINT:
            raise KeyboardInterrupt
        asked.append(signum)
        request_stop()

    with handling(names, handler):
        yield


def serve(o: ServeOptions, out: Callable[[str], None] = print) -> int:
    """Run ``testbed vehicles``; the exit code (0 completed or stopped, 1 crashed/diverged, 2
    bad input). Bad input raises ScenarioError before anything is bound or written."""
    out_addr = _check_options(o)
    from testbed.assembly.registry import plant_kind
    from testbed.build import load_and_build
    from testbed.scenario import resolve_scenario_path

    # the Python FBWA, last so that it wins (module doc: a set must reach the running FBWA)
    built = load_and_build(o.scenario, [*o.overrides, "autopilot.fbwa=python"], o.seed,
                           o.duration_s)  # fmt: skip
    sc = built.scenario
    source = str(resolve_scenario_path(o.scenario))
    if not plant_kind(sc.plant).aircraft:
        raise ScenarioError(source, "plant", f"{sc.plant!r} flies no aircraft, so there is no "
                            "vehicle to serve; testbed vehicles needs plant: jsbsim")  # fmt: skip
    from testbed.run_dir import out_dir_problem

    out_dir = o.out_dir if o.out_dir is not None else Path("runs") / f"{sc.name}-vehicles"
    problem = out_dir_problem(out_dir, o.force)
    if problem is not None:
        raise _bad("--out", f"{out_dir}: {problem}")
    ids = [a.id for a in sc.agents]
    flying_leader = sc.leader.kind == "aircraft"
    names = (["leader"] if flying_leader else []) + ids
    socks = bind_sockets(o.bind, o.base_port, names)
    try:
        return _serve_bound(o, built, socks, names, out_dir, out_addr, out)
    finally:
        for s in socks:
            s.close()


def _serve_bound(o: ServeOptions, built: Any, socks: list[socket.socket], names: list[str],
                 out_dir: Path, out_addr: tuple[str, int] | None,
                 out: Callable[[str], None]) -> int:  # fmt: skip
    import numpy as np

    from testbed import run_dir
    from testbed.assembly.params import fbwa_params
    from testbed.assembly.params import origin as origin_of
    from testbed.assembly.registry import plant_kind
    from testbed.autopilot.rc_override import RcOverrideDecoder
    from testbed.flightline.vehicle import MODE_AUTO, MODE_FBWA, MODE_STABILIZE, Vehicle
    from testbed.flightline.vehicle_blocks import Pacer, VehicleFBWABlock, VehicleIOBlock
    from testbed.flightline.vehicle_params import VehicleParams
    from testbed.runner import RunOutput, add_reports, summarise
    from testbed.sim import Simulation
    from testbed.telemetry.tlog import TlogWriter

    sc = built.scenario
    n = len(sc.agents)
    flying_leader = sc.leader.kind == "aircraft"
    parts = plant_kind(sc.plant).assemble()(built, True)
    if sc.faults:
        out(f"warning: {len(sc.faults)} fault(s) of the scenario are not served by testbed "
            "vehicles (only wind gusts act, through the wind model)")  # fmt: skip
    by_name = {b.name: b for b in parts.blocks}
    source = by_name["broadcast"].source if "broadcast" in by_name else None
    receiver = parts.handles.get("gps.receiver")
    io_hz = sc.autopilot_hz
    io_ticks = sc.period_ticks(io_hz)
    origin = origin_of(sc.origin)
    base = fbwa_params(sc.autopilot.params)
    control_hz = sc.rates_hz.control
    gps_hz = sc.gps_hz if sc.environment.gps is not None else 5.0
    defaults = {"HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "GPS_RAW_INT": gps_hz,
                "GLOBAL_POSITION_INT": control_hz, "ATTITUDE": control_hz, "VFR_HUD": control_hz,
                "SERVO_OUTPUT_RAW": 1.0, "RC_CHANNELS": 1.0, "SYSTEM_TIME": 1.0}  # fmt: skip
    messages: list[str] = []

    def log(line: str) -> None:
        messages.append(line)
        if not o.quiet:
            out(line)

    target = run_dir.resolved_out_dir(out_dir)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = run_dir._fresh_dir(target.parent, f".{target.name}.staging-", mark=True)
    (staging / run_dir.TLOG_DIR).mkdir()
    tlogs: list[TlogWriter] = []
    try:
        vehicles, fleet_index = [], []
        for k, name in enumerate(names):
            leader = flying_leader and k == 0
            i = n if leader else k - (1 if flying_leader else 0)
            sysid = i + 1
            w = TlogWriter(staging / run_dir.TLOG_DIR / f"{name}.tlog", sysid, origin)
            tlogs.append(w)
            params = VehicleParams(base, sysid, o.companion_sysid)
            modes = (MODE_AUTO,) if leader else (MODE_FBWA, MODE_STABILIZE)
            vehicles.append(Vehicle(name, socks[k], params, origin, io_hz=io_hz,
                                    default_rates_hz=defaults, mode=modes[0], modes=modes,
                                    out=out_addr, tlog=w, log=log))  # fmt: skip
            fleet_index.append(i)
        for v, s in zip(vehicles, socks, strict=True):
            host, port = s.getsockname()[:2]
            mode = "AUTO (its own guidance)" if v.mode == MODE_AUTO else "FBWA"
            out(f"vehicle {v.name}: udp {host}:{port}, system {v.system_id}, {mode}")
        if out_addr is not None:
            out(f"also sending to {out_addr[0]}:{out_addr[1]}")
        params_by_row = [None] * (n + flying_leader)
        for v, i in zip(vehicles, fleet_index, strict=True):
            params_by_row[i] = v.params

        def estimate(tick: int, t: float, bus: dict) -> tuple:
            if source is None:
                st = bus["aircraft"]
                return st.position_m, st.velocity_mps
            est_pos, est_vel, *_ = source.at(tick, t, bus)
            return est_pos, est_vel

        def gps(tick: int) -> tuple:
            fix = receiver.latest(tick)
            return fix.t_fix_s, fix.position, fix.velocity, fix.valid

        g = sc.environment.gps
        sigma = (0.0, 0.0, 0.0) if g is None else (g.position_sigma_m, g.vertical_sigma_m,
                                                   g.velocity_sigma_mps)  # fmt: skip
        pacer = Pacer(o.speed, io_ticks / sc.rates_hz.physics)
        pitot = getattr(by_name.get("sensing"), "airspeed", None)  # the followers' sensors

        def airspeed(st: Any) -> Any:
            """Airspeed (m/s) as each pitot reads it: the followers' sensor model of
            ``environment.airspeed`` (the leader's, and without one: the truth)."""
            if pitot is None:
                return st.airspeed_mps
            from testbed.environment.sensing import isa_density

            out = np.array(st.airspeed_mps, dtype=float)
            out[:n] = pitot.measure(out[:n], isa_density(sc.origin.alt_m - st.position_m[:n, 2]))
            return out

        fbwa = VehicleFBWABlock([(lambda p=p: p.fbwa) for p in params_by_row], io_ticks, io_hz)
        io = VehicleIOBlock(
            vehicles, fleet_index, pacer, io_ticks, estimate, gps if receiver is not None else None,
            sigma, leader_decoder=RcOverrideDecoder(system_id=n + 1) if flying_leader else None,
            leader_index=n if flying_leader else None, servos=lambda: fbwa.last,
            airspeed=airspeed,
        )  # fmt: skip
        dropped = {"broadcast", "sensing", "control", "middle_loop", "fbwa"}
        head = [b for b in parts.blocks if b.name not in dropped and b.name != "recorder"]
        blocks = [*head, io, parts.recorder, fbwa]
        sim = Simulation(parts.physics_hz, parts.n_ticks, parts.plant, blocks)
        out(f"{sc.name}: {sc.duration_s:g} s of flight at {o.speed:g}x real time "
            f"(Ctrl-C stops and writes {out_dir})")  # fmt: skip
        start = time.perf_counter()
        with _stop_signals(lambda: setattr(pacer, "stop_requested", True)):
            result = sim.run()
        wall = time.perf_counter() - start
        summary = summarise(built, result, parts.recorder, wall)
        add_reports(summary, sim.reports(parts.recorder), result)
        summary["vehicles"] = _vehicles_section(o, vehicles, socks, pacer, fbwa, messages)
        for w in tlogs:
            w.close()
        errors = {f"{run_dir.TLOG_DIR}/{Path(w.path).name}": w.error for w in tlogs if w.error}
        run_dir.write_run_dir(built, RunOutput(result, parts.recorder, summary), out_dir,
                              force=o.force, staged=staging, sink_errors=errors)  # fmt: skip
    except BaseException:
        for w in tlogs:
            w.close()
        shutil.rmtree(staging, ignore_errors=True)
        raise
    _print_end(summary, out_dir, out)
    return 0 if result.status in ("completed", "stopped") else 1


def _vehicles_section(o: ServeOptions, vehicles: list, socks: list, pacer: Any, fbwa: Any,
                      messages: list[str]) -> dict[str, Any]:  # fmt: skip
    """The summary's ``vehicles`` entry: the server's settings, each vehicle's endpoint, mode,
    counts and rates at the end, the pacing figures and the events logged."""
    from dataclasses import asdict

    rows = []
    for v, s in zip(vehicles, socks, strict=True):
        host, port = s.getsockname()[:2]
        rows.append({"name": v.name, "endpoint": f"udp:{host}:{port}", "system_id": v.system_id,
                     "mode": v.mode, "counters": asdict(v.counters),
                     "stream_rates_hz": v.rates()})  # fmt: skip
    return {"speed": o.speed, "companion_sysid": o.companion_sysid, "vehicles": rows,
            "pacing": pacer.stats.figures(), "fbwa_retunes": fbwa.retunes,
            "events": messages[-200:]}  # fmt: skip


def _print_end(summary: dict[str, Any], out_dir: Path, out: Callable[[str], None]) -> None:
    sec = summary["vehicles"]
    pace = sec["pacing"]
    out(f"status: {summary['status']} at {summary['sim_time_s']:.1f} s simulated, "
        f"{summary['wall_time_s']:.1f} s wall")  # fmt: skip
    late = pace["lateness_p99_ms"]
    out(
        f"pacing: {pace['ticks']} I/O ticks, {pace['overruns']} overruns, {pace['resyncs']} "
        f"resyncs, lateness p99 {late if late is None else round(late, 2)} ms, busy share "
        f"{pace['busy_share'] if pace['busy_share'] is None else round(pace['busy_share'], 3)}"
    )
    for row in sec["vehicles"]:
        c = row["counters"]
        out(f"{row['name']}: {c['messages_in']} messages in ({c['malformed']} malformed), "
            f"{c['frames_out']} out; overrides {c['overrides_accepted']} accepted, "
            f"{c['overrides_ignored_sysid'] + c['overrides_ignored_target']} ignored, "
            f"{c['override_timeouts']} timeouts")  # fmt: skip
    f = summary["formation"]
    rms = f["rms_position_error_m"]
    windows = {k: (None if x is None else round(x, 3))
               for k, x in f["rms_position_error_windows_m"].items()}  # fmt: skip
    out(f"formation: rms |zeta| {rms if rms is None else round(rms, 3)} m, windows {windows}")
    out(f"run directory: {out_dir}")


def main_error(exc: ScenarioError) -> int:
    """Print a bad-input error the CLI's way; exit code 2."""
    print(f"error: {exc}", file=sys.stderr)
    return 2
