"""One served vehicle's MAVLink side: what an ArduPlane SITL instance says and accepts, over one
UDP endpoint. No simulation here: the server's I/O block (:mod:`.vehicle_blocks`) hands in the
state at simulated time t and takes out the RC input in force.

Endpoint: a non-blocking UDP socket bound to the vehicle's address. Like SITL, it answers
whoever talked to it last (the sender of the newest valid MAVLink message) and, when given,
also sends to a fixed ``out`` address. Datagrams are parsed with pymavlink (MAVLink 1 and 2);
one that holds no valid frame, a bad checksum or trailing garbage is counted in ``malformed``
and dropped, never raised.

Time: the vehicle's clock is the simulated time t of the loop (s; ``time_boot_ms`` = t in ms,
SYSTEM_TIME's Unix time = :data:`testbed.telemetry.tlog.EPOCH_US` + t), as SITL's boot clock is
its simulated time. The RC override timeout runs on this clock too.

Streams (ArduPlane's grouping, ArduPlane/GCS_Mavlink.cpp stream tables): EXTENDED_STATUS (2):
SYS_STATUS, GPS_RAW_INT; RC_CHANNELS (3): SERVO_OUTPUT_RAW, RC_CHANNELS; POSITION (6):
GLOBAL_POSITION_INT; EXTRA1 (10): ATTITUDE; EXTRA2 (11): VFR_HUD; EXTRA3 (12): SYSTEM_TIME.
REQUEST_DATA_STREAM sets a group's rate (0 or start_stop = 0 stops it; ALL (0) sets every
group); MAV_CMD_SET_MESSAGE_INTERVAL sets one message's (interval us; -1 off; 0 the default),
answered with COMMAND_ACK. A rate above the I/O rate is served at the I/O rate.

Contents: the messages the tlogs log too (HEARTBEAT, GLOBAL_POSITION_INT, ATTITUDE, VFR_HUD,
GPS_RAW_INT, SYS_STATUS, SERVO_OUTPUT_RAW) are made by :mod:`testbed.mavlink_messages`, so a
vehicle and a tlog say the same thing: SERVO_OUTPUT_RAW is ArduPlane's elevon mix (servo1 left
elevon, servo2 right elevon, servo3 throttle) of the FBWA's outputs; GPS_RAW_INT its fixed
satellite count and HDOP/VDOP, time_usec the fix's epoch in us since boot, and a no-fix message
while the receiver has none. SYS_STATUS reports ArduPlane's default sensor set (below) with the
RC receiver healthy while an override is in force, battery voltage unknown, and the share and
count of malformed datagrams as the communication drop rate and errors. RC_CHANNELS (the RC
input in force), SYSTEM_TIME, AUTOPILOT_VERSION, PARAM_VALUE, COMMAND_ACK and TIMESYNC are the
vehicle's own.

RC_CHANNELS_OVERRIDE (arduplane_facts.md 5): taken only from system ``SYSID_MYGCS`` (default
255) and for this vehicle's system id (MAVLink routing delivers a targeted message to its
target only); channel value 65535 leaves a channel as it is, 0 releases it, anything else
overrides it and restarts its timer. An override older than RC_OVERRIDE_TIME (default 3 s; < 0
never expires; 0 disables overrides) lapses and the channel returns to its trim, where a
receiver's sticks rest: RC1/RC2_TRIM (centred: wings level) and RC3_TRIM for the throttle
(default 1500 us, RCx_TRIM's firmware default, arduplane_facts.md 1.1: half throttle, the X8
keeps flying; SITL's parameter file sets 1000 us, motor off, and the FBWA then glides). The
same RC input is in force before the first override. ArduPlane's throttle failsafe
(THR_FS_VALUE, the 1 s RC-lost timer, FS_SHORT_ACTN) is not modelled.
"""

from __future__ import annotations

import math
import os
import socket
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink2

from testbed import mavlink_messages as msgs
from testbed.flightline.vehicle_params import VehicleParams
from testbed.geodesy import GeodeticE7, Origin
from testbed.mavlink_messages import COMPONENT_ID
from testbed.telemetry.tlog import EPOCH_US, TlogWriter

Array = NDArray[np.float64]

# ArduPlane's mode numbers (custom_mode of HEARTBEAT; ArduPlane/mode.h)
MODE_MANUAL, MODE_STABILIZE, MODE_FBWA, MODE_AUTO = 0, 2, 5, 10
MODE_NAMES = {MODE_STABILIZE: "STABILIZE", MODE_FBWA: "FBWA", MODE_AUTO: "AUTO"}
_F = mavlink2
# ArduPlane's HEARTBEAT base_mode (ArduPlane/GCS_Mavlink.cpp): custom mode enabled, stabilize for
# FBWA and STABILIZE, guided + stabilize for AUTO, manual input, armed (in flight).
_BASE = _F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | _F.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
BASE_MODE = {
    MODE_STABILIZE: _BASE | _F.MAV_MODE_FLAG_STABILIZE_ENABLED,
    MODE_FBWA: _BASE | _F.MAV_MODE_FLAG_STABILIZE_ENABLED,
    MODE_AUTO: _BASE | _F.MAV_MODE_FLAG_STABILIZE_ENABLED | _F.MAV_MODE_FLAG_GUIDED_ENABLED,
}
ARMED = _F.MAV_MODE_FLAG_SAFETY_ARMED

STREAM_GROUPS: dict[int, tuple[str, ...]] = {
    _F.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "GPS_RAW_INT"),
    _F.MAV_DATA_STREAM_RC_CHANNELS: ("SERVO_OUTPUT_RAW", "RC_CHANNELS"),
    _F.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT",),
    _F.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    _F.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    _F.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME",),
}
STREAMED = ("HEARTBEAT", *(m for g in STREAM_GROUPS.values() for m in g))
MSG_IDS = {name: getattr(_F, f"MAVLINK_MSG_ID_{name}") for name in STREAMED}
REQUESTABLE = {**MSG_IDS, "AUTOPILOT_VERSION": _F.MAVLINK_MSG_ID_AUTOPILOT_VERSION}

# SYS_STATUS sensors: ArduPlane's MAVLINK_SENSOR_PRESENT_DEFAULT (ArduPlane/GCS_Mavlink.cpp)
# plus the GNSS receiver and the pitot the model has.
SENSORS = (
    _F.MAV_SYS_STATUS_SENSOR_3D_GYRO | _F.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | _F.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | _F.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
    | _F.MAV_SYS_STATUS_SENSOR_GPS | _F.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | _F.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | _F.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | _F.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | _F.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | _F.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | _F.MAV_SYS_STATUS_AHRS
    | _F.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
)  # fmt: skip

IGNORE_PWM = 65535  # RC_CHANNELS_OVERRIDE: leave the channel as it is (arduplane_facts 5.1)
RELEASE_PWM = 0  # ... release it to the RC radio
N_OVERRIDE = 8  # channels 1-8 (the model flies on 1-3)
MAX_DATAGRAM = 1400  # bytes of frames per datagram sent (below a typical MTU)
_U16 = 65535


@dataclass
class TelemetryState:
    """What the vehicle reports at simulated time ``t_s``: SI units, frame E (NED) about the
    scenario's origin, the body frame for rates.

    ``position_m``, ``velocity_mps``: the vehicle's own estimate (GLOBAL_POSITION_INT, as
    ArduPlane's EKF output); ``euler_rad`` roll, pitch, yaw; ``rates_rps`` p, q, r;
    ``airspeed_mps``; ``surfaces``: aileron, elevator (-1..1) and throttle (0..1) out of the
    FBWA; ``gps``: (fix time s, position m, velocity m/s, valid) of the newest GNSS fix.
    """

    t_s: float
    position_m: Array
    velocity_mps: Array
    euler_rad: Array
    rates_rps: Array
    airspeed_mps: float
    surfaces: tuple[float, float, float]
    gps: tuple[float, Array, Array, bool]
    gps_sigma_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """1-sigma horizontal, vertical position (m) and velocity (m/s) errors of the receiver."""


@dataclass
class Counters:
    """What a vehicle saw and did, for the summary and the tests."""

    datagrams_in: int = 0
    messages_in: int = 0
    malformed: int = 0
    frames_out: int = 0
    datagrams_out: int = 0
    send_errors: int = 0
    overrides_accepted: int = 0
    overrides_ignored_sysid: int = 0
    overrides_ignored_target: int = 0
    overrides_ignored_mode: int = 0
    override_timeouts: int = 0
    params_set: int = 0
    params_rejected: int = 0
    mode_changes: int = 0
    by_type: dict[str, int] = field(default_factory=dict)


class Vehicle:
    """One ArduPlane-like MAVLink vehicle on one UDP socket (module doc)."""

    def __init__(
        self,
        name: str,
        sock: socket.socket,
        params: VehicleParams,
        origin: Origin,
        *,
        io_hz: float,
        default_rates_hz: dict[str, float],
        mode: int = MODE_FBWA,
        modes: tuple[int, ...] = (MODE_FBWA, MODE_STABILIZE),
        out: tuple[str, int] | None = None,
        tlog: TlogWriter | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        """``sock``: bound, non-blocking; ``io_hz``: how often :meth:`service` is called
        (the fastest a stream can go); ``default_rates_hz``: message name -> rate at start
        (0 = off); ``modes``: the custom modes SET_MODE may choose (the first is the start);
        ``out``: an address always sent to; ``tlog``: every frame sent and every valid frame
        received is logged there at simulated time; ``log``: one-line events (overrides
        starting and lapsing, mode and parameter changes)."""
        self.name = name
        self.sock = sock
        self.params = params
        self.system_id = params.system_id
        self.io_hz = float(io_hz)
        self.mode = mode
        self.modes = modes
        self.out = out
        self.tlog = tlog
        self.log = log or (lambda _line: None)
        self.peer: tuple[str, int] | None = None
        self.counters = Counters()
        self._geo = GeodeticE7(origin)
        self._origin_alt_m = origin.alt_m
        self._mav = mavlink2.MAVLink(None, srcSystem=self.system_id, srcComponent=COMPONENT_ID)
        self._parser = self._new_parser()
        self._defaults = {m: float(default_rates_hz.get(m, 0.0)) for m in STREAMED}
        self._interval: dict[str, float | None] = {}
        self._due: dict[str, float] = {}
        for m in STREAMED:
            self._set_rate(m, self._defaults[m], 0.0)
        self._pending: list[bytes] = []  # frames to send at the next flush
        self._once: list[str] = []  # messages requested once (MAV_CMD_REQUEST_MESSAGE)
        self._override = np.zeros(N_OVERRIDE, dtype=np.int64)  # 0: no override on the channel
        self._override_t = np.full(N_OVERRIDE, -math.inf)
        self._override_live = False
        self._t = 0.0
        self.load_permille = 0  # SYS_STATUS load, set by the server (its loop's busy share)

    # --- the RC input in force ---------------------------------------------------------------

    def _live(self, ch: int, t: float) -> bool:
        """Channel ``ch`` (0-based) has an override in force at time t (arduplane_facts 5.2)."""
        timeout = self.params.rc_override_time_s
        if self._override[ch] == RELEASE_PWM or timeout == 0:
            return False
        return timeout < 0 or t - self._override_t[ch] <= timeout

    def rc_input_pwm(self, t: float) -> tuple[float, float, float]:
        """Roll, pitch, throttle PWM (us) the RC input gives at time t: the override where one
        is in force, else the channel's trim (RC1_TRIM, RC2_TRIM, RC3_TRIM)."""
        p = self.params
        trims = (p.fbwa.RC_TRIM_US, p.fbwa.RC_TRIM_US, p.throttle_trim_us)
        return tuple(float(self._override[c]) if self._live(c, t) else trims[c] for c in range(3))

    def fbwa_pwm(self, t: float) -> tuple[float, float, float]:
        """The PWM the FBWA flies on at time t: the RC input in FBWA; in STABILIZE the sticks
        are read as centred (wings level, level pitch) and only the throttle is taken."""
        roll, pitch, thr = self.rc_input_pwm(t)
        if self.mode == MODE_STABILIZE:
            trim = self.params.fbwa.RC_TRIM_US
            return (trim, trim, thr)
        return (roll, pitch, thr)

    def override_live(self, t: float) -> bool:
        """Any of channels 1-3 overridden at time t."""
        return any(self._live(c, t) for c in range(3))

    # --- receiving ---------------------------------------------------------------------------

    @staticmethod
    def _new_parser() -> mavlink2.MAVLink:
        parser = mavlink2.MAVLink(None)
        parser.robust_parsing = True
        return parser

    def poll(self, t: float) -> int:
        """Read and handle every datagram waiting on the socket (time t); the number read."""
        self._t = t
        count = 0
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return count
            except OSError:  # e.g. ICMP port unreachable reported on the socket: nothing to read
                return count
            count += 1
            self.handle_datagram(data, addr, t)

    def handle_datagram(self, data: bytes, addr: tuple[str, int], t: float) -> None:
        """Parse one datagram and handle its messages; a bad one is counted and dropped."""
        c = self.counters
        c.datagrams_in += 1
        try:
            msgs = self._parser.parse_buffer(data) or []
            bad = any(m.get_type() == "BAD_DATA" for m in msgs)
            residue = len(self._parser.buf) - self._parser.buf_index > 0
        except Exception:  # pymavlink raises assorted errors on hostile bytes
            msgs, bad, residue = [], True, False
        good = [m for m in msgs if m.get_type() != "BAD_DATA"]
        if bad or residue or not good:
            c.malformed += 1
            self._parser = self._new_parser()  # a partial frame must not join the next datagram
        for msg in good:
            c.messages_in += 1
            kind = msg.get_type()
            c.by_type[kind] = c.by_type.get(kind, 0) + 1
            self.peer = addr
            if self.tlog is not None:
                self.tlog.write_frame(t, bytes(msg.get_msgbuf()))
            try:
                self._handle(msg, t)
            except Exception as exc:  # a message whose fields make no sense: count, go on
                c.malformed += 1
                self.log(f"{self.name}: {kind} not handled ({type(exc).__name__}: {exc})")

    def _for_me(self, msg) -> bool:
        target = getattr(msg, "target_system", 0)
        return target in (0, self.system_id)

    def _handle(self, msg, t: float) -> None:
        kind = msg.get_type()
        if kind == "RC_CHANNELS_OVERRIDE":
            self._rc_override(msg, t)
        elif not self._for_me(msg):
            return
        elif kind == "PARAM_REQUEST_LIST":
            for i, _ in enumerate(self.params.names()):
                self._param_value(i)
        elif kind == "PARAM_REQUEST_READ":
            names = self.params.names()
            name = msg.param_id if msg.param_index < 0 else None
            index = names.index(name) if name in names else msg.param_index
            if 0 <= index < len(names):
                self._param_value(index)
        elif kind == "PARAM_SET":
            self._param_set(msg.param_id, float(msg.param_value))
        elif kind == "REQUEST_DATA_STREAM":
            rate = float(msg.req_message_rate) if msg.start_stop else 0.0
            groups = (
                STREAM_GROUPS.values()
                if msg.req_stream_id == _F.MAV_DATA_STREAM_ALL
                else (
                    [STREAM_GROUPS[msg.req_stream_id]] if msg.req_stream_id in STREAM_GROUPS else []
                )
            )
            for group in groups:
                for m in group:
                    self._set_rate(m, rate, t)
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(msg, t)
        elif kind == "SET_MODE":
            custom = msg.custom_mode if msg.base_mode & _F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else -1
            result = self._set_mode(custom)
            self._ack(msg, _F.MAVLINK_MSG_ID_SET_MODE, result)
        elif kind == "TIMESYNC" and msg.tc1 == 0:
            self._queue(self._mav.timesync_encode(round(t * 1e9), msg.ts1))

    def _rc_override(self, msg, t: float) -> None:
        c = self.counters
        if msg.get_srcSystem() != self.params.gcs_sysid:
            c.overrides_ignored_sysid += 1
            return
        if msg.target_system != self.system_id:
            c.overrides_ignored_target += 1
            return
        if self.mode not in (MODE_FBWA, MODE_STABILIZE):  # AUTO flies its own guidance
            c.overrides_ignored_mode += 1
            return
        c.overrides_accepted += 1
        if self.params.rc_override_time_s == 0:  # RC_OVERRIDE_TIME = 0 disables overrides
            return
        for ch in range(N_OVERRIDE):
            value = int(getattr(msg, f"chan{ch + 1}_raw"))
            if value == IGNORE_PWM:
                continue
            self._override[ch] = value
            self._override_t[ch] = t
        live = self.override_live(t)
        if live and not self._override_live:
            self.log(f"{self.name}: RC override from system {msg.get_srcSystem()} in force")
        self._override_live = live

    def _command(self, msg, t: float) -> None:
        cmd = msg.command
        p1, p2 = float(msg.param1), float(msg.param2)
        result = _F.MAV_RESULT_ACCEPTED
        if cmd == _F.MAV_CMD_SET_MESSAGE_INTERVAL:
            name = _name_of(int(p1), MSG_IDS)
            if name is None:
                result = _F.MAV_RESULT_DENIED
            elif p2 < 0:
                self._set_rate(name, 0.0, t)
            elif p2 == 0:
                self._set_rate(name, self._defaults[name], t)
            else:
                self._set_rate(name, 1e6 / p2, t)
        elif cmd == _F.MAV_CMD_REQUEST_MESSAGE:
            name = _name_of(int(p1), REQUESTABLE)
            if name is None:
                result = _F.MAV_RESULT_DENIED
            else:
                self._once.append(name)
        elif cmd == _F.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._once.append("AUTOPILOT_VERSION")
        elif cmd == _F.MAV_CMD_DO_SET_MODE:
            custom = int(p2) if int(p1) & _F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else -1
            result = self._set_mode(custom)
        elif cmd == _F.MAV_CMD_COMPONENT_ARM_DISARM:
            result = _F.MAV_RESULT_DENIED  # in flight: always armed in this model
        else:
            result = _F.MAV_RESULT_UNSUPPORTED
        self._ack(msg, cmd, result)

    def _ack(self, msg, command: int, result: int) -> None:
        """COMMAND_ACK of ``command`` to the sender of ``msg``."""
        self._queue(self._mav.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(),
                                                 msg.get_srcComponent()))  # fmt: skip

    def _set_mode(self, custom: int) -> int:
        if custom not in self.modes:
            return _F.MAV_RESULT_FAILED
        if custom != self.mode:
            self.counters.mode_changes += 1
            self.log(f"{self.name}: mode {MODE_NAMES.get(self.mode)} -> {MODE_NAMES.get(custom)}")
        self.mode = custom
        self._due["HEARTBEAT"] = self._t  # ArduPilot announces a new mode without waiting
        return _F.MAV_RESULT_ACCEPTED

    def _set_rate(self, name: str, rate_hz: float, t: float) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            self._interval[name] = None
            return
        self._interval[name] = 1.0 / min(rate_hz, self.io_hz)
        self._due[name] = t

    def stream_rate_hz(self, name: str) -> float:
        """The rate a message streams at now (Hz; 0 when off)."""
        interval = self._interval.get(name)
        return 0.0 if interval is None else 1.0 / interval

    def _param_value(self, index: int) -> None:
        names = self.params.names()
        name = names[index]
        self._queue(self._mav.param_value_encode(
            name.encode(), float(self.params.get(name)), _F.MAV_PARAM_TYPE_REAL32, len(names),
            index,
        ))  # fmt: skip

    def _param_set(self, name: str, value: float) -> None:
        names = self.params.names()
        if name not in names:
            self.counters.params_rejected += 1
            return  # ArduPilot ignores a set of a parameter it does not have
        why = self.params.set(name, value)
        if why is None:
            self.counters.params_set += 1
            self.log(f"{self.name}: {name} = {value:g}")
        else:
            self.counters.params_rejected += 1
            self.log(f"{self.name}: PARAM_SET refused: {why}")
        self._param_value(names.index(name))

    # --- sending -----------------------------------------------------------------------------

    def _queue(self, msg) -> None:
        frame = bytes(msg.pack(self._mav))
        self._mav.seq = (self._mav.seq + 1) % 256
        if self.tlog is not None:
            self.tlog.write_frame(self._t, frame)
        self._pending.append(frame)

    def service(self, state: TelemetryState) -> None:
        """At the state's time: note the override lapsing, queue the streams due and the
        requested messages, and send everything queued."""
        t = self._t = state.t_s
        live = self.override_live(t)
        if self._override_live and not live:
            self.counters.override_timeouts += 1
            self.log(f"{self.name}: RC override lapsed ({self.params.rc_override_time_s:g} s "
                     "without one, RC_OVERRIDE_TIME): sticks at trim")  # fmt: skip
        self._override_live = live
        for name in STREAMED:
            interval = self._interval[name]
            if interval is None or t + 1e-9 < self._due[name]:
                continue
            self._queue(self._encode(name, state))
            due = self._due[name] + interval
            self._due[name] = due if due > t else t + interval  # no burst after a stall
        for name in self._once:
            self._queue(self._encode(name, state))
        self._once.clear()
        self.flush()

    def flush(self) -> None:
        """Send the queued frames (datagrams of at most :data:`MAX_DATAGRAM` bytes) to the
        last peer and the ``out`` address; a send that fails is counted, never raised."""
        frames, self._pending = self._pending, []
        self.counters.frames_out += len(frames)
        targets = [a for a in (self.peer, self.out) if a is not None]
        if not frames or not targets:
            return
        chunks, chunk = [], b""
        for f in frames:
            if chunk and len(chunk) + len(f) > MAX_DATAGRAM:
                chunks.append(chunk)
                chunk = b""
            chunk += f
        chunks.append(chunk)
        for addr in dict.fromkeys(targets):
            for data in chunks:
                try:
                    self.sock.sendto(data, addr)
                    self.counters.datagrams_out += 1
                except OSError:
                    self.counters.send_errors += 1

    def _encode(self, name: str, s: TelemetryState):
        """The message ``name`` of state ``s``: the ones the tlogs log too come from
        :mod:`testbed.mavlink_messages` (one encoder per message), the rest are the vehicle's."""
        t = s.t_s
        yaw = float(s.euler_rad[2])
        if name == "HEARTBEAT":
            return msgs.heartbeat(BASE_MODE[self.mode] | ARMED, self.mode)
        if name == "GLOBAL_POSITION_INT":
            return msgs.global_position_int(self._geo, t, s.position_m, s.velocity_mps, yaw)
        if name == "ATTITUDE":
            return msgs.attitude(t, s.euler_rad, s.rates_rps)
        if name == "VFR_HUD":
            return msgs.vfr_hud(self._origin_alt_m, s.airspeed_mps, s.velocity_mps, yaw,
                                s.surfaces[2], s.position_m[2])  # fmt: skip
        if name == "GPS_RAW_INT":
            t_fix, pos, vel, valid = s.gps
            if not valid:
                return msgs.gps_raw_int_no_fix()
            return msgs.gps_raw_int(self._geo, round(t_fix * 1e6), pos, vel, *s.gps_sigma_m)
        if name == "SYS_STATUS":
            rc = _F.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
            health = SENSORS if self.override_live(t) else SENSORS & ~rc
            c = self.counters
            drop = 0 if c.datagrams_in == 0 else round(10000 * c.malformed / c.datagrams_in)
            return msgs.sys_status(
                voltage_v=None, load_pct=self.load_permille / 10.0,
                sensors=(SENSORS, SENSORS, health), drop_rate_comm=drop, errors_comm=c.malformed,
            )  # fmt: skip
        if name == "SERVO_OUTPUT_RAW":
            return msgs.servo_output_raw(t, msgs.elevon_servo_pwm(*s.surfaces))
        m = self._mav
        if name == "RC_CHANNELS":
            pwm = [round(x) for x in self.rc_input_pwm(t)]
            return m.rc_channels_encode(msgs.boot_ms(t), 3, *pwm, *([_U16] * 15), 255)
        if name == "SYSTEM_TIME":
            return m.system_time_encode(EPOCH_US + round(t * 1e6), msgs.boot_ms(t))
        if name == "AUTOPILOT_VERSION":
            caps = (_F.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | _F.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                    | _F.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)  # fmt: skip
            # 4.5.0, FIRMWARE_VERSION_TYPE_DEV: the parameter names served are 4.5+ names
            version = (4 << 24) | (5 << 16) | (0 << 8) | _F.FIRMWARE_VERSION_TYPE_DEV
            return m.autopilot_version_encode(caps, version, 0, 0, 0, b"\0" * 8, b"\0" * 8,
                                              b"\0" * 8, 0, 0, self.system_id)  # fmt: skip
        raise ValueError(f"no encoder for {name}")

    def rates(self) -> dict[str, float]:
        """Every streamed message's rate now (Hz)."""
        return {name: self.stream_rate_hz(name) for name in STREAMED}


def _name_of(msg_id: int, table: dict[str, int]) -> str | None:
    for name, i in table.items():
        if i == msg_id:
            return name
    return None
