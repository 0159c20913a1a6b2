"""Fly one trimmed X8 under the FBWA inside its FDM with a TECS holding height and airspeed
demands (docs/tecs.md), wings level, for the TECS tests and for measuring its responses:

    python tests/tecs_flight.py height   # a 10 m height step at 10 s
    python tests/tecs_flight.py speed    # a 3 m/s airspeed step at 10 s
    python tests/tecs_flight.py motor    # the motor fails at 10 s
    python tests/tecs_flight.py sink     # sink rate at THR_MIN and 18 m/s (TECS_SINK_MIN)
    python tests/tecs_flight.py polar    # the power-off glide at 12-18 m/s (PROP_FAIL_ARSPD)

The loop: a 10 Hz block calls :class:`testbed.autopilot.tecs.TECS` on the true state (height
up, climb rate, airspeed, acceleration along the flight path from the change of the inertial
speed over the period), sends the pitch and throttle demands and a zero roll target as RC
override frames; the FBWA system of each FDM (``autopilot.fbwa: jsbsim``) flies them at 60 Hz;
JSBSim at 120 Hz.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from testbed.autopilot.fbwa import FBWAParams
from testbed.autopilot.fbwa_block import RcInputBlock, neutral_pwm
from testbed.autopilot.fbwa_jsbsim import ENGAGED, PWM, fbwa_system_xml
from testbed.autopilot.middle_loop import rc_frames
from testbed.autopilot.rc_override import RcOverrideEncoder
from testbed.autopilot.tecs import TECS, TECSParams
from testbed.geodesy import Origin
from testbed.plants.aircraft_fleet import AircraftFleet
from testbed.plants.jsbsim_aircraft import JSBSimAircraft, start_trimmed
from testbed.sim import Bus, Simulation

PHYSICS_HZ, AUTOPILOT_HZ, CONTROL_HZ = 120, 60, 10
ORIGIN = Origin(38.05, -84.60, 300.0)


@dataclass(frozen=True)
class Flight:
    """Samples at 10 Hz: time (s), height up (m above the origin), airspeed (m/s), alpha (rad),
    pitch and throttle demands (rad, fraction), the TECS flags; and how the flight ended."""

    status: str
    t: np.ndarray
    height: np.ndarray
    airspeed: np.ndarray
    alpha: np.ndarray
    pitch_dem: np.ndarray
    throttle: np.ndarray
    underspeed: np.ndarray
    gliding: np.ndarray


def fly_tecs(
    height_dem: Callable[[float], float],
    airspeed_dem: Callable[[float], float],
    duration_s: float,
    *,
    speed_mps: float = 18.0,
    height_m: float = 100.0,
    params: TECSParams | None = None,
    fbwa: FBWAParams | None = None,
    motor_fails_at_s: float | None = None,
    motor_back_at_s: float | None = None,
) -> Flight:
    """One X8 trimmed at ``speed_mps`` and ``height_m`` above the origin, flown for
    ``duration_s`` with the demands ``height_dem(t)`` (m up) and ``airspeed_dem(t)`` (m/s);
    its motor fails at ``motor_fails_at_s`` (None: never) until ``motor_back_at_s`` (None: for
    good)."""
    fbwa = fbwa or FBWAParams()
    system = fbwa_system_xml(fbwa, PHYSICS_HZ, AUTOPILOT_HZ)
    a = JSBSimAircraft("skywalker_x8", 1 / PHYSICS_HZ, 0, ORIGIN, systems=(system,))
    trim = a.trim(speed_mps, ORIGIN.alt_m + height_m)
    start_trimmed(a, trim, np.array([0.0, 0.0, -height_m]), 0.0)
    tecs = TECS(1, 1.0 / CONTROL_HZ, params, fbwa)
    encoders = [RcOverrideEncoder(target_system=1)]
    rows: list[tuple] = []

    class TecsBlock:
        name, at_end, period_ticks = "tecs", False, PHYSICS_HZ // CONTROL_HZ
        inputs, outputs = ("aircraft",), ("rc.frames",)
        last_speed: np.ndarray | None = None

        def step(self, tick: int, t: float, bus: Bus) -> None:
            if motor_fails_at_s is not None and t >= motor_fails_at_s:
                back = motor_back_at_s is not None and t >= motor_back_at_s
                a.set_failure("motor", not back)
            st = bus["aircraft"]
            speed = np.linalg.norm(st.velocity_mps, axis=1)
            dt = 1.0 / CONTROL_HZ
            accel = np.zeros(1) if self.last_speed is None else (speed - self.last_speed) / dt
            self.last_speed = speed
            h = -st.position_m[:, 2]
            out = tecs.update(
                h, -st.velocity_mps[:, 2], st.airspeed_mps, accel, st.euler_rad[:, 0],
                st.euler_rad[:, 1], np.array([airspeed_dem(t)]),
                height_dem=np.array([height_dem(t)]),
            )  # fmt: skip
            _, frames = rc_frames(encoders, np.zeros(1), out.pitch_dem, out.throttle_dem, fbwa)
            bus["rc.frames"] = frames
            rows.append((t, h[0], st.airspeed_mps[0], st.alpha_rad[0], out.pitch_dem[0],
                         out.throttle_dem[0], out.underspeed[0], out.gliding[0]))  # fmt: skip

    ticks = PHYSICS_HZ // CONTROL_HZ
    blocks = [TecsBlock(), RcInputBlock(1, ticks, neutral_pwm(fbwa))]
    plant = AircraftFleet([a], ["x8"], pwm_properties=(ENGAGED, *PWM))
    result = Simulation(PHYSICS_HZ, round(duration_s * PHYSICS_HZ), plant, blocks).run()
    cols = [np.array(c) for c in zip(*rows, strict=True)]
    return Flight(result.status, *cols)


@dataclass(frozen=True)
class StepResponse:
    """A step of size ``step`` at ``t0``: overshoot past the final value as a fraction of the
    step, settling time (s after t0) into a band of ``band`` x step about the demand, and the
    largest excursion of the other quantity."""

    overshoot: float
    settling_s: float
    final: float


def step_response(t: np.ndarray, y: np.ndarray, t0: float, y0: float, step: float,
                  band: float = 0.05) -> StepResponse:  # fmt: skip
    """Overshoot and settling of ``y`` stepped from ``y0`` by ``step`` at ``t0``."""
    after = t >= t0
    tt, yy = t[after], y[after]
    frac = (yy - y0) / step
    outside = np.abs(frac - 1.0) > band
    settle = float(tt[np.nonzero(outside)[0][-1] + 1] - t0) if outside.any() else 0.0
    return StepResponse(float(max(frac.max() - 1.0, 0.0)), settle, float(y0 + step * frac[-1]))


def main() -> None:
    ap = argparse.ArgumentParser(description="TECS responses of one X8 (docs/tecs.md).")
    ap.add_argument("case", choices=["height", "speed", "motor", "sink", "polar"])
    ap.add_argument("--duration", type=float, default=55.0)
    args = ap.parse_args()
    if args.case == "height":
        f = fly_tecs(lambda t: 100.0 + 10.0 * (t >= 10.0), lambda t: 18.0, args.duration)
        r = step_response(f.t, f.height, 10.0, 100.0, 10.0)
        other = np.abs(f.airspeed[f.t >= 10.0] - 18.0).max()
        print(f"{f.status}: height step 10 m: overshoot {100 * r.overshoot:.1f} %, settles "
              f"(5 %) in {r.settling_s:.1f} s; airspeed within {other:.2f} m/s of 18")  # fmt: skip
    elif args.case == "speed":
        f = fly_tecs(lambda t: 100.0, lambda t: 18.0 + 3.0 * (t >= 10.0), args.duration)
        r = step_response(f.t, f.airspeed, 10.0, 18.0, 3.0)
        other = np.abs(f.height[f.t >= 10.0] - 100.0).max()
        print(f"{f.status}: airspeed step 3 m/s: overshoot {100 * r.overshoot:.1f} %, settles "
              f"(5 %) in {r.settling_s:.1f} s; height within {other:.2f} m of 100")  # fmt: skip
    elif args.case in ("sink", "polar"):
        # pitch holds the airspeed (TECS_SPDWEIGHT 2), no throttle: THR_MAX 0 (sink) or the
        # motor failed from the start and the TECS told so (polar)
        for v in (18.0,) if args.case == "sink" else (12.0, 13.0, 14.0, 15.0, 16.0, 18.0):
            p = TECSParams(TECS_SPDWEIGHT=2.0, PROP_FAIL_DETECT=0, PROP_FAIL_ARSPD=v)
            f = fly_tecs(lambda t: 600.0, lambda t, v=v: v, 40.0, speed_mps=v, height_m=600.0,
                         params=p, fbwa=FBWAParams(THR_MAX=0.0),
                         motor_fails_at_s=None if args.case == "sink" else 0.0)  # fmt: skip
            m = f.t > 20.0
            sink = -np.polyfit(f.t[m], f.height[m], 1)[0]
            print(f"{f.status}: demand {v:g} m/s: airspeed {f.airspeed[m].mean():.2f} m/s, sink "
                  f"{sink:.2f} m/s, alpha {np.degrees(f.alpha[m].mean()):.1f} deg")  # fmt: skip
    else:
        f = fly_tecs(lambda t: 300.0, lambda t: 18.0, args.duration, height_m=300.0,
                     motor_fails_at_s=10.0)  # fmt: skip
        after = f.t >= 10.0
        glide = f.t >= 20.0
        sink = -np.polyfit(f.t[glide], f.height[glide], 1)[0]
        print(f"{f.status}: motor failed at 10 s: min airspeed {f.airspeed[after].min():.2f} m/s, "
              f"max alpha {np.degrees(f.alpha[after].max()):.1f} deg, gliding from "
              f"{f.t[np.argmax(f.gliding)]:.1f} s, sink {sink:.2f} m/s from 20 s, final "
              f"throttle {f.throttle[-1]:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
