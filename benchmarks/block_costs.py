"""Where the loop's time goes: wall time per simulated second of each block, of the plant's
publish and advance, and of JSBSim's ``run()`` alone, for the bench formation of n followers
(``testbed bench``'s scenario: the paper's stack, every environment model on, recording off).

    python benchmarks/block_costs.py [--sizes 3 30 100] [--duration 10]

Each block's ``step`` (and the plant's ``publish`` / ``advance``) is wrapped with a
``perf_counter`` timer: two clock reads per call, far less distortion than cProfile or a sampling
profiler, which both inflate functions made of many small calls (they overstated MAVLink's share
two- to fivefold). "raw run" is the same aircraft stepped again afterwards with nothing else, the
figure ``testbed bench`` divides by; "loop" is what the timers do not cover (the scheduler).
"""

from __future__ import annotations

import argparse
import collections
import os
import time

os.environ.setdefault("CI", "1")  # no Rerun analytics from a benchmark

from testbed.bench import _build
from testbed.runner import make_simulation


def block_costs(n: int, duration_s: float) -> dict[str, float]:
    """ms of wall time per simulated second, by block, for n followers (plus the X8 leader)."""
    built, _ = _build(n, duration_s)
    sim, _ = make_simulation(built, keep_series=False)
    spent: collections.Counter[str] = collections.Counter()
    clock = time.perf_counter

    def timed(name: str, f):
        def wrapper(*args):
            t0 = clock()
            out = f(*args)
            spent[name] += clock() - t0
            return out

        return wrapper

    for block in sim.blocks:
        block.step = timed(block.name, block.step)
    plant = sim.plant
    plant.publish = timed("publish", plant.publish)
    plant.advance = timed("advance", plant.advance)
    t0 = clock()
    result = sim.run()
    wall = clock() - t0
    if result.status != "completed":
        raise RuntimeError(f"n = {n}: the run ended {result.status}")
    runs = [a.fdm.run for a in plant.aircraft]
    t1 = clock()
    for _ in range(round(duration_s * built.scenario.rates_hz.physics)):
        for run in runs:
            run()
    raw = clock() - t1
    out = {name: 1000.0 * s / duration_s for name, s in spent.most_common()}
    out["loop"] = 1000.0 * (wall - sum(spent.values())) / duration_s
    out["total"] = 1000.0 * wall / duration_s
    out["raw run"] = 1000.0 * raw / duration_s
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[3, 30, 100])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    args = parser.parse_args()
    for n in args.sizes:
        costs = block_costs(n, args.duration)
        print(f"n = {n} followers ({n + 1} aircraft), ms per simulated second:")
        for name, ms in costs.items():
            print(f"  {name:16s} {ms:8.2f}")
        print(f"  full/raw (a bench ratio): {costs['raw run'] / costs['total']:.3f}")


if __name__ == "__main__":
    main()
