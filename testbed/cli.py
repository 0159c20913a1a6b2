"""The ``testbed`` command line (the commands in README.md; the layers in docs/architecture.md).

Exit codes: 0 success; 1 a run ended badly (crashed, diverged) or failed one of its specs
(``specs:``, ``--spec``; ``testbed batch``: any run did); 2 bad input (scenario, arguments).
``testbed batch`` stopped by SIGINT / SIGTERM: 130 / 143 (the same command resumes it).
Bad input never prints a traceback: one line ``error: FILE:LINE: FIELD: MESSAGE``
(``testbed validate``: one such line per problem of a file, at most :data:`MAX_ERRORS`).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from testbed import __version__
from testbed.errors import ScenarioError

if TYPE_CHECKING:
    from testbed.build import Built
    from testbed.telemetry.session import TelemetryOptions

# Start-up: this module imports only the standard library and testbed.errors; each command
# imports what it needs (the scenario model, JSBSim, pyarrow, Rerun, dask) when it runs, so
# ``testbed --help`` and ``testbed validate`` load neither JSBSim, Rerun, pandas nor dask
# (tests/test_startup.py).

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2

DEFAULT_SCENARIO_HELP = "paper_2019_rectangle"
"""testbed.scenario.DEFAULT_SCENARIO, repeated here for the help text (importing the scenario
model for it would cost every command line its start-up; tests/test_startup.py checks the two
agree)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own usage errors: exit 2, no traceback
        self.print_usage(sys.stderr)
        print(f"error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="testbed", description="Multi-UAV formation-flight testbed.")
    p.add_argument("--version", action="version", version=f"testbed {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run one scenario and write its run directory")
    run.add_argument(
        "scenario",
        nargs="?",
        help=f"a YAML file or the name of a shipped scenario (default: {DEFAULT_SCENARIO_HELP})",
    )
    run.add_argument("--out", type=Path, help="run directory (default: runs/NAME[-k])")
    run.add_argument("--force", action="store_true", help="replace an existing run directory")
    run.add_argument("--seed", type=int, help="override the scenario seed")
    run.add_argument("--duration", type=float, help="override duration_s (s)")
    run.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="PATH=VALUE",
        help="override a scenario field by dotted path, e.g. --set formation.gamma=2",
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar or summary table")
    run.add_argument("--spec", dest="specs", action="append", default=[], metavar="TEXT",
                     help="a requirement on the summary, e.g. 'rms_position_error_steady_m <= "
                     "6' (repeatable; added to the scenario's specs:; exit 1 when one "
                     "fails)")  # fmt: skip
    rec = run.add_argument_group("recording (Rerun, MAVLink)")
    rec.add_argument("--spawn", action="store_true", help="start a Rerun viewer and stream to it")
    rec.add_argument(
        "--connect", metavar="URL", help="stream to a running Rerun viewer or server "
        "(e.g. rerun+http://127.0.0.1:9876/proxy)",
    )  # fmt: skip
    rec.add_argument(
        "--rrd", type=Path, metavar="FILE", help="Rerun file (default DIR/recording.rrd)"
    )
    rec.add_argument("--no-rrd", action="store_true", help="write no .rrd recording")
    rec.add_argument("--no-tlog", action="store_true", help="write no MAVLink .tlog files")
    rec.add_argument(
        "--mavlink-udp", metavar="HOST:PORT", help="also stream MAVLink live over UDP "
        "(e.g. 127.0.0.1:14550 for a ground station; off by default)",
    )  # fmt: skip
    pace = rec.add_mutually_exclusive_group()
    pace.add_argument("--speed", type=float, metavar="K",
                      help="pace the run to K simulated seconds per wall second (default: as "
                      "fast as it goes); outputs are the same")  # fmt: skip
    pace.add_argument("--realtime", action="store_true", help="pace the run to the wall clock "
                      "(--speed 1)")  # fmt: skip

    batch = sub.add_parser("batch", help="run sweeps and seeds in parallel into a results table")
    batch.add_argument("scenarios", nargs="+", help="YAML files or shipped scenario names")
    batch.add_argument("--sweep", type=Path, help="sweep file (grid, zip, random)")
    batch.add_argument("--seeds", type=int, help="run each point with N seeds (seed, seed+1, ...)")
    batch.add_argument("--workers", type=int,
                       help="local worker processes (default: one per core; at most two per "
                       "core)")  # fmt: skip
    batch.add_argument("--scheduler", metavar="ADDRESS",
                       help="a dask.distributed scheduler (tcp://HOST:PORT) instead of local "
                       "processes")  # fmt: skip
    batch.add_argument("--out", type=Path, required=True, help="batch directory")
    batch.add_argument("--record", choices=("none", "failed", "all"), default="none",
                       help="Rerun recordings to keep per run (default none)")  # fmt: skip
    batch.add_argument("--retry-failed", action="store_true",
                       help="rerun the failed rows of an existing table")  # fmt: skip
    batch.add_argument("--duration", type=float, help="override duration_s of every run (s)")
    batch.add_argument("--set", dest="overrides", action="append", default=[],
                       metavar="PATH=VALUE", help="override a field of every run")  # fmt: skip
    batch.add_argument("--quiet", action="store_true", help="no progress bar or closing table")
    batch.add_argument("--spec", dest="specs", action="append", default=[], metavar="TEXT",
                       help="a requirement checked on every run (repeatable; added to each "
                       "scenario's specs:; exit 1 when a run fails one)")  # fmt: skip

    fal = sub.add_parser("falsify", help="search a space of variants for runs that break a spec")
    fal.add_argument("scenario", help="a YAML file or the name of a shipped scenario")
    fal.add_argument("--space", type=Path, required=True,
                     help="space file: bounded axes (uniform, integer, choice) by scenario path, "
                     "or a shipped one's name (paper_link_wind)")  # fmt: skip
    fal.add_argument("--spec", dest="specs", action="append", default=[], metavar="TEXT",
                     help="a requirement to break, e.g. 'rms_position_error_steady_m <= 10' "
                     "(repeatable; the scenario's specs: count too)")  # fmt: skip
    fal.add_argument("--budget", type=int, required=True, help="evaluations (runs) to spend")
    fal.add_argument(
        "--sampler",
        default="tpe",
        metavar="NAME",
        help="tpe (default), cmaes, or random (the baseline: uniform draws)",
    )
    fal.add_argument(
        "--search-seed",
        type=int,
        default=0,
        metavar="K",
        help="seeds the sampler (default 0); the run seed is an axis: seed",
    )
    fal.add_argument("--workers", type=int,
                     help="local worker processes (default: one per core)")  # fmt: skip
    fal.add_argument("--scheduler", metavar="ADDRESS",
                     help="a dask.distributed scheduler (tcp://HOST:PORT)")  # fmt: skip
    fal.add_argument("--duration", type=float, help="override duration_s of every run (s)")
    fal.add_argument("--set", dest="overrides", action="append", default=[],
                     metavar="PATH=VALUE", help="override a field of every run")  # fmt: skip
    fal.add_argument(
        "--keep",
        type=int,
        default=1,
        metavar="N",
        help="counterexample files to write: the N worst violations (default 1)",
    )
    fal.add_argument("--record", choices=("none", "failed", "all"), default="none",
                     help="Rerun recordings to keep per run (default none)")  # fmt: skip
    fal.add_argument("--out", type=Path, required=True, help="search directory (a batch one)")
    fal.add_argument("--quiet", action="store_true", help="no progress bar or closing lines")

    reg = sub.add_parser("regress", help="run the regression suite against stored baselines")
    reg.add_argument("suite", nargs="?", type=Path,
                     help="folder of scenario files (default: scenarios/regression)")  # fmt: skip
    reg.add_argument("--baselines", type=Path, help="baseline folder (default SUITE/baselines)")
    reg.add_argument("--update", action="store_true", help="rewrite the baselines on purpose")
    reg.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                     help="local worker processes (default: one per core)")  # fmt: skip
    reg.add_argument("--set", dest="overrides", action="append", default=[],
                     metavar="PATH=VALUE", help="override a field of every case")  # fmt: skip
    reg.add_argument("--out", type=Path, help="keep the runs in this batch directory")
    reg.add_argument("--quiet", action="store_true", help="no progress bar")

    bench = sub.add_parser("bench", help="throughput against raw JSBSim (one process)")
    bench.add_argument("--sizes", type=int, nargs="+", default=[1, 3, 10, 30, 100],
                       help="numbers of followers (an X8 leader flies too)")  # fmt: skip
    bench.add_argument("--duration", type=float, help="simulated seconds per measurement")
    bench.add_argument("--json", type=Path, help="write the figures to this JSON file")
    bench.add_argument("--repeats", type=int, default=3,
                       help="interleaved measurements per size; medians are reported")  # fmt: skip
    bench.add_argument("--scenario-duration", type=float, default=60.0, metavar="S",
                       help="simulated seconds of the default-scenario row (default 60: the "
                       "convergence and a turn)")  # fmt: skip
    bench.add_argument("--no-scenario", action="store_true",
                       help="leave out the default-scenario row")  # fmt: skip
    bench.add_argument("--no-startup", action="store_true",
                       help="leave out the start-up rows (whole processes: a 1 s run, --help, "
                       "validate, against python -c loading JSBSim)")  # fmt: skip

    plot = sub.add_parser("plot", help="write PNG figures of a run or a batch directory")
    plot.add_argument(
        "run_dir",
        type=Path,
        metavar="DIR",
        help="a run directory (paper-style figures) or a batch / falsify "
        "directory (metrics against swept values, histograms, search progress)",
    )
    plot.add_argument("--out", type=Path, help="folder for the PNGs (default DIR/plots)")

    compare = sub.add_parser("compare", help="side-by-side summary differences of two run "
                             "directories and overlaid figures")  # fmt: skip
    compare.add_argument("run_a", type=Path, metavar="RUN_A", help="a run directory (A)")
    compare.add_argument("run_b", type=Path, metavar="RUN_B", help="a run directory (B)")
    compare.add_argument("--out", type=Path, help="folder for differences.json and the figures "
                         "(default ./compare-A-vs-B, -2, -3, ... when taken)")  # fmt: skip

    veh = sub.add_parser(
        "vehicles",
        help="serve the scenario's aircraft as ArduPlane-like "
        "MAVLink vehicles, paced to the wall clock (docs/flightline.md)",
    )
    veh.add_argument("scenario", nargs="?", help="a YAML file or a shipped scenario name "
                     f"(default: {DEFAULT_SCENARIO_HELP}); plant: jsbsim")  # fmt: skip
    veh.add_argument(
        "--speed",
        type=float,
        default=1.0,
        metavar="K",
        help="K x real time (default 1); never changes the physics",
    )
    veh.add_argument("--base-port", type=int, default=14550, metavar="PORT",
                     help="vehicle k (the leader k = 0) listens on PORT + 10 k (default 14550, "
                     "as SITL; 0: free ports, printed)")  # fmt: skip
    veh.add_argument(
        "--bind",
        default="127.0.0.1",
        metavar="ADDRESS",
        help="address to listen on (default 127.0.0.1)",
    )
    veh.add_argument(
        "--out-udp",
        metavar="HOST:PORT",
        help="also send every vehicle's telemetry here (e.g. a ground station)",
    )
    veh.add_argument("--companion-sysid", type=int, default=255, metavar="ID",
                     help="the only system id whose RC overrides are taken (SYSID_MYGCS, "
                     "default 255)")  # fmt: skip
    veh.add_argument("--out", type=Path, help="run directory (default runs/NAME-vehicles[-k])")
    veh.add_argument("--force", action="store_true", help="replace an existing run directory")
    veh.add_argument("--seed", type=int, help="override the scenario seed")
    veh.add_argument("--duration", type=float, help="override duration_s (s, simulated)")
    veh.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="PATH=VALUE",
        help="override a scenario field by dotted path",
    )
    veh.add_argument("--quiet", action="store_true", help="no event lines while serving")

    val = sub.add_parser("validate", help="check scenarios and sweeps without running them")
    val.add_argument("scenarios", nargs="+",
                     help="YAML files (scenarios or sweeps, told apart by their keys) or shipped "
                     "scenario or sweep names")  # fmt: skip
    val.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE")
    val.add_argument("--spec", dest="specs", action="append", default=[], metavar="TEXT",
                     help="also check these specs against each scenario")  # fmt: skip
    val.add_argument("--sweep", metavar="FILE",
                     help="also check every run this sweep makes of each scenario (as testbed "
                     "batch SCENARIO --sweep FILE would, without running)")  # fmt: skip

    sub.add_parser("list", help="the shipped scenarios, sweeps and aircraft, one line each")
    _add_companion(sub)
    return p


def _add_companion(sub: argparse._SubParsersAction) -> None:
    """``testbed companion`` (testbed/flightline/companion.py; README, "From testbed to flight
    line")."""
    c = sub.add_parser("companion", help="the law and middle loop as a real-time MAVLink node "
                       "driving vehicles by RC override")  # fmt: skip
    c.add_argument("scenario", nargs="?", help="a YAML file or a shipped scenario name "
                   f"(default: {DEFAULT_SCENARIO_HELP})")  # fmt: skip
    c.add_argument("--agent", metavar="ID", help="drive only this follower (one process per "
                   "aircraft); default: every follower (one process)")  # fmt: skip
    c.add_argument("--vehicle", dest="vehicles", action="append", default=[],
                   metavar="[ID=]URL", help="a vehicle's pymavlink connection (udpout:HOST:PORT, "
                   "udpin:, tcp:, /dev/ttyUSB0,57600); default udpout:HOST:BASE+10k")  # fmt: skip
    c.add_argument("--leader", metavar="URL", help="the leader vehicle (default "
                   "udpout:HOST:BASE), or 'peer': relayed by a peer companion")  # fmt: skip
    c.add_argument("--peer", dest="peers", action="append", default=[], metavar="ID=URL",
                   help="with --agent: where a neighbour's companion listens "
                   "(default udpout:HOST:PEER_BASE+10k)")  # fmt: skip
    c.add_argument("--listen", metavar="URL", help="with --agent: where the neighbours' states "
                   "arrive (default udpin:HOST:PEER_BASE+10k of this agent)")  # fmt: skip
    c.add_argument("--host", default="127.0.0.1", help="host of the default endpoints")
    c.add_argument("--base-port", type=int, default=14550, help="the leader vehicle's port; "
                   "agent k's is BASE+10k, as testbed vehicles serves them")  # fmt: skip
    c.add_argument("--peer-base-port", type=int, default=15550,
                   help="agent k's companion listens on PEER_BASE+10k")  # fmt: skip
    c.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="vehicle seconds per wall second (the vehicle server's --speed)",
    )
    c.add_argument("--sysid", type=int, default=255, help="our MAVLink system id (default 255, "
                   "the ground-station id ArduPlane takes overrides from)")  # fmt: skip
    c.add_argument("--compid", type=int, default=190, help="our MAVLink component id")
    c.add_argument(
        "--timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="wall seconds to wait for each vehicle's HEARTBEAT and first states",
    )
    c.add_argument("--duration", type=float, metavar="S", help="stop after S vehicle seconds")
    c.add_argument("--start-at", type=float, metavar="T", help="connect now, send the first "
                   "override at vehicle time T s (a hand-over at a set time)")  # fmt: skip
    c.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="PATH=VALUE", help="override a scenario field")  # fmt: skip
    c.add_argument(
        "--report-every",
        type=float,
        default=0.0,
        metavar="S",
        help="a status line every S wall seconds (default: only at the end)",
    )
    c.add_argument("--stats-json", type=Path, metavar="FILE",
                   help="also write the closing figures to FILE")  # fmt: skip
    c.add_argument("--quiet", action="store_true", help="no start-up lines")


def cmd_companion(args: argparse.Namespace) -> int:
    """``testbed companion`` (:func:`testbed.flightline.companion.run_companion`)."""
    from testbed.flightline.companion import CompanionConfig, run_companion

    names = (
        "scenario",
        "overrides",
        "agent",
        "vehicles",
        "leader",
        "peers",
        "listen",
        "host",
        "base_port",
        "peer_base_port",
        "speed",
        "sysid",
        "compid",
        "stats_json",
        "quiet",
    )
    return run_companion(CompanionConfig(**{k: getattr(args, k) for k in names},
                                         timeout_s=args.timeout, duration_s=args.duration,
                                         start_at_s=args.start_at,
                                         report_every_s=args.report_every))  # fmt: skip


def _warn(messages: list[str], source: str) -> None:
    """Print each warning as ``warning: SOURCE: MESSAGE`` on stderr (build.py gives one line per
    kind: Proposition 1's covers every agent it cannot guarantee (A1) for)."""
    for msg in messages:
        print(f"warning: {source}: {msg}", file=sys.stderr)


MAX_ERRORS = 20
"""The most ``error:`` lines ``testbed validate`` prints for one file."""


def _print_errors(exc: ScenarioError) -> None:
    """Every problem of ``exc`` on its own ``error:`` line, at most :data:`MAX_ERRORS`."""
    problems = exc.problems or (exc,)
    for problem in problems[:MAX_ERRORS]:
        print(f"error: {problem}", file=sys.stderr)
    if len(problems) > MAX_ERRORS:
        print(f"error: {exc.source}: and {len(problems) - MAX_ERRORS} more problems",
              file=sys.stderr)  # fmt: skip


SWEEP_KEYS = ("grid", "zip", "random", "seeds")
SCENARIO_KEYS = ("duration_s", "plant", "leader", "agents")


def _sweep_path(name: str) -> Path | None:
    """The sweep file ``name`` means, or None when it means a scenario.

    A name that is not a file is a shipped sweep when no shipped scenario has it. A file is told
    by its top-level keys: any of a scenario's required keys (:data:`SCENARIO_KEYS`) make it a
    scenario; else any of ``grid``, ``zip``, ``random``, ``seeds`` a sweep; else it is a
    scenario when its other keys (besides ``name`` and ``description``) are all scenario
    fields, and a sweep otherwise. A file that does not read as a YAML mapping is left to the
    scenario checks to report.
    """
    from testbed.batch.sweep import shipped_sweeps
    from testbed.scenario import Scenario, is_path_like, load_yaml, shipped_scenarios

    if not is_path_like(name):
        if (shipped_scenarios() / f"{name}.yaml").is_file():
            return None
        sweep = shipped_sweeps() / f"{name}.yaml"
        return sweep if sweep.is_file() else None
    try:
        data, _ = load_yaml(Path(name))
    except ScenarioError:
        return None
    if not isinstance(data, dict):
        return None
    keys = set(data)
    if keys & set(SCENARIO_KEYS):
        return None
    if keys & set(SWEEP_KEYS):
        return Path(name)
    rest = keys - {"name", "description"}
    return None if rest and rest <= set(Scenario.model_fields) else Path(name)


def _validate_sweep(path: Path) -> bool:
    """Check one sweep file on its own (:func:`testbed.batch.sweep.load_sweep`)."""
    from testbed.batch.sweep import load_sweep

    try:
        sweep = load_sweep(path)
    except ScenarioError as exc:
        _print_errors(exc)
        return False
    seeds = f" x {sweep.seeds} seeds" if sweep.seeds else ""
    print(f"ok: {path}: sweep '{sweep.name}', {len(sweep)} points{seeds}, paths "
          f"{', '.join(sweep.paths)} (its runs: testbed validate SCENARIO --sweep "
          f"{path})")  # fmt: skip
    return True


def cmd_validate(args: argparse.Namespace) -> int:
    """``testbed validate``: check scenarios and sweeps; every problem of a file is an
    ``error:`` line (exit 2 when any), warnings are ``warning:`` lines (exit 0)."""
    from testbed.batch.sweep import expand, load_sweep
    from testbed.build import load_and_build

    sweep = None
    if args.sweep is not None:
        try:
            sweep = load_sweep(args.sweep)
        except ScenarioError as exc:
            _print_errors(exc)
            return EXIT_BAD_INPUT
    code = EXIT_OK
    for name in args.scenarios:
        sweep_file = _sweep_path(name)
        if sweep_file is not None:
            code = code if _validate_sweep(sweep_file) else EXIT_BAD_INPUT
            continue
        try:
            built = load_and_build(name, args.overrides)
            _apply_specs(built, args.specs)
            specs = expand([name], sweep, None, args.overrides) if sweep is not None else []
        except ScenarioError as exc:
            _print_errors(exc)
            code = EXIT_BAD_INPUT
            continue
        source = built.source
        _warn(built.warnings, source)
        sc = built.scenario
        runs = f", sweep '{sweep.name}': {len(specs)} runs" if sweep is not None else ""
        print(
            f"ok: {source}: '{sc.name}', plant {sc.plant}, m = {sc.dimension}, "
            f"{len(sc.agents)} agents, {len(sc.formation.edges)} edges, {sc.duration_s:g} s{runs}"
        )
    return code


def _description(path: Path) -> str:
    """The ``description`` of a scenario or sweep file, on one line ('' without one)."""
    import yaml

    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        return f"(cannot read: {type(exc).__name__})"
    text = data.get("description", "") if isinstance(data, dict) else ""
    return " ".join(str(text).split())


def _aircraft_description(xml: Path) -> str:
    """The ``<fileheader><description>`` of a JSBSim model, on one line."""
    import xml.etree.ElementTree as ET

    try:
        node = ET.parse(xml).getroot().find("fileheader/description")
    except (OSError, ET.ParseError) as exc:
        return f"(cannot read: {type(exc).__name__})"
    return " ".join((node.text or "").split()) if node is not None else ""


def cmd_list(args: argparse.Namespace) -> int:
    """``testbed list``: the shipped scenarios, sweeps and aircraft, each with one line."""
    from testbed.batch.sweep import shipped_sweeps
    from testbed.data_files import installed_folder, origin_of
    from testbed.scenario import DEFAULT_SCENARIO, shipped_scenarios

    folder = shipped_scenarios()
    aircraft = installed_folder("aircraft")
    groups = [
        (f"scenarios (testbed run NAME; {folder}, {origin_of(folder)})",
         [(p.stem, _description(p)) for p in sorted(folder.glob("*.yaml"))]),
        (f"sweeps (testbed batch SCENARIO --sweep NAME; {shipped_sweeps()})",
         [(p.stem, _description(p)) for p in sorted(shipped_sweeps().glob("*.yaml"))]),
        (f"aircraft (agents[].aircraft: NAME; {aircraft})",
         [(d.name, _aircraft_description(d / f"{d.name}.xml")) for d in sorted(aircraft.iterdir())
          if (d / f"{d.name}.xml").is_file()]),
    ]  # fmt: skip
    for k, (title, rows) in enumerate(groups):
        print(("\n" if k else "") + title)
        width = max((len(name) for name, _ in rows), default=0)
        for name, text in rows:
            default = " (default)" if k == 0 and name == DEFAULT_SCENARIO else ""
            print(f"  {name:<{width}}  {text}{default}".rstrip())
    return EXIT_OK


def _say_source(name: str | None, source: str) -> None:
    """For a shipped name (or the default), which file it resolved to, on stderr: the working
    tree's copy when run from a checkout, else the installed package's."""
    from testbed.data_files import origin_of
    from testbed.scenario import DEFAULT_SCENARIO, is_path_like

    if name is None or not is_path_like(name):
        shown = name or f"{DEFAULT_SCENARIO} (the default)"
        print(f"scenario: {shown} is {source} ({origin_of(Path(source))})", file=sys.stderr)


def _default_out(name: str) -> Path:
    """``runs/NAME``, else ``runs/NAME-k`` for the first free k: nothing there (not even a
    dangling link) and no run writing it (its lock ``runs/.NAME-k.lock``). ``name`` is a
    validated scenario name, a safe folder name."""
    runs = Path("runs")

    def free(stem: str) -> bool:
        return not os.path.lexists(runs / stem) and not os.path.lexists(runs / f".{stem}.lock")

    if free(name):
        return runs / name
    k = 1
    while not free(f"{name}-{k}"):
        k += 1
    return runs / f"{name}-{k}"


class _Stopped(BaseException):
    """SIGTERM or SIGHUP during ``testbed run``: unwinds the run like Ctrl-C does, so its staging
    folder is removed and nothing is written."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


@contextmanager
def _stop_on_terminate() -> Iterator[None]:
    """While inside, SIGTERM and SIGHUP raise :class:`_Stopped` (once: a second one is ignored
    while the run cleans up); the previous handlers are back after. Outside the main thread
    (signals cannot be caught there) nothing changes."""
    import signal

    from testbed.signals import handling

    names = (signal.SIGTERM, signal.SIGHUP)

    def stop(signum: int, _frame: object) -> None:
        for name in names:
            signal.signal(name, signal.SIG_IGN)
        raise _Stopped(signum)

    with handling(names, stop):
        yield


def _rrd_problem(rrd: Path, out_dir: Path) -> str | None:
    """Why ``--rrd FILE`` cannot be written beside a run into ``out_dir``, or None (creates
    nothing): a file name within the limit, not the run directory, in it or above it (the run
    directory is written whole and moved into place), not a directory, under a directory."""
    from testbed.run_dir import NAME_MAX, resolved_out_dir

    if rrd.name in ("", ".", ".."):
        return "not a file name"
    size = len(os.fsencode(rrd.name))
    if size > NAME_MAX:
        return f"its name is {size} bytes, at most {NAME_MAX}"
    path, target = resolved_out_dir(rrd), resolved_out_dir(out_dir)
    if path == target or target in path.parents:
        return (f"is in the run directory --out {out_dir}, which is written whole (leave --rrd "
                "out: the recording is then DIR/recording.rrd)")  # fmt: skip
    if path in target.parents:
        return f"is a folder of the run directory --out {out_dir}"
    try:
        if path.is_dir():
            return "is a directory"
        folder = path.parent
        while not folder.exists():
            folder = folder.parent
        if not folder.is_dir():
            return f"{folder} is not a directory"
    except OSError as exc:
        return f"cannot be checked: {exc.strerror or exc}"
    return None


def cmd_run(args: argparse.Namespace) -> int:
    """``testbed run``: one scenario into its run directory (:func:`testbed.run_dir.run_to_dir`)."""
    from testbed.build import load_and_build
    from testbed.errors import one_line
    from testbed.run_dir import OutDirError, failed_outputs, out_dir_problem, run_to_dir
    from testbed.scenario import resolve_scenario_path

    try:
        built = load_and_build(args.scenario, args.overrides, args.seed, args.duration)
        built = _apply_specs(built, args.specs)
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    source = str(resolve_scenario_path(args.scenario))
    _warn(built.warnings, source)
    out_dir = args.out or _default_out(built.scenario.name)
    problem = out_dir_problem(out_dir, args.force)
    if problem:
        print(f"error: --out {out_dir}: {problem}", file=sys.stderr)
        return EXIT_BAD_INPUT
    rrd_problem = None if args.rrd is None else _rrd_problem(args.rrd, out_dir)
    if rrd_problem:
        print(f"error: --rrd {args.rrd}: {rrd_problem}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        options = _telemetry_options(args, out_dir)
        pacer = _pacer(args, built, lambda message: _warn([message], source))
        # compiled or interpreted kernels (the same bits): interpreted when numba's start-up
        # would cost more than this run saves by it (testbed.arrays.interpreted_pays)
        from testbed.arrays import kernels_for_run

        kernels = kernels_for_run(built.scenario.duration_s, len(built.scenario.agents) + 1)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if not args.quiet:
        _say_source(args.scenario, source)
    try:
        with _stop_on_terminate(), kernels:  # SIGTERM unwinds the run: its staging is removed
            summary = run_to_dir(
                built, out_dir, options, force=args.force,
                progress=not args.quiet,  # a bar on a terminal, else periodic lines
                rrd_in_run_dir=options.rrd is None and not args.no_rrd, run_name=str(out_dir),
                warn=lambda message: _warn([message], source), pacer=pacer,
            )  # fmt: skip
    except OutDirError as exc:  # found before the run: taken by another run, not writable
        print(f"error: --out {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except _Stopped as exc:
        print(f"interrupted: testbed run stopped by signal {exc.signum}; nothing was written to "
              f"{out_dir}", file=sys.stderr)  # fmt: skip
        return 128 + exc.signum
    except OSError as exc:  # the outputs could not be written (the run itself is lost)
        print(f"error: {one_line(str(exc))}", file=sys.stderr)
        return EXIT_FAILED
    _warn([w for w in summary["warnings"] if w not in built.warnings], source)  # the run's own
    if pacer is not None and pacer.report():
        _warn([pacer.report()], source)
    if not args.quiet:
        _print_summary(summary, out_dir)
        _print_specs(summary)
    failed = failed_outputs(summary, out_dir)  # a sink that could not write its file
    for line in failed:
        print(f"error: {line}", file=sys.stderr)
    ok = summary["status"] == "completed" and summary.get("specs_passed") is not False
    return EXIT_OK if ok and not failed else EXIT_FAILED


def _telemetry_options(args: argparse.Namespace, out_dir: Path) -> TelemetryOptions:
    """The recording flags of ``testbed run``; ValueError naming the flag when one is bad."""
    from testbed.telemetry.session import TelemetryOptions, parse_udp

    if args.rrd is not None and args.no_rrd:
        raise ValueError("--rrd and --no-rrd contradict each other")
    if args.connect is not None and not args.connect.startswith(
        ("rerun://", "rerun+http://", "rerun+https://")
    ):
        raise ValueError(
            f"--connect {args.connect}: not a Rerun URL (rerun+http://HOST:PORT/proxy)"
        )
    if args.mavlink_udp is not None:
        try:
            host, port = parse_udp(args.mavlink_udp)
        except ValueError as exc:
            raise ValueError(f"--mavlink-udp: {exc}") from None
        import socket

        try:  # as the UDP output will, now rather than once the run has started
            socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        except OSError as exc:
            raise ValueError(f"--mavlink-udp {args.mavlink_udp}: cannot resolve {host!r}: "
                             f"{exc.strerror or exc}") from None  # fmt: skip
    return TelemetryOptions(rrd=args.rrd, spawn=args.spawn, connect=args.connect,
                            tlog=not args.no_tlog, mavlink_udp=args.mavlink_udp)  # fmt: skip


def _pacer(args: argparse.Namespace, built: Any, warn: Any) -> Any:
    """The wall-clock pacer of ``--speed K`` / ``--realtime`` (:mod:`testbed.pacing`), None
    without them; ValueError naming the flag when K is not > 0, or when ``--mavlink-udp`` is
    asked of a plant that streams no MAVLink."""
    if args.mavlink_udp is not None:
        from testbed.assembly.registry import plant_kind

        if not plant_kind(built.scenario.plant).aircraft:
            raise ValueError(
                f"--mavlink-udp: plant {built.scenario.plant} streams no MAVLink (only "
                "aircraft runs, plant: jsbsim, have vehicles to stream)"
            )
    speed = 1.0 if args.realtime else args.speed
    if speed is None:
        return None
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"--speed: must be a number > 0 (simulated s per wall s), got {speed:g}")
    from testbed.pacing import Pacer

    return Pacer(speed, built.scenario.rates_hz.physics, warn=warn)


def _batch_warning(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr)


def cmd_batch(args: argparse.Namespace) -> int:
    """``testbed batch``: runs into ``--out`` (:func:`testbed.batch.runner.run_batch`).

    SIGINT and SIGTERM stop it cleanly: no new runs, the running ones get a few seconds (a
    second signal: none), every finished run is recorded, staging is removed, one line
    ``interrupted: ...`` on stderr, exit 130 (SIGINT) or 143 (SIGTERM); the same command
    resumes.
    """
    from testbed.batch.executors import Stop, max_workers, stop_on_signals
    from testbed.batch.runner import BatchError, closing_table, manifest_of, run_batch
    from testbed.batch.sweep import MAX_SEEDS, expand, load_sweep
    from testbed.specs import batch_specs, spec_table

    started = time.monotonic()  # the batch's wall time counts the sweep's expansion too
    most = max_workers()
    workers = most // 2 if args.workers is None else args.workers
    if not 1 <= workers <= most:
        print(f"error: --workers {workers}: must be 1..{most} (twice the cores)",
              file=sys.stderr)  # fmt: skip
        return EXIT_BAD_INPUT
    if args.seeds is not None and not 1 <= args.seeds <= MAX_SEEDS:
        print(f"error: --seeds {args.seeds}: must be 1..{MAX_SEEDS}", file=sys.stderr)
        return EXIT_BAD_INPUT
    base = list(args.overrides)
    if args.duration is not None:
        base.append(f"duration_s={args.duration!r}")
    try:
        sweep = load_sweep(args.sweep) if args.sweep is not None else None
        specs = expand(args.scenarios, sweep, args.seeds, base)
        checks = batch_specs(args.specs, args.scenarios, base)
        manifest = manifest_of(args.scenarios, args.sweep, args.seeds, args.overrides,
                               args.duration, checks)  # fmt: skip
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # a scenario or sweep file gone since it was read
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.out.exists() and not args.out.is_dir():
        print(f"error: --out {args.out}: exists and is not a directory", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.scheduler:
        from testbed.batch.executors import DaskExecutor

        try:
            executor = DaskExecutor(args.scheduler)
        except (OSError, TimeoutError, ValueError) as exc:
            print(f"error: --scheduler {args.scheduler}: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
    else:
        from testbed.batch.executors import LocalExecutor

        executor = LocalExecutor(workers)
    stop = Stop()
    try:
        with stop_on_signals(stop):
            outcome = run_batch(specs, args.out, executor, record=args.record,
                                retry_failed=args.retry_failed,
                                progress=not args.quiet and sys.stderr.isatty(), stop=stop,
                                manifest=manifest, warn=_batch_warning,
                                started=started, spec_texts=checks)  # fmt: skip
    except BatchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    finally:
        executor.close()
    if outcome.interrupted is not None:
        done = len(specs) - outcome.left
        print(f"interrupted: {done} run(s) done, {outcome.left} left; resume with the same "
              "command", file=sys.stderr)  # fmt: skip
        return 128 + outcome.interrupted
    if not args.quiet:
        print(closing_table(outcome.rows))
        if any(r.get("specs_passed") is not None for r in outcome.rows):
            print(spec_table(outcome.rows))
        recovered = f", {outcome.recovered} recovered" if outcome.recovered else ""
        share = outcome.timing()["loop_share"]  # the figure batch.json records, as printed
        spent = (f"; wall {outcome.wall_time_s:.0f} s, {share:.0%} of {outcome.workers} "
                 "worker(s)' time in simulation loops" if share is not None else "")  # fmt: skip
        print(f"{outcome.ran} run(s) now, {outcome.skipped} already in the table{recovered}, "
              f"{outcome.failed} failed; table: {args.out / 'results.parquet'}{spent}")  # fmt: skip
    failed_specs = any(r.get("specs_passed") is False for r in outcome.rows)
    return EXIT_OK if outcome.failed == 0 and not failed_specs else EXIT_FAILED


def cmd_falsify(args: argparse.Namespace) -> int:
    """``testbed falsify``: :func:`testbed.batch.falsify.command` (exit 0 not falsified, 1
    falsified, 2 bad input, 130 / 143 stopped: the same command resumes)."""
    from testbed.batch.falsify import command

    return command(args, warn=_batch_warning)


def cmd_regress(args: argparse.Namespace) -> int:
    from testbed.regress import default_suite, run_suite, table

    suite = args.suite or default_suite()
    if not suite.is_dir():
        print(f"error: {suite}: not a folder of scenario files", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.workers < 1:
        print(f"error: --workers {args.workers}: must be >= 1", file=sys.stderr)
        return EXIT_BAD_INPUT
    baselines = args.baselines or suite / "baselines"
    try:
        outcome = run_suite(suite, baselines, args.workers, args.update, args.overrides,
                            args.out, progress=not args.quiet and sys.stderr.isatty())  # fmt: skip
    except (ScenarioError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(table(outcome.rows))
    if args.update:
        print(f"baselines rewritten: {', '.join(outcome.updated) or 'none (all unchanged)'} "
              f"in {baselines}")  # fmt: skip
        return EXIT_OK
    bad = [r for r in outcome.rows if r.failed]
    print(f"regress: {len(bad)} regression(s) in {len(outcome.rows)} rows"
          + ("" if bad else ": all within tolerance"))  # fmt: skip
    return EXIT_FAILED if bad else EXIT_OK


def cmd_vehicles(args: argparse.Namespace) -> int:
    """``testbed vehicles``: the scenario's aircraft as MAVLink vehicles
    (:func:`testbed.flightline.vehicle_server.serve`)."""
    from testbed.flightline.vehicle_server import ServeOptions, serve

    options = ServeOptions(
        args.scenario, args.overrides, args.seed, args.duration, args.speed, args.base_port,
        args.bind, args.out_udp, args.companion_sysid,
        args.out or _default_out(f"{_scenario_name(args.scenario)}-vehicles"), args.force,
        args.quiet,
    )  # fmt: skip
    try:
        return serve(options, lambda line: print(line, flush=True))
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _scenario_name(scenario: str | None) -> str:
    """The folder-safe stem of a scenario argument (a file's stem, or the name as given)."""
    name = Path(scenario).stem if scenario else DEFAULT_SCENARIO_HELP
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name) or "scenario"


def cmd_bench(args: argparse.Namespace) -> int:
    from testbed.bench import option_problem, run_bench, write_json

    scenario_s = None if args.no_scenario else args.scenario_duration
    problem = option_problem(args.sizes, args.duration, args.repeats, args.json, scenario_s)
    if problem:  # checked before the (long) measurement, --json's target too
        print(f"error: {problem}", file=sys.stderr)
        return EXIT_BAD_INPUT
    rows = run_bench(args.sizes, args.duration, repeats=args.repeats,
                     scenario_duration_s=scenario_s, startup=not args.no_startup)  # fmt: skip
    if args.json is not None:
        try:
            write_json(rows, args.json)
        except OSError as exc:
            print(f"error: --json {args.json}: cannot write: {exc.strerror or exc}",
                  file=sys.stderr)  # fmt: skip
            return EXIT_BAD_INPUT
    return EXIT_OK


def cmd_plot(args: argparse.Namespace) -> int:
    from testbed.batch.figures import plot_dir

    try:
        paths = plot_dir(args.run_dir, args.out, warn=_batch_warning)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    for path in paths:
        print(path)
    return EXIT_OK


def cmd_compare(args: argparse.Namespace) -> int:
    from testbed.telemetry.compare import compare_runs

    try:
        out = compare_runs(args.run_a, args.run_b, args.out)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(out.text)
    for note in out.notes:
        print(f"note: {note}", file=sys.stderr)
    for path in out.written:
        print(path)
    return EXIT_OK


def _apply_specs(built: Built, texts: list[str]) -> Built:
    """``built`` with the ``--spec`` texts added to its scenario's specs (testbed.specs);
    ScenarioError (``--spec``) when one does not read or cannot apply to the scenario."""
    if not texts:
        return built
    from testbed.specs import apply_cli_specs

    return apply_cli_specs(built, texts)


def _print_specs(summary: dict) -> None:
    """One line per spec of the summary: PASS or FAIL, value, bound and margin."""
    if summary.get("specs"):
        from testbed.specs import format_result

        for result in summary["specs"]:
            print(format_result(result))


def _fmt(value: object, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def _print_summary(summary: dict, out_dir: Path) -> None:
    s = summary
    print(
        f"{s['scenario']}: {s['status']} after {s['sim_time_s']:g} s simulated in "
        f"{s['wall_time_s']:.2f} s ({_fmt(s['real_time_factor'], '.0f')}x real time), "
        f"seed {s['seed']}"
    )
    head = f"{'agent':<12}{'rms |zeta| m':>14}{'steady m':>10}{'final m':>10}{'reach s':>9}"
    print(head + f"{'conv. s':>9}{'speed m/s':>16}")
    for a in s["agents"][:20]:
        speeds = f"{a['min_speed_mps']:.1f}-{a['max_speed_mps']:.1f}"
        print(
            f"{a['id']:<12}{_fmt(a['rms_position_error_m'], '.3f'):>14}"
            f"{_fmt(a['rms_position_error_steady_m'], '.3f'):>10}"
            f"{_fmt(a['final_position_error_m'], '.3g'):>10}"
            f"{_fmt(a.get('first_within_threshold_s'), '.1f'):>9}"
            f"{_fmt(a['converged_at_s'], '.1f'):>9}{speeds:>16}"
        )
    if len(s["agents"]) > 20:
        print(f"... and {len(s['agents']) - 20} more agents (see summary.json)")
    f = s["formation"]
    formed = f.get("formed_at_s")
    named = f.get("rms_position_error_windows_m") or {}
    windows = "".join(f", {name} {_fmt(v, '.3f')} m" for name, v in named.items())
    since = _fmt(f.get("rms_position_error_formed_m"), ".3f")
    print(
        f"formation: rms |zeta| {_fmt(f['rms_position_error_m'], '.3f')} m"
        + (f" (formed at {formed:.1f} s, from then {since} m{windows})" if formed is not None
           else f" (never formed{windows})")
        + f", inter-agent rms {_fmt(f['rms_interagent_error_m'], '.3f')} m"
    )  # fmt: skip
    if s.get("safety"):
        print(_safety_line(s["safety"]))
    print(f"run directory: {out_dir}")


def _safety_line(safety: dict) -> str:
    """One line: the minimum separation (pair, time, time below the threshold) and the closest
    follower-leader distance of a summary's ``safety`` section."""
    sep = safety.get("min_separation_m")
    if sep is None:
        head = "safety: min separation - (fewer than two aircraft)"
    else:
        pair = "-".join(safety.get("min_separation_pair") or [])
        head = (f"safety: min separation {sep:.2f} m ({pair} at "
                f"{_fmt(safety.get('min_separation_at_s'), '.1f')} s), "
                f"{_fmt(safety.get('time_below_separation_threshold_s'), '.1f')} s below "
                f"{_fmt(safety.get('separation_threshold_m'), 'g')} m")  # fmt: skip
    lead = safety.get("min_leader_distance_m")
    if lead is None:
        return head
    return (f"{head}; min leader distance {lead:.2f} m ({safety.get('min_leader_distance_agent')}"
            f" at {_fmt(safety.get('min_leader_distance_at_s'), '.1f')} s)")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``testbed`` console script."""
    args = _parser().parse_args(argv)
    handlers = {
        "run": cmd_run,
        "validate": cmd_validate,
        "list": cmd_list,
        "plot": cmd_plot,
        "batch": cmd_batch,
        "falsify": cmd_falsify,
        "regress": cmd_regress,
        "bench": cmd_bench,
        "companion": cmd_companion,
        "compare": cmd_compare,
        "vehicles": cmd_vehicles,
    }
    try:
        return handlers[args.command](args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
