"""A small closed loop for the aircraft tests: fixed or scheduled stick -> RC override frames at
10 Hz -> FBWA at 60 Hz -> JSBSim X8s at 120 Hz, on the lockstep loop of testbed.sim."""

from __future__ import annotations

import numpy as np

from testbed.autopilot.fbwa import FBWAParams, pitch_pwm, roll_pwm, throttle_pwm
from testbed.autopilot.fbwa_block import FBWABlock
from testbed.autopilot.rc_override import RcOverrideEncoder
from testbed.geodesy import Origin
from testbed.plants.aircraft_fleet import AircraftFleet
from testbed.plants.jsbsim_aircraft import JSBSimAircraft, start_trimmed
from testbed.sim import Simulation

PHYSICS_HZ, FBWA_HZ, STICK_HZ = 120, 60, 10
ORIGIN = Origin(38.05, -84.60, 300.0)
ALTITUDE_M = 400.0


class StickBlock:
    """Sends (roll, pitch) targets in rad and throttle as RC override frames; ``schedule(t)``
    returns arrays (roll, pitch, throttle) for all aircraft. Records the attitude it sees."""

    name = "stick"
    at_end = True

    def __init__(self, n, schedule, params: FBWAParams, period_ticks: int) -> None:
        self.schedule = schedule
        self.params = params
        self.period_ticks = period_ticks
        self.encoders = [RcOverrideEncoder(target_system=k + 1) for k in range(n)]
        self.log: list[tuple] = []

    inputs = ("aircraft",)
    outputs = ("rc.frames",)

    def step(self, tick, t, bus):
        roll, pitch, thr = self.schedule(t)
        p = self.params
        r, q, th = roll_pwm(roll, p), pitch_pwm(pitch, p), throttle_pwm(thr, p)
        bus["rc.frames"] = [
            e.encode(round(r[k]), round(q[k]), round(th[k])) for k, e in enumerate(self.encoders)
        ]
        st = bus["aircraft"]
        self.log.append((t, st.euler_rad.copy(), st.airspeed_mps.copy(), st.position_m.copy()))


def fly(names, schedule, duration_s, trims, seeds=None, setup=None, params=None, slots=None):
    """Fly aircraft ``names`` from their ``trims`` for ``duration_s``; returns (result, stick).
    Aircraft k starts 60 * slots[k] m east of the origin (slots default to 0, 1, 2, ...)."""
    slots = list(range(len(names))) if slots is None else slots
    params = params or FBWAParams()
    aircraft = []
    for k, name in enumerate(names):
        a = JSBSimAircraft(name, 1 / PHYSICS_HZ, seed=(seeds or [k])[k % len(seeds or [k])],
                           origin=ORIGIN)  # fmt: skip
        start = np.array([0.0, 60.0 * slots[k], ORIGIN.alt_m - ALTITUDE_M])
        start_trimmed(a, trims[k], start, 0.0)
        if setup is not None:
            setup(a)
        aircraft.append(a)
    n = len(names)
    stick = StickBlock(n, schedule, params, PHYSICS_HZ // STICK_HZ)
    fbwa = FBWABlock(n, PHYSICS_HZ // FBWA_HZ, FBWA_HZ, params)
    sim = Simulation(
        PHYSICS_HZ, round(duration_s * PHYSICS_HZ), AircraftFleet(aircraft), [stick, fbwa]
    )
    return sim.run(), stick
