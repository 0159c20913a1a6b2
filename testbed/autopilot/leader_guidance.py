"""Guidance for an aircraft leader: an L1 path follower (like ArduPlane's AP_L1_Control) around a
closed polygon, with altitude and airspeed hold, producing FBWA stick commands.

- lateral: L1 waypoint tracking (arduplane_facts 3.2): L1 = zeta P V_g / pi, K = 4 zeta^2,
  eta = eta1 + eta2 with the 45 deg capture limit, a_lat = K V_g^2 sin(eta) / L1, bank
  phi_d = atan(a_lat / (g cos theta)) within the FBWA roll limit; a waypoint is passed when the
  along-track distance comes within L1 of its end (ArduPlane's turn distance);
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

Array = NDArray[np.float64]
G = 9.80665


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
    """L1 around ``waypoints`` (closed loop), holding ``altitude_m`` and ``airspeed_mps``."""

    def __init__(
        self,
        waypoints: Array,
        altitude_m: float,
        airspeed_mps: float,
        trim_pitch: float,
        trim_throttle: float,
        dt: float,
        params: LeaderGuidanceParams | None = None,
    ) -> None:
        self.wp = np.asarray(waypoints, dtype=float)
        self.segment = 0  # flying from wp[segment] to wp[segment + 1]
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
        a = self.wp[self.segment % len(self.wp)]
        b = self.wp[(self.segment + 1) % len(self.wp)]
        pos, vel = position[:2], velocity[:2]
        vg = max(float(np.hypot(*vel)), 0.1)
        zeta, period = p.NAVL1_DAMPING, p.NAVL1_PERIOD
        l1 = zeta * period * vg / math.pi
        track = (b - a) / np.linalg.norm(b - a)
        along = float(np.dot(pos - a, track))
        if np.linalg.norm(b - a) - along < l1:  # within the turn distance: next leg
            self.segment += 1
            return self.step(position, velocity, airspeed, theta)
        # ArduPlane's 2-D cross products in (north, east): x % y = x_n y_e - x_e y_n; the
        # cross-track error is positive to the left of the track, and a_lat > 0 turns right
        d = pos - a
        xtrack = float(d[0] * track[1] - d[1] * track[0])
        eta2 = math.atan2(vel[0] * track[1] - vel[1] * track[0], float(np.dot(vel, track)))
        eta1 = math.asin(max(-0.7071, min(0.7071, xtrack / max(l1, 0.1))))
        eta = max(-math.pi / 2, min(math.pi / 2, eta1 + eta2))
        a_lat = 4 * zeta * zeta * vg * vg * math.sin(eta) / l1
        cos_t = math.cos(max(-1.047, min(1.047, theta)))
        roll = max(-p.roll_limit_rad, min(p.roll_limit_rad, math.atan(a_lat / (G * cos_t))))
        h, h_dot = -position[2], -velocity[2]
        pitch = self.trim_pitch + p.k_h * (self.altitude_m - h) - p.k_hdot * h_dot
        pitch = max(-p.pitch_limit_rad, min(p.pitch_limit_rad, pitch))
        thr = float(self.speed.step(self.airspeed_mps - airspeed, self.trim_throttle)[0])
        return roll, pitch, thr
