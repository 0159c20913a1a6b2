"""Cost of one physics step of the X8 models, and of X8 + FBWA per tick, beside JSBSim's shipped
c172p in the same process (issue 3's benchmark).

    python benchmarks/aircraft_step.py [--steps 24000]

Prints microseconds per step: the raw FDM ``run()`` of each model, and with the FBWA system of
``autopilot.fbwa: jsbsim`` engaged (its 60 Hz channel inside the step); the adapter's state
read-back; and the Python FBWA (``autopilot.fbwa: python``) per tick (it runs at 60 Hz, every
second physics tick at 120 Hz, with one RC override frame decoded per 10 Hz control step),
amortised per physics tick.
"""

from __future__ import annotations

import argparse
import time

import jsbsim
import numpy as np

from testbed.autopilot.fbwa import FBWA
from testbed.autopilot.fbwa_jsbsim import ENGAGED, fbwa_system_xml
from testbed.autopilot.rc_override import RcOverrideDecoder, RcOverrideEncoder
from testbed.geodesy import Origin
from testbed.plants.jsbsim_aircraft import JSBSimAircraft, start_trimmed


def per_step(fn, steps: int) -> float:
    t0 = time.perf_counter()
    for _ in range(steps):
        fn()
    return (time.perf_counter() - t0) / steps * 1e6


def c172p(steps: int) -> float:
    jsbsim.FGJSBBase().debug_lvl = 0
    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    fdm.set_dt(1 / 120)
    fdm.load_model("c172p")
    fdm["ic/h-sl-ft"] = 3000
    fdm["ic/vc-kts"] = 100
    fdm.run_ic()
    fdm["propulsion/set-running"] = -1
    fdm["fcs/throttle-cmd-norm"] = 0.7
    return per_step(fdm.run, steps)


def fbwa_per_aircraft_tick(n: int, ticks: int) -> float:
    """FBWA for n aircraft: 60 Hz steps (every 2nd tick at 120 Hz) plus one RC override frame
    decoded per aircraft per 10 Hz control step (every 12th tick); us per aircraft per tick."""
    ap = FBWA(n)
    decoders = [RcOverrideDecoder(k + 1) for k in range(n)]
    frames = [RcOverrideEncoder(k + 1).encode(1500, 1550, 1540) for k in range(n)]
    z, v, pwm = np.zeros(n), np.full(n, 18.0), np.full(n, 1540.0)
    t0 = time.perf_counter()
    for k in range(ticks):
        if k % 12 == 0:
            for d, f in zip(decoders, frames, strict=True):
                d.decode(f)
        if k % 2 == 0:
            ap.step(pwm, pwm, pwm, z, z, z, z, v)
    return (time.perf_counter() - t0) / ticks / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=24000)
    args = ap.parse_args()
    n = args.steps
    print(f"{'model':<26}{'run() us':>10}{'with FBWA us':>14}{'state read us':>15}")
    print(f"{'c172p (JSBSim shipped)':<26}{c172p(n):>10.1f}")
    origin = Origin(38.05, -84.6, 300.0)
    for name in ("skywalker_x8", "skywalker_x8_gryte2018"):
        a = JSBSimAircraft(name, origin=origin)
        tr = a.trim(18.0, 400.0)
        start_trimmed(a, tr, np.array([0.0, 0.0, -100.0]), 0.0)
        run_us = per_step(a.run, n)
        state_us = per_step(a.state, n // 4)
        b = JSBSimAircraft(name, origin=origin, systems=(fbwa_system_xml(),))
        start_trimmed(b, tr, np.array([0.0, 0.0, -100.0]), 0.0)
        b.fdm[ENGAGED] = 1.0
        fbwa_us = per_step(b.run, n)
        print(f"{name:<26}{run_us:>10.1f}{fbwa_us:>14.1f}{state_us:>15.1f}")
    print()
    print(f"{'aircraft':>8}{'Python FBWA + decode, us per aircraft per tick':>49}")
    for count in (1, 10, 100):
        print(f"{count:>8}{fbwa_per_aircraft_tick(count, max(1200, n // count)):>49.1f}")


if __name__ == "__main__":
    main()
