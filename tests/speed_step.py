"""Measure the closed-loop speed dynamics that the law's model (2) assumes (Sec. VI-VII).

The paper models the X8 plus its middle-loop throttle controller as s_dot = -0.4 s + 0.4 u and
tuned the throttle loop to match. :func:`speed_step_pole` flies one trimmed X8 straight and level
under FBWA and the middle loop, steps the speed input u, and fits a first-order response to the
speed: the pole is 1 / (time to 63 % of the step).

    python tests/speed_step.py [--aircraft skywalker_x8] [--step 3]
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from testbed.autopilot.fbwa_block import FBWABlock
from testbed.autopilot.middle_loop import MiddleLoop, MiddleLoopParams
from testbed.geodesy import Origin
from testbed.plants.aircraft_fleet import AircraftFleet
from testbed.plants.jsbsim_aircraft import JSBSimAircraft, start_trimmed
from testbed.sim import Bus, Simulation


@dataclass(frozen=True)
class SpeedStep:
    """Result of a speed step: fitted pole (1/s), 63 % time (s), final speed, overshoot."""

    pole_per_s: float
    t63_s: float
    final_mps: float
    overshoot: float
    times_s: np.ndarray
    speeds_mps: np.ndarray


def speed_step_pole(
    aircraft: str = "skywalker_x8",
    speed_mps: float = 18.0,
    step_mps: float = 3.0,
    params: MiddleLoopParams | None = None,
    duration_s: float = 40.0,
) -> SpeedStep:
    """Step the middle loop's speed input u from ``speed_mps`` by ``step_mps`` at t = 5 s."""
    origin = Origin(38.05, -84.60, 300.0)
    a = JSBSimAircraft(aircraft, 1 / 120, 0, origin)
    trim = a.trim(speed_mps, 400.0)
    start_trimmed(a, trim, np.array([0.0, 0.0, -100.0]), 0.0)
    loop = MiddleLoop(1, 0.1, params)
    log: list[tuple[float, float]] = []
    p_d = np.array([[speed_mps, 0.0, 0.0]])

    class Step:
        name, at_end, period_ticks = "speed_step", False, 12
        inputs, outputs = ("aircraft",), ("rc.frames",)

        def step(self, tick: int, t: float, bus: Bus) -> None:
            st = bus["aircraft"]
            u = np.array([speed_mps if t < 5.0 else speed_mps + step_mps])
            out = loop.step(p_d, np.zeros((1, 3)), np.array([speed_mps]), u, st.velocity_mps,
                            st.airspeed_mps, st.euler_rad[:, 0], st.euler_rad[:, 1])  # fmt: skip
            bus["rc.frames"] = out.frames
            log.append((t, float(np.linalg.norm(st.velocity_mps[0]))))

    sim = Simulation(
        120, round(duration_s * 120), AircraftFleet([a]), [Step(), FBWABlock(1, 2, 60)]
    )
    result = sim.run()
    if result.status != "completed":
        raise RuntimeError(f"speed step flight ended {result.status}")
    t = np.array([e[0] for e in log])
    s = np.array([e[1] for e in log])
    after = t >= 5.0
    tt, ss = t[after] - 5.0, s[after]
    final = float(np.mean(ss[-50:]))
    frac = (ss - speed_mps) / (final - speed_mps)
    t63 = float(tt[np.argmax(frac >= 1 - np.exp(-1))])
    return SpeedStep(1.0 / t63, t63, final, float(frac.max() - 1.0), tt, ss)


def main() -> None:
    ap = argparse.ArgumentParser(description="Fit the X8 + middle-loop speed pole (Sec. VI).")
    ap.add_argument("--aircraft", default="skywalker_x8")
    ap.add_argument("--step", type=float, default=3.0, help="speed step (m/s)")
    args = ap.parse_args()
    r = speed_step_pole(args.aircraft, step_mps=args.step)
    print(f"{args.aircraft}: first-order fit pole -{r.pole_per_s:.3f} 1/s (t63 {r.t63_s:.2f} s), "
          f"final {r.final_mps:.2f} m/s, overshoot {100 * r.overshoot:.1f} %; "
          f"the law assumes -0.4 1/s")  # fmt: skip


if __name__ == "__main__":
    main()
