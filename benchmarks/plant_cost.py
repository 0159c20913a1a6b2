"""Where the JSBSim plant's time per control period goes (issue 17): JSBSim's own step with and
without the FBWA system, the fleet's publish and the wind block (compiled kernel against the
numpy reference), and what a cold cache does to the advance.

    python benchmarks/plant_cost.py [--repeats 15]

All figures are this thread's CPU time (time.thread_time), the smallest of ``--repeats``
interleaved rounds, so a loaded machine disturbs them less; compare figures of one run.

Rows:

- ``fdm.run``: one JSBSim step of a trimmed X8 without systems, with the FBWA system loaded
  but not engaged, and engaged (it then runs every ``execrate`` = 2 steps at 60 Hz): the
  difference is the FBWA's cost per execution inside the FDM.
- ``advance``: the default scenario's two advances of 6 steps per period for 3 engaged X8s,
  warm (back to back) and cold (a mix of numpy and Python work between advances, as the loop's
  blocks do): the cold one is what ``scripts/profile_blocks.py`` reports as ``(plant advance)``.
- ``publish`` / ``wind``: a call of each on the default scenario's fleet after 5 s of flight,
  ``kernels="kernel"`` and ``"numpy"``.
"""

from __future__ import annotations

import argparse
import json
import re
import time
from collections.abc import Callable

import numpy as np


def best(fn: Callable[[], object], n: int) -> float:
    """Thread CPU time of one call of ``fn`` (us), over ``n`` calls."""
    t0 = time.thread_time()
    for _ in range(n):
        fn()
    return 1e6 * (time.thread_time() - t0) / n


def fdm_rows(repeats: int) -> dict[str, float]:
    from testbed.autopilot.fbwa_jsbsim import ENGAGED, PWM, fbwa_system_xml
    from testbed.geodesy import Origin
    from testbed.plants.jsbsim_aircraft import JSBSimAircraft, cached_trim, start_trimmed

    origin = Origin(38.05, -84.60, 300.0)
    systems = (fbwa_system_xml(None, 120.0, 60.0),)
    trim = cached_trim(JSBSimAircraft("skywalker_x8", 1 / 120, 1, origin), 18.0, 400.0)

    def make(sy: tuple[str, ...], engaged: bool, k: int = 0) -> JSBSimAircraft:
        a = JSBSimAircraft("skywalker_x8", 1 / 120, k + 1, origin, systems=sy)
        start_trimmed(a, trim, np.array([0.0, 40.0 * k, -100.0]), 0.0)
        if engaged:
            a.fdm[ENGAGED] = 1.0
            for name, value in zip(PWM, (1500.0, 1500.0, 1600.0), strict=True):
                a.fdm[name] = value
        return a

    single = {"raw": make((), False), "off": make(systems, False), "on": make(systems, True)}
    fleet = [make(systems, True, k) for k in range(3)]
    runs = [a.fdm.run for a in fleet]

    def advance() -> None:
        for _ in range(6):
            for run in runs:
                run()

    table = np.random.default_rng(0).standard_normal((10, 3))
    junk = np.zeros(500_000)

    def blocks_between() -> None:  # a stand-in for the loop's blocks between two advances
        junk.sum()
        for _ in range(20):
            np.einsum("ij,kj->ik", table, table)
            np.linalg.norm(table, axis=1)
            np.sort(table, axis=0)
            np.clip(table, -1, 1)
            json.dumps({"a": list(range(20))})
            re.sub("a", "b", "banana" * 5)
            np.median(table, axis=0)
            table.T @ table

    def cold() -> None:
        blocks_between()
        t0 = time.thread_time()
        advance()
        cold_time[0] += time.thread_time() - t0

    out = {key: float("inf") for key in ("raw", "off", "on", "warm", "cold")}
    for _ in range(repeats):
        for key, a in single.items():
            out[key] = min(out[key], best(a.fdm.run, 1200))
        out["warm"] = min(out["warm"], 2 * best(advance, 100))
        cold_time = [0.0]
        for _ in range(100):
            cold()
        out["cold"] = min(out["cold"], 2e6 * cold_time[0] / 100)
    return out


def loop_rows(repeats: int) -> dict[str, float]:
    from testbed.build import load_and_build
    from testbed.environment.wind_block import WindBlock
    from testbed.plants.aircraft_fleet import AircraftFleet
    from testbed.runner import make_simulation

    built = load_and_build("paper_2019_rectangle", duration_s=5.0)
    sim, _ = make_simulation(built, keep_series=False)
    sim.run()
    bus, plant = sim.bus, sim.plant
    wind = next(b for b in sim.blocks if b.name == "wind")
    variants = {}
    for kernels in ("kernel", "numpy"):
        fleet = AircraftFleet(plant.aircraft, plant.ids, kernels=kernels)
        block = WindBlock(wind.aircraft, wind.n, wind.model, wind.field, wind.dryden,
                          wind.period_ticks, kernels)  # fmt: skip

        def step(block: WindBlock = block, tick: list[int] = [0]) -> None:  # noqa: B006
            tick[0] += 1  # a new tick: the writes too
            block.step(tick[0], 5.0, bus)

        variants[f"publish ({kernels})"] = lambda fleet=fleet: fleet.publish(5.0, bus)
        variants[f"wind ({kernels})"] = step
    out = {key: float("inf") for key in variants}
    for _ in range(repeats):
        for key, fn in variants.items():
            out[key] = min(out[key], best(fn, 1000))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    f = fdm_rows(args.repeats)
    print(f"fdm.run, no systems            {f['raw']:8.2f} us/step")
    print(f"fdm.run, FBWA loaded, off      {f['off']:8.2f} us/step")
    print(f"fdm.run, FBWA engaged          {f['on']:8.2f} us/step "
          f"(FBWA {2 * (f['on'] - f['off']):.2f} us per 60 Hz execution)")  # fmt: skip
    print(f"advance, 3 X8, 2 x 6 steps     {f['warm']:8.1f} us/period warm, "
          f"{f['cold']:.1f} cold ({f['cold'] / f['warm']:.2f}x)")  # fmt: skip
    for key, value in loop_rows(args.repeats).items():
        print(f"{key:<31}{value:8.1f} us/call")


if __name__ == "__main__":
    main()
