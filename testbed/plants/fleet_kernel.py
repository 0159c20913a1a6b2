"""Compiled kernel (numba, nopython) of :meth:`testbed.plants.aircraft_fleet.AircraftFleet.publish`:
the conversion of the raw JSBSim properties of every aircraft to the SI state in E and the
flying check, in one call instead of some forty numpy calls on (n, 3) arrays.

The numpy code in :mod:`testbed.plants.aircraft_fleet` stays the reference
(``TESTBED_KERNELS=numpy``, :data:`testbed.arrays.KERNELS`); this kernel computes the same
values with the same floating-point operations in the same order, so the two agree bit for bit:
every operation is one IEEE subtraction, multiplication or comparison (numpy's ``radians(x)`` is
``x * (pi / 180)``), there is no sum that could be reordered or fused (no ``fastmath``), and
``error_model="numpy"`` keeps NaN and inf where numpy keeps them (tests/test_fleet_publish.py
checks the two on random and non-finite inputs).

This module imports numba: :class:`~testbed.plants.aircraft_fleet.AircraftFleet` imports it when
a fleet is built (``cache=True``: compiled once per install, then loaded from ``__pycache__``).
"""

from __future__ import annotations

import math

from numba import njit
from numba import types as nt

from testbed.units import FT

RADIANS = math.pi / 180.0  # numpy's radians(x) is x * (pi / 180.0)
THETA_LIMIT = math.radians(85)  # as JSBSimAircraft.status

# raw (n, 17): the fleet's _PUBLISH_KEYS per aircraft (any layout); origin (6, n): lat0 (deg),
# lon0 (deg), alt0 (m), the meridian and prime-vertical radii m, n (m), cos(lat0); frozen (n,);
# outputs: position (n, 3) m in E, velocity (n, 3) m/s in E, airspeed (n,) m/s
PUBLISH_SIGNATURE = nt.int64(
    nt.Array(nt.float64, 2, "A", readonly=True),
    nt.Array(nt.float64, 2, "A", readonly=True),
    nt.Array(nt.boolean, 1, "A", readonly=True),
    nt.Array(nt.float64, 2, "C"),
    nt.Array(nt.float64, 2, "C"),
    nt.Array(nt.float64, 1, "C"),
)


@njit(PUBLISH_SIGNATURE, cache=True, error_model="numpy", nogil=True)
def publish_kernel(raw, origin, frozen, position, velocity, airspeed):  # pragma: no cover - numba
    """Fill ``position``, ``velocity`` and ``airspeed`` from ``raw`` (JSBSim units: deg, m, ft/s,
    rad, rad/s, ft) and return 1 when every aircraft is flying or frozen, else 0 (the caller
    then finds out which aircraft failed and how). Flying: lat, lon, h, vt, phi, theta and p
    finite, gear/wow <= 0.5, h_agl > 0 ft, airspeed >= 3 m/s, |theta| <= 85 deg, |p| <= 20
    rad/s (:meth:`testbed.plants.jsbsim_aircraft.JSBSimAircraft.status`); -1 (nothing written)
    for inconsistent shapes."""
    n = raw.shape[0]
    if (
        raw.shape[1] < 17 or origin.shape[0] != 6 or origin.shape[1] != n or frozen.shape[0] != n
        or position.shape != (n, 3) or velocity.shape != (n, 3) or airspeed.shape[0] != n
    ):  # fmt: skip
        return -1
    every = 1
    for k in range(n):
        lat, lon, h = raw[k, 0], raw[k, 1], raw[k, 2]
        position[k, 0] = (lat - origin[0, k]) * RADIANS * origin[3, k]
        position[k, 1] = (lon - origin[1, k]) * RADIANS * origin[4, k] * origin[5, k]
        position[k, 2] = origin[2, k] - h
        velocity[k, 0] = FT * raw[k, 3]
        velocity[k, 1] = FT * raw[k, 4]
        velocity[k, 2] = FT * raw[k, 5]
        vt_mps = FT * raw[k, 12]
        airspeed[k] = vt_mps
        phi, theta, p = raw[k, 6], raw[k, 7], raw[k, 9]
        finite = (
            math.isfinite(lat) and math.isfinite(lon) and math.isfinite(h)
            and math.isfinite(raw[k, 12]) and math.isfinite(phi) and math.isfinite(theta)
            and math.isfinite(p)
        )  # fmt: skip
        flying = (
            finite and raw[k, 16] <= 0.5 and raw[k, 15] > 0.0 and vt_mps >= 3.0
            and abs(theta) <= THETA_LIMIT and abs(p) <= 20.0
        )  # fmt: skip
        if not (flying or frozen[k]):
            every = 0
    return every
