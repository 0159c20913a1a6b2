"""Lifecycle check (issue 9 item 5): does the resident memory stay flat when JSBSim FDMs are
created and destroyed, or when one FDM is re-initialised, many times over?

Two phases, each of ``--count`` iterations (default 1000), in one process:

create  ``JSBSimAircraft("skywalker_x8", 1/120, ...)`` is loaded, started in the air with
        ``start_trimmed`` (one trim computed up front), stepped 0.5 s, then dropped
        (``del`` + ``gc.collect()``); a weak reference checks that every instance is freed.
reset   one instance flies 0.5 s, then is re-initialised with ``start_trimmed`` (``run_ic``
        plus the motor and actuator warm-up), over and over.

The resident set size (VmRSS from /proc/self/status) is sampled every 50 iterations. The
verdict compares the growth from iteration 100 (after warm-up: allocator pools, caches) to the
last one against a threshold of 5 KB per iteration; the script exits 1 when a phase exceeds it.
Wall times are per create + start + destroy (with its load and its del + gc.collect() parts)
and per reset.

Run (not part of CI)::

    source .venv/bin/activate
    python scripts/lifecycle.py --json /tmp/s5/lifecycle.json
"""

from __future__ import annotations

import os

os.environ.setdefault("CI", "1")  # no Rerun analytics from a measurement script

import argparse
import gc
import json
import sys
import time
import weakref
from pathlib import Path
from typing import Any

import numpy as np
from rss import rss_mb  # scripts/rss.py (this folder is on sys.path when run as a script)

from testbed.geodesy import Origin
from testbed.plants.jsbsim_aircraft import JSBSimAircraft, Trim, start_trimmed

AIRCRAFT = "skywalker_x8"
DT = 1 / 120
ORIGIN = Origin(38.05, -84.60, 300.0)
POSITION = np.array([0.0, 0.0, -100.0])  # 100 m above the origin, 400 m above sea level
FLY_STEPS = 60  # 0.5 s of flight between start and destroy/reset
SAMPLE_EVERY = 50
WARM_UP = 100  # growth is measured from this iteration to the last
FLAT_KB_PER_ITER = 5.0


def make_trim() -> Trim:
    """The 18 m/s level trim at 400 m, computed once on a throw-away instance."""
    a = JSBSimAircraft(AIRCRAFT, DT, seed=1, origin=ORIGIN)
    trim = a.trim(18.0, 400.0)
    del a
    gc.collect()
    return trim


def fly(a: JSBSimAircraft, steps: int = FLY_STEPS) -> None:
    run = a.fdm.run
    for _ in range(steps):
        run()


def sample_due(i: int, count: int) -> bool:
    """After iterations 1, 50, 100, ... and the last one (1-based)."""
    return i == 1 or i % SAMPLE_EVERY == 0 or i == count


def create_phase(count: int, trim: Trim) -> dict[str, Any]:
    """Create, start, fly and destroy ``count`` instances."""
    samples: list[tuple[int, float]] = [(0, rss_mb())]
    alive = 0
    load_s = destroy_s = 0.0
    t0 = time.perf_counter()
    for k in range(count):
        t1 = time.perf_counter()
        a = JSBSimAircraft(AIRCRAFT, DT, seed=k + 1, origin=ORIGIN)
        load_s += time.perf_counter() - t1
        start_trimmed(a, trim, POSITION, 0.0)
        fly(a)
        ref = weakref.ref(a)
        t2 = time.perf_counter()
        del a
        gc.collect()
        destroy_s += time.perf_counter() - t2
        if ref() is not None:
            alive += 1
        if sample_due(k + 1, count):
            samples.append((k + 1, rss_mb()))
    wall = time.perf_counter() - t0
    return {
        "samples": samples,
        "not_freed": alive,
        "wall_s": wall,
        "ms_per_iteration": 1000 * wall / count,
        "ms_per_load": 1000 * load_s / count,
        "ms_per_destroy": 1000 * destroy_s / count,
    }


def reset_phase(count: int, trim: Trim) -> dict[str, Any]:
    """Fly one instance and re-initialise it with ``start_trimmed``, ``count`` times."""
    a = JSBSimAircraft(AIRCRAFT, DT, seed=1, origin=ORIGIN)
    start_trimmed(a, trim, POSITION, 0.0)
    gc.collect()
    samples: list[tuple[int, float]] = [(0, rss_mb())]
    reset_s = 0.0
    t0 = time.perf_counter()
    for k in range(count):
        fly(a)
        t1 = time.perf_counter()
        start_trimmed(a, trim, POSITION, 0.01 * k)
        reset_s += time.perf_counter() - t1
        if sample_due(k + 1, count):
            samples.append((k + 1, rss_mb()))
    wall = time.perf_counter() - t0
    status = a.status()
    del a
    gc.collect()
    return {
        "samples": samples,
        "final_status": status,
        "wall_s": wall,
        "ms_per_iteration": 1000 * wall / count,
        "ms_per_reset": 1000 * reset_s / count,
    }


def growth(samples: list[tuple[int, float]]) -> tuple[int, float, float]:
    """(iterations, MB, KB per iteration) from the sample at WARM_UP (or the nearest after it,
    or the first one for short runs) to the last."""
    start = next((s for s in samples if s[0] >= WARM_UP), samples[0])
    if start == samples[-1]:
        start = samples[0]
    iters = samples[-1][0] - start[0]
    mb = samples[-1][1] - start[1]
    return iters, mb, 1024 * mb / iters if iters else 0.0


def print_table(create: dict[str, Any], reset: dict[str, Any]) -> None:
    print(f"{'iteration':>9} {'create RSS MB':>14} {'reset RSS MB':>13}")
    rows = dict(create["samples"])
    resets = dict(reset["samples"])
    for i in sorted(set(rows) | set(resets)):
        c = f"{rows[i]:.1f}" if i in rows else "-"
        r = f"{resets[i]:.1f}" if i in resets else "-"
        print(f"{i:>9} {c:>14} {r:>13}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--count", type=int, default=1000, help="iterations per phase")
    parser.add_argument("--json", type=Path, default=None, help="write the figures here")
    args = parser.parse_args(argv)
    if args.count < 1:
        parser.error("--count must be at least 1")

    rss0 = rss_mb()
    trim = make_trim()
    create = create_phase(args.count, trim)
    reset = reset_phase(args.count, trim)
    print(f"JSBSim {AIRCRAFT}, dt 1/120 s, {args.count} iterations per phase; RSS before any"
          f" FDM {rss0:.1f} MB")  # fmt: skip
    print_table(create, reset)

    verdicts = []
    figures: dict[str, Any] = {"count": args.count, "rss_before_mb": rss0,
                               "threshold_kb_per_iteration": FLAT_KB_PER_ITER}  # fmt: skip
    failed = False
    for name, phase, what in (("create", create, "creates"), ("reset", reset, "resets")):
        iters, mb, kb = growth(phase["samples"])
        flat = kb < FLAT_KB_PER_ITER
        failed |= not flat
        phase.update(growth_from=phase["samples"][-1][0] - iters, growth_iterations=iters,
                     growth_mb=mb, growth_kb_per_iteration=kb, flat=flat)  # fmt: skip
        figures[name] = phase
        word = "flat" if flat else "GROWING"
        verdicts.append(f"{name}: memory {word}: {mb:+.2f} MB over {iters} {what}"
                        f" ({kb:.1f} KB each; flat means < {FLAT_KB_PER_ITER:g} KB)")  # fmt: skip
    print(f"create + start + 0.5 s flight + destroy: {create['ms_per_iteration']:.2f} ms each"
          f" (load {create['ms_per_load']:.2f} ms, del + gc.collect()"
          f" {create['ms_per_destroy']:.2f} ms); instances not freed:"
          f" {create['not_freed']}")  # fmt: skip
    print(f"reset (start_trimmed: run_ic + warm-up): {reset['ms_per_reset']:.2f} ms each"
          f" ({reset['ms_per_iteration']:.2f} ms with the 0.5 s flight); final status"
          f" {reset['final_status'] or 'flying'}")  # fmt: skip
    if create["not_freed"]:
        failed = True
        verdicts.append(f"create: {create['not_freed']} instances were still referenced")
    for line in verdicts:
        print(line)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
