"""Per-block cost of one control period: time each block's ``step`` (and the plant's publish and
advance, and the loop's NaN check of the ``checked`` outputs) per call over a run, and print a
table in microseconds.

Usage::

    python scripts/profile_blocks.py [SCENARIO] [--duration 60] [--set PATH=VALUE ...]
        [--clock cpu|wall] [--repeats 1] [--cprofile N] [--json OUT]

SCENARIO defaults to ``paper_2019_rectangle``. The loop is :meth:`testbed.sim.Simulation.run`
itself: each block's ``step`` and the plant's ``publish``/``advance`` are wrapped with a timer (a
fraction of a microsecond per call is the timer's own cost), and the loop's NaN check
(:func:`testbed.sim.all_finite`, or ``checked_finite`` where the loop has it) as ``(nan check)``.

Columns: ``us/call``, the mean time per call; ``us/period``, the block's total over the number
of control periods; ``%``, its share of the loop's time. The clock is this thread's CPU time by
default (a loaded machine disturbs it less than the wall time); ``--clock wall`` for wall time.
With ``--repeats K`` the run is made K times (each a fresh simulation) and the smallest total of
each row is kept. With ``--cprofile N`` the run is profiled instead and the top N functions by
cumulative time are printed. Compare tables made under the same load.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import sys
import time
from collections import defaultdict


def _timed(fn, name: str, acc: dict[str, list[float]], clock):
    """``fn`` timed into ``acc[name]`` = [seconds, calls]; a recursive call (the NaN check calls
    itself through its module's name) is counted once, in its outermost call."""
    cell = acc[name]
    depth = [0]

    def wrapper(*args, **kwargs):
        if depth[0]:
            return fn(*args, **kwargs)
        depth[0] = 1
        t0 = clock()
        try:
            return fn(*args, **kwargs)
        finally:
            cell[0] += clock() - t0
            cell[1] += 1
            depth[0] = 0

    return wrapper


def _one_run(args, clock) -> tuple[dict[str, list[float]], float, float, str, int]:
    from testbed import sim as sim_module
    from testbed.build import load_and_build
    from testbed.runner import make_simulation

    built = load_and_build(args.scenario, args.sets, duration_s=args.duration)
    sim, _ = make_simulation(built, keep_series=False)
    periods = round(args.duration * built.scenario.rates_hz.control)
    acc: dict[str, list[float]] = defaultdict(lambda: [0.0, 0])
    for b in sim.blocks:
        b.step = _timed(b.step, b.name, acc, clock)
    sim.plant.publish = _timed(sim.plant.publish, "(plant publish)", acc, clock)
    sim.plant.advance = _timed(sim.plant.advance, "(plant advance)", acc, clock)
    saved = {}
    for fname in ("all_finite", "checked_finite"):
        if hasattr(sim_module, fname):
            saved[fname] = getattr(sim_module, fname)
            setattr(sim_module, fname, _timed(saved[fname], "(nan check)", acc, clock))
    try:
        start, start_wall = clock(), time.perf_counter()
        result = sim.run()
        total, wall = clock() - start, time.perf_counter() - start_wall
    finally:
        for fname, fn in saved.items():
            setattr(sim_module, fname, fn)
    return acc, total, wall, result.status, periods


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("scenario", nargs="?", default="paper_2019_rectangle")
    p.add_argument("--duration", type=float, default=60.0, help="simulated seconds (60)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=VALUE")
    p.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                   help="cpu: this thread's CPU time (default), wall: wall time")  # fmt: skip
    p.add_argument("--repeats", type=int, default=1, help="runs; the smallest of each row")
    p.add_argument("--cprofile", type=int, default=0, metavar="N", help="profile; print top N")
    p.add_argument("--json", default=None, help="write the table as JSON here")
    args = p.parse_args(argv)

    if args.cprofile:
        from testbed.build import load_and_build
        from testbed.runner import make_simulation

        built = load_and_build(args.scenario, args.sets, duration_s=args.duration)
        sim, _ = make_simulation(built, keep_series=False)
        prof = cProfile.Profile()
        start = time.perf_counter()
        prof.enable()
        result = sim.run()
        prof.disable()
        wall = time.perf_counter() - start
        print(f"{args.scenario}: {result.status}, {args.duration:g} s simulated, {wall:.2f} s wall")
        pstats.Stats(prof, stream=sys.stdout).sort_stats("cumulative").print_stats(args.cprofile)
        return 0

    clock = time.thread_time if args.clock == "cpu" else time.perf_counter
    best: dict[str, list[float]] = {}
    best_total = best_wall = float("inf")
    for _ in range(max(1, args.repeats)):
        acc, total, wall, status, periods = _one_run(args, clock)
        best_total, best_wall = min(best_total, total), min(best_wall, wall)
        for name, (seconds, calls) in acc.items():
            if name not in best or seconds < best[name][0]:
                best[name] = [seconds, calls]

    rows = [
        {
            "block": name,
            "calls": calls,
            "us_per_call": 1e6 * seconds / calls,
            "us_per_period": 1e6 * seconds / periods,
            "share": seconds / best_total,
        }
        for name, (seconds, calls) in best.items()
        if calls
    ]
    rows.sort(key=lambda r: -r["us_per_period"])
    per_period = 1e6 * best_total / periods
    print(f"{args.scenario}: {status}, {args.duration:g} s simulated, {periods} control periods; "
          f"best of {max(1, args.repeats)}: {best_wall:.2f} s wall "
          f"({args.duration / best_wall:.1f}x real time), {best_total:.2f} s {args.clock}, "
          f"{per_period:.0f} us per period")  # fmt: skip
    print(f"{'block':<22}{'calls':>8}{'us/call':>10}{'us/period':>11}{'%':>7}")
    for r in rows:
        print(f"{r['block']:<22}{r['calls']:>8}{r['us_per_call']:>10.1f}"
              f"{r['us_per_period']:>11.1f}{100 * r['share']:>7.1f}")  # fmt: skip
    other = per_period - sum(r["us_per_period"] for r in rows)
    print(f"{'(loop, other)':<22}{'':>8}{'':>10}{other:>11.1f}{100 * other / per_period:>7.1f}")
    if args.json:
        out = {
            "scenario": args.scenario,
            "duration_s": args.duration,
            "clock": args.clock,
            "total_s": best_total,
            "wall_s": best_wall,
            "periods": periods,
            "rows": rows,
        }
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=2)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
