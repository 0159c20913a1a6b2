"""The local frame E and geodetic coordinates: the origin of E and the map between them.

E is a local tangent plane at the scenario origin (north, east, down; m). The map between E and
WGS-84 geodetic latitude, longitude (deg) and altitude above sea level (m) is the flat-earth
one, with the meridian and prime-vertical radii of curvature at the origin: linear, so its
inverse is exact up to float rounding, and accurate to centimetres over the few kilometres a
formation flies. Everything that turns positions in E into latitude and longitude (the JSBSim
adapter's initial conditions and state, the MAVLink broadcast codec, the tlog writer) uses it.

:class:`GeodeticE7` is the same map quantised to the integer fields of MAVLink's
GLOBAL_POSITION_INT (lat, lon in degE7; alt and relative_alt in mm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

WGS84_A = 6378137.0
"""WGS-84 semi-major axis, m."""
WGS84_E2 = 6.69437999014e-3
"""WGS-84 first eccentricity squared (dimensionless)."""


@dataclass(frozen=True)
class Origin:
    """Geodetic origin of E: latitude, longitude (deg, WGS-84) and altitude above sea level (m).

    The scenario's ``origin`` section (:class:`testbed.scenario.OriginSpec`) takes its defaults
    from these fields and becomes an ``Origin`` in :func:`testbed.assembly.params.origin`.
    """

    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0

    def radii(self) -> tuple[float, float]:
        """Meridian and prime-vertical radii of curvature at the origin (m)."""
        s2 = math.sin(math.radians(self.lat_deg)) ** 2
        n = WGS84_A / math.sqrt(1 - WGS84_E2 * s2)
        m = WGS84_A * (1 - WGS84_E2) / (1 - WGS84_E2 * s2) ** 1.5
        return m, n

    def to_geodetic(self, ned_m: Array) -> tuple[float, float, float]:
        """NED position (m) in E -> latitude, longitude (deg), altitude above sea level (m)."""
        m, n = self.radii()
        lat = self.lat_deg + math.degrees(ned_m[0] / m)
        lon = self.lon_deg + math.degrees(ned_m[1] / (n * math.cos(math.radians(self.lat_deg))))
        return lat, lon, self.alt_m - ned_m[2]

    def to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> Array:
        """Latitude, longitude (deg) and altitude above sea level (m) -> NED position (m) in E:
        the inverse of :meth:`to_geodetic`. (The vectorised copy in
        :class:`testbed.plants.aircraft_fleet.AircraftFleet` does the same arithmetic in the same
        order, so both give the same bits.)"""
        m, n = self.radii()
        north = math.radians(lat_deg - self.lat_deg) * m
        east = math.radians(lon_deg - self.lon_deg) * n * math.cos(math.radians(self.lat_deg))
        return np.array([north, east, self.alt_m - alt_m])


def ned_from_geodetic(origin: Origin, lat_deg: float, lon_deg: float, alt_m: float) -> Array:
    """Latitude, longitude (deg) and altitude above sea level (m) -> NED position (m) in E about
    ``origin`` (:meth:`Origin.to_ned`)."""
    return origin.to_ned(lat_deg, lon_deg, alt_m)


class GeodeticE7:
    """The integer geodetic fields of GLOBAL_POSITION_INT about an origin: lat, lon (degE7),
    alt (MSL, mm) and relative_alt (mm) of a NED position in E, with the flat-earth radii of
    :meth:`Origin.to_geodetic`. Shared by the state broadcast and the tlog writer."""

    def __init__(self, origin: Origin) -> None:
        m, n = origin.radii()
        self.e7_per_m_north = 1e7 * math.degrees(1.0 / m)
        self.e7_per_m_east = 1e7 * math.degrees(1.0 / (n * math.cos(math.radians(origin.lat_deg))))
        self.lat0_e7 = origin.lat_deg * 1e7
        self.lon0_e7 = origin.lon_deg * 1e7
        self.alt0_mm = round(origin.alt_m * 1000.0)

    def encode(self, north: float, east: float, down: float) -> tuple[int, int, int, int]:
        """(lat_e7, lon_e7, alt_mm, relative_alt_mm) of a position (m) in E; ValueError beyond
        +-90 deg latitude, +-180 deg longitude or the int32 mm altitude."""
        rel_mm = round(-down * 1000.0)
        lat_e7 = round(self.lat0_e7 + north * self.e7_per_m_north)
        lon_e7 = round(self.lon0_e7 + east * self.e7_per_m_east)
        alt_mm = self.alt0_mm + rel_mm
        if abs(lat_e7) > 900_000_000 or abs(lon_e7) > 1_800_000_000 or abs(alt_mm) >= 2**31:
            raise ValueError(f"position {[north, east, down]} m is outside the geodetic range")
        return lat_e7, lon_e7, alt_mm, rel_mm

    def north_east(self, lat_e7: int, lon_e7: int) -> tuple[float, float]:
        """The inverse for the horizontal position (m north, m east)."""
        return (
            (lat_e7 - self.lat0_e7) / self.e7_per_m_north,
            (lon_e7 - self.lon0_e7) / self.e7_per_m_east,
        )
