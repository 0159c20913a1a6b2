"""Soak check (issue 9 item 5): fly the default paper scenario (``paper_2019_rectangle``: X8
leader on a rectangle, two X8 followers, every environment model on) for two hours of simulated
time and check that it stays finite and that its memory stays bounded.

The run is the one ``testbed run`` makes with recording off (``make_simulation(built,
keep_series=False)``, then ``sim.run(progress=...)``). The progress callback samples the
resident set size (VmRSS from /proc/self/status) every simulated 60 s. At the end the script
prints the status (must be 'completed'; a NaN state ends a run 'diverged'), checks that the
summary built from the recorder (``runner.summarise`` + ``add_reports``) and the
recorder's own columns are free of NaN, and reports wall time, real-time factor, RSS at the
start, at 10 min and at the end, and the growth per simulated hour after the first 10 minutes.
Memory counts as bounded below 10 MB per simulated hour; the script exits 1 otherwise, or on a
status other than 'completed', or on a NaN.

The recorder preallocates its arrays for the whole duration, and the kernel maps zero pages
lazily, so part of the RSS growth is those arrays being filled in (bounded by the duration; the
script prints their size). ``--tracemalloc`` traces Python allocations (much slower: about 20x) and
prints the top allocation sites grown from 10 min to the end.

Run (not part of CI; about 5-8 min of wall time on one core)::

    source .venv/bin/activate
    python scripts/soak.py --json /tmp/s5/soak.json
"""

from __future__ import annotations

import os

os.environ.setdefault("CI", "1")  # no Rerun analytics from a measurement script

import argparse
import json
import math
import sys
import time
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np
from rss import rss_mb  # scripts/rss.py (this folder is on sys.path when run as a script)

from testbed.build import load_and_build
from testbed.runner import add_reports, make_simulation, summarise
from testbed.scenario import shipped_scenarios

SCENARIO = "paper_2019_rectangle.yaml"
SAMPLE_S = 60.0
SETTLED_S = 600.0  # growth is measured from here to the end
BOUNDED_MB_PER_H = 10.0
PRINT_EVERY_S = 600.0


class Sampler:
    """The progress callback: RSS and wall time every ``every_s`` simulated seconds, and a
    tracemalloc snapshot at ``snapshot_s`` when tracing."""

    def __init__(self, physics_hz: float, every_s: float, snapshot_s: float) -> None:
        self.physics_hz = physics_hz
        self.every = round(every_s * physics_hz)
        self.snapshot_tick = round(snapshot_s * physics_hz)
        self.ticks = 0
        self.next = self.every
        self.start = time.perf_counter()
        self.samples: list[tuple[float, float, float]] = [(0.0, 0.0, rss_mb())]
        self.snapshot: tracemalloc.Snapshot | None = None

    def __call__(self, ticks: int) -> None:
        self.ticks += ticks
        if self.ticks < self.next:
            return
        self.next += self.every
        t = self.ticks / self.physics_hz
        self.samples.append((t, time.perf_counter() - self.start, rss_mb()))
        if self.snapshot is None and tracemalloc.is_tracing() and self.ticks >= self.snapshot_tick:
            self.snapshot = tracemalloc.take_snapshot()


def nan_paths(value: Any, path: str = "") -> list[str]:
    """Where a summary holds NaN, or an infinity other than an open speed limit."""
    if isinstance(value, dict):
        return [p for k, v in value.items() for p in nan_paths(v, f"{path}.{k}")]
    if isinstance(value, list | tuple):
        if path.endswith("speed_limits_mps"):  # [-inf, inf] means no limit
            return [f"{path}[{i}]" for i, v in enumerate(value) if math.isnan(v)]
        return [p for i, v in enumerate(value) for p in nan_paths(v, f"{path}[{i}]")]
    if isinstance(value, float | np.floating) and not math.isfinite(value):
        return [path]
    return []


def rss_at(samples: list[tuple[float, float, float]], t: float) -> tuple[float, float, float]:
    """The first sample at or after simulated time ``t`` (the last one if none is)."""
    return next((s for s in samples if s[0] >= t - 1e-9), samples[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=7200.0, help="simulated seconds")
    parser.add_argument("--json", type=Path, default=None, help="write the figures here")
    parser.add_argument("--tracemalloc", action="store_true", help="trace Python allocations")
    args = parser.parse_args(argv)

    rss_before = rss_mb()
    built = load_and_build(str(shipped_scenarios() / SCENARIO), duration_s=args.duration)
    sc = built.scenario
    sim, rec = make_simulation(built, keep_series=False)
    prealloc = sum(
        a.nbytes for a in (rec.t, rec.zeta_norm, rec.zeta_sum, rec.zeta_sq_sum, rec.s, rec.s_d)
    )
    if args.tracemalloc:
        tracemalloc.start(1)
    settled = min(SETTLED_S, args.duration)
    sampler = Sampler(sc.rates_hz.physics, SAMPLE_S, settled)
    result = sim.run(progress=sampler)
    wall = time.perf_counter() - sampler.start
    if sampler.samples[-1][0] < result.sim_time_s - 1e-9:
        sampler.samples.append((result.sim_time_s, wall, rss_mb()))
    end_snapshot = tracemalloc.take_snapshot() if args.tracemalloc else None

    summary = summarise(built, result, rec, wall)
    add_reports(summary, sim.reports(rec), result)
    bad = nan_paths(summary)
    k = rec.count
    columns = {"zeta_norm": rec.zeta_norm, "s": rec.s, "s_d": rec.s_d, "zeta_sum": rec.zeta_sum}
    bad += [f"recorder.{name}" for name, a in columns.items() if not np.isfinite(a[:k]).all()]
    extra_nan = {name: int(np.isnan(a[:k]).sum()) for name, a in rec.extra.items()}

    samples = sampler.samples
    t0, t10, t_end = samples[0], rss_at(samples, settled), samples[-1]
    hours = (t_end[0] - t10[0]) / 3600.0
    growth_mb = t_end[2] - t10[2]
    per_hour = growth_mb / hours if hours > 0 else 0.0
    bounded = per_hour < BOUNDED_MB_PER_H

    print(f"{sc.name}: {len(sc.agents)} followers + {sc.leader.kind} leader, "
          f"{args.duration:g} s simulated; RSS before build {rss_before:.1f} MB")  # fmt: skip
    print(f"{'sim min':>8} {'wall s':>8} {'RSS MB':>8}")
    step = round(PRINT_EVERY_S / SAMPLE_S)
    for i, (t, w, r) in enumerate(samples):
        if i % step == 0 or i == len(samples) - 1 or t == t10[0]:
            print(f"{t / 60:>8.0f} {w:>8.1f} {r:>8.1f}")
    rtf = result.sim_time_s / wall if wall > 0 else math.nan
    per_aircraft = rtf * (len(sc.agents) + 1)
    print(f"status {result.status} at {result.sim_time_s:.1f} s; wall {wall:.1f} s;"
          f" real-time factor {rtf:.1f}x ({per_aircraft:.1f} aircraft-s/s)")  # fmt: skip
    print(f"RSS start {t0[2]:.1f} MB, {t10[0] / 60:.0f} min {t10[2]:.1f} MB, end {t_end[2]:.1f}"
          f" MB: {growth_mb:+.2f} MB after {t10[0] / 60:.0f} min = {per_hour:+.2f} MB per"
          f" simulated hour (bounded means < {BOUNDED_MB_PER_H:g} MB/h)")  # fmt: skip
    extra_mb = sum(a.nbytes for a in rec.extra.values()) / 2**20
    print(f"recorder arrays preallocated for the whole run: {prealloc / 2**20:.2f} MB of zeros"
          f" ({prealloc / 2**20 / (args.duration / 3600):.2f} MB per simulated hour, paged in as"
          f" they fill) + {extra_mb:.2f} MB of {len(rec.extra)} extra columns (NaN-filled, so"
          " resident from their first sample)")  # fmt: skip
    nonzero = {name: n for name, n in extra_nan.items() if n}
    print(f"formation RMS {summary['formation']['rms_position_error_m']:.2f} m; NaN samples in"
          f" extra columns (normal before its first value): {nonzero or 'none'}")  # fmt: skip

    top: list[dict[str, Any]] = []
    if sampler.snapshot is not None and end_snapshot is not None:
        filt = [tracemalloc.Filter(False, tracemalloc.__file__)]
        diff = end_snapshot.filter_traces(filt).compare_to(
            sampler.snapshot.filter_traces(filt), "lineno"
        )
        print(f"tracemalloc: top allocation sites grown from {settled / 60:.0f} min to the end")
        for stat in diff[:10]:
            frame = stat.traceback[0]
            top.append({"file": frame.filename, "line": frame.lineno,
                        "size_diff_kb": stat.size_diff / 1024,
                        "count_diff": stat.count_diff})  # fmt: skip
            print(f"  {stat.size_diff / 1024:+9.1f} KB {stat.count_diff:+8d} blocks"
                  f"  {frame.filename}:{frame.lineno}")  # fmt: skip
        traced, peak = tracemalloc.get_traced_memory()
        print(f"  traced now {traced / 2**20:.2f} MB, peak {peak / 2**20:.2f} MB")

    ok_status = result.status == "completed"
    nan_word = "no NaN" if not bad else f"NaN/inf in {', '.join(bad)}"
    mem_word = "memory bounded" if bounded else "memory GROWING"
    print(f"{nan_word}, status {result.status}, {mem_word}: {growth_mb:+.1f} MB from"
          f" {t10[0] / 60:.0f} min to {t_end[0] / 3600:.2g} h ({per_hour:+.2f} MB/h)")  # fmt: skip

    if args.json is not None:
        figures = {
            "scenario": sc.name,
            "duration_s": args.duration,
            "status": result.status,
            "sim_time_s": result.sim_time_s,
            "wall_s": wall,
            "real_time_factor": rtf,
            "rss_before_build_mb": rss_before,
            "rss_start_mb": t0[2],
            "rss_settled_mb": t10[2],
            "settled_at_s": t10[0],
            "rss_end_mb": t_end[2],
            "growth_mb": growth_mb,
            "growth_mb_per_sim_hour": per_hour,
            "threshold_mb_per_sim_hour": BOUNDED_MB_PER_H,
            "bounded": bounded,
            "recorder_prealloc_mb": prealloc / 2**20,
            "recorder_extra_mb": extra_mb,
            "nan": bad,
            "extra_nan_counts": extra_nan,
            "formation_rms_m": summary["formation"]["rms_position_error_m"],
            "samples": [{"sim_s": t, "wall_s": w, "rss_mb": r} for t, w, r in samples],
            "tracemalloc_top": top,
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    return 0 if ok_status and not bad and bounded else 1


if __name__ == "__main__":
    sys.exit(main())
