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
sent by the middle loop (and a flying leader's guidance), byte for byte, with the stamp of the
firing that first saw them: their source is the companion's identity, the scenario's
``telemetry.mavlink`` (``companion_system_id`` 255, the GCS id ArduPilot accepts overrides from
by default, ``companion_component_id`` 190), the ids ``testbed companion`` sends as too.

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
GPS_RAW_INT           each GNSS fix of the aircraft's receiver (what the GNSS model measured,
                      not the truth), logged at the first control step that has it (5 Hz by
                      default: one per fix while the GNSS rate is at most the control rate):
                      time_usec = the fix's epoch (us since the Unix epoch, as ArduPilot gives a
                      GPS's own time), fix_type 3, lat, lon, alt (MSL), vel, cog, 10 satellites,
                      HDOP 0.9, VDOP 1.4 (fixed), h_acc / v_acc / vel_acc the GNSS model's 1-sigma
                      errors; none during a GNSS outage (no fix is made). Without a GNSS model
                      the true state once per GNSS period (``rates_hz.gps``), accuracies 0
SYS_STATUS            with each HEARTBEAT (1 Hz): sensors present/enabled/healthy as
                      :func:`testbed.mavlink_messages.sensor_bits` (GPS unhealthy during an
                      outage), battery 15.8 V (constant: the motor model's pack, no sag),
                      current = throttle position x motor current of JSBSim's brushless motor
                      (A, an ideal ESC), remaining -1 (no capacity model), load 0 (not modelled)
SERVO_OUTPUT_RAW      each control step, port 0: servo1 elevon left, servo2 elevon right, servo3
                      throttle (us), ArduPlane's elevon mixer of the FBWA's commands as the FDM
                      last received them (:func:`testbed.mavlink_messages.elevon_servo_pwm`);
                      servo4..16 0; time_usec = us since boot (uint32)
===================== ============================================================================

Order within a firing: HEARTBEAT, SYS_STATUS, GPS_RAW_INT, GLOBAL_POSITION_INT, ATTITUDE,
VFR_HUD, SERVO_OUTPUT_RAW, RC_CHANNELS_OVERRIDE. The messages that were logged before
GPS_RAW_INT, SYS_STATUS and SERVO_OUTPUT_RAW were added are byte-identical frames but for their
sequence numbers (and so CRCs), which count the new ones too. The encoders are
:mod:`testbed.mavlink_messages`, shared with anything else that speaks ArduPlane-like MAVLink.

Live output: :class:`UdpMavlinkOutput` sends, per aircraft and firing, one datagram holding the
frames just logged (no timestamps) to a ground station (QGroundControl and MAVProxy listen on
UDP 14550). It is off unless given to :class:`TlogBlock`; it is bounded and cannot stall or
break the run: a non-blocking socket, a datagram that cannot be sent is dropped and counted,
and nothing it does raises into the loop.

Use (the CLI wiring is the runner's; ``run_info``: :func:`testbed.assembly.telemetry.run_info`)::

    assembly = assemble(built)  # testbed.assembly: the loop and the model handles
    block = tlog_block(run_info(built), run_dir / "tlog", handles=assembly.handles)
    sim = assembly.simulation  # (+ udp=UdpMavlinkOutput() to tlog_block for a GCS)
    sim.add(block)  # after the middle loop: fires on control ticks and at the end
    with block:
        sim.run()

Reading: ``mavlogdump.py uav1.tlog`` (``--types GLOBAL_POSITION_INT,VFR_HUD``,
``--format csv``), ``mavflightmodes.py``, ``mavflighttime.py uav1.tlog`` (time in the air and
the distance flown, from GPS_RAW_INT), ``mavtogpx.py --type GPS_RAW_INT -- uav1.tlog`` (a GPX
track, one point per fix; without ``--type`` it adds every GLOBAL_POSITION_INT after the first
fix), ``mavsummarize.py``, ``MAVExplorer.py uav1.tlog``, or in Python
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
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink2

from testbed import bus as keys
from testbed import mavlink_messages as msgs
from testbed.geodesy import GeodeticE7, Origin
from testbed.mavlink_frames import MessageLayout
from testbed.mavlink_messages import (  # noqa: F401 (re-exported: their home was here)
    BASE_MODE_FBWA_ARMED,
    COMPONENT_ID,
    FBWA_CUSTOM_MODE,
    MAX_TIME_S,
)
from testbed.sim import Bus
from testbed.telemetry.info import RunInfo

Array = NDArray[np.float64]

EPOCH_UNIX_S = 1_546_300_800  # 2019-01-01T00:00:00Z
EPOCH_US = EPOCH_UNIX_S * 1_000_000
"""Microseconds since the Unix epoch of simulated time t = 0."""
_STAMP = struct.Struct(">Q")
_LAYOUTS: dict[int, MessageLayout] = {}  # message id -> its wire layout (testbed.mavlink_frames)
_MSG_RC_OVERRIDE = mavlink2.MAVLINK_MSG_ID_RC_CHANNELS_OVERRIDE
_IGNORE_PWM = 65535


def stamp_us(t: float, epoch_us: int = EPOCH_US) -> int:
    """The tlog timestamp (us since the Unix epoch) of simulated time t (s)."""
    return epoch_us + round(t * 1e6)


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
        layout = _LAYOUTS.get(msg.id)
        if layout is None:  # a message of its own class: pymavlink's layout, CRC and trim
            layout = _LAYOUTS[msg.id] = MessageLayout(type(msg))
        mav = self._mav  # the frame pymavlink's msg.pack(mav) gives, without its overhead
        frame = layout.pack(mav.seq, mav.srcSystem, mav.srcComponent,
                            [getattr(msg, name) for name in layout.names])  # fmt: skip
        mav.seq = (mav.seq + 1) % 256  # pack() does not advance it; send() would
        self._write(stamp + frame)
        self.records += 1
        return frame

    def heartbeat(self, t: float) -> bytes:
        """HEARTBEAT: an armed ArduPilot fixed wing in FBWA (custom mode 5)."""
        return self._emit(t, msgs.heartbeat())

    def global_position_int(
        self, t: float, position_ned_m: Sequence[float], velocity_ned_mps: Sequence[float],
        yaw_rad: float,
    ) -> bytes:  # fmt: skip
        """GLOBAL_POSITION_INT of a position (m) and velocity (m/s) in E and yaw (rad)."""
        return self._emit(
            t, msgs.global_position_int(self._geo, t, position_ned_m, velocity_ned_mps, yaw_rad)
        )

    def attitude(self, t: float, euler_rad: Sequence[float], rates_rps: Sequence[float]) -> bytes:
        """ATTITUDE: roll, pitch, yaw (rad, relative to E) and body rates p, q, r (rad/s)."""
        return self._emit(t, msgs.attitude(t, euler_rad, rates_rps))

    def vfr_hud(
        self, t: float, airspeed_mps: float, velocity_ned_mps: Sequence[float], yaw_rad: float,
        throttle: float, down_m: float,
    ) -> bytes:  # fmt: skip
        """VFR_HUD from the airspeed (m/s), velocity in E (m/s), yaw (rad), throttle fraction
        (0..1, clipped) and the down position in E (m; alt is reported above sea level)."""
        return self._emit(
            t,
            msgs.vfr_hud(self.origin.alt_m, airspeed_mps, velocity_ned_mps, yaw_rad, throttle,
                         down_m),
        )  # fmt: skip

    def gps_raw_int(
        self, t: float, t_fix: float, position_ned_m: Sequence[float],
        velocity_ned_mps: Sequence[float], accuracy: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> bytes:  # fmt: skip
        """GPS_RAW_INT, logged at time t (s), of the fix measured at ``t_fix`` (s; its
        time_usec is that epoch in us since the Unix epoch, on the log's clock): measured
        position (m) and velocity (m/s) in E and the claimed 1-sigma accuracy (horizontal,
        vertical position in m, horizontal velocity in m/s; 0 = not given)."""
        self._stamp(t_fix)  # the same range check for the fix's epoch
        time_usec = self.epoch_us + round(t_fix * 1e6)
        return self._emit(
            t, msgs.gps_raw_int(self._geo, time_usec, position_ned_m, velocity_ned_mps, *accuracy)
        )

    def sys_status(
        self, t: float, gps_healthy: bool = True, current_a: float | None = None,
        voltage_v: float | None = msgs.BATTERY_VOLTAGE_V,
    ) -> bytes:  # fmt: skip
        """SYS_STATUS (:func:`testbed.mavlink_messages.sys_status`): the sensors, GPS health,
        battery voltage (V) and current (A; None: unknown)."""
        return self._emit(t, msgs.sys_status(gps_healthy, voltage_v, current_a))

    def servo_output_raw(self, t: float, pwm_us: Sequence[int]) -> bytes:
        """SERVO_OUTPUT_RAW (port 0) of the servo PWMs (us) at time t (s)."""
        return self._emit(t, msgs.servo_output_raw(t, pwm_us))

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


class GpsFixes(Protocol):
    """The newest fix of every receiver node (:class:`testbed.environment.sensors.gps.GpsFix`):
    (nodes,) epochs ``t_fix_s`` (s), (nodes, 3) ``position`` (m) and ``velocity`` (m/s) in E,
    (nodes,) ``valid``."""

    t_fix_s: NDArray[np.float64]
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    valid: NDArray[np.bool_]


class GpsSource(Protocol):
    """What the tlog reads of the run's GNSS receivers
    (:class:`testbed.environment.sensors.gps.GpsReceiver`, the handle ``gps.receiver``): node k
    is aircraft k. ``latest(tick)`` is called once per firing, after every other block of the
    tick (ticks never decrease), so it hands out the fixes the controllers already had."""

    def latest(self, tick: int) -> GpsFixes: ...

    @property
    def outage(self) -> NDArray[np.bool_]: ...


FDM_OUTPUT_PROPERTIES = (
    "fcs/aileron-cmd-norm", "fcs/elevator-cmd-norm", "fcs/throttle-cmd-norm",
    "fcs/throttle-pos-norm", "propulsion/engine/current-amperes",
)  # fmt: skip
"""What :class:`FdmOutputs` reads of each FDM: the FBWA's commands (the aircraft interface of
aircraft/README.md, written by either FBWA), the throttle actuator's output (the fraction of the
battery voltage across the motor) and the motor current (A) of JSBSim's brushless motor."""


class FdmOutputs:
    """The FBWA's surface and throttle commands and the battery current of each aircraft, read
    from its JSBSim FDM (``aircraft``: objects with an ``fdm``, the handle ``fleet.properties``).
    Read-only: it reads properties the FDM already computed.

    :meth:`read` -> per aircraft (aileron, elevator, throttle command, throttle position, motor
    current A); the battery current of an ideal ESC is throttle position x motor current (the
    X8 facts' cruise point: 22.5 A at 8.64 V of 15.8 V is 12.3 A from the battery)."""

    def __init__(self, aircraft: Sequence[Any]) -> None:
        self._getters = [
            [a.fdm.get_property_manager().get_node(name, False).get_double_value
             for name in FDM_OUTPUT_PROPERTIES]
            for a in aircraft
        ]  # fmt: skip

    def read(self) -> list[list[float]]:
        """(aileron, elevator, throttle, throttle position, motor current A) per aircraft."""
        return [[get() for get in row] for row in self._getters]


class TlogBlock:
    """Loop block: per aircraft, GLOBAL_POSITION_INT, ATTITUDE, VFR_HUD and its newest
    RC_CHANNELS_OVERRIDE frame to its :class:`TlogWriter`, HEARTBEAT every
    ``heartbeat_period_ticks`` (and at the first firing); optionally the same frames live over
    ``udp``. With the sources of a run (:func:`tlog_block` gives them all) also:

    - GPS_RAW_INT of every new fix of ``gps`` (a :class:`GpsSource`: receiver node k is
      aircraft k) the first time a firing sees it, stamped with that firing and time_usec =
      the fix's epoch; during a GNSS outage no fix is new, so none is logged. Without ``gps``
      but with ``gps_period_ticks``, the true state at the first firing of each GPS period (a
      perfect receiver, accuracy 0 = not given).
    - SYS_STATUS with each HEARTBEAT (``sys_status``): GPS unhealthy while the receiver is in an
      outage; battery current from ``fdm_outputs`` when given.
    - SERVO_OUTPUT_RAW with each new fleet state, from ``fdm_outputs`` (:class:`FdmOutputs`):
      the FBWA's commands through ArduPlane's elevon mixer
      (:func:`testbed.mavlink_messages.elevon_servo_pwm`).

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
        *,
        gps: GpsSource | None = None,
        gps_period_ticks: int | None = None,
        gps_accuracy: tuple[float, float, float] = (0.0, 0.0, 0.0),
        sys_status: bool = False,
        fdm_outputs: FdmOutputs | None = None,
    ) -> None:
        """``throttle_pwm_range_us``: RC_MIN/RC_MAX (us) that map a frame's throttle PWM to
        0..1 for aircraft without a middle-loop throttle (the leader). ``gps_accuracy``: the
        1-sigma accuracy GPS_RAW_INT claims (horizontal, vertical position in m, horizontal
        velocity in m/s)."""
        if period_ticks < 1 or heartbeat_period_ticks < 1:
            raise ValueError("period_ticks and heartbeat_period_ticks must be >= 1")
        if gps_period_ticks is not None and gps_period_ticks < 1:
            raise ValueError("gps_period_ticks must be >= 1")
        self.gps = gps
        self.gps_period_ticks = gps_period_ticks
        self.gps_accuracy = tuple(float(x) for x in gps_accuracy)
        self.sys_status = bool(sys_status)
        self.fdm_outputs = fdm_outputs
        self._last_fix = [math.nan] * len(writers)  # per aircraft: the epoch of its last fix
        self._last_gps_epoch = -1  # without a receiver: the last GPS period logged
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
        fixes = self._new_fixes(tick, t, fresh, positions, velocities)
        outage = None
        if self.gps is not None and heartbeat and self.sys_status:
            outage = self.gps.outage.tolist()
        fdm = None
        if self.fdm_outputs is not None and (fresh or heartbeat):
            fdm = self.fdm_outputs.read()
        for k, w in enumerate(self.writers):
            out: list[bytes] = []
            frame = frames[k] if k < len(frames) else None
            try:
                if heartbeat:
                    out.append(w.heartbeat(t))
                    if self.sys_status:
                        current = None if fdm is None else fdm[k][3] * fdm[k][4]
                        healthy = outage is None or k >= len(outage) or not outage[k]
                        out.append(w.sys_status(t, healthy, current))
                fix = fixes.get(k)
                if fix is not None:
                    out.append(w.gps_raw_int(t, fix[0], fix[1], fix[2], self.gps_accuracy))
                if fresh and k < n_aircraft:
                    pos, vel, euler = positions[k], velocities[k], eulers[k]
                    out.append(w.global_position_int(t, pos, vel, euler[2]))
                    out.append(w.attitude(t, euler, rates[k]))
                    thr = self._throttle(k, middle, frame)
                    out.append(w.vfr_hud(t, airspeeds[k], vel, euler[2], thr, pos[2]))
                    if fdm is not None:
                        ail, elev, thr_cmd = fdm[k][:3]
                        out.append(w.servo_output_raw(t, msgs.elevon_servo_pwm(ail, elev, thr_cmd)))
            except ValueError:
                self.skipped += 1
            if frame is not None and frame is not self._last_frames[k]:
                self._last_frames[k] = frame
                out.append(w.write_frame(t, frame))
            if self.udp is not None and out:
                self.udp.send(w.system_id, t, b"".join(out), force=heartbeat)
        return None

    def _new_fixes(
        self, tick: int, t: float, fresh: bool, positions: list, velocities: list
    ) -> dict[int, tuple[float, list[float], list[float]]]:
        """Aircraft k -> (epoch s, position, velocity) of a GNSS fix not logged yet."""
        out: dict[int, tuple[float, list[float], list[float]]] = {}
        if self.gps is not None:
            fix = self.gps.latest(tick)
            t_fix, valid = fix.t_fix_s.tolist(), fix.valid.tolist()
            pos, vel = fix.position.tolist(), fix.velocity.tolist()
            for k in range(min(len(self.writers), len(valid))):
                if valid[k] and t_fix[k] != self._last_fix[k]:
                    self._last_fix[k] = t_fix[k]
                    out[k] = (t_fix[k], pos[k], vel[k])
        elif self.gps_period_ticks is not None and fresh:
            epoch = tick // self.gps_period_ticks
            if epoch != self._last_gps_epoch:
                self._last_gps_epoch = epoch
                for k in range(min(len(self.writers), len(positions))):
                    out[k] = (t, positions[k], velocities[k])
        return out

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
    handles: Mapping[str, Any] | None = None,
) -> TlogBlock:
    """A :class:`TlogBlock` for every aircraft of a run with aircraft (``info.aircraft``: a
    ``plant: jsbsim`` scenario), writing ``<directory>/<name>.tlog`` (:func:`tlog_names`;
    ``directory=None``: live output only) at the control rate with a 1 Hz heartbeat and
    SYS_STATUS; aircraft k is system k + 1, positions about ``info.origin``. ``handles``: the
    run's model handles (:class:`testbed.assembly.Assembly`): GPS_RAW_INT from its
    ``gps.receiver`` (else from the true state at ``info.gps_period_ticks``), SERVO_OUTPUT_RAW
    and the battery current from its ``fleet.properties`` (else none, and the current unknown).
    Add it to the simulation (:meth:`testbed.sim.Simulation.add`) before running, and close it
    after."""
    if not info.aircraft:
        raise ValueError(f"telemetry logs need plant: jsbsim, not {info.plant!r}")
    handles = handles or {}
    origin = info.origin
    folder = None if directory is None else Path(directory)
    fleet = handles.get("fleet.properties")
    fdm = None if fleet is None else FdmOutputs(fleet)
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
    gps = handles.get("gps.receiver")
    return TlogBlock(
        writers,
        info.control_period_ticks,
        max(1, round(info.physics_hz)),
        udp=udp,
        throttle_pwm_range_us=(info.rc_min_us, info.rc_max_us),
        gps=gps,
        gps_period_ticks=info.gps_period_ticks or None,
        gps_accuracy=info.gps_accuracy if gps is not None else (0.0, 0.0, 0.0),
        sys_status=True,
        fdm_outputs=fdm,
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
