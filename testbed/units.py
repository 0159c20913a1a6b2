"""Unit conversion factors and physical constants used across the package, defined once.

JSBSim works in imperial units (ft, slug, lbf); everything the testbed exposes is SI. Multiply by a
factor to go to SI (``FT * h_ft`` is metres), divide to go back (``h_m / FT`` is feet).
"""

from __future__ import annotations

import math

FT = 0.3048
"""Metres per international foot (exact by definition)."""

KG_PER_SLUG = 14.593902937
"""Kilograms per slug (1 lbf s^2 / ft)."""

LBF = 4.4482216152605
"""Newtons per pound-force (exact by definition)."""

DEG = 180.0 / math.pi
"""Degrees per radian."""

STANDARD_GRAVITY_MPS2 = 9.80665
"""Standard acceleration of gravity g0, m/s^2 (exact by definition; ArduPilot's
``GRAVITY_MSS``)."""
