"""Cost of recording: the default scenario with no telemetry, with the Rerun ``.rrd`` recording,
and with the recording plus the MAVLink tlogs, in one process, alternating.

    python benchmarks/recording_cost.py [--duration 600] [--repeats 2]

Prints the wall time of each (the loop plus closing the recording; set-up and trims excluded)
and the ratios to the run without telemetry.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from testbed.assembly.telemetry import run_info
from testbed.build import load_and_build
from testbed.runner import make_simulation
from testbed.telemetry.session import TelemetryOptions, TelemetrySession

os.environ.setdefault("CI", "1")  # no Rerun analytics from a benchmark


def wall(duration: float, rrd: bool, tlog: bool, folder: Path) -> float:
    built = load_and_build(None, [], duration_s=duration)
    sim, rec = make_simulation(built, keep_series=True)
    session = None
    if rrd or tlog:
        options = TelemetryOptions(rrd=folder / "r.rrd" if rrd else None, tlog=tlog)
        session = TelemetrySession(options, run_info(built), folder / "tlog")
        session.attach(sim, rec, "bench")
    t0 = time.perf_counter()
    sim.run()
    if session is not None:
        session.finish({"bench": True})
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=600.0)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    cases = {"none": (False, False), "rrd": (True, False), "rrd+tlog": (True, True)}
    best = {name: float("inf") for name in cases}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):
            for name, (rrd, tlog) in cases.items():
                best[name] = min(best[name], wall(args.duration, rrd, tlog, Path(tmp)))
    for name, value in best.items():
        print(
            f"{name:9s} {value:7.2f} s wall for {args.duration:g} s simulated "
            f"({value / best['none']:.3f} of no telemetry)"
        )


if __name__ == "__main__":
    main()
