"""MAVLink telemetry logs (``.tlog``), one per aircraft, stamped with simulated time; optional
live output of the same frames over UDP to a ground station.

File format (what MAVProxy, Mission Planner and QGroundControl write, and what pymavlink's
``mavutil.mavlink_connection(path)`` / ``mavlogdump.py`` / MAVExplorer read): a sequence of
records, each an 8-byte big-endian unsigned timestamp (microseconds since the Unix epoch)
followed by one complete MAVLink 2 frame. No header, no index.

Timestamps (deterministic, no wall clock): a record written at simulated time t (s, = tick /
physics_hz) is stamped ``EPOCH_US + round(t * 1e6)`` with ``EPOCH_US`` = 2019-01-01T00:00:00Z
(1 546 300 800 s after the Unix epoch), so tools show a sane date and t = stamp - epoch. All
records of one firing share the stamp. ``time_boot_ms`` in GLOBAL_POSITION_INT and ATTITUDE is
``round(t * 1000)``: the aircraft "boots" at the start of the run. The same run gives
byte-identical files. (pymavlink reads the low 2 bits of a stamp as MAVProxy's link number,
``msg._link`` / ``mavlogdump.py --link``; stamps at multiples of 4 us, e.g. at 10 Hz, are link 0.)

Identities: each aircraft logs as MAVLink system ``system_id`` (follower i -> i + 1, the
target_system of its RC overrides; a flying leader, the last aircraft, -> n + 1), component 1
(the autopilot), with its own sequence counter. The RC_CHANNELS_OVERRIDE frames are logged as
sent by the middle loop (source system 255, the GCS id ArduPilot accepts overrides from,
component 190), byte for byte, with the stamp of the firing that first saw them.

Messages (frame E is NED about the scenario's geodetic :class:`Origin`, flat-earth map of
``Origin.to_geodetic``; quantisation as :mod:`testbed.environment.network.codec`):

===================== ============================================================================
HEARTBEAT             MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode custom | stabilize
                      | manual input | armed (209, as ArduPlane in FBWA), custom_mode 5 (FBWA),
                      MAV_STATE_ACTIVE; once per ``heartbeat_period_ticks`` (1 Hz)
GLOBAL_POSITION_INT   lat, lon (degE7), alt (mm above sea level), relative_alt (mm above the
                      origin = home), vx, vy, vz (cm/s NED, saturated to int16), hdg (cdeg, yaw
                      in [0, 360))
ATTITUDE              roll, pitch, yaw (rad; yaw wrapped to [-pi, pi)), rollspeed, pitchspeed,
                      yawspeed (body rates p, q, r, rad/s)
VFR_HUD               airspeed (m/s), groundspeed (horizontal |v|, m/s), heading (deg 0..359),
                      throttle (% 0..100: a follower's middle-loop throttle, otherwise the
                      throttle channel of its RC override frame), alt (m above sea level), climb
                      (-v_down, m/s)
RC_CHANNELS_OVERRIDE  the frame as sent (PWM us on channels 1-3, 65535 = ignore on 4-8)
===================== ============================================================================

Live output: :class:`UdpMavlinkOutput` sends, per aircraft and firing, one datagram holding the
frames just logged (no timestamps) to a ground station (QGroundControl and MAVProxy listen on
UDP 14550). It is off unless given to :class:`TlogBlock`; it is bounded and cannot stall or
break the run: a non-blocking socket, a datagram that cannot be sent is dropped and counted,
and nothing it does raises into the loop.

Use (the CLI wiring is the runner's; ``run_info``: :func:`testbed.assembly.telemetry.run_info`)::

    sim, rec = make_simulation(built)
    block = tlog_block(run_info(built), run_dir / "tlog")  # + udp=UdpMavlinkOutput() for a GCS
    sim.add(block)  # after the middle loop: fires on control ticks and at the end
    with block:
        sim.run()

Reading: ``mavlogdump.py uav1.tlog`` (``--types GLOBAL_POSITION_INT,VFR_HUD``,
``--format csv``), ``mavflightmodes.py``, ``MAVExplorer.py uav1.tlog``, or in Python
``mavutil.mavlink_connection("uav1.tlog")`` then ``recv_match()`` (``msg._timestamp``: s since
the Unix epoch). ``mavplayback.py uav1.tlog --out=127.0.0.1:14550`` streams a log to a ground
station; QGroundControl also replays a .tlog itself (Application Settings > General > Fly View >
"Show Telemetry Log Replay Status Bar", then Load Telemetry Log), Mission Planner from its
Telemetry Logs tab. Each file holds one aircraft; play several for the formation.
"""

from __future__ import annotations

import math
import os
import socket
import struct
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink2

from testbed import bus as keys
from testbed.geodesy import GeodeticE7, Origin
from testbed.sim import Bus
from testbed.telemetry.info import RunInfo

Array = NDArray[np.float64]

EPOCH_UNIX_S = 1_546_300_800  # 2019-01-01T00:00:00Z
EPOCH_US = EPOCH_UNIX_S * 1_000_000
"""Microseconds since the Unix epoch of simulated time t = 0."""
COMPONENT_ID = 1  # MAV_COMP_ID_AUTOPILOT1
FBWA_CUSTOM_MODE = 5  # ArduPlane's FLY_BY_WIRE_A
BASE_MODE_FBWA_ARMED = (
    mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    | mavlink2.MAV_MODE_FLAG_STABILIZE_ENABLED
    | mavlink2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    | mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
)
MAX_TIME_S = (2**32 - 1) / 1000.0  # time_boot_ms is uint32 ms
_INT16_MAX = 32767
_FLOAT_LIMIT = 1e30  # float32 fields: anything beyond is not a state, it is a diverged run
_STAMP = struct.Struct(">Q")
_MSG_RC_OVERRIDE = mavlink2.MAVLINK_MSG_ID_RC_CHANNELS_OVERRIDE
_IGNORE_PWM = 65535


def stamp_us(t: float, epoch_us: int = EPOCH_US) -> int:
    """The tlog timestamp (us since the Unix epoch) of simulated time t (s)."""
    return epoch_us + round(t * 1e6)


def _finite(*values: float) -> None:
    for v in values:
        if not (math.isfinite(v) and abs(v) < _FLOAT_LIMIT):
            raise ValueError(f"not a finite telemetry value: {values}")


def _wrap_pi(angle: float) -> float:
    """Angle (rad) wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _saturate16(x: float) -> int:
    return max(-_INT16_MAX, min(_INT16_MAX, round(x)))


def rc_throttle_pwm(frame: bytes) -> int | None:
    """Channel 3 (throttle, us) of a MAVLink 2 RC_CHANNELS_OVERRIDE frame; None if ``frame`` is
    not one or the channel is released (0) or ignored (65535). The CRC is not checked (the frames
    come from our own encoder)."""
    if len(frame) < 18 or frame[0] != 0xFD or frame[1] < 6:
        return None
    if frame[7] | (frame[8] << 8) | (frame[9] << 16) != _MSG_RC_OVERRIDE:
        return None
    (pwm,) = struct.unpack_from("<H", frame, 14)  # payload: chan1_raw, chan2_raw, chan3_raw, ...
    return None if pwm in (0, _IGNORE_PWM) else int(pwm)


class TlogWriter:
    """One aircraft's ``.tlog``: MAVLink 2 frames from ``system_id``, each after its timestamp.

    Every message method takes the simulated time t (s, 0 <= t < 49.7 days), writes one record
    and returns the frame's bytes (without the timestamp), e.g. to forward them live. Inputs are
    SI, frame E (NED about ``origin``). A non-finite or absurd input (a diverged aircraft) raises
    ValueError before anything is written; velocities beyond the int16 cm/s range saturate.

    ``path=None`` makes an encoder without a file (for live output only). Writes go through a
    ``buffer_bytes`` buffer; :meth:`close` (or the context manager) flushes and closes.

    A file that cannot be written (disk full, file-size limit) never raises into the caller:
    the first OSError is kept in ``error``, the file is closed and later records are only
    encoded (the frames still go to a live output). The log is then incomplete; the run that
    wrote it reports it (:meth:`testbed.telemetry.session.TelemetrySession.finish`).

    Attributes:
        system_id: MAVLink system id of the aircraft (1..255).
        records: records written (or encoded, without a file).
        path: the file (None without one).
        error: why the file could not be written, e.g. ``[Errno 28] No space left on device``
            (None while it is fine).
    """

    def __init__(
        self,
        path: str | os.PathLike[str] | None,
        system_id: int,
        origin: Origin,
        component_id: int = COMPONENT_ID,
        epoch_us: int = EPOCH_US,
        buffer_bytes: int = 1 << 16,
    ) -> None:
        if isinstance(system_id, bool) or not 1 <= int(system_id) <= 255:
            raise ValueError(f"system_id must be a MAVLink system id in 1..255, got {system_id}")
        self.system_id = int(system_id)
        self.origin = origin
        self.epoch_us = int(epoch_us)
        self.records = 0
        self.path = None if path is None else Path(path)
        self._mav = mavlink2.MAVLink(None, srcSystem=self.system_id, srcComponent=component_id)
        self._geo = GeodeticE7(origin)  # the broadcast codec's geodetic map
        self._file = None
        self.error: str | None = None
        if self.path is not None:
            self._file = open(self.path, "wb", buffering=buffer_bytes)

    def _write(self, record: bytes) -> None:
        """Write one record to the file (if any and not failed); see ``error``."""
        if self._file is not None and self.error is None:
            try:
                self._file.write(record)
            except OSError as exc:
                self._fail(exc)

    def _fail(self, exc: OSError) -> None:
        """Keep the first write error and close the file (what is on disk stays)."""
        if self.error is None:
            self.error = str(exc) or type(exc).__name__
        try:
            self._file.close()  # flushes again, which fails too: the descriptor still closes
        except OSError:
            pass

    # --- records ---------------------------------------------------------------------------

    def _stamp(self, t: float) -> bytes:
        if not (math.isfinite(t) and 0.0 <= t <= MAX_TIME_S):
            raise ValueError(f"t must be a simulated time in [0, {MAX_TIME_S}] s, got {t}")
        return _STAMP.pack(self.epoch_us + round(t * 1e6))

    def write_frame(self, t: float, frame: bytes) -> bytes:
        """Log one complete MAVLink frame as it is (e.g. an RC override as sent) at time t."""
        self._write(self._stamp(t) + frame)
        self.records += 1
        return frame

    def _emit(self, t: float, msg: Any) -> bytes:
        stamp = self._stamp(t)
        frame = bytes(msg.pack(self._mav))
        self._mav.seq = (self._mav.seq + 1) % 256  # pack() does not advance it; send() would
        self._write(stamp + frame)
        self.records += 1
        return frame

    def heartbeat(self, t: float) -> bytes:
        """HEARTBEAT: an armed ArduPilot fixed wing in FBWA (custom mode 5)."""
        return self._emit(
            t,
            self._mav.heartbeat_encode(
                mavlink2.MAV_TYPE_FIXED_WING,
                mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                BASE_MODE_FBWA_ARMED,
                FBWA_CUSTOM_MODE,
                mavlink2.MAV_STATE_ACTIVE,
            ),
        )

    def global_position_int(
        self, t: float, position_ned_m: Sequence[float], velocity_ned_mps: Sequence[float],
        yaw_rad: float,
    ) -> bytes:  # fmt: skip
        """GLOBAL_POSITION_INT of a position (m) and velocity (m/s) in E and yaw (rad)."""
        north, east, down = (float(x) for x in position_ned_m)
        vn, ve, vd = (float(x) for x in velocity_ned_mps)
        yaw = float(yaw_rad)
        _finite(north, east, down, vn, ve, vd, yaw)
        lat_e7, lon_e7, alt_mm, rel_mm = self._geo.encode(north, east, down)
        hdg = round(math.degrees(yaw) * 100.0) % 36000
        return self._emit(
            t,
            self._mav.global_position_int_encode(
                round(t * 1000.0), lat_e7, lon_e7, alt_mm, rel_mm,
                _saturate16(vn * 100.0), _saturate16(ve * 100.0), _saturate16(vd * 100.0), hdg,
            ),
        )  # fmt: skip

    def attitude(self, t: float, euler_rad: Sequence[float], rates_rps: Sequence[float]) -> bytes:
        """ATTITUDE: roll, pitch, yaw (rad, relative to E) and body rates p, q, r (rad/s)."""
        roll, pitch, yaw = (float(x) for x in euler_rad)
        p, q, r = (float(x) for x in rates_rps)
        _finite(roll, pitch, yaw, p, q, r)
        return self._emit(
            t, self._mav.attitude_encode(round(t * 1000.0), roll, pitch, _wrap_pi(yaw), p, q, r)
        )

    def vfr_hud(
        self, t: float, airspeed_mps: float, velocity_ned_mps: Sequence[float], yaw_rad: float,
        throttle: float, down_m: float,
    ) -> bytes:  # fmt: skip
        """VFR_HUD from the airspeed (m/s), velocity in E (m/s), yaw (rad), throttle fraction
        (0..1, clipped) and the down position in E (m; alt is reported above sea level)."""
        vn, ve, vd = (float(x) for x in velocity_ned_mps)
        air, yaw, thr, down = float(airspeed_mps), float(yaw_rad), float(throttle), float(down_m)
        _finite(vn, ve, vd, air, yaw, thr, down)
        return self._emit(
            t,
            self._mav.vfr_hud_encode(
                air, math.hypot(vn, ve), round(math.degrees(yaw)) % 360,
                round(100.0 * min(1.0, max(0.0, thr))), self.origin.alt_m - down, -vd,
            ),
        )  # fmt: skip

    # --- file ------------------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        """True once closed (always False without a file)."""
        return self._file is not None and self._file.closed

    def flush(self) -> None:
        """Push the buffered records to the file (a failure goes to ``error``)."""
        if self._file is not None and not self._file.closed:
            try:
                self._file.flush()
            except OSError as exc:
                self._fail(exc)

    def close(self) -> None:
        """Flush and close the file (idempotent; a failure goes to ``error``)."""
        if self._file is not None and not self._file.closed:
            try:
                self._file.close()
            except OSError as exc:
                self._fail(exc)

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class UdpMavlinkOutput:
    """Live MAVLink to a ground station over UDP (e.g. QGroundControl or MAVProxy on 14550).

    :meth:`send` sends one datagram (the frames of one aircraft for one firing) from a
    non-blocking socket. It never blocks and never raises: a full socket buffer, an unreachable
    address or any other error drops the datagram (counted in ``dropped``). ``max_rate_hz``
    bounds the state datagrams per aircraft per SIMULATED second (deterministic; a run faster
    than real time sends faster in wall time, e.g. 3 aircraft at 10 Hz and 20x real time are
    600 datagrams of ~170 bytes per wall second); heartbeat datagrams (``force``) always go, so
    the ground station keeps the vehicles. None: every firing.

    The address is resolved when constructed (OSError for a bad host: a configuration error,
    raised before the run starts).

    Attributes:
        sent, dropped, limited: datagrams sent, dropped on an error, held back by the rate limit.
    """

    def __init__(
        self, host: str = "127.0.0.1", port: int = 14550, max_rate_hz: float | None = 10.0
    ) -> None:
        if max_rate_hz is not None and not (math.isfinite(max_rate_hz) and max_rate_hz > 0):
            raise ValueError(f"max_rate_hz must be > 0 or None, got {max_rate_hz}")
        family, kind, proto, _, addr = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0]
        self.address = addr
        self.max_rate_hz = max_rate_hz
        self._period = None if max_rate_hz is None else 1.0 / max_rate_hz
        self._sock = socket.socket(family, kind, proto)
        self._sock.setblocking(False)
        self._next: dict[int, float] = {}  # system id -> earliest t of its next state datagram
        self.sent = 0
        self.dropped = 0
        self.limited = 0

    def send(self, system_id: int, t: float, data: bytes, force: bool = False) -> bool:
        """Send ``data`` for ``system_id`` at simulated time t (s); True if it went out."""
        try:
            period = self._period
            if period is not None and not force and t < self._next.get(system_id, -math.inf):
                self.limited += 1
                return False
            self._sock.sendto(data, self.address)
            if period is not None:
                self._next[system_id] = t + period - 1e-9 * max(1.0, period)
            self.sent += 1
            return True
        except Exception:  # the loop must never see a network error
            self.dropped += 1
            return False

    def close(self) -> None:
        """Close the socket (idempotent)."""
        try:
            self._sock.close()
        except Exception:
            pass


class TlogBlock:
    """Loop block: per aircraft, GLOBAL_POSITION_INT, ATTITUDE, VFR_HUD and its newest
    RC_CHANNELS_OVERRIDE frame to its :class:`TlogWriter`, HEARTBEAT every
    ``heartbeat_period_ticks`` (and at the first firing); optionally the same frames live over
    ``udp``.

    ``writers[k]`` is aircraft k of ``bus["aircraft"]`` (followers 0..n-1, then a flying leader).
    Follower k's frame is ``bus["rc.frames"][k]``, the leader's ``bus["rc.frames.leader"][0]``;
    a frame is logged once, the first time the block sees it (the loop's final ``at_end`` call
    sees the frames of the last control step again and does not log them twice). The final
    call also does not repeat a tick or a fleet state already logged (a run that stopped early).
    Place the block after the middle loop (and leader guidance) so a control tick logs that
    tick's frames: adding it last (:meth:`testbed.sim.Simulation.add`) does.

    A message that cannot be encoded (a diverged aircraft: NaN or absurd values) is skipped and
    counted in ``skipped``; the block never stops the run. Call :meth:`close` after the run
    (closes writers and the UDP socket), or use the block as a context manager.
    """

    name = "tlog"
    sink = True  # only reads: left out of the summary's block counts
    at_end = True
    inputs: tuple[str, ...] = ()
    optional_inputs = (keys.AIRCRAFT, keys.RC_FRAMES, keys.RC_FRAMES_LEADER, keys.MIDDLE_LOOP)
    outputs: tuple[str, ...] = ()

    def __init__(
        self,
        writers: Sequence[TlogWriter],
        period_ticks: int,
        heartbeat_period_ticks: int,
        udp: UdpMavlinkOutput | None = None,
        throttle_pwm_range_us: tuple[float, float] = (1000.0, 2000.0),
    ) -> None:
        """``throttle_pwm_range_us``: RC_MIN/RC_MAX (us) that map a frame's throttle PWM to
        0..1 for aircraft without a middle-loop throttle (the leader)."""
        if period_ticks < 1 or heartbeat_period_ticks < 1:
            raise ValueError("period_ticks and heartbeat_period_ticks must be >= 1")
        self.writers = list(writers)
        self.period_ticks = int(period_ticks)
        self.heartbeat_period_ticks = int(heartbeat_period_ticks)
        self.udp = udp
        self.throttle_pwm_range_us = throttle_pwm_range_us
        self.skipped = 0
        self._last_tick = -1
        self._last_heartbeat: int | None = None
        self._last_state: object = None
        self._last_frames: list[bytes | None] = [None] * len(self.writers)

    def _throttle(self, k: int, middle: Any, frame: bytes | None) -> float:
        if middle is not None and k < len(middle.throttle):
            return float(middle.throttle[k])
        pwm = None if frame is None else rc_throttle_pwm(frame)
        if pwm is None:
            return 0.0
        lo, hi = self.throttle_pwm_range_us
        return (min(hi, max(lo, pwm)) - lo) / (hi - lo)

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        st = bus.get(keys.AIRCRAFT)
        if tick == self._last_tick or st is None:
            return None
        self._last_tick = tick
        last = self._last_heartbeat
        heartbeat = last is None or tick - last >= self.heartbeat_period_ticks
        if heartbeat:
            self._last_heartbeat = tick
        fresh = st is not self._last_state
        self._last_state = st
        frames = list(bus.get(keys.RC_FRAMES) or ()) + list(bus.get(keys.RC_FRAMES_LEADER) or ())
        middle = bus.get(keys.MIDDLE_LOOP)
        n_aircraft = len(st.position_m)
        # Python floats once per firing: cheaper than numpy scalars per field
        positions, velocities, eulers, rates, airspeeds = (
            (a.tolist() if fresh else [])
            for a in (st.position_m, st.velocity_mps, st.euler_rad, st.rates_rps, st.airspeed_mps)
        )
        for k, w in enumerate(self.writers):
            out: list[bytes] = []
            frame = frames[k] if k < len(frames) else None
            try:
                if heartbeat:
                    out.append(w.heartbeat(t))
                if fresh and k < n_aircraft:
                    pos, vel, euler = positions[k], velocities[k], eulers[k]
                    out.append(w.global_position_int(t, pos, vel, euler[2]))
                    out.append(w.attitude(t, euler, rates[k]))
                    thr = self._throttle(k, middle, frame)
                    out.append(w.vfr_hud(t, airspeeds[k], vel, euler[2], thr, pos[2]))
            except ValueError:
                self.skipped += 1
            if frame is not None and frame is not self._last_frames[k]:
                self._last_frames[k] = frame
                out.append(w.write_frame(t, frame))
            if self.udp is not None and out:
                self.udp.send(w.system_id, t, b"".join(out), force=heartbeat)
        return None

    def flush(self) -> None:
        """Flush every writer."""
        for w in self.writers:
            w.flush()

    def close(self) -> None:
        """Close the writers and the UDP output (idempotent)."""
        for w in self.writers:
            w.close()
        if self.udp is not None:
            self.udp.close()

    def __enter__(self) -> TlogBlock:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def tlog_names(info: RunInfo) -> list[str]:
    """File stems of the aircraft, in fleet order: the agent ids, then ``leader`` for a flying
    leader (``leader.aircraft`` if an agent is called ``leader`` in any case; ids have no dots).

    Raises ValueError when two stems differ only in case (one log would overwrite another on a
    file system that ignores case; the scenario's checks already refuse such ids)."""
    names = list(info.agent_ids)
    folded = {name.casefold() for name in names}
    if info.leader_kind == "aircraft":
        names.append("leader" if "leader" not in folded else "leader.aircraft")
    seen: dict[str, int] = {}
    for k, name in enumerate(names):
        first = seen.setdefault(name.casefold(), k)
        if first != k:
            raise ValueError(f"aircraft {names[first]!r} and {name!r} would share one tlog file")
    return names


def tlog_block(
    info: RunInfo,
    directory: str | os.PathLike[str] | None,
    udp: UdpMavlinkOutput | None = None,
) -> TlogBlock:
    """A :class:`TlogBlock` for every aircraft of a run with aircraft (``info.aircraft``: a
    ``plant: jsbsim`` scenario), writing ``<directory>/<name>.tlog`` (:func:`tlog_names`;
    ``directory=None``: live output only) at the control rate with a 1 Hz heartbeat; aircraft k
    is system k + 1, positions about ``info.origin``. Add it to the simulation
    (:meth:`testbed.sim.Simulation.add`) before running, and close it after."""
    if not info.aircraft:
        raise ValueError(f"telemetry logs need plant: jsbsim, not {info.plant!r}")
    origin = info.origin
    folder = None if directory is None else Path(directory)
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
    writers: list[TlogWriter] = []
    try:
        for k, name in enumerate(tlog_names(info)):
            path = None if folder is None else folder / f"{name}.tlog"
            writers.append(TlogWriter(path, k + 1, origin))
    except BaseException:
        for w in writers:
            w.close()
        raise
    return TlogBlock(
        writers,
        info.control_period_ticks,
        max(1, round(info.physics_hz)),
        udp=udp,
        throttle_pwm_range_us=(info.rc_min_us, info.rc_max_us),
    )


def verify_tlog(path: str | os.PathLike[str]) -> str | None:
    """Why the ``.tlog`` at ``path`` is not a complete log, or None when it is.

    Walks the records end to end (an 8-byte stamp, then a MAVLink 2 frame: start byte 0xFD,
    header, payload of the length it declares, CRC, signature when flagged), with stamps that
    never decrease, the last ending exactly at the end of the file. It does not check CRCs (a
    write cut short leaves a short last record, not a bad checksum); about 50 ms per MB, a
    fortieth of pymavlink's reader. An empty file is incomplete: a log starts with a heartbeat.
    """
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        return f"cannot be read: {exc.strerror or exc}"
    if not data:
        return "empty (no record)"
    size, pos, last, count = len(data), 0, 0, 0
    unpack = _STAMP.unpack_from
    while pos < size:
        if pos + 8 + 12 > size:
            return f"cut short: a partial record at byte {pos} after {count} records"
        (stamp,) = unpack(data, pos)
        if data[pos + 8] != 0xFD:
            return f"not a MAVLink 2 frame at byte {pos + 8} (record {count + 1})"
        end = pos + 20 + data[pos + 9] + (13 if data[pos + 10] & 1 else 0)
        if end > size:
            return f"cut short: record {count + 1} at byte {pos} ends past the end of the file"
        if stamp < last:
            return f"timestamps go back at record {count + 1} (byte {pos})"
        last, pos, count = stamp, end, count + 1
    return None
