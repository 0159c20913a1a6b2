"""``testbed bench``: what the testbed costs beside JSBSim itself, all in one process so the ratios
hold on a noisy machine.

For each size n (followers; an X8 leader flies too, so n + 1 aircraft):

(a) raw: n + 1 JSBSim X8 instances, trimmed, stepped in lockstep at 120 Hz with fixed controls,
    nothing else, in stretches of 1/20 s, each aircraft's stretch back to back, as the full
    loop's plant steps them (:data:`RAW_STRETCH_TICKS`);
(b) full: the paper's stack (FBWA, middle loop, formation law, L1 leader) with every environment
    model of the paper scenario on (wind, coherent turbulence, GNSS, airspeed, MAVLink network),
    recording off; the FBWA runs where the scenario default puts it, inside each FDM
    (``autopilot.fbwa: jsbsim``), so (b) pays its cost in JSBSim's step and (a) does not;
(c) recorded: (b) recording to a ``.rrd`` file.

Reported as aircraft-seconds simulated per wall second, with the ratios full/raw (the share of
the loop that is JSBSim: 1 means our code costs nothing, 0.5 that it costs as much as the FDM)
and recorded/full. Set-up (loading, trimming) is not timed.

(g) what the FBWA system alone costs inside JSBSim: a step of an X8 flying it (engaged, sticks
    centred) against a bare X8's, :data:`FBWA_COST_AIRCRAFT` aircraft stepped as in (a), and
    the ceiling that puts on full/raw (bare / with FBWA): (a) flies no autopilot, (b) pays the
    FBWA in every step, so (b) cannot reach 1 even if nothing else cost anything.

Then two more measurements (each can be left out):

(d) the default scenario, ``paper_2019_rectangle`` as shipped (its X8 leader under L1 guidance
    and two followers: 3 aircraft, every environment model of the scenario on: wind with
    coherent light turbulence, GNSS, pitot noise, the lossy MAVLink network), its first
    ``scenario_duration_s`` seconds (default 60: the convergence into the formation and the
    first turn), recording off as in (b), beside (a) with the same number of aircraft. Reported
    as aircraft-seconds per wall second, full/raw and the real-time factor (simulated seconds
    per wall second). Set-up is not timed here either;
(e) start-up, each a whole process as a user starts it (``python -m testbed``, which is what the
    ``testbed`` script runs), timed from launch to exit: ``testbed run --duration 1 --no-rrd
    --no-tlog`` of the default scenario (parse, build, load and trim three X8s, one second of
    flight, write the run directory), against a ``python -c`` that imports JSBSim, loads one
    X8 and steps it for one second (:data:`BASELINE_CODE`: the floor any JSBSim program pays),
    and their ratio; the same run with its kernels compiled (``TESTBED_KERNELS=kernel``: a 1 s
    run interprets them by default, :func:`testbed.arrays.interpreted_pays`), whose extra CPU
    time is numba's fixed start-up; ``testbed --help`` and ``testbed validate
    paper_2019_rectangle``. Each command runs once untimed first (the disk caches, and the
    record of the models that load kept by ``jsbsim_aircraft.check_loads``), then ``repeats``
    times interleaved;
(f) the interpreted kernels' cost: the CPU time of the default scenario's loop over
    :data:`KERNEL_COST_DURATION_S` with every kernel interpreted, against compiled, per
    aircraft-second (:func:`run_kernel_cost`).

On a shared machine the load changes between measurements, so each size is measured
``repeats`` times with (a), (b) and (c) interleaved, and the figures are medians: the rates'
medians, and the medians of each repeat's ratios (adjacent measurements share the load). (d)
and (e) are interleaved the same way.

``--json`` writes ``{"rows": [...]}``: a row per size (keyed ``n``), the row of (g) (keyed
``plant``), the row of (d) (keyed
``scenario``) and a row per start-up command (keyed ``startup``: ``run_1s``, ``run_1s_compiled``,
``python_c_jsbsim``, ``help``, ``validate``, each with ``wall_s`` and ``cpu_s``; ``run_1s`` also
carries ``over_python_c`` and ``cpu_over_python_c``, ``run_1s_compiled`` ``numba_start_cpu_s``),
and the row of (f) (``startup: "kernel_cost"``, with ``interpreted_s_per_aircraft_s``).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from testbed.limits import MAX_BENCH_DURATION_S, MAX_RECORD_BYTES, record_bytes, size_text

SIZES = (1, 3, 10, 30, 100)
MAX_SIZE = 250  # followers; MAVLink's system ids allow 254 (testbed.limits.MAX_MAVLINK_AGENTS)
MAX_REPEATS = 100
SCENARIO = "paper_2019_rectangle"
SCENARIO_DURATION_S = 60.0
"""(d): the first minute of the default scenario: the convergence and a turn."""
SCENARIO_MAX_DURATION_S = 600.0  # its own duration_s

BASELINE_CODE = """\
import jsbsim
jsbsim.FGJSBBase().debug_lvl = 0
fdm = jsbsim.FGFDMExec(None)
fdm.set_debug_level(0)
fdm.set_engine_path({engines!r})
fdm.set_systems_path({folder!r})
fdm.set_aircraft_path({root!r})
fdm.set_dt(1 / 120)
assert fdm.load_model("skywalker_x8")
fdm["ic/h-sl-ft"] = 1312.0
fdm["ic/u-fps"] = 59.0
fdm.run_ic()
for _ in range(120):
    fdm.run()
"""
"""(e): the ``python -c`` baseline, formatted with the shipped aircraft folders: import JSBSim,
load the X8 and step it for 1 s at 120 Hz (400 m above sea level, 18 m/s)."""


def option_problem(
    sizes: list[int],
    duration_s: float | None,
    repeats: int,
    json_path: Path | None = None,
    scenario_duration_s: float | None = None,
) -> str | None:
    """What is wrong with the options of ``testbed bench``, as the error line names it (``--duration
    inf: ...``), or None. Checked before anything runs: ``--duration`` must be a finite number of
    seconds in [1, MAX_BENCH_DURATION_S], ``--scenario-duration`` whole control periods (0.1 s)
    in [1, 600] (the scenario's own length), and ``--json`` a file that can be created (not a
    folder, in an existing folder)."""
    if not sizes or any(not 1 <= n <= MAX_SIZE for n in sizes):
        return f"--sizes: each must be 1..{MAX_SIZE} followers"
    if duration_s is not None and not 1.0 <= duration_s <= MAX_BENCH_DURATION_S:
        return (f"--duration {duration_s:g}: must be a number of seconds in [1, "
                f"{MAX_BENCH_DURATION_S:g}]")  # fmt: skip
    d = scenario_duration_s
    if d is not None and not (
        1.0 <= d <= SCENARIO_MAX_DURATION_S and abs(d * 10 - round(d * 10)) < 1e-9
    ):
        return (f"--scenario-duration {d:g}: must be a number of seconds in [1, "
                f"{SCENARIO_MAX_DURATION_S:g}], whole tenths (control periods)")  # fmt: skip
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


RAW_STRETCH_TICKS = 6
"""(a) steps its aircraft in stretches of this many physics ticks (1/20 s, the full loop's
shortest block period: the wind's), each aircraft's stretch back to back, as the fleet's
``advance`` does (:data:`testbed.plants.aircraft_fleet.ORDERS`): the cheapest order for JSBSim,
so the ratios compare like with like. Tick by tick over 100 aircraft a step costs about 1.8x
as much (the FDMs' working sets no longer stay in the caches)."""


def _trimmed_x8s(n_aircraft: int, systems: tuple[str, ...] = ()) -> list:
    """``n_aircraft`` X8s (flying the JSBSim ``systems``, none by default), each started from
    the trim at 18 m/s and 400 m, 40 m apart."""
    from testbed.geodesy import Origin
    from testbed.plants.jsbsim_aircraft import JSBSimAircraft, start_trimmed

    origin = Origin(38.05, -84.60, 300.0)
    aircraft = []
    trim = None
    for k in range(n_aircraft):
        a = JSBSimAircraft("skywalker_x8", 1 / 120, seed=k + 1, origin=origin, systems=systems)
        trim = trim or a.trim(18.0, 400.0)
        start_trimmed(a, trim, np.array([0.0, 40.0 * k, -100.0]), 0.0)
        aircraft.append(a)
    return aircraft


def _stepped_wall_s(aircraft: list, steps: int) -> float:
    """Wall seconds to step every aircraft ``steps`` ticks in stretches of
    :data:`RAW_STRETCH_TICKS`, each aircraft's stretch back to back, as the fleet steps them."""
    runs = [a.fdm.run for a in aircraft]
    stretches = [RAW_STRETCH_TICKS] * (steps // RAW_STRETCH_TICKS)
    stretches += [steps % RAW_STRETCH_TICKS] if steps % RAW_STRETCH_TICKS else []
    t0 = time.perf_counter()
    for stretch in stretches:
        for run in runs:
            for _ in range(stretch):
                run()
    return time.perf_counter() - t0


def raw_rate(n_aircraft: int, duration_s: float) -> float:
    """(a): aircraft-seconds per wall second of bare JSBSim X8s in lockstep, stepped in
    stretches of :data:`RAW_STRETCH_TICKS` ticks, each aircraft's stretch back to back."""
    wall = _stepped_wall_s(_trimmed_x8s(n_aircraft), round(duration_s * 120))
    return n_aircraft * duration_s / wall


FBWA_COST_AIRCRAFT = 4  # as (a) at n = 3
FBWA_COST_DURATION_S = 2.0


def fbwa_step_costs(
    n_aircraft: int = FBWA_COST_AIRCRAFT, duration_s: float = FBWA_COST_DURATION_S
) -> tuple[float, float, float]:
    """(g): microseconds per JSBSim step of an X8 bare, as (a) steps it, and of the same X8
    flying the FBWA system (:func:`testbed.autopilot.fbwa_jsbsim.fbwa_system_xml` at its
    default rates, engaged, sticks centred), each ``n_aircraft`` aircraft stepped in stretches
    as (a); and the airspeed the first FBWA computed last (m/s: the system's own output, 0 if
    it never ran)."""
    from testbed.autopilot.fbwa_jsbsim import ENGAGED, PREFIX, PWM, fbwa_system_xml

    steps = round(duration_s * 120)
    bare = _stepped_wall_s(_trimmed_x8s(n_aircraft), steps)
    flying = _trimmed_x8s(n_aircraft, (fbwa_system_xml(),))
    for a in flying:
        a.fdm[ENGAGED] = 1.0
        for name, pwm in zip(PWM, (1500.0, 1500.0, 1500.0), strict=True):
            a.fdm[name] = pwm
    fbwa = _stepped_wall_s(flying, steps)
    per_step = 1e6 / (steps * n_aircraft)
    return bare * per_step, fbwa * per_step, float(flying[0].fdm[PREFIX + "airspeed-mps"])


def run_fbwa_cost(repeats: int = 3, out=print) -> dict[str, Any]:
    """(g) ``repeats`` times: the row keyed ``plant: "fbwa_system"`` with the medians, the
    FBWA's share of a step and the ceiling it puts on (b)'s full/raw, bare / with FBWA (what
    full/raw would be if nothing but the FBWA cost anything), printed as a line."""
    samples = [fbwa_step_costs() for _ in range(repeats)]
    bare = float(np.median([s[0] for s in samples]))
    fbwa = float(np.median([s[1] for s in samples]))
    ceiling = float(np.median([b / f for b, f, _ in samples]))
    row = {
        "plant": "fbwa_system", "aircraft": FBWA_COST_AIRCRAFT, "repeats": repeats,
        "duration_s": FBWA_COST_DURATION_S, "bare_us_per_step": bare, "fbwa_us_per_step": fbwa,
        "fbwa_extra_us_per_step": fbwa - bare, "ceiling_full_over_raw": ceiling,
        "samples": [{"bare": b, "fbwa": f} for b, f, _ in samples],
    }  # fmt: skip
    out(f"  FBWA inside JSBSim: {bare:.1f} -> {fbwa:.1f} us per X8 step "
        f"(+{fbwa - bare:.1f} us): full/raw can be at most {ceiling:.2f}")  # fmt: skip
    return row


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


def scenario_rate(duration_s: float) -> tuple[int, float, float]:
    """(d): (aircraft, aircraft-seconds per wall second, real-time factor) of the first
    ``duration_s`` seconds of the default scenario as shipped, recording off."""
    from testbed.build import load_and_build
    from testbed.runner import make_simulation

    built = load_and_build(SCENARIO, duration_s=duration_s)
    sc = built.scenario
    aircraft = len(sc.agents) + (sc.leader.kind == "aircraft")
    sim, _ = make_simulation(built, keep_series=False)
    t0 = time.perf_counter()
    result = sim.run()
    wall = time.perf_counter() - t0
    if result.status != "completed":
        raise RuntimeError(f"bench run of {SCENARIO} ended {result.status} at "
                           f"{result.sim_time_s} s")  # fmt: skip
    return aircraft, aircraft * result.sim_time_s / wall, result.sim_time_s / wall


def run_scenario(
    duration_s: float = SCENARIO_DURATION_S, repeats: int = 3, out=print
) -> dict[str, Any]:
    """(d) beside (a) with as many aircraft, ``repeats`` times interleaved: the row keyed
    ``scenario``, printed as a line of its own."""
    samples = []
    for _ in range(repeats):
        aircraft, full, rtf = scenario_rate(duration_s)
        samples.append((raw_rate(aircraft, duration_s), full, rtf))
    raw, full, rtf = (float(np.median([s[k] for s in samples])) for k in range(3))
    row = {
        "scenario": SCENARIO,
        "aircraft": aircraft,
        "duration_s": duration_s,
        "repeats": repeats,
        "raw_aircraft_s_per_s": raw,
        "full_aircraft_s_per_s": full,
        "full_over_raw": float(np.median([f / r for r, f, _ in samples])),
        "real_time_factor": rtf,
        "samples": [{"raw": r, "full": f, "real_time_factor": x} for r, f, x in samples],
    }
    out(f"\n{'scenario':<22} {'aircraft':>8} {'sim s':>6} {'raw ac-s/s':>11} {'full ac-s/s':>12}"
        f" {'full/raw':>9} {'x real time':>12}")  # fmt: skip
    out(f"{SCENARIO:<22} {aircraft:>8} {duration_s:>6g} {raw:>11.0f} {full:>12.1f}"
        f" {row['full_over_raw']:>9.3f} {rtf:>12.1f}")  # fmt: skip
    return row


STARTUP = {
    "run_1s": "testbed run --duration 1 --no-rrd --no-tlog --out DIR",
    "run_1s_compiled": "the same, TESTBED_KERNELS=kernel (numba)",
    "python_c_jsbsim": "python -c: import jsbsim, load one X8, step 1 s",
    "help": "testbed --help",
    "validate": f"testbed validate {SCENARIO}",
}
"""(e): the start-up rows, by key, with what each runs."""


def startup_commands(folder: Path) -> dict[str, list[str]]:
    """The command line of each :data:`STARTUP` row; the run writes ``folder/run``."""
    from testbed.plants.jsbsim_aircraft import aircraft_root  # imports no JSBSim

    root = aircraft_root()
    code = BASELINE_CODE.format(engines=str(root / "Engines"), folder=str(root / "skywalker_x8"),
                                root=str(root))  # fmt: skip
    testbed = [sys.executable, "-m", "testbed"]
    run = ["run", "--duration", "1", "--no-rrd", "--no-tlog", "--out", str(folder / "run")]
    return {
        "run_1s": [*testbed, *run],
        "run_1s_compiled": ["env", "TESTBED_KERNELS=kernel", *testbed, *run],
        "python_c_jsbsim": [sys.executable, "-c", code],
        "help": [*testbed, "--help"],
        "validate": [*testbed, "validate", SCENARIO],
    }


def _children_cpu_s() -> float:
    """User + system CPU seconds of this process's waited-for children so far."""
    import resource  # POSIX (as is the rest of the testbed's process handling)

    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _wall_s(name: str, cmd: list[str]) -> tuple[float, float]:
    """Seconds from launching ``cmd`` to its exit, and the CPU seconds (user + system) it used:
    a shared machine's load stretches the first far more than the second. RuntimeError when it
    fails."""
    cpu0, t0 = _children_cpu_s(), time.perf_counter()
    proc = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                          check=False)  # fmt: skip
    wall, cpu = time.perf_counter() - t0, _children_cpu_s() - cpu0
    if proc.returncode != 0:
        tail = " ".join(proc.stderr.split()[-40:])
        raise RuntimeError(f"start-up command {name} exited {proc.returncode}: {tail}")
    return wall, cpu


def run_startup(repeats: int = 3, out=print) -> list[dict[str, Any]]:
    """(e): each :data:`STARTUP` command once untimed, then ``repeats`` times interleaved; a row
    per command (keyed ``startup``) with the median wall time and the median CPU time
    (``cpu_s``, user + system, which the machine's load disturbs less), printed as a table;
    ``run_1s`` also carries both ratios to ``python_c_jsbsim``."""
    tmp = Path(tempfile.mkdtemp(prefix="testbed-bench-startup-"))
    try:
        commands = startup_commands(tmp)
        samples: dict[str, list[float]] = {name: [] for name in commands}
        cpu: dict[str, list[float]] = {name: [] for name in commands}
        for k in range(repeats + 1):  # the first round warms the caches, untimed
            for name, cmd in commands.items():
                shutil.rmtree(tmp / "run", ignore_errors=True)  # each run writes a new one
                wall, used = _wall_s(name, cmd)
                if k:
                    samples[name].append(wall)
                    cpu[name].append(used)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    rows = [{"startup": name, "command": STARTUP[name], "repeats": repeats,
             "wall_s": float(np.median(samples[name])), "samples_s": samples[name],
             "cpu_s": float(np.median(cpu[name])), "samples_cpu_s": cpu[name]}
            for name in commands]  # fmt: skip
    for key, times in (("over_python_c", samples), ("cpu_over_python_c", cpu)):
        runs, base = times["run_1s"], times["python_c_jsbsim"]
        rows[0][key] = float(np.median([r / b for r, b in zip(runs, base, strict=True)]))
    # numba's fixed cost: the compiled run's CPU beyond the interpreted one's (a 1 s run is
    # interpreted by default, testbed.arrays.interpreted_pays), pairwise
    compiled = rows[list(commands).index("run_1s_compiled")]
    compiled["numba_start_cpu_s"] = float(np.median([
        c - r for c, r in zip(cpu["run_1s_compiled"], cpu["run_1s"], strict=True)]))  # fmt: skip
    out(f"\n{'start-up, whole processes (median of ' + str(repeats) + ')':<58} {'wall s':>7}"
        f" {'cpu s':>6}")  # fmt: skip
    for row in rows:
        extra = ""
        if "over_python_c" in row:
            extra = (f"  {row['over_python_c']:.1f}x python -c"
                     f" ({row['cpu_over_python_c']:.1f}x in CPU)")  # fmt: skip
        if "numba_start_cpu_s" in row:
            extra = f"  numba's start-up: {row['numba_start_cpu_s']:.2f} s of CPU"
        out(f"  {row['command']:<56} {row['wall_s']:>7.2f} {row['cpu_s']:>6.2f}{extra}")
    return rows


KERNEL_COST_DURATION_S = 20.0
"""(f): the flight over which the interpreted kernels' cost is measured."""

_KERNEL_COST_CODE = """\
import json, sys, time
from testbed.build import load_and_build
from testbed.runner import make_simulation
make_simulation(load_and_build({scenario!r}, duration_s=0.5), keep_series=False)[0].run()
built = load_and_build({scenario!r}, duration_s={duration!r})
sim, _ = make_simulation(built, keep_series=False)
cpu = time.process_time()
status = sim.run().status
print(json.dumps({{"cpu_s": time.process_time() - cpu, "status": status,
                  "aircraft": len(built.scenario.agents) + 1}}))
"""


def run_kernel_cost(repeats: int = 3, out=print) -> dict[str, Any]:
    """(f): what the interpreted kernels cost, the figure ``testbed run``'s choice of compiled or
    interpreted kernels rests on (:func:`testbed.arrays.interpreted_pays`): the CPU time of the
    loop alone (set-up not timed, and the kernels loaded before, by a first 0.5 s flight in the
    same process: a kernel some block loads at its first call would otherwise count) of
    :data:`KERNEL_COST_DURATION_S` of the default scenario, in a fresh process with
    ``TESTBED_KERNELS=python`` and one with ``kernel``, ``repeats``
    times interleaved; a row keyed ``startup: "kernel_cost"`` with both medians and the median
    pairwise difference per aircraft per simulated second (``interpreted_s_per_aircraft_s``).
    RuntimeError when a process fails."""
    code = _KERNEL_COST_CODE.format(scenario=SCENARIO, duration=KERNEL_COST_DURATION_S)
    cpu: dict[str, list[float]] = {"python": [], "kernel": []}
    aircraft = 1
    for _ in range(repeats):
        for mode in cpu:
            env = dict(os.environ, TESTBED_KERNELS=mode)
            proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                  env=env, check=False)  # fmt: skip
            if proc.returncode != 0:
                raise RuntimeError(f"kernel cost ({mode}) failed: {proc.stderr[-2000:]}")
            result = json.loads(proc.stdout.strip().splitlines()[-1])
            cpu[mode].append(result["cpu_s"])
            aircraft = result["aircraft"]
    scale = KERNEL_COST_DURATION_S * aircraft
    row = {
        "startup": "kernel_cost", "repeats": repeats, "duration_s": KERNEL_COST_DURATION_S,
        "aircraft": aircraft, "interpreted_loop_cpu_s": float(np.median(cpu["python"])),
        "compiled_loop_cpu_s": float(np.median(cpu["kernel"])),
        "samples_interpreted_cpu_s": cpu["python"], "samples_compiled_cpu_s": cpu["kernel"],
        "interpreted_s_per_aircraft_s": float(np.median(
            [(p - k) / scale for p, k in zip(cpu["python"], cpu["kernel"], strict=True)])),
    }  # fmt: skip
    per_ms = row["interpreted_s_per_aircraft_s"] * 1e3
    out(f"  kernels interpreted, {SCENARIO} {KERNEL_COST_DURATION_S:g} s, loop CPU "
        f"{row['interpreted_loop_cpu_s']:.2f} s against {row['compiled_loop_cpu_s']:.2f} s "
        f"compiled: {per_ms:.2f} ms per aircraft-second")  # fmt: skip
    return row


def run_bench(
    sizes=SIZES,
    duration_s: float | None = None,
    out=print,
    repeats: int = 3,
    scenario_duration_s: float | None = SCENARIO_DURATION_S,
    startup: bool = True,
) -> list[dict[str, Any]]:
    """Measure every size ``repeats`` times, interleaved; ``duration_s`` defaults to 20 s of
    flight shrinking with n. Then the default scenario's first ``scenario_duration_s`` seconds
    (None: not measured) and, with ``startup``, the start-up of whole processes, each
    ``repeats`` times too. ValueError on the options :func:`option_problem` refuses."""
    problem = option_problem(list(sizes), duration_s, repeats, None, scenario_duration_s)
    if problem:
        raise ValueError(problem)
    os.environ.setdefault("CI", "1")  # no Rerun analytics from a benchmark (nor its processes)
    rows = _size_rows(sizes, duration_s, out, repeats)
    rows.append(run_fbwa_cost(repeats, out))
    if scenario_duration_s is not None:
        rows.append(run_scenario(scenario_duration_s, repeats, out))
    if startup:
        rows.extend(run_startup(repeats, out))
        rows.append(run_kernel_cost(repeats, out))
    return rows


def _size_rows(sizes, duration_s: float | None, out, repeats: int) -> list[dict[str, Any]]:
    """(a), (b) and (c) for every size: a row each, printed as a table."""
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
    """``{"rows": [...]}`` as the issue's contract gives it (the module docstring: a row per
    size, the default scenario's and the start-up rows)."""
    Path(path).write_text(json.dumps({"rows": rows}, indent=2) + "\n")
