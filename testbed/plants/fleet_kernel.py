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

The kernel is loaded when :class:`~testbed.plants.aircraft_fleet.AircraftFleet` is built (its
first access as a module attribute), compiled by numba (``cache=True``: compiled once per install,
then loaded from ``__pycache__``) or, in a run too short for numba to pay, interpreted with the
same bits (``TESTBED_KERNELS``, :mod:`testbed.arrays`); this module imports no numba.
"""

from __future__ import annotations

import math
from typing import Any

from testbed.arrays import KernelSet
from testbed.units import FT

KERNEL_SET = KernelSet(__name__)

RADIANS = math.pi / 180.0  # numpy's radians(x) is x * (pi / 180.0)
THETA_LIMIT = math.radians(85)  # as JSBSimAircraft.status

# raw (n, 17): the fleet's _PUBLISH_KEYS per aircraft (any layout); origin (6, n): lat0 (deg),
# lon0 (deg), alt0 (m), the meridian and prime-vertical radii m, n (m), cos(lat0); frozen (n,);
# outputs: position (n, 3) m in E, velocity (n, 3) m/s in E, airspeed (n,) m/s
# (codes of testbed.arrays.numba_signature: F read-only of any layout, O C-contiguous outputs)
PUBLISH_SIGNATURE = ("int64", "F2", "F2", "B1", "O2", "O2", "O1")


@KERNEL_SET.kernel(PUBLISH_SIGNATURE)
def publish_kernel(raw, origin, frozen, position, velocity, airspeed):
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


KERNEL_SET.unbind(globals())


def __getattr__(name: str) -> Any:
    """``publish_kernel``, compiled or interpreted as :func:`testbed.arrays.kernel_execution`
    says, on its first access (then a module attribute); AttributeError for anything else."""
    return KERNEL_SET.attribute(name)
