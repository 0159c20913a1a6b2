"""An independent numpy model of the X8's rigid-body dynamics, for validating the JSBSim models.

Written from the facts sheet (skywalker_x8_facts.md), not from the XML, so that linearising both
and comparing their modes catches unit, axis and sign errors in either. It is never used to fly.

State x = (u, v, w, p, q, r, phi, theta) in the body frame (m/s, rad/s, rad), flat earth, still
air; inputs (delta_e, delta_a, thrust N). Thrust is held at its trim value in the linearisation
(the propeller's speed dynamics are milliseconds, far faster than the five modes), and acts along
body x through the centre of gravity.

Rigid body (body axes, J with the product of inertia Ixz = int xz dm):
    m (u_dot + q w - r v) = X - m g sin(theta)
    m (v_dot + r u - p w) = Y + m g cos(theta) sin(phi)
    m (w_dot + p v - q u) = Z + m g cos(theta) cos(phi)
    J omega_dot + omega x J omega = (L, M, N)
    phi_dot = p + (q sin(phi) + r cos(phi)) tan(theta),  theta_dot = q cos(phi) - r sin(phi)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from testbed.units import STANDARD_GRAVITY_MPS2

Array = NDArray[np.float64]
G = STANDARD_GRAVITY_MPS2  # m/s^2
RHO = 1.225  # ISA sea level, kg/m^3


@dataclass(frozen=True)
class Airframe:
    """Mass (kg), inertia (kg m^2, Ixz = int xz dm), reference geometry (m^2, m)."""

    mass: float
    Ix: float
    Iy: float
    Iz: float
    Ixz: float
    S: float
    b: float
    c: float


# Coefficient functions: (alpha, beta, p_hat, q_hat, r_hat, de, da) -> body-axis force and
# moment coefficients (CX, CY, CZ, Cl, Cm, Cn).
AeroFn = Callable[[float, float, float, float, float, float, float], Array]

# Løw-Hansen et al. 2025, Table 1 and Table 8 (facts section 3).
LOWHANSEN_AIRFRAME = Airframe(3.364, 0.325, 0.140, 0.400, 0.029, 0.75, 2.10, 0.36)
LH = {
    "CD0": 0.058, "CDq": 0.480, "CD_CT": -0.217, "CDk1": -0.034, "CDk2": 0.225,
    "CL0": -0.077, "CLa": 2.573, "CLq": 17.119, "CLde": 1.369,
    "Cm0": 0.027, "Cma": -0.274, "Cmq": -1.608, "Cmde": -0.276,
    "CY0": 0.011, "CYb": -0.285, "CYp": -0.270, "CYr": 0.108, "CYda": 0.097,
    "Cl0": 0.007, "Clb": -0.108, "Clp": -0.313, "Clr": 0.037, "Clda": 0.102,
    "Cn0": -0.00063, "Cnb": 0.022, "Cnp": -0.009, "Cnr": -0.050, "Cnda": -0.007,
}  # fmt: skip


def lowhansen_aero(ct: float = 0.0) -> AeroFn:
    """Table 8 with the CL-based drag polar CD = CD0 + CDq q^ + CD_CT CT + CDk1 CL + CDk2 CL^2
    (the form of facts S10/S11) and stability-frame forces CX = -CD cos a + CL sin a,
    CZ = -CD sin a - CL cos a. ``ct`` is the propeller thrust coefficient, held at trim."""
    k = LH

    def aero(a, b, ph, qh, rh, de, da):
        CL = k["CL0"] + k["CLa"] * a + k["CLq"] * qh + k["CLde"] * de
        CD = k["CD0"] + k["CDq"] * qh + k["CD_CT"] * ct + k["CDk1"] * CL + k["CDk2"] * CL * CL
        CY = k["CY0"] + k["CYb"] * b + k["CYp"] * ph + k["CYr"] * rh + k["CYda"] * da
        Cl = k["Cl0"] + k["Clb"] * b + k["Clp"] * ph + k["Clr"] * rh + k["Clda"] * da
        Cm = k["Cm0"] + k["Cma"] * a + k["Cmq"] * qh + k["Cmde"] * de
        Cn = k["Cn0"] + k["Cnb"] * b + k["Cnp"] * ph + k["Cnr"] * rh + k["Cnda"] * da
        ca, sa = math.cos(a), math.sin(a)
        return np.array([-CD * ca + CL * sa, CY, -CD * sa - CL * ca, Cl, Cm, Cn])

    return aero


def derivatives(x: Array, de: float, da: float, thrust: float, frame: Airframe, aero: AeroFn):
    """x_dot of the rigid body for x = (u, v, w, p, q, r, phi, theta)."""
    u, v, w, p, q, r, phi, theta = x
    V = math.sqrt(u * u + v * v + w * w)
    a = math.atan2(w, u)
    b = math.asin(v / V)
    qbar = 0.5 * RHO * V * V
    C = aero(a, b, frame.b * p / (2 * V), frame.c * q / (2 * V), frame.b * r / (2 * V), de, da)
    S, m = frame.S, frame.mass
    X, Y, Z = qbar * S * C[0] + thrust, qbar * S * C[1], qbar * S * C[2]
    L, M, N = qbar * S * frame.b * C[3], qbar * S * frame.c * C[4], qbar * S * frame.b * C[5]
    J = np.array([[frame.Ix, 0, -frame.Ixz], [0, frame.Iy, 0], [-frame.Ixz, 0, frame.Iz]])
    om = np.array([p, q, r])
    om_dot = np.linalg.solve(J, np.array([L, M, N]) - np.cross(om, J @ om))
    st, ct_, sp, cp = math.sin(theta), math.cos(theta), math.sin(phi), math.cos(phi)
    return np.array([
        X / m - G * st - q * w + r * v,
        Y / m + G * ct_ * sp - r * u + p * w,
        Z / m + G * ct_ * cp - p * v + q * u,
        *om_dot,
        p + (q * sp + r * cp) * math.tan(theta),
        q * cp - r * sp,
    ])  # fmt: skip


@dataclass(frozen=True)
class ReferenceTrim:
    """Wings-level steady flight of the reference model (angles rad, thrust N)."""

    x: Array
    alpha: float
    beta: float
    phi: float
    de: float
    da: float
    thrust: float


def trim(V: float, frame: Airframe, aero: AeroFn) -> ReferenceTrim:
    """Level, straight flight at airspeed V: unknowns alpha, beta, phi, de, da, thrust."""

    def state(z):
        a, b, phi = z[:3]
        u, v, w = V * math.cos(a) * math.cos(b), V * math.sin(b), V * math.sin(a) * math.cos(b)
        ca, cb = math.cos(a) * math.cos(b), math.sin(phi) * math.sin(b)
        theta = math.atan2(cb + math.cos(phi) * math.sin(a) * math.cos(b), ca)
        return np.array([u, v, w, 0, 0, 0, phi, theta])

    def res(z):
        return derivatives(state(z), z[3], z[4], z[5], frame, aero)[:6]

    sol = least_squares(res, np.array([0.05, 0, 0, 0, 0, 5.0]), xtol=1e-14, ftol=1e-14)
    a, b, phi, de, da, T = sol.x
    return ReferenceTrim(state(sol.x), a, b, phi, de, da, T)


def linearise(tr: ReferenceTrim, frame: Airframe, aero: AeroFn, h: float = 1e-6) -> Array:
    """A = d x_dot / d x at the trim, by central differences (8 x 8)."""
    A = np.zeros((8, 8))
    for j in range(8):
        dx = np.zeros(8)
        dx[j] = h * max(1.0, abs(tr.x[j]))
        fp = derivatives(tr.x + dx, tr.de, tr.da, tr.thrust, frame, aero)
        fm = derivatives(tr.x - dx, tr.de, tr.da, tr.thrust, frame, aero)
        A[:, j] = (fp - fm) / (2 * dx[j])
    return A


@dataclass(frozen=True)
class Modes:
    """The five classic modes: (natural frequency rad/s, damping) pairs and real poles 1/s."""

    short_period: tuple[float, float]
    phugoid: tuple[float, float]
    dutch_roll: tuple[float, float]
    roll: float
    spiral: float


def classify(long_eigs: Array, lat_eigs: Array) -> Modes:
    """Name the modes from the longitudinal and lateral eigenvalues (rigid-body parts only).

    Longitudinal: two complex pairs, the faster is the short period. Lateral: one complex pair
    (Dutch roll) and two real poles, the faster is roll subsidence, the slower the spiral.
    """

    def pair(e):
        wn = abs(e)
        return float(wn), float(-e.real / wn)

    lc = sorted([e for e in long_eigs if e.imag > 1e-9], key=abs)
    if len(lc) < 2:  # short period may split into two real poles on a stiff airframe
        raise ValueError(f"longitudinal eigenvalues are not two oscillatory pairs: {long_eigs}")
    latc = [e for e in lat_eigs if e.imag > 1e-9]
    real = sorted([e.real for e in lat_eigs if abs(e.imag) <= 1e-9 and abs(e) > 1e-9])
    if len(latc) != 1 or len(real) < 2:
        raise ValueError(f"lateral eigenvalues not one pair and two real poles: {lat_eigs}")
    return Modes(pair(lc[-1]), pair(lc[0]), pair(latc[0]), float(real[0]), float(real[-1]))


def reference_modes(tr: ReferenceTrim, frame: Airframe, aero: AeroFn) -> Modes:
    """Modes of the reference model: longitudinal (u, w, q, theta), lateral (v, p, r, phi)."""
    A = linearise(tr, frame, aero)
    lon = [0, 2, 4, 7]
    lat = [1, 3, 5, 6]
    return classify(np.linalg.eigvals(A[np.ix_(lon, lon)]), np.linalg.eigvals(A[np.ix_(lat, lat)]))


PROP_D = 0.3556  # m, 14 in (facts 2.3)


def prop_ct(J: float) -> float:
    """Løw-Hansen 2025 thrust coefficient CT(J) of the 14x8 propeller (facts 2.3)."""
    return 0.1400 - 0.0300 * J - 0.2370 * J * J + 0.0847 * J**3


def thrust_coefficient(thrust: float, V: float) -> float:
    """CT at the propeller speed n that gives ``thrust`` (N) at airspeed V: T = rho n^2 D^4 CT."""

    def f(n):
        return RHO * n * n * PROP_D**4 * prop_ct(V / (n * PROP_D)) - thrust

    lo, hi = V / (0.83 * PROP_D), 1000.0  # CT > 0 needs J < 0.83
    for _ in range(100):  # bisection: f(lo) < 0 < f(hi)
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    n = 0.5 * (lo + hi)
    return prop_ct(V / (n * PROP_D))


def lowhansen_trim(V: float) -> tuple[ReferenceTrim, AeroFn, float]:
    """Trim of the Løw-Hansen model with its CD_CT drag term consistent with the trim thrust:
    fixed-point iteration on CT. Returns the trim, the aero function at that CT, and CT."""
    ct = 0.0
    for _ in range(50):
        aero = lowhansen_aero(ct)
        tr = trim(V, LOWHANSEN_AIRFRAME, aero)
        new = thrust_coefficient(tr.thrust, V)
        if abs(new - ct) < 1e-10:
            break
        ct = new
    return tr, aero, ct
