"""Modes of a JSBSim aircraft about its trim, by finite differences of JSBSim's own dynamics.

The state x = (u, v, w, p, q, r, phi, theta) of the trimmed aircraft is perturbed through JSBSim's
initial-condition properties (run_ic keeps the motor speed and the actuator states settled at the
trim commands), JSBSim evaluates its dynamics there with integration suspended, and its body
accelerations give the columns of A; the Euler angle rates use the kinematic relations. The
longitudinal block (u, w, q, theta) and the lateral block (v, p, r, phi) give the five classic
modes through :func:`testbed.plants.x8_reference.classify`, in the same state basis as the
independent model. The dynamics are evaluated twice per point, so that quantities JSBSim derives
from the previous frame (the air-relative rates behind p-hat, q-hat, r-hat) belong to it.

(JSBSim's FGLinearization was tried first: its Vt-Alpha-Theta-Q derivatives gave a short period
10 % faster than both this linearisation and the independent model, and an all-zero row for the
brushless motor's speed, so it is not used here.)
"""

from __future__ import annotations

import math

import numpy as np

from testbed.plants.jsbsim_aircraft import IC, JSBSimAircraft, Trim, start_trimmed
from testbed.plants.x8_reference import Modes, classify
from testbed.units import FT

LONGITUDINAL = (0, 2, 4, 7)  # u, w, q, theta
LATERAL = (1, 3, 5, 6)  # v, p, r, phi


def _derivative(aircraft: JSBSimAircraft, x: np.ndarray) -> np.ndarray:
    u, v, w, p, q, r, phi, theta = x
    fdm = aircraft.fdm
    for key, value in zip(("u", "v", "w"), (u, v, w), strict=True):
        fdm[IC[key]] = value / FT
    for key, value in zip(("p", "q", "r"), (p, q, r), strict=True):
        fdm[IC[key]] = value
    fdm[IC["phi"]] = math.degrees(phi)
    fdm[IC["theta"]] = math.degrees(theta)
    fdm.run_ic()
    fdm.suspend_integration()  # evaluate the dynamics at this state without moving it; twice,
    fdm.run()  # so that quantities JSBSim derives from the previous frame (the air-relative
    fdm.run()  # rates behind p-hat, q-hat, r-hat) are those of this state too
    fdm.resume_integration()
    lin = [FT * aircraft.value(k) for k in ("udot", "vdot", "wdot")]
    ang = [aircraft.value(k) for k in ("pdot", "qdot", "rdot")]
    phi_dot = p + (q * math.sin(phi) + r * math.cos(phi)) * math.tan(theta)
    theta_dot = q * math.cos(phi) - r * math.sin(phi)
    return np.array([*lin, *ang, phi_dot, theta_dot])


def jsbsim_state_matrix(aircraft: JSBSimAircraft, trim: Trim, altitude_m: float) -> np.ndarray:
    """A = d x_dot / d x (8 x 8) of ``aircraft`` at ``trim`` (level flight at ``altitude_m``)."""
    position = np.array([0.0, 0.0, aircraft.origin.alt_m - altitude_m])
    start_trimmed(aircraft, trim, position, 0.0, terrain_m=altitude_m - 500.0)
    V, a, b = trim.airspeed_mps, trim.alpha, trim.beta
    x0 = np.array([
        V * math.cos(a) * math.cos(b), V * math.sin(b), V * math.sin(a) * math.cos(b),
        0.0, 0.0, 0.0, trim.phi, trim.theta,
    ])  # fmt: skip
    steps = np.array([0.05, 0.05, 0.05, 0.005, 0.005, 0.005, 0.002, 0.002])
    A = np.zeros((8, 8))
    for j in range(8):
        dx = np.zeros(8)
        dx[j] = steps[j]
        A[:, j] = (_derivative(aircraft, x0 + dx) - _derivative(aircraft, x0 - dx)) / (2 * steps[j])
    return A


def jsbsim_modes(aircraft: JSBSimAircraft, trim: Trim, altitude_m: float) -> Modes:
    """The five modes of ``aircraft`` linearised at ``trim``."""
    A = jsbsim_state_matrix(aircraft, trim, altitude_m)
    lon, lat = list(LONGITUDINAL), list(LATERAL)
    return classify(np.linalg.eigvals(A[np.ix_(lon, lon)]), np.linalg.eigvals(A[np.ix_(lat, lat)]))
