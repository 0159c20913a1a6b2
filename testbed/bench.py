"""``testbed bench``: what the testbed costs beside JSBSim itself, all in one process so the ratios
hold on a noisy machine.

For each size n (followers; an X8 leader flies too, so n + 1 aircraft):

(a) raw: n + 1 JSBSim X8 instances, trimmed, stepped in lockstep at 120 Hz with fixed controls,
    nothing else;
(b) full: the paper's stack (FBWA, middle loop, formation law, L1 leader) with every environment
    model of the paper scenario on (wind, coherent turbulence, GNSS, airspeed, MAVLink network),
    recording off; the FBWA runs where the scenario default puts it, inside each FDM
    (``autopilot.fbwa: jsbsim``), so (b) pays its cost in JSBSim's step and (a) does not;
(c) recorded: (b) recording to a ``.rrd`` file.

Reported as aircraft-seconds simulated per wall second, with the ratios full/raw (the share of
the loop that is JSBSim: 1 means our code costs nothing, 0.5 that it costs as much as the FDM)
and recorded/full. Set-up (loading, trimming) is not timed.

On a shared machine the load changes between measurements, so each size is measured
``repeats`` times with (a), (b) and (c) interleaved, and the figures are medians: the rates'
medians, and the medians of each repeat's ratios (adjacent measurements share the load).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from testbed.limits import MAX_BENCH_DURATION_S, MAX_RECORD_BYTES, record_bytes, size_text

SIZES = (1, 3, 10, 30, 100)
MAX_SIZE = 250  # followers; MAVLink's system ids allow 254 (testbed.limits.MAX_MAVLINK_AGENTS)
MAX_REPEATS = 100


def option_problem(
    sizes: list[int], duration_s: float | None, repeats: int, json_path: Path | None = None
) -> str | None:
    """What is wrong with the options of ``testbed bench``, as the error line names it (``--duration
    inf: ...``), or None. Checked before anything runs: ``--duration`` must be a finite number of
    seconds in [1, MAX_BENCH_DURATION_S], and ``--json`` a file that can be created (not a folder,
    in an existing folder)."""
    if not sizes or any(not 1 <= n <= MAX_SIZE for n in sizes):
        return f"--sizes: each must be 1..{MAX_SIZE} followers"
    if duration_s is not None and not 1.0 <= duration_s <= MAX_BENCH_DURATION_S:
        return (f"--duration {duration_s:g}: must be a number of seconds in [1, "
                f"{MAX_BENCH_DURATION_S:g}]")  # fmt: skip
    if not 1 <= repeats <= MAX_REPEATS:
        return f"--repeats: 1..{MAX_REPEATS}"
    if duration_s is not None:  # (c) records: its scenario must pass the recording limit
        n = max(sizes)
        need = record_bytes(round(duration_s * 10) + 1, n, 3, 2 * n, 16)  # 10 Hz, full environment
        if need > MAX_RECORD_BYTES:
            return (f"--duration {duration_s:g}: recording {n} followers for that long needs "
                    f"about {size_text(need)}, more than the {size_text(MAX_RECORD_BYTES)} "
                    "allowed")  # fmt: skip
    if json_path is not None:
        path = Path(json_path)
        if path.is_dir():
            return f"--json {path}: is a directory; give a file name"
        if path.exists() and not path.is_file():
            return f"--json {path}: exists and is not a regular file"
        if not path.parent.is_dir():
            return f"--json {path}: its folder {path.parent} does not exist"
    return None


def formation_scenario(n: int, duration_s: float) -> dict[str, Any]:
    """The paper scenario with ``n`` followers in rows behind the leader, on a ring graph."""
    import yaml

    from testbed.scenario import shipped_scenarios

    data = yaml.safe_load((shipped_scenarios() / "paper_2019_rectangle.yaml").read_text())
    data["name"] = f"bench_{n}"
    data["duration_s"] = duration_s
    data["leader"]["roll_limit_deg"] = 15  # wide turns: the outer slots stay flyable
    agents = []
    per_row = 6
    for k in range(n):
        row, col = divmod(k, per_row)
        side = (col // 2 + 1) * (1 if col % 2 == 0 else -1)
        offset = [-12.0 * (row + 1), 12.0 * side, 4.0 * ((k % 3) - 1)]
        start = [-350.0 + offset[0], -200.0 + offset[1], -100.0 + offset[2]]
        agents.append({"id": f"uav{k + 1}", "offset_m": offset,
                       "initial": {"position_m": start, "speed_mps": 18, "heading_deg": 0},
                       "alpha": [105, 105, 31.5]})  # fmt: skip
    data["agents"] = agents
    ids = [a["id"] for a in agents]
    data["formation"]["edges"] = (
        [] if n == 1 else [[ids[k], ids[(k + 1) % n]] for k in range(n if n > 2 else 1)]
    )
    return data


def _build(n: int, duration_s: float):
    import yaml

    from testbed.build import load_and_build

    tmp = Path(tempfile.mkdtemp(prefix="testbed-bench-"))
    path = tmp / f"bench_{n}.yaml"
    path.write_text(yaml.safe_dump(formation_scenario(n, duration_s)))
    return load_and_build(str(path)), tmp


def raw_rate(n_aircraft: int, duration_s: float) -> float:
    """(a): aircraft-seconds per wall second of bare JSBSim X8s in lockstep."""
    from testbed.geodesy import Origin
    from testbed.plants.jsbsim_aircraft import JSBSimAircraft, start_trimmed

    origin = Origin(38.05, -84.60, 300.0)
    aircraft = []
    trim = None
    for k in range(n_aircraft):
        a = JSBSimAircraft("skywalker_x8", 1 / 120, seed=k + 1, origin=origin)
        trim = trim or a.trim(18.0, 400.0)
        start_trimmed(a, trim, np.array([0.0, 40.0 * k, -100.0]), 0.0)
        aircraft.append(a)
    steps = round(duration_s * 120)
    runs = [a.fdm.run for a in aircraft]
    t0 = time.perf_counter()
    for _ in range(steps):
        for run in runs:
            run()
    wall = time.perf_counter() - t0
    return n_aircraft * duration_s / wall


def loop_rate(n: int, duration_s: float, record: bool) -> float:
    """(b) or (c): aircraft-seconds per wall second of the full loop (n followers + leader)."""
    from testbed.assembly.telemetry import run_info
    from testbed.runner import make_simulation
    from testbed.telemetry.session import TelemetryOptions, TelemetrySession

    built, tmp = _build(n, duration_s)
    try:  # the scenario and the recording live in a folder of its own, removed afterwards
        sim, rec = make_simulation(built, keep_series=record)
        session = None
        if record:
            options = TelemetryOptions(rrd=tmp / "bench.rrd", tlog=False)
            session = TelemetrySession(options, run_info(built), None)
            session.attach(sim, rec, f"bench-{n}")
        t0 = time.perf_counter()
        result = sim.run()
        if session is not None:
            session.finish(None)
        wall = time.perf_counter() - t0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if result.status != "completed":
        raise RuntimeError(f"bench run n = {n} ended {result.status} at {result.sim_time_s} s")
    return (n + 1) * result.sim_time_s / wall


def run_bench(
    sizes=SIZES, duration_s: float | None = None, out=print, repeats: int = 3
) -> list[dict[str, Any]]:
    """Measure every size ``repeats`` times, interleaved; ``duration_s`` defaults to 20 s of
    flight shrinking with n. ValueError on the options :func:`option_problem` refuses."""
    problem = option_problem(list(sizes), duration_s, repeats)
    if problem:
        raise ValueError(problem)
    os.environ.setdefault("CI", "1")  # no Rerun analytics from a benchmark
    rows = []
    out(f"{'n':>4} {'aircraft':>8} {'raw ac-s/s':>11} {'full ac-s/s':>12} {'recorded':>10}"
        f" {'full/raw':>9} {'rec/full':>9} {'us/ac/tick':>11}")  # fmt: skip
    for n in sizes:
        d = duration_s or max(4.0, 40.0 / math.sqrt(n + 1))
        d = round(d * 10) / 10  # whole control periods
        samples = []
        for _ in range(repeats):
            samples.append((raw_rate(n + 1, d), loop_rate(n, d, record=False),
                            loop_rate(n, d, record=True)))  # fmt: skip
        raw, full, recorded = (float(np.median([s[k] for s in samples])) for k in range(3))
        row = {
            "n": n,
            "aircraft": n + 1,
            "duration_s": d,
            "repeats": repeats,
            "raw_aircraft_s_per_s": raw,
            "full_aircraft_s_per_s": full,
            "recorded_aircraft_s_per_s": recorded,
            "full_over_raw": float(np.median([f / r for r, f, _ in samples])),
            "recorded_over_full": float(np.median([c / f for _, f, c in samples])),
            "full_us_per_aircraft_tick": 1e6 / (full * 120),
            "samples": [{"raw": r, "full": f, "recorded": c} for r, f, c in samples],
        }
        rows.append(row)
        out(f"{n:>4} {n + 1:>8} {raw:>11.0f} {full:>12.1f} {recorded:>10.1f}"
            f" {row['full_over_raw']:>9.3f} {row['recorded_over_full']:>9.3f}"
            f" {row['full_us_per_aircraft_tick']:>11.1f}")  # fmt: skip
    return rows


def write_json(rows: list[dict[str, Any]], path: Path) -> None:
    """``{"rows": [...]}`` as the issue's contract gives it."""
    Path(path).write_text(json.dumps({"rows": rows}, indent=2) + "\n")
