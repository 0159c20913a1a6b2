"""Guidance for an aircraft leader: L1 navigation like ArduPlane's AP_L1_Control around a closed
path, with altitude and airspeed hold, producing FBWA stick commands.

- lateral, two modes giving a lateral acceleration demand a_lat (m/s^2, > 0 turns right):
  - :class:`WaypointL1`, waypoint tracking around a polygon (arduplane_facts 3.2):
    L1 = zeta P V_g / pi, K = 4 zeta^2, eta = eta1 + eta2 with the 45 deg capture limit,
    a_lat = K V_g^2 sin(eta) / L1; a waypoint is passed when the along-track distance comes
    within L1 of its end (ArduPlane's turn distance);
  - :class:`PathL1`, tracking a path of lines and arcs (circle, figure-eight): lines as in
    waypoint tracking (but switching exactly at the end of the line, where an arc takes over
    tangentially), arcs with the loiter circle law (arduplane_facts 3.3): radial error e_r and
    outward speed r_dot through a PD with Kx = omega^2, Kv = 2 zeta omega, omega = 2 pi / P, plus
    the centripetal term v_t^2 / max(R/2, R + e_r);
- bank phi_d = atan(a_lat / (g cos theta)) within the FBWA roll limit (arduplane_facts 3.5);
- altitude: pitch target = trim pitch + k_h (h_ref - h) - k_hdot h_dot within the pitch limits;
- airspeed: throttle = trim throttle + PI on the airspeed error (the project's PID).

Positions in E (NED, m), angles in rad, speeds in m/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from testbed.autopilot.pid import PID, PIDGains
from testbed.units import STANDARD_GRAVITY_MPS2

Array = NDArray[np.float64]
G = STANDARD_GRAVITY_MPS2  # m/s^2


@dataclass(frozen=True)
class LeaderGuidanceParams:
    """NAVL1_* names where ArduPlane has them."""

    NAVL1_PERIOD: float = 17.0  # s
    NAVL1_DAMPING: float = 0.75
    roll_limit_rad: float = math.radians(30.0)
    pitch_limit_rad: float = math.radians(20.0)
    k_h: float = 0.03  # rad of pitch per m of altitude error
    k_hdot: float = 0.05  # rad of pitch per m/s of climb rate
    speed_kp: float = 0.08  # throttle per m/s of airspeed error
    speed_ki: float = 0.04


def _l1_accel(p: LeaderGuidanceParams, pos: Array, vel: Array, a: Array, track: Array,
              vg: float | None = None, d: Array | None = None) -> float:  # fmt: skip
    """Waypoint-mode a_lat (m/s^2) for the line through ``a`` along unit ``track`` (north-east).
    ``vg`` (the ground speed max(|vel|, 0.1), m/s) and ``d`` (pos - a, m): when the caller has
    them already."""
    if vg is None:
        vg = max(float(np.hypot(*vel)), 0.1)
    zeta, period = p.NAVL1_DAMPING, p.NAVL1_PERIOD
    l1 = zeta * period * vg / math.pi
    # ArduPlane's 2-D cross products in (north, east): x % y = x_n y_e - x_e y_n; the
    # cross-track error is positive to the left of the track, and a_lat > 0 turns right
    if d is None:
        d = pos - a
    xtrack = float(d[0] * track[1] - d[1] * track[0])
    eta2 = math.atan2(vel[0] * track[1] - vel[1] * track[0], float(np.dot(vel, track)))
    eta1 = math.asin(max(-0.7071, min(0.7071, xtrack / max(l1, 0.1))))
    eta = max(-math.pi / 2, min(math.pi / 2, eta1 + eta2))
    return 4 * zeta * zeta * vg * vg * math.sin(eta) / l1


class WaypointL1:
    """L1 waypoint navigation around a closed polygon ``waypoints`` (k, 2) north-east (m)."""

    def __init__(self, waypoints: Array, params: LeaderGuidanceParams) -> None:
        self.wp = np.asarray(waypoints, dtype=float)
        self.p = params
        self.segment = 0  # flying from wp[segment] to wp[segment + 1]
        # per leg k (wp[k] to wp[k + 1]): its start, length (m) and unit track (north-east),
        # computed when first flown (as each call used to, so a zero-length leg warns then)
        self._legs: list[tuple[Array, float, Array] | None] = [None] * len(self.wp)

    def _leg(self, k: int) -> tuple[Array, float, Array]:
        leg = self._legs[k]
        if leg is None:
            a = self.wp[k]
            b = self.wp[(k + 1) % len(self.wp)]
            length = float(np.linalg.norm(b - a))
            leg = self._legs[k] = (a, length, (b - a) / length)
        return leg

    def accel(self, pos: Array, vel: Array) -> float:
        """a_lat (m/s^2) from the horizontal position and velocity (north-east)."""
        vg = max(float(np.hypot(*vel)), 0.1)
        l1 = self.p.NAVL1_DAMPING * self.p.NAVL1_PERIOD * vg / math.pi
        legs = self._legs
        for _ in range(len(legs)):  # skip legs already within the turn distance
            a, length, track = legs[self.segment % len(legs)] or self._leg(self.segment % len(legs))
            d = pos - a
            if length - float(np.dot(d, track)) >= l1:
                break
            self.segment += 1
        return _l1_accel(self.p, pos, vel, a, track, vg, d)


class PathL1:
    """L1 tracking of a closed path of lines and arcs (:class:`~testbed.leaders.Segment`).

    Progress along the current piece is tracked incrementally (along-track distance on a line,
    swept angle on an arc), so a path that crosses itself (figure-eight) never jumps to the
    wrong branch, and a full circle is one piece.
    """

    def __init__(self, segments: list, params: LeaderGuidanceParams) -> None:
        self.segments = segments
        self.p = params
        self.index = 0
        self.progress = 0.0  # m along the current piece
        self._angle = self._start_angle()

    def _start_angle(self) -> float:
        seg = self.segments[self.index]
        if seg.turn == 0.0:
            return 0.0
        rv = seg.start_xy - seg.center_xy
        return math.atan2(rv[1], rv[0])

    def accel(self, pos: Array, vel: Array) -> float:
        """a_lat (m/s^2) from the horizontal position and velocity (north-east)."""
        p = self.p
        for _ in range(len(self.segments) + 1):
            seg = self.segments[self.index]
            if seg.turn == 0.0:
                track = np.array([math.cos(seg.heading), math.sin(seg.heading)])
                self.progress = float(np.dot(pos - seg.start_xy, track))
            else:
                rv = pos - seg.center_xy
                angle = math.atan2(rv[1], rv[0])
                swept = (angle - self._angle + math.pi) % (2 * math.pi) - math.pi
                self.progress += math.copysign(1.0, seg.turn) * swept / abs(seg.turn)
                self._angle = angle
            if self.progress < seg.length_m:
                break
            carry = self.progress - seg.length_m
            self.index = (self.index + 1) % len(self.segments)
            self._angle = self._start_angle()
            self.progress = carry if self.segments[self.index].turn != 0.0 else 0.0
        if seg.turn == 0.0:
            return _l1_accel(p, pos, vel, seg.start_xy, track)
        # Loiter circle law (arduplane_facts 3.3) on the arc's circle.
        direction = math.copysign(1.0, seg.turn)  # +1 clockwise (right turns)
        radius = 1.0 / abs(seg.turn)
        dist = max(float(np.hypot(*rv)), 1e-6)
        outward = rv / dist
        tangent = direction * np.array([-outward[1], outward[0]])
        e_r = dist - radius
        r_dot = float(np.dot(vel, outward))
        v_t = float(np.dot(vel, tangent))
        omega = 2 * math.pi / p.NAVL1_PERIOD
        a_pd = omega * omega * e_r + 2 * p.NAVL1_DAMPING * omega * r_dot
        if v_t < 0 and a_pd < 0:  # flying the wrong way round: never push outward
            a_pd = 0.0
        a_c = v_t * v_t / max(0.5 * radius, radius + e_r)
        return direction * (a_pd + a_c)


def rectangle_waypoints(
    length_m: float, width_m: float, center: tuple[float, float], clockwise: bool
) -> Array:
    """Corners (4, 2) north-east of a rectangle flown from its south-west (clockwise) corner."""
    n0, e0 = center
    h, w = length_m / 2, width_m / 2
    if clockwise:  # north along the west side, then east, south, west: right turns
        pts = [(n0 - h, e0 - w), (n0 + h, e0 - w), (n0 + h, e0 + w), (n0 - h, e0 + w)]
    else:
        pts = [(n0 - h, e0 + w), (n0 + h, e0 + w), (n0 + h, e0 - w), (n0 - h, e0 - w)]
    return np.array(pts, dtype=float)


class LeaderGuidance:
    """Lateral guidance ``lateral`` (:class:`WaypointL1` or :class:`PathL1`), holding
    ``altitude_m`` (above the origin) and ``airspeed_mps``."""

    def __init__(
        self,
        lateral: WaypointL1 | PathL1,
        altitude_m: float,
        airspeed_mps: float,
        trim_pitch: float,
        trim_throttle: float,
        dt: float,
        params: LeaderGuidanceParams | None = None,
    ) -> None:
        self.lateral = lateral
        self.altitude_m = altitude_m
        self.airspeed_mps = airspeed_mps
        self.trim_pitch = trim_pitch
        self.p = params or LeaderGuidanceParams()
        self.speed = PID(1, PIDGains(self.p.speed_kp, self.p.speed_ki, 0.0, 0.0, 1.0), dt)
        self.trim_throttle = trim_throttle

    def step(
        self, position: Array, velocity: Array, airspeed: float, theta: float
    ) -> tuple[float, float, float]:
        """(roll target, pitch target, throttle) from the leader's position and velocity (NED)."""
        p = self.p
        a_lat = self.lateral.accel(position[:2], velocity[:2])
        cos_t = math.cos(max(-1.047, min(1.047, theta)))
        roll = max(-p.roll_limit_rad, min(p.roll_limit_rad, math.atan(a_lat / (G * cos_t))))
        h, h_dot = -float(position[2]), -float(velocity[2])  # (the same IEEE operations)
        pitch = self.trim_pitch + p.k_h * (self.altitude_m - h) - p.k_hdot * h_dot
        pitch = max(-p.pitch_limit_rad, min(p.pitch_limit_rad, pitch))
        thr = float(self.speed.step(self.airspeed_mps - airspeed, self.trim_throttle)[0])
        return roll, pitch, thr
