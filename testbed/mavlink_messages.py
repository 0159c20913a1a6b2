"""An aircraft's state -> the fields of the MAVLink messages an ArduPlane vehicle streams: one
function per message, each returning a pymavlink message object (pack it with
``msg.pack(mav)`` for bytes, or ``mav.send(msg)`` on a connection, which numbers it with the
connection's own sequence counter).

Shared by the tlog writer (:mod:`testbed.telemetry.tlog`) and anything else that speaks
ArduPlane-like MAVLink (a vehicle server, a companion): it imports no model, no loop and no
telemetry, only pymavlink and :mod:`testbed.geodesy`, so any layer may use it. Inputs are SI,
positions and velocities in E (NED about the scenario's geodetic :class:`~testbed.geodesy.
Origin`, mapped by :class:`~testbed.geodesy.GeodeticE7`), angles in rad; a non-finite or absurd
input (a diverged aircraft) raises ValueError before a message is made.

Functions and their messages (what is modelled, what is fixed):

- :func:`heartbeat`: HEARTBEAT, MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_ARDUPILOTMEGA; by default
  base_mode custom | stabilize | manual input | armed (209, ArduPlane in FBWA), custom_mode 5
  (FLY_BY_WIRE_A), MAV_STATE_ACTIVE.
- :func:`global_position_int`: lat, lon (degE7), alt (mm MSL), relative_alt (mm above the
  origin = home), vx, vy, vz (cm/s NED, saturated to int16), hdg (cdeg, yaw in [0, 360)).
- :func:`attitude`: roll, pitch, yaw (rad, yaw wrapped to [-pi, pi)), body rates p, q, r.
- :func:`vfr_hud`: airspeed, horizontal groundspeed (m/s), heading (deg 0..359), throttle
  (% 0..100), alt (m MSL), climb (m/s up).
- :func:`gps_raw_int`: one GNSS fix; time_usec (us, the fix's epoch), fix_type 3 (3D), lat,
  lon, alt (MSL), vel (horizontal ground speed, cm/s), cog (course over ground, cdeg
  [0, 36000)), satellites_visible (:data:`GPS_SATELLITES`, fixed), eph/epv (HDOP/VDOP x 100,
  :data:`GPS_HDOP`/:data:`GPS_VDOP`, fixed: the GNSS model has no constellation geometry),
  h_acc, v_acc (mm), vel_acc (mm/s) as given (0 = not given); alt_ellipsoid, hdg_acc and yaw 0
  (not given). :func:`gps_raw_int_no_fix`: the same message with no fix (fix_type 1,
  GPS_FIX_TYPE_NO_FIX: a receiver without a fix; every other field 0 or its "unknown" value).
- :func:`sys_status`: the sensor bitmasks of :func:`sensor_bits` (or as given), battery voltage
  (mV), current (cA; -1 unknown), remaining (%; -1 not estimated), load (d%); the
  communication drop rate and error count as given (default 0), the other error counters 0.
- :func:`servo_output_raw`: port 0, servo1..3 = elevon left, elevon right, throttle PWM (us)
  of :func:`elevon_servo_pwm`, servo4..16 = 0 (no output assigned); time_usec = us since boot
  modulo 2**32 (the field is uint32, as ArduPilot's micros()).

Servo outputs (:func:`elevon_servo_pwm`): ArduPlane's elevon mixer on an X8 set up the usual way
(SERVO1_FUNCTION 77 elevon left, SERVO2_FUNCTION 78 elevon right, SERVO3_FUNCTION 70 throttle):
with the FBWA's aileron and elevator outputs in ArduPlane's scaled units (+-4500 = full
travel; aileron > 0 rolls right, elevator > 0 pitches up), ArduPlane/servos.cpp
``channel_function_mixer`` gives left = (elevator - aileron) x MIXING_GAIN and right = (elevator +
aileron) x MIXING_GAIN, each clipped to +-4500, MIXING_GAIN = 0.5 (its default); an angle channel
maps s to TRIM + s/4500 x (MAX - TRIM) above trim and TRIM + s/4500 x (TRIM - MIN) below, with
SRV_Channel's defaults MIN 1100, TRIM 1500, MAX 1900 us (arduplane_facts 1.5), not reversed
(PWM above trim = trailing edge up); the throttle (a range channel) maps 0..1 to SERVO3_MIN..MAX
= 1000..2000 us (SITL's plane.parm, arduplane_facts 1.1). In the testbed's aircraft interface
(aircraft/README.md: aileron +1 rolls right, elevator +1 is trailing edge down) ArduPlane's
elevator is minus ours, so left PWM = 1500 - 200 (elevator + aileron) and right PWM = 1500 - 200
(elevator - aileron) for normalised commands within +-1: the left elevon's deflection of the
airframe's mixer (left = elevator + aileron, trailing edge down) is -(PWM - 1500)/200 x 30 deg,
clipped by the airframe to +-30 deg (the PWM spans 1100..1900 us, +-60 deg of that scale, as the
mixer's +-4500 allows).

SYS_STATUS sensors (:func:`sensor_bits`; present = enabled, healthy unless said): 3D gyro and
accelerometer and the AHRS (the FBWA flies on attitude and body rates: an ideal IMU), GPS
(unhealthy during a GNSS outage), differential pressure (the pitot the airspeed comes from),
angular rate control and attitude stabilisation (FBWA), motor outputs, battery. Not modelled and
so not reported: the magnetometer, the barometer, an RC receiver (the sticks come as overrides).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink2

from testbed.geodesy import GeodeticE7

COMPONENT_ID = 1  # MAV_COMP_ID_AUTOPILOT1
FBWA_CUSTOM_MODE = 5  # ArduPlane's FLY_BY_WIRE_A
BASE_MODE_FBWA_ARMED = (
    mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    | mavlink2.MAV_MODE_FLAG_STABILIZE_ENABLED
    | mavlink2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    | mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
)
GPS_FIX_3D = mavlink2.GPS_FIX_TYPE_3D_FIX
GPS_SATELLITES = 10
"""satellites_visible: ArduPilot SITL's simulated GPS default (SIM_GPS1_NUMSATS 10,
arduplane_facts 6.1)."""
GPS_HDOP = 0.9
GPS_VDOP = 1.4
"""HDOP and VDOP reported (eph, epv = x 100): open-sky values of the order a u-blox M8 class
receiver reports with about ten satellites [U: an assumption, not from a source in the
repository; the GNSS model has no satellite geometry, its errors are set in metres]."""
MIXING_GAIN = 0.5  # ArduPlane MIXING_GAIN default
SERVO_MIN_US, SERVO_TRIM_US, SERVO_MAX_US = 1100, 1500, 1900  # SRV_Channel defaults
THROTTLE_MIN_US, THROTTLE_MAX_US = 1000, 2000  # SERVO3_MIN / MAX of SITL's plane.parm
BATTERY_VOLTAGE_V = 15.8
"""The motor model's battery (aircraft/Engines/motor_a40_12_kv610.xml ``maxvolts``, a 4S pack at
15.8 V nominal): JSBSim's brushless motor has no battery model, so the voltage never sags."""
MAX_TIME_S = (2**32 - 1) / 1000.0  # time_boot_ms is uint32 ms

_INT16_MAX = 32767
_UINT16_MAX = 65535
_FLOAT_LIMIT = 1e30  # float32 fields: anything beyond is not a state, it is a diverged run
_S = mavlink2  # the MAV_SYS_STATUS_* bits
SENSORS_PRESENT = (
    _S.MAV_SYS_STATUS_SENSOR_3D_GYRO | _S.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | _S.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE | _S.MAV_SYS_STATUS_SENSOR_GPS
    | _S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | _S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | _S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | _S.MAV_SYS_STATUS_AHRS | _S.MAV_SYS_STATUS_SENSOR_BATTERY
)  # fmt: skip
"""The SYS_STATUS sensors of a testbed X8 (see the module docstring)."""


def check_finite(*values: float) -> None:
    """ValueError unless every value is finite and below 1e30 in size (a float32 state)."""
    for v in values:
        if not (math.isfinite(v) and abs(v) < _FLOAT_LIMIT):
            raise ValueError(f"not a finite telemetry value: {values}")


def wrap_pi(angle: float) -> float:
    """Angle (rad) wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def saturate16(x: float) -> int:
    """x rounded and saturated to +-32767 (an int16 field)."""
    return max(-_INT16_MAX, min(_INT16_MAX, round(x)))


def boot_ms(t: float) -> int:
    """time_boot_ms of simulated time t (s): the vehicle boots at t = 0."""
    if not (math.isfinite(t) and 0.0 <= t <= MAX_TIME_S):
        raise ValueError(f"t must be a simulated time in [0, {MAX_TIME_S}] s, got {t}")
    return round(t * 1000.0)


def heartbeat(
    base_mode: int = BASE_MODE_FBWA_ARMED,
    custom_mode: int = FBWA_CUSTOM_MODE,
    system_status: int = mavlink2.MAV_STATE_ACTIVE,
) -> mavlink2.MAVLink_heartbeat_message:
    """HEARTBEAT of an ArduPilot fixed wing (default: armed, in FBWA)."""
    return mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_FIXED_WING, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode,
        custom_mode, system_status, 3,
    )  # fmt: skip


def global_position_int(
    geo: GeodeticE7, t: float, position_ned_m: Sequence[float],
    velocity_ned_mps: Sequence[float], yaw_rad: float,
) -> mavlink2.MAVLink_global_position_int_message:  # fmt: skip
    """GLOBAL_POSITION_INT at simulated time t (s) of a position (m) and velocity (m/s) in E
    and yaw (rad)."""
    north, east, down = (float(x) for x in position_ned_m)
    vn, ve, vd = (float(x) for x in velocity_ned_mps)
    yaw = float(yaw_rad)
    check_finite(north, east, down, vn, ve, vd, yaw)
    lat_e7, lon_e7, alt_mm, rel_mm = geo.encode(north, east, down)
    hdg = round(math.degrees(yaw) * 100.0) % 36000
    return mavlink2.MAVLink_global_position_int_message(
        boot_ms(t), lat_e7, lon_e7, alt_mm, rel_mm,
        saturate16(vn * 100.0), saturate16(ve * 100.0), saturate16(vd * 100.0), hdg,
    )  # fmt: skip


def attitude(
    t: float, euler_rad: Sequence[float], rates_rps: Sequence[float]
) -> mavlink2.MAVLink_attitude_message:
    """ATTITUDE at time t (s): roll, pitch, yaw (rad, relative to E) and body rates p, q, r
    (rad/s)."""
    roll, pitch, yaw = (float(x) for x in euler_rad)
    p, q, r = (float(x) for x in rates_rps)
    check_finite(roll, pitch, yaw, p, q, r)
    return mavlink2.MAVLink_attitude_message(boot_ms(t), roll, pitch, wrap_pi(yaw), p, q, r)


def vfr_hud(
    origin_alt_m: float, airspeed_mps: float, velocity_ned_mps: Sequence[float], yaw_rad: float,
    throttle: float, down_m: float,
) -> mavlink2.MAVLink_vfr_hud_message:  # fmt: skip
    """VFR_HUD from the airspeed (m/s), velocity in E (m/s), yaw (rad), throttle fraction
    (0..1, clipped) and the down position in E (m; alt is reported above sea level, the origin
    at ``origin_alt_m``)."""
    vn, ve, vd = (float(x) for x in velocity_ned_mps)
    air, yaw, thr, down = float(airspeed_mps), float(yaw_rad), float(throttle), float(down_m)
    check_finite(vn, ve, vd, air, yaw, thr, down)
    return mavlink2.MAVLink_vfr_hud_message(
        air, math.hypot(vn, ve), round(math.degrees(yaw)) % 360,
        round(100.0 * min(1.0, max(0.0, thr))), origin_alt_m - down, -vd,
    )  # fmt: skip


def gps_raw_int(
    geo: GeodeticE7, time_usec: int, position_ned_m: Sequence[float],
    velocity_ned_mps: Sequence[float], h_acc_m: float = 0.0, v_acc_m: float = 0.0,
    vel_acc_mps: float = 0.0,
) -> mavlink2.MAVLink_gps_raw_int_message:  # fmt: skip
    """GPS_RAW_INT of one 3D fix: its epoch ``time_usec`` (us, UNIX epoch as ArduPilot reports
    a GPS's own time, or since boot), the measured position (m) and velocity (m/s) in E, and
    the accuracy the receiver claims (1-sigma, m and m/s; 0 = not given)."""
    north, east, down = (float(x) for x in position_ned_m)
    vn, ve, _ = (float(x) for x in velocity_ned_mps)
    check_finite(north, east, down, vn, ve, h_acc_m, v_acc_m, vel_acc_mps)
    lat_e7, lon_e7, alt_mm, _ = geo.encode(north, east, down)
    vel = min(_UINT16_MAX - 1, round(100.0 * math.hypot(vn, ve)))
    cog = round(math.degrees(math.atan2(ve, vn)) * 100.0) % 36000
    return mavlink2.MAVLink_gps_raw_int_message(
        int(time_usec), GPS_FIX_3D, lat_e7, lon_e7, alt_mm, round(100 * GPS_HDOP),
        round(100 * GPS_VDOP), vel, cog, GPS_SATELLITES, 0, round(1000.0 * h_acc_m),
        round(1000.0 * v_acc_m), round(1000.0 * vel_acc_mps), 0, 0,
    )  # fmt: skip


def gps_raw_int_no_fix() -> mavlink2.MAVLink_gps_raw_int_message:
    """GPS_RAW_INT without a fix (a GNSS outage): time_usec 0, fix_type GPS_FIX_TYPE_NO_FIX,
    lat, lon, alt 0, eph, epv, vel and cog 65535 (unknown), satellites_visible 255 (unknown),
    the accuracies 0 (not given)."""
    u = _UINT16_MAX
    return mavlink2.MAVLink_gps_raw_int_message(
        0, mavlink2.GPS_FIX_TYPE_NO_FIX, 0, 0, 0, u, u, u, u, 255, 0, 0, 0, 0, 0, 0,
    )  # fmt: skip


def sensor_bits(gps_healthy: bool = True) -> tuple[int, int, int]:
    """(present, enabled, health) bitmasks of SYS_STATUS (:data:`SENSORS_PRESENT`; the GPS
    bit leaves ``health`` while ``gps_healthy`` is False, as in a GNSS outage)."""
    health = SENSORS_PRESENT
    if not gps_healthy:
        health &= ~mavlink2.MAV_SYS_STATUS_SENSOR_GPS
    return SENSORS_PRESENT, SENSORS_PRESENT, health


def sys_status(
    gps_healthy: bool = True, voltage_v: float | None = BATTERY_VOLTAGE_V,
    current_a: float | None = None, remaining_pct: int = -1, load_pct: float = 0.0,
    *, sensors: tuple[int, int, int] | None = None, drop_rate_comm: int = 0,
    errors_comm: int = 0,
) -> mavlink2.MAVLink_sys_status_message:  # fmt: skip
    """SYS_STATUS: the sensors of :func:`sensor_bits`, the battery voltage (V; None: unknown,
    sent as 65535), current (A, drawn from the battery: a negative one, a windmilling motor
    at idle, is sent as 0, an ESC does not charge; None: unknown, -1) and remaining charge (%;
    -1: not estimated), the processor load (%, sent in d%).

    ``sensors``: (present, enabled, health) bitmasks to send instead of :func:`sensor_bits`
    (``gps_healthy`` is then not used); ``drop_rate_comm``: the share of communication packets
    dropped (c%, clipped to 0..10000); ``errors_comm``: communication errors (clipped to
    0..65535)."""
    for v in (voltage_v, current_a, load_pct):
        if v is not None:
            check_finite(v)
    present, enabled, health = sensor_bits(gps_healthy) if sensors is None else sensors
    drop = max(0, min(10000, int(drop_rate_comm)))
    errors = max(0, min(_UINT16_MAX, int(errors_comm)))
    mv = _UINT16_MAX if voltage_v is None else max(0, min(_UINT16_MAX - 1, round(1000 * voltage_v)))
    ca = -1 if current_a is None else max(0, min(_INT16_MAX, round(100 * current_a)))
    load = max(0, min(1000, round(10 * load_pct)))
    return mavlink2.MAVLink_sys_status_message(
        present, enabled, health, load, mv, ca, int(remaining_pct), drop, errors, 0, 0, 0, 0,
    )  # fmt: skip


def _angle_pwm(scaled: float) -> int:
    """SRV_Channel's PWM of an angle output (scaled +-4500), default MIN/TRIM/MAX."""
    s = max(-4500.0, min(4500.0, scaled))
    if s >= 0:
        return round(SERVO_TRIM_US + s / 4500.0 * (SERVO_MAX_US - SERVO_TRIM_US))
    return round(SERVO_TRIM_US + s / 4500.0 * (SERVO_TRIM_US - SERVO_MIN_US))


def elevon_servo_pwm(aileron: float, elevator: float, throttle: float) -> tuple[int, int, int]:
    """(elevon left, elevon right, throttle) PWM (us) of the FBWA's normalised commands in the
    aircraft interface (aileron +1 rolls right, elevator +1 trailing edge down, throttle 0..1),
    through ArduPlane's elevon mixer (module docstring)."""
    check_finite(aileron, elevator, throttle)
    ail = 4500.0 * max(-1.0, min(1.0, aileron))  # ArduPlane's scaled aileron (roll right > 0)
    elev = -4500.0 * max(-1.0, min(1.0, elevator))  # ArduPlane's elevator (pitch up > 0)
    left = _angle_pwm((elev - ail) * MIXING_GAIN)
    right = _angle_pwm((elev + ail) * MIXING_GAIN)
    thr = max(0.0, min(1.0, throttle))
    return left, right, round(THROTTLE_MIN_US + thr * (THROTTLE_MAX_US - THROTTLE_MIN_US))


def servo_output_raw(t: float, pwm_us: Sequence[int]) -> mavlink2.MAVLink_servo_output_raw_message:
    """SERVO_OUTPUT_RAW, port 0, at time t (s): servo1.. as given (us; e.g.
    :func:`elevon_servo_pwm`), the rest of the 16 outputs 0."""
    if not (math.isfinite(t) and t >= 0.0):
        raise ValueError(f"t must be a simulated time >= 0 s, got {t}")
    raw = [int(x) for x in pwm_us] + [0] * (16 - len(pwm_us))
    return mavlink2.MAVLink_servo_output_raw_message(round(t * 1e6) % 2**32, 0, *raw)
