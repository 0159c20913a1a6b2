"""The run directory: one run into it (:func:`run_to_dir`), its writer and its reader.

A run directory holds (contract, README "Run directory"):

* ``summary.json``: schema ``testbed.summary/1`` (:func:`testbed.runner.summarise`);
* ``timeseries.parquet``: one row per agent per recorded sample (:func:`timeseries_table`);
* ``scenario.yaml``: the resolved scenario the run flew (after ``--set``, ``--seed`` and
  ``--duration``), every field written out, so ``testbed run DIR/scenario.yaml`` repeats the run
  bit for bit (relative ``aircraft_dirs`` are written as absolute paths, since the file no longer
  sits beside the original scenario);
* ``versions.json``: the versions of the testbed, Python, JSBSim, numpy, pymavlink, pyarrow and
  rerun-sdk that ran it;
* ``recording.rrd`` and ``tlog/`` when recorded (written beside the run and moved in with it).

The directory is written under a fresh temporary name beside the target and renamed when
complete, so a reader never sees half a run; an existing run directory is replaced only when
asked (``force``), and never a directory that is not a run directory. Readers (``testbed plot``,
``testbed regress``) take what the run recorded through :func:`load_run`, never a shipped
scenario by name.
"""

from __future__ import annotations

import json
import os
import platform
import secrets
import shutil
from collections.abc import Callable
from dataclasses import replace
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import yaml

from testbed import __version__
from testbed.errors import ScenarioError

if TYPE_CHECKING:
    from testbed.build import Built
    from testbed.recorder import Recorder
    from testbed.runner import RunOutput
    from testbed.scenario import Scenario
    from testbed.telemetry.session import TelemetryOptions

SUMMARY_FILE = "summary.json"
SERIES_FILE = "timeseries.parquet"
SCENARIO_FILE = "scenario.yaml"
VERSIONS_FILE = "versions.json"
RECORDING_FILE = "recording.rrd"
TLOG_DIR = "tlog"
VERSIONS_SCHEMA = "testbed.versions/1"

#: Distributions whose versions ``versions.json`` records (read from their installed metadata,
#: nothing imported), beside the testbed's own and Python's.
VERSIONED = ("jsbsim", "numpy", "pymavlink", "pyarrow", "rerun-sdk")

_SCENARIO_HEADER = (
    "# The resolved scenario of this run (after --set, --seed and --duration), every field\n"
    "# written out. `testbed run THIS_FILE --out DIR` repeats the run bit for bit.\n"
)


# ---------------------------------------------------------------------------------------------
# What the run directory holds


def scenario_data(scenario: Scenario, source: str) -> dict[str, Any]:
    """The scenario as plain data (lists, no tuples) with every field, ready for YAML.

    ``aircraft_dirs`` are made absolute against the folder of ``source`` (the scenario file they
    were relative to); everything else, the name included, is written as validated.
    """
    from testbed.build import aircraft_dirs

    data = _plain(scenario.model_dump(mode="python"))
    data["aircraft_dirs"] = [os.path.abspath(d) for d in aircraft_dirs(scenario, source)]
    return data


def scenario_yaml(scenario: Scenario, source: str) -> str:
    """``scenario.yaml``: :func:`scenario_data` as YAML in field order (deterministic: the same
    scenario always gives the same text), read back by :func:`testbed.scenario.read_scenario`
    into an equal Scenario."""
    body = yaml.safe_dump(scenario_data(scenario, source), sort_keys=False,
                          default_flow_style=None, allow_unicode=True, width=100)  # fmt: skip
    return _SCENARIO_HEADER + body


def versions() -> dict[str, str | None]:
    """``versions.json``: the testbed's version, Python's, and each of :data:`VERSIONED` (None
    when a distribution is not installed)."""
    out: dict[str, str | None] = {"schema": VERSIONS_SCHEMA, "testbed": __version__,
                                  "python": platform.python_version()}  # fmt: skip
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def timeseries_table(built: Built, rec: Recorder) -> pa.Table:
    """One row per agent per sample: time, agent and the recorded quantities (README "Run
    directory")."""
    k, n = rec.count, built.graph.n
    m = built.scenario.dimension
    cols: dict[str, Any] = {
        "time_s": np.repeat(rec.t[:k], n),
        "agent": pa.array(np.tile(np.array(built.graph.ids, dtype=object), k), pa.string()),
    }
    vectors = {"q_m": rec.q, "q_des_m": rec.q_des, "zeta_m": rec.zeta, "zeta_g_m": rec.zeta_g}
    for name, arr in vectors.items():
        flat = arr[:k].reshape(k * n, m)
        stem = name.removesuffix("_m")
        for a in range(m):
            cols[f"{stem}_{a + 1}_m"] = flat[:, a]
    cols["zeta_norm_m"] = rec.zeta_norm[:k].ravel()
    cols["s_mps"] = rec.s[:k].ravel()
    cols["s_d_mps"] = rec.s_d[:k].ravel()
    cols["u_mps"] = rec.u[:k].ravel()
    cols["pointing_error"] = rec.pointing_error[:k].ravel()
    q_g = np.repeat(rec.q_g[:k], n, axis=0)
    for a in range(m):
        cols[f"q_g_{a + 1}_m"] = q_g[:, a]
    for name, column in rec.extra.items():
        cols[name] = column[:k].ravel()
    return pa.table(cols)


# ---------------------------------------------------------------------------------------------
# Writing


def out_dir_problem(out_dir: Path, force: bool) -> str | None:
    """Why ``out_dir`` cannot receive a run, or None (checked before running, so no work is
    lost, and again when the run is written). Creates the parent folder when missing.

    An existing path is replaced only with ``force``, only when it is a directory that is empty
    or a run directory (holds ``summary.json``), and never when it is the current directory or
    one above it.
    """
    out_dir = Path(out_dir)
    if out_dir.exists():
        if not out_dir.is_dir():
            return "exists and is not a directory"
        if not force:
            return "the run directory exists; use --force to replace it"
        here = Path.cwd().resolve()
        target = out_dir.resolve()
        if target == here or target in here.parents:
            return "--force will not replace the current directory or one above it"
        if any(out_dir.iterdir()) and not (out_dir / SUMMARY_FILE).is_file():
            return "--force replaces only a run directory (one with summary.json); this is not one"
    try:
        out_dir.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"cannot create its parent directory: {exc.strerror or exc}"
    return None


def write_run_dir(
    built: Built, out: RunOutput, out_dir: Path, force: bool = False, staged: Path | None = None
) -> Path:
    """Write the run directory (summary, series, scenario, versions) to ``out_dir`` atomically:
    into a fresh temporary directory beside it, renamed into place when complete.

    ``staged``: a directory whose contents (recordings, tlogs written during the run) move into
    the run directory with the rest, before the rename; it is removed afterwards. Raises
    FileExistsError when ``out_dir`` cannot be replaced (:func:`out_dir_problem`).
    """
    out_dir = Path(out_dir)
    try:
        problem = out_dir_problem(out_dir, force)
        if problem is not None:
            raise FileExistsError(f"{out_dir}: {problem}")
        tmp = _fresh_dir(out_dir.parent, f".{out_dir.name}.tmp-")
        try:
            with open(tmp / SUMMARY_FILE, "w", encoding="utf-8") as fh:
                json.dump(_finite(out.summary), fh, indent=2, allow_nan=False,
                          default=_json_default)  # fmt: skip
                fh.write("\n")
            if out.recorder.keep_series:
                pq.write_table(timeseries_table(built, out.recorder), tmp / SERIES_FILE)
            text = scenario_yaml(built.scenario, built.source)
            (tmp / SCENARIO_FILE).write_text(text, encoding="utf-8")
            (tmp / VERSIONS_FILE).write_text(json.dumps(versions(), indent=2) + "\n",
                                             encoding="utf-8")  # fmt: skip
            if staged is not None and staged.is_dir():
                for item in sorted(staged.iterdir()):
                    item.rename(tmp / item.name)
            _replace_dir(tmp, out_dir)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    finally:
        if staged is not None:
            shutil.rmtree(staged, ignore_errors=True)
    return out_dir


def _fresh_dir(parent: Path, prefix: str) -> Path:
    """Create and return a new, empty directory ``parent/prefix<pid>-<random>`` (never one that
    existed: only what this process made is ever removed). Made with the umask's permissions,
    unlike :func:`tempfile.mkdtemp`'s 0o700, since it becomes the run directory."""
    while True:
        path = parent / f"{prefix}{os.getpid()}-{secrets.token_hex(4)}"
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path


def _replace_dir(new: Path, target: Path) -> None:
    """Rename ``new`` to ``target``; an existing ``target`` is first renamed aside (so the old
    run stays whole until the new one is in place) and removed after."""
    if not target.exists():
        new.rename(target)
        return
    old = _fresh_dir(target.parent, f".{target.name}.old-")
    target.replace(old)  # onto the empty directory just made
    try:
        new.rename(target)
    except BaseException:
        old.rename(target)
        raise
    shutil.rmtree(old, ignore_errors=True)


def run_to_dir(
    built: Built,
    out_dir: Path,
    telemetry: TelemetryOptions | None = None,
    *,
    force: bool = False,
    progress: bool = False,
    rrd_in_run_dir: bool = False,
    keep_recordings: Literal["all", "failed"] = "all",
    run_name: str | None = None,
    warn: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run a built scenario and write its run directory ``out_dir``; returns the summary.

    The one pipeline of ``testbed run``, ``testbed batch`` and (through the batch)
    ``testbed regress``. ``telemetry``: what to record (None: nothing); tlogs go to
    ``out_dir/tlog`` and, with ``rrd_in_run_dir``, the Rerun recording to
    ``out_dir/recording.rrd``: both are written into a fresh staging directory beside ``out_dir``
    during the run and moved in with the rest. ``keep_recordings="failed"`` drops them when the
    run completed. ``force`` replaces an existing run directory (:func:`out_dir_problem`);
    ``progress`` shows a progress bar; ``run_name`` names the Rerun recording (default
    ``out_dir``); ``warn`` receives the telemetry's warnings (a recording it could not make).

    Raises FileExistsError before running when ``out_dir`` cannot receive the run. A run that
    ends badly (crashed, diverged) is written and returned like any other; on an exception
    nothing is written and the staging directory is removed.
    """
    from testbed.assembly.telemetry import run_info
    from testbed.runner import run_built
    from testbed.telemetry.session import TelemetrySession

    out_dir = Path(out_dir)
    problem = out_dir_problem(out_dir, force)
    if problem is not None:
        raise FileExistsError(f"{out_dir}: {problem}")
    staging = _fresh_dir(out_dir.parent, f".{out_dir.name}.staging-")
    try:
        session = None
        if telemetry is not None:
            if rrd_in_run_dir:
                telemetry = replace(telemetry, rrd=staging / RECORDING_FILE)
            session = TelemetrySession(telemetry, run_info(built), staging / TLOG_DIR)
        name = str(out_dir) if run_name is None else run_name
        out = run_built(built, keep_series=True, progress=progress, telemetry=session,
                        run_name=name)  # fmt: skip
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    keep = keep_recordings == "all" or out.summary["status"] != "completed"
    if not keep:
        shutil.rmtree(staging, ignore_errors=True)
    write_run_dir(built, out, out_dir, force=force, staged=staging if keep else None)
    if warn is not None and session is not None:
        for message in session.warnings:
            warn(message)
    return out.summary


def _finite(value: Any) -> Any:
    """Replace NaN and infinities (a diverged run's metrics) by None, recursively."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if isinstance(value, float | np.floating) and not np.isfinite(value):
        return None
    return value


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _plain(value: Any) -> Any:
    """Dictionaries, lists and scalars only (tuples become lists), for ``yaml.safe_dump``."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


# ---------------------------------------------------------------------------------------------
# Reading


def load_run_summary(run_dir: Path) -> dict[str, Any]:
    """``run_dir/summary.json``; ValueError (one line naming the file) when it is missing or
    not a JSON object."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ValueError(f"{run_dir}: not a run directory (no such directory)")
    path = run_dir / SUMMARY_FILE
    if not path.is_file():
        raise ValueError(f"{run_dir}: not a run directory (summary.json is missing)")
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(_one_line(f"{path}: not a valid summary ({exc})")) from None
    if not isinstance(summary, dict):
        raise ValueError(f"{path}: not a valid summary (expected a JSON object)")
    return summary


def load_run_scenario(run_dir: Path) -> Scenario:
    """``run_dir/scenario.yaml``, read and checked as any scenario file; ValueError (one line
    naming the file) when it is missing (a run directory from before runs recorded their
    scenario) or not a valid scenario."""
    from testbed.scenario import read_scenario

    run_dir = Path(run_dir)
    path = run_dir / SCENARIO_FILE
    if not path.is_file():
        raise ValueError(
            f"{run_dir}: scenario.yaml is missing (the run directory was written by a testbed "
            "that did not record the scenario it ran; run it again to get one)"
        )
    try:
        return read_scenario(path)[0]
    except ScenarioError as exc:
        raise ValueError(f"{exc} (the run's recorded scenario)") from None


def load_run(run_dir: Path) -> tuple[dict[str, Any], Scenario]:
    """What a run directory recorded: its summary and the scenario it ran.

    Raises ValueError, one line naming the file, for a missing directory or a missing or damaged
    ``summary.json`` or ``scenario.yaml``.
    """
    summary = load_run_summary(run_dir)
    return summary, load_run_scenario(run_dir)


def _one_line(text: str) -> str:
    return " ".join(text.split())
