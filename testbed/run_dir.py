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
* ``recording.rrd`` and ``tlog/`` when recorded (written beside the run and moved in with it);
* ``.testbed-run``: the writer's marker (:data:`RUN_MARKER`).

The directory is written under a fresh temporary name beside the target and renamed when
complete, so a reader never sees half a run; an existing run directory is replaced only when
asked (``force``), and never a directory that is not a run directory (:func:`is_run_dir`), a
link, the current directory or one above it. While a run runs it holds a lock beside its
directory (one run per directory), and the next run into a directory removes what killed runs
left beside it (:func:`_remove_stale`); nothing else outside the directory is touched.
Readers (``testbed plot``, ``testbed regress``) take what the run recorded through
:func:`load_run`, never a shipped scenario by name.
"""

from __future__ import annotations

import fcntl
import functools
import json
import os
import platform
import re
import secrets
import shutil
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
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
#: The writer's marker in every run directory; with a ``summary.json`` of its schema it is what
#: makes a folder a run directory that ``force`` may replace (:func:`is_run_dir`).
RUN_MARKER = ".testbed-run"
RUN_SCHEMA = "testbed.run/1"
#: The marker of a staging or temporary folder beside a run directory: a later run into the same
#: directory removes such a folder once the process named in its name is gone.
STAGING_MARKER = ".testbed-staging"
#: The longest file name (bytes) of common file systems; a run directory's own name must leave
#: room for the names beside it (``.NAME.staging-PID-XXXXXXXX``, ``.NAME.lock``).
NAME_MAX = 255
_NAME_ROOM = 32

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


# libyaml's safe dumper and loader when PyYAML has them (about 5x faster for scenario.yaml, the
# same text: checked on every shipped scenario), else the pure-Python ones
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def scenario_yaml(scenario: Scenario, source: str) -> str:
    """``scenario.yaml``: :func:`scenario_data` as YAML in field order (deterministic: the same
    scenario always gives the same text), read back by :func:`testbed.scenario.read_scenario`
    into an equal Scenario."""
    body = yaml.dump(scenario_data(scenario, source), Dumper=_DUMPER, sort_keys=False,
                     default_flow_style=None, allow_unicode=True, width=100)  # fmt: skip
    return _SCENARIO_HEADER + body


def versions() -> dict[str, str | None]:
    """``versions.json``: the testbed's version, Python's, and each of :data:`VERSIONED` (None
    when a distribution is not installed). Looked up once per process (the installed
    distributions' metadata, about 30 ms, is read for the first run only: a batch worker's
    later runs reuse it; the modules a process imported do not change under it)."""
    return dict(_versions())


@functools.cache
def _versions() -> dict[str, str | None]:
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


class OutDirError(FileExistsError):
    """``out_dir`` cannot receive a run (bad input, found before the run starts): the message,
    one line, starts with the path and says why."""


def is_run_dir(path: Path) -> bool:
    """True for a run directory the testbed wrote: a real directory (not a symbolic link) with
    a ``summary.json`` of schema ``testbed.summary/1`` and the writer's marker
    :data:`RUN_MARKER`. A folder that only holds a file called ``summary.json`` is not one."""
    from testbed.runner import SUMMARY_SCHEMA

    path = Path(path)
    if path.is_symlink() or not path.is_dir():
        return False
    return (_schema(path / RUN_MARKER) == RUN_SCHEMA
            and _schema(path / SUMMARY_FILE) == SUMMARY_SCHEMA)  # fmt: skip


def _schema(path: Path) -> object:
    """The ``schema`` of a JSON object in a regular file (not a link), or None."""
    try:
        if path.is_symlink() or not path.is_file():
            return None
        value = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return value.get("schema") if isinstance(value, dict) else None


def resolved_out_dir(out_dir: Path) -> Path:
    """Where ``out_dir`` really is: its parent with links and ``..`` resolved (nothing is
    created), its own name kept (a link there is never followed). Every check and every write of
    a run directory uses this path."""
    out_dir = Path(out_dir)
    return Path(os.path.realpath(out_dir.parent)) / out_dir.name


def _protected() -> set[Path]:
    """The current directory, every folder above it and the home directory: never a run
    directory, whatever they hold."""
    out: set[Path] = set()
    try:
        here = Path.cwd().resolve()
        out.update((here, *here.parents))
    except OSError:
        pass
    try:
        out.add(Path.home().resolve())
    except (OSError, RuntimeError, KeyError):
        pass
    return out


_NOT_A_RUN = (
    f"--force replaces only a run directory (summary.json of schema testbed.summary/1 and the "
    f"{RUN_MARKER} marker the testbed writes): this is not one"
)


def out_dir_problem(out_dir: Path, force: bool) -> str | None:
    """Why ``out_dir`` cannot receive a run, or None. Creates nothing; checked before running
    (so no work is lost), again under the run's lock and when the run is written.

    ``out_dir`` must end in a folder name (not ``.``, ``..`` or ``/``) short enough for the
    temporary names beside it; resolved (:func:`resolved_out_dir`), it must not be the current
    directory, one above it or the home directory, nor a symbolic link, and the nearest folder
    that exists up its path must be a directory. An existing path is replaced only with
    ``force``, and only when it is an empty directory or a run directory (:func:`is_run_dir`).
    """
    out_dir = Path(out_dir)
    name = out_dir.name
    if name in ("", ".", ".."):
        return "not a folder name (it ends in '.', '..' or '/'); name the run directory itself"
    if "\0" in str(out_dir):
        return "contains a NUL character"
    size = len(os.fsencode(name))
    if size > NAME_MAX - _NAME_ROOM:
        return (f"its name is {size} bytes, at most {NAME_MAX - _NAME_ROOM} (a file name "
                f"has at most {NAME_MAX}; the temporary folders beside it add to it)")  # fmt: skip
    target = resolved_out_dir(out_dir)
    long = next((part for part in target.parts if len(os.fsencode(part)) > NAME_MAX), None)
    if long is not None:
        return f"a folder name in it is {len(os.fsencode(long))} bytes, at most {NAME_MAX}"
    if target in _protected():
        return "is the current directory, one above it or the home directory, not a run directory"
    try:
        if target.is_symlink():
            return "is a symbolic link; give the directory itself"
        if target.exists():
            if not target.is_dir():
                return "exists and is not a directory"
            if not force:
                return "the run directory exists; use --force to replace it"
            if any(target.iterdir()) and not is_run_dir(target):
                return _NOT_A_RUN
            return None
        folder = target.parent
        while not folder.exists():  # the parent is resolved: no links left, ends at '/'
            folder = folder.parent
        if not folder.is_dir():
            return f"{folder} is not a directory"
    except OSError as exc:
        return f"cannot be checked: {exc.strerror or exc}"
    return None


def write_run_dir(
    built: Built,
    out: RunOutput,
    out_dir: Path,
    force: bool = False,
    staged: Path | None = None,
    sink_errors: Mapping[str, str] | None = None,
) -> Path:
    """Write the run directory (summary, series, scenario, versions) to ``out_dir`` atomically:
    into a fresh temporary directory beside it, renamed into place when complete.

    ``staged``: a directory whose contents (recordings, tlogs written during the run) move into
    the run directory with the rest, before the rename; it is removed afterwards. Raises
    FileExistsError when ``out_dir`` cannot be replaced (:func:`out_dir_problem`).

    Every file is verified before the rename (:func:`verify_outputs`). A file that cannot be
    written or does not verify (disk full), or that ``sink_errors`` names (name in the run
    directory -> what went wrong while the run wrote it), does not stop the others: the run
    directory is published with what was written, and ``out.summary`` (also in
    ``summary.json``) gets ``sinks``: name -> ``"error: ..."`` (:func:`failed_outputs`).
    """
    out_dir = Path(out_dir)
    published = False
    try:
        problem = out_dir_problem(out_dir, force)
        if problem is not None:
            raise OutDirError(f"{out_dir}: {problem}")
        target = resolved_out_dir(out_dir)
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = _fresh_dir(target.parent, f".{target.name}.tmp-", mark=True)
        try:
            # the marker first (a few bytes): what follows may fill the disk
            (tmp / RUN_MARKER).write_text(json.dumps({"schema": RUN_SCHEMA}) + "\n")
            _write_outputs(built, out, tmp, staged, sink_errors)  # OSErrors become `sinks`
            (tmp / STAGING_MARKER).unlink(missing_ok=True)
            _replace_dir(tmp, target)
        except BaseException as exc:
            _keep_or_remove(tmp, staged, exc)
            raise
        published = True
    finally:
        if staged is not None and (published or not _has_files(staged)):
            shutil.rmtree(staged, ignore_errors=True)
    return out_dir


class RunKeptError(OSError):
    """Publishing a finished run failed after some of its files were written: they are kept
    where they are (named in the message), never deleted."""


def _has_files(folder: Path) -> bool:
    """True when ``folder`` holds anything but the staging and run markers."""
    try:
        return any(p.name not in (STAGING_MARKER, RUN_MARKER) for p in folder.iterdir())
    except OSError:
        return False


def _keep_or_remove(tmp: Path, staged: Path | None, exc: BaseException) -> None:
    """After a failed publish: a temporary directory that holds any of the run's files is kept
    (its staging marker removed, so no later run takes it for stale staging) and the failure is
    re-raised as :class:`RunKeptError` naming it; an empty one is removed. A staging directory
    whose files were not moved yet is kept as well."""
    kept = [d for d in (tmp, staged) if d is not None and _has_files(d)]
    if not kept:
        shutil.rmtree(tmp, ignore_errors=True)
        return
    if tmp not in kept:
        shutil.rmtree(tmp, ignore_errors=True)
    for d in kept:
        (d / STAGING_MARKER).unlink(missing_ok=True)
    where = " and ".join(str(d) for d in kept)
    raise RunKeptError(f"the run finished but its directory could not be published ({exc}); "
                       f"its files are kept in {where}") from exc  # fmt: skip


def _fresh_dir(parent: Path, prefix: str, mark: bool = False) -> Path:
    """Create and return a new, empty directory ``parent/prefix<pid>-<random>`` (never one that
    existed: only what this process made is ever removed). Made with the umask's permissions,
    unlike :func:`tempfile.mkdtemp`'s 0o700, since it becomes the run directory. ``mark``: put
    :data:`STAGING_MARKER` in it, so a later run may remove it if this process is killed."""
    while True:
        path = parent / f"{prefix}{os.getpid()}-{secrets.token_hex(4)}"
        try:
            path.mkdir()
        except FileExistsError:
            continue
        if mark:
            (path / STAGING_MARKER).touch()
        return path


def _replace_dir(new: Path, target: Path) -> None:
    """Rename ``new`` to ``target``; an existing ``target`` (checked: an empty directory or a run
    directory) is first renamed aside, so the old run stays whole until the new one is in place,
    and removed after."""
    if not os.path.lexists(target):
        new.rename(target)
        return
    old = _fresh_dir(target.parent, f".{target.name}.old-")
    target.replace(old)  # onto the empty directory just made
    try:
        new.rename(target)
    except BaseException:
        old.rename(target)
        raise
    _remove_replaced(old)


def _remove_replaced(old: Path) -> None:
    """Remove a replaced run directory moved aside; an empty one only while it is empty."""
    if is_run_dir(old):
        shutil.rmtree(old, ignore_errors=True)
    else:
        try:
            old.rmdir()
        except OSError:
            pass  # something was put in it since the check: keep it


@contextmanager
def _claim(out_dir: Path, force: bool) -> Iterator[Path]:
    """Hold ``out_dir`` for one run; yields where it really is (:func:`resolved_out_dir`).

    Checks it (:func:`out_dir_problem`), creates its missing parents, takes its lock (the file
    ``.NAME.lock`` beside it, ``flock``-ed: another run into the same directory raises
    OutDirError at once), removes what killed runs left beside it (:func:`_remove_stale`) and
    checks again. The lock file is removed on the way out. Raises OutDirError (nothing run yet).
    """
    problem = out_dir_problem(out_dir, force)
    if problem is not None:
        raise OutDirError(f"{out_dir}: {problem}")
    target = resolved_out_dir(out_dir)
    created = _make_parents(out_dir, target.parent)
    try:
        fd, lock = _lock(out_dir, target)
        try:
            _remove_stale(target)
            problem = out_dir_problem(out_dir, force)
            if problem is not None:
                raise OutDirError(f"{out_dir}: {problem}")
            yield target
        finally:
            _unlock(fd, lock)
    finally:
        if not os.path.lexists(target):  # no run published: the folders made for it go again
            _remove_empty(created)


def _make_parents(out_dir: Path, folder: Path) -> list[Path]:
    """Create ``folder`` and its missing parents; the ones created, outermost first. On an
    error those are removed again and OutDirError says why."""
    missing = [p for p in (folder, *folder.parents) if not os.path.lexists(p)][::-1]
    created: list[Path] = []
    try:
        for path in missing:
            try:
                path.mkdir()
            except FileExistsError:
                if path.is_dir():
                    continue  # made meanwhile by another run
                raise
            created.append(path)
    except OSError as exc:
        _remove_empty(created)
        raise OutDirError(f"{out_dir}: cannot create {path}: {exc.strerror or exc}") from None
    return created


def _remove_empty(created: list[Path]) -> None:
    """Remove the folders in ``created`` (outermost first) that are still empty, innermost
    first; stop at the first that is not."""
    for path in reversed(created):
        try:
            path.rmdir()
        except OSError:
            return


def _lock(out_dir: Path, target: Path) -> tuple[int, Path]:
    """Open and ``flock`` ``.NAME.lock`` beside ``target`` (never through a link), write this
    process's id in it; (descriptor, path). A lock file that its holder removed meanwhile is
    left for the new one, so two runs never both hold the directory."""
    path = target.parent / f".{target.name}.lock"
    for _ in range(100):
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW, 0o644)
        except FileNotFoundError as exc:
            if os.path.isdir(target.parent):
                problem = f"cannot write in {target.parent}: {exc.strerror}"
                raise OutDirError(f"{out_dir}: {problem}") from None
            _make_parents(out_dir, target.parent)  # removed by a run that failed: made again
            continue
        except OSError as exc:
            raise OutDirError(
                f"{out_dir}: cannot write in {target.parent}: {exc.strerror or exc}"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
            os.close(fd)
            if isinstance(exc, BlockingIOError):
                pid = f" (pid {holder})" if holder.isdigit() else ""
                raise OutDirError(f"{out_dir}: another testbed run{pid} is writing it; wait for "
                                  "it to end or choose another --out") from None  # fmt: skip
            raise OutDirError(f"{out_dir}: cannot lock {path}: {exc.strerror or exc}") from None
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(path, follow_symlinks=False))
        except OSError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            return fd, path
        os.close(fd)
    raise OutDirError(f"{out_dir}: cannot take its lock {path}")


def _unlock(fd: int, path: Path) -> None:
    """Remove the lock file (if it is still this one), then release it."""
    try:
        if os.path.samestat(os.fstat(fd), os.stat(path, follow_symlinks=False)):
            path.unlink()
    except OSError:
        pass
    finally:
        os.close(fd)


def _alive(pid: int) -> bool:
    """Whether process ``pid`` may still be running (when unsure: yes)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (OSError, OverflowError):
        return True
    return True


def _remove_stale(target: Path) -> None:
    """Remove what killed runs (SIGKILL, a crash) left beside ``target``, under its lock.

    Only folders named by this module's pattern for ``target`` (``.NAME.staging-PID-XXXXXXXX``,
    ``.NAME.tmp-...``, ``.NAME.old-...``) whose process PID is gone, never a link: a staging or
    temporary folder when it holds :data:`STAGING_MARKER` (or is empty); a replaced run moved
    aside goes back to ``target`` when ``target`` is missing (the run was killed between the two
    renames, and that is the only copy), else it is removed if it is a run directory (or empty).
    """
    pattern = re.compile(rf"\.{re.escape(target.name)}\.(staging|tmp|old)-(\d+)-[0-9a-f]{{8}}")
    try:
        entries = sorted(os.scandir(target.parent), key=lambda e: e.name)
    except OSError:
        return
    for entry in entries:
        match = pattern.fullmatch(entry.name)
        if match is None or not entry.is_dir(follow_symlinks=False):
            continue
        if _alive(int(match.group(2))):
            continue
        path = Path(entry.path)
        try:
            if match.group(1) != "old":
                if (path / STAGING_MARKER).is_file() and not is_run_dir(path):
                    shutil.rmtree(path, ignore_errors=True)
                else:
                    path.rmdir()  # empty (killed before its marker), else not ours: kept
            elif not os.path.lexists(target) and is_run_dir(path):
                path.rename(target)
            else:
                _remove_replaced(path)
        except OSError:
            continue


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
    pacer: Any = None,
) -> dict[str, Any]:
    """Run a built scenario and write its run directory ``out_dir``; returns the summary.

    The one pipeline of ``testbed run``, ``testbed batch`` and (through the batch)
    ``testbed regress``. ``telemetry``: what to record (None: nothing); tlogs go to
    ``out_dir/tlog`` and, with ``rrd_in_run_dir``, the Rerun recording to
    ``out_dir/recording.rrd``: both are written into a fresh staging directory beside ``out_dir``
    during the run and moved in with the rest. ``keep_recordings="failed"`` drops them when the
    run completed. ``force`` replaces an existing run directory (:func:`out_dir_problem`);
    ``progress`` shows a progress bar; ``run_name`` names the Rerun recording (default
    ``out_dir``); ``warn`` receives the telemetry's warnings as they happen (a recording it
    could not make, a viewer that is not there); ``pacer`` paces the loop to the wall clock
    (:class:`testbed.pacing.Pacer`, :func:`testbed.runner.run_built`).

    Raises OutDirError (a FileExistsError) before running when ``out_dir`` cannot receive the
    run (:func:`out_dir_problem`, a folder that cannot be made, another run holding it). A run that
    ends badly (crashed, diverged) is written and returned like any other; on an exception
    nothing is written and the staging directory is removed. Outputs that could not be written
    (disk full) are in the summary's ``sinks`` (:func:`write_run_dir`, :func:`failed_outputs`);
    a recording written outside the run directory (``--rrd FILE``) is verified too.
    """
    out_dir = Path(out_dir)
    with _claim(out_dir, force) as target:
        return _run_claimed(built, out_dir, target, telemetry, force=force, progress=progress,
                            rrd_in_run_dir=rrd_in_run_dir, keep_recordings=keep_recordings,
                            run_name=run_name, warn=warn, pacer=pacer)  # fmt: skip


def _run_claimed(
    built: Built,
    out_dir: Path,
    target: Path,
    telemetry: TelemetryOptions | None,
    *,
    force: bool,
    progress: bool,
    rrd_in_run_dir: bool,
    keep_recordings: Literal["all", "failed"],
    run_name: str | None,
    warn: Callable[[str], None] | None,
    pacer: Any = None,
) -> dict[str, Any]:
    """:func:`run_to_dir` once ``out_dir`` is held (``target``: where it really is)."""
    from testbed.assembly.telemetry import run_info
    from testbed.runner import run_built
    from testbed.telemetry.session import TelemetrySession

    staging = _fresh_dir(target.parent, f".{target.name}.staging-", mark=True)
    try:
        session = None
        if telemetry is not None:
            if rrd_in_run_dir:
                telemetry = replace(telemetry, rrd=staging / RECORDING_FILE)
            session = TelemetrySession(telemetry, run_info(built), staging / TLOG_DIR, warn)
        name = str(out_dir) if run_name is None else run_name
        out = run_built(built, keep_series=True, progress=progress, telemetry=session,
                        run_name=name, pacer=pacer)  # fmt: skip
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    keep = keep_recordings == "all" or out.summary["status"] != "completed"
    if not keep:
        shutil.rmtree(staging, ignore_errors=True)
    errors = _session_errors(session, staging, keep)
    write_run_dir(built, out, out_dir, force=force, staged=staging if keep else None,
                  sink_errors=errors)  # fmt: skip
    return out.summary


# ---------------------------------------------------------------------------------------------
# Verifying: no output that looks complete and is not


def verify_outputs(directory: Path, expected_rows: int | None = None) -> list[str]:
    """What is wrong with the outputs in a run directory (or one being written), one
    ``NAME: problem`` per damaged file, NAME relative to ``directory``; empty when all is well.

    ``summary.json`` and ``versions.json`` must read back as JSON objects, ``scenario.yaml`` as
    YAML, ``timeseries.parquet`` must have its footer (``expected_rows`` rows when given), the
    ``recording.rrd`` and every ``tlog/*.tlog`` present must be complete
    (:func:`testbed.telemetry.rerun_log.verify_rrd`, :func:`testbed.telemetry.tlog.verify_tlog`).
    About 0.2 s for the default 600 s run (its 7 MB recording 20 ms, three 1 MB tlogs 150 ms).
    """
    return [f"{name}: {problem}" for name, problem in _problems(Path(directory), expected_rows)]


def failed_outputs(summary: Mapping[str, Any], out_dir: Path) -> list[str]:
    """``PATH: problem`` for each output the run could not write (the summary's ``sinks``),
    PATH under ``out_dir`` (or as given, for a recording elsewhere); empty when none failed."""
    sinks = summary.get("sinks") or {}
    return [f"{Path(out_dir) / name}: {str(msg).removeprefix('error: ')}"
            for name, msg in sinks.items()]  # fmt: skip


def _problems(
    directory: Path, expected_rows: int | None, summary: bool = True
) -> Iterator[tuple[str, str]]:
    """(name, problem) of each damaged output in ``directory`` (see :func:`verify_outputs`)."""
    checks: list[tuple[str, Callable[[Path], str | None]]] = [
        (VERSIONS_FILE, _json_problem),
        (SCENARIO_FILE, _yaml_problem),
    ]
    if summary:
        checks.insert(0, (SUMMARY_FILE, _json_problem))
    if expected_rows is not None or (directory / SERIES_FILE).exists():
        checks.append((SERIES_FILE, lambda path: _parquet_problem(path, expected_rows)))
    if (directory / RECORDING_FILE).exists():
        from testbed.telemetry.rerun_log import verify_rrd  # imports Rerun: only when needed

        checks.append((RECORDING_FILE, verify_rrd))
    tlogs = directory / TLOG_DIR
    if tlogs.is_dir():
        from testbed.telemetry.tlog import verify_tlog

        checks.extend((f"{TLOG_DIR}/{p.name}", verify_tlog) for p in sorted(tlogs.glob("*.tlog")))
    for name, check in checks:
        path = directory / name
        problem = check(path) if path.exists() else "missing"
        if problem is not None:
            yield name, problem


def _json_problem(path: Path) -> str | None:
    try:
        value = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return _one_line(f"not valid JSON ({exc})")
    return None if isinstance(value, dict) else "not a JSON object"


def _yaml_problem(path: Path) -> str | None:
    try:
        value = yaml.load(path.read_text(encoding="utf-8"), Loader=_LOADER)  # a safe loader
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        return _one_line(f"not valid YAML ({exc})")
    return None if isinstance(value, dict) else "not a YAML mapping"


def _parquet_problem(path: Path, expected_rows: int | None) -> str | None:
    try:
        rows = pq.read_metadata(path).num_rows  # the footer: written last
    except (OSError, pa.ArrowException) as exc:
        return _one_line(f"not a readable Parquet file ({exc})")
    if expected_rows is not None and rows != expected_rows:
        return f"{rows} rows, {expected_rows} expected"
    return None


def _disk_hint(path: Path, text: str = "") -> str:
    """Why a file may have stopped growing: the disk is full, or the file reached the file-size
    limit (``ulimit -f``; its size, or ``text``, the error, says so); empty when neither."""
    try:
        if os.statvfs(path.parent).f_bavail == 0 or "No space left" in text:
            return " (the disk is full)"
    except OSError:
        pass
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
        size = path.stat().st_size if path.exists() else -1
        if soft != resource.RLIM_INFINITY and (size >= soft or "File too large" in text):
            return f" (the file-size limit, ulimit -f {soft // 1024} KiB, was reached)"
    except (ImportError, OSError):
        pass
    return ""


def _write_outputs(
    built: Built,
    out: RunOutput,
    tmp: Path,
    staged: Path | None,
    sink_errors: Mapping[str, str] | None,
) -> None:
    """Write every output into ``tmp`` (the run directory before its rename), verify them, and
    record each one that failed in ``out.summary["sinks"]``, ``summary.json`` last. Raises no
    OSError for a file: what was written stays, to be published."""
    problems: dict[str, list[str]] = {k: [v] for k, v in (sink_errors or {}).items()}

    def write(name: str, make: Callable[[Path], object]) -> None:
        try:
            make(tmp / name)
        except OSError as exc:
            problems.setdefault(name, []).append(_one_line(str(exc)) or type(exc).__name__)

    if out.recorder.keep_series:
        write(SERIES_FILE, lambda p: pq.write_table(timeseries_table(built, out.recorder), p))
    text = scenario_yaml(built.scenario, built.source)
    write(SCENARIO_FILE, lambda p: p.write_text(text, encoding="utf-8"))
    write(VERSIONS_FILE, lambda p: p.write_text(json.dumps(versions(), indent=2) + "\n",
                                                encoding="utf-8"))  # fmt: skip
    if staged is not None and staged.is_dir():
        for item in sorted(staged.iterdir()):
            item.rename(tmp / item.name)
    rows = out.recorder.count * built.graph.n if out.recorder.keep_series else None
    for name, problem in _problems(tmp, rows, summary=False):
        if problem not in problems.get(name, []):
            problems.setdefault(name, []).append(problem)
    summary = out.summary
    if problems:
        summary["sinks"] = {name: _sink_message(tmp, name, problems[name]) for name in problems}
    body = json.dumps(_finite(summary), indent=2, allow_nan=False, default=_json_default)
    body += "\n"
    path = tmp / SUMMARY_FILE
    try:
        path.write_text(body, encoding="utf-8")
        written = None if path.read_text(encoding="utf-8") == body else "it reads back different"
    except OSError as exc:
        written = _one_line(str(exc)) or type(exc).__name__
    if written is not None:
        sinks = summary.setdefault("sinks", {})
        sinks[SUMMARY_FILE] = _sink_message(tmp, SUMMARY_FILE, [f"not written: {written}"])


def _sink_message(directory: Path, name: str, problems: list[str]) -> str:
    """The summary's word on a damaged output: ``error: PROBLEM; PROBLEM (HINT)``."""
    text = "; ".join(problems)
    return f"error: {text}{_disk_hint(directory / name, text)}"  # an absolute name stays one


def _session_errors(session: Any, staging: Path, keep: bool) -> dict[str, str]:
    """The telemetry files that failed, by name in the run directory (as given when written
    elsewhere), with a recording written outside the run directory verified here."""
    if session is None:
        return {}
    errors: dict[str, str] = {}
    for path, problem in session.errors.items():
        if Path(path).is_relative_to(staging):
            if keep:  # else the recordings were dropped with the staging directory, as asked
                errors[Path(path).relative_to(staging).as_posix()] = problem
        else:
            errors[os.path.abspath(path)] = problem
    rrd = session.options.rrd
    if rrd is not None and not Path(rrd).is_relative_to(staging) and Path(rrd).exists():
        from testbed.telemetry.rerun_log import verify_rrd  # imports Rerun: only when needed

        problem = verify_rrd(rrd)
        if problem is not None:
            key = os.path.abspath(rrd)
            errors[key] = f"{errors[key]}; {problem}" if key in errors else problem
    return errors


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
