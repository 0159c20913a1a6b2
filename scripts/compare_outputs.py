"""Byte-level safety net for refactors: snapshot every run's outputs, then compare two snapshots.

A refactor of ``testbed/`` must leave the outputs of every run byte-identical. This script runs
every shipped scenario (``scenarios/*.yaml``) and every regression case
(``scenarios/regression/*.yaml``) of a source tree, hashes what each run wrote, and compares two
such snapshots.

Subcommands::

    python scripts/compare_outputs.py snapshot OUT_DIR [--duration 60] [--jobs 2]
        [--testbed CMD] [--tree DIR] [--force] [--no-fallback]
    python scripts/compare_outputs.py compare A B

``snapshot`` runs, for each scenario file FILE of group G (``scenarios`` or ``regression``)::

    CMD run FILE --out OUT_DIR/G/STEM --duration D --no-rrd --quiet --force

with the working directory set to the tree (default: the current directory, which must hold
``scenarios/``), ``--jobs`` runs at a time. ``CMD`` (default ``testbed`` on ``PATH``) may be the
``testbed`` of another installed copy, e.g. ``--testbed /path/to/venv/bin/testbed``, so that a
snapshot of another version can be made. The script imports nothing from ``testbed``.

A case that ``testbed run`` rejects as bad input at ``--duration`` (exit 2, nothing written;
e.g. ``paper_2019_faults``, whose first fault starts at 60 s) is run again at the scenario's own
``duration_s`` so that it is still covered; ``--no-fallback`` turns this off. Each run's output
(stdout and stderr) goes to ``OUT_DIR/logs/G__STEM.log``, kept for diagnosis, never compared.

``OUT_DIR/manifest.json`` holds, per run (key ``G/STEM``):

* ``duration_s``: the ``--duration`` used (null: the scenario's own, after a fallback, with
  ``first_exit_code`` 2);
* ``exit_code`` of ``testbed run``. A run that ends badly (exit 1, status ``diverged``,
  ``crashed``, ...) still wrote outputs and is kept and compared like any other; a run that
  wrote nothing (bad input, or a crash before writing) is recorded with its exit code and no
  files;
* ``files``: sha256 of ``timeseries.parquet``, of each ``tlog/*.tlog`` and of ``summary.json``
  after normalisation (below), for those of them that exist;
* ``summary``: the normalised summary itself, so that ``compare`` can show which fields differ;
* ``log``, ``status`` and ``elapsed_s``: informative, not compared (the status is in the
  summary); ``compare`` prints the last log line of a run that failed without a summary.

Normalisation of ``summary.json``: the file is parsed, the fields that depend on the wall clock
are removed and the rest is re-serialised canonically (``json.dumps(sort_keys=True)``) before
hashing. The removed fields are the top-level ``wall_time_s`` and ``real_time_factor``
(``testbed.runner.WALL_CLOCK_FIELDS``; copied here, not imported, so that the script does not
depend on which ``testbed`` it would import). No other field of the summary depends on the wall
clock, the process id or the output path (checked against ``testbed/runner.py``,
``testbed/faults.py`` and ``testbed/build.py``: the process id only names temporary
directories, the output path only seeds the Rerun recording id, and ``--no-rrd`` writes no
recording). ``timeseries.parquet`` and the tlogs are hashed as they are: the tlogs are stamped
with simulated time, and the parquet file's ``created_by`` metadata names the pyarrow version,
so two snapshots are comparable only when made with the same pyarrow (and numpy, scipy,
JSBSim) versions.

Only these three kinds of file are compared. Anything else in a run directory (for example a
future ``scenario.yaml`` or ``versions.json``, or a ``recording.rrd``) is ignored.

``compare A B`` reads the two manifests and prints one line per run: ``same``, which files
differ (and a differing exit code), or that the run or a file is missing on one side; for a
differing summary it prints each differing JSON path with both values. Exit 0 when every run is
identical, 1 otherwise (2 for a missing or unreadable manifest).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

MANIFEST = "manifest.json"
MANIFEST_FORMAT = "compare_outputs/1"
WALL_CLOCK_FIELDS = ("wall_time_s", "real_time_factor")
"""Top-level summary fields that depend on the wall clock (``testbed.runner``)."""
GROUPS = (("scenarios", "scenarios"), ("regression", "scenarios/regression"))
"""(group name in the snapshot, folder of scenario files relative to the tree)."""
SUMMARY = "summary.json"
TIMESERIES = "timeseries.parquet"


@dataclass(frozen=True)
class Case:
    """One run of a snapshot: its key ``group/stem`` and its scenario file."""

    group: str
    scenario: Path

    @property
    def key(self) -> str:
        """The run's key in the manifest and its run directory relative to the snapshot."""
        return f"{self.group}/{self.scenario.stem}"


def sha256_bytes(data: bytes) -> str:
    """Hex sha256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: Path) -> str:
    """Hex sha256 of the file at ``path``."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def normalise_summary(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary without its wall-clock fields (see the module docstring)."""
    return {k: v for k, v in summary.items() if k not in WALL_CLOCK_FIELDS}


def canonical_json(value: Any) -> str:
    """Canonical serialisation used for hashing (``json.dumps`` with sorted keys)."""
    return json.dumps(value, sort_keys=True)


def discover(tree: Path) -> list[Case]:
    """Every shipped scenario and regression case of ``tree``, sorted by key."""
    cases = [
        Case(group, path)
        for group, folder in GROUPS
        for path in sorted((tree / folder).glob("*.yaml"))
    ]
    keys = [c.key for c in cases]
    if len(set(keys)) != len(keys):
        raise SystemExit(f"error: duplicate run keys in {tree}: {keys}")
    return cases


def hash_run_dir(run_dir: Path) -> tuple[dict[str, str], dict[str, Any] | None]:
    """The ``files`` hashes and the normalised summary of one run directory (what exists)."""
    files: dict[str, str] = {}
    summary = None
    if (run_dir / SUMMARY).is_file():
        summary = normalise_summary(json.loads((run_dir / SUMMARY).read_text(encoding="utf-8")))
        files[SUMMARY] = sha256_bytes(canonical_json(summary).encode("utf-8"))
    if (run_dir / TIMESERIES).is_file():
        files[TIMESERIES] = sha256_file(run_dir / TIMESERIES)
    for tlog in sorted((run_dir / "tlog").glob("*.tlog")):
        files[f"tlog/{tlog.name}"] = sha256_file(tlog)
    return files, summary


def _parent_present(scenario: Path, path: str) -> bool:
    """True when the scenario file has the mapping that dotted ``path`` sets a key of (an
    override is applied only there, so it never creates a section, e.g. a network, that the
    scenario does not have)."""
    import yaml

    node = yaml.safe_load(scenario.read_text())
    for part in path.split(".")[:-1]:
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return isinstance(node, dict)


def run_case(
    case: Case,
    out_dir: Path,
    testbed: str,
    duration: float,
    tree: Path,
    fallback: bool,
    sets: tuple[str, ...] = (),
) -> dict:
    """Run one case into ``out_dir/<key>`` and return its manifest entry.

    With ``fallback``, a case that ``testbed run`` rejects as bad input (exit 2, nothing
    written) at ``duration``, e.g. because a fault starts after it, is run again at the
    scenario's own ``duration_s``; the entry's ``duration_s`` is then null and
    ``first_exit_code`` is 2."""
    run_dir = out_dir / case.key
    log = out_dir / "logs" / f"{case.group}__{case.scenario.stem}.log"
    base = [testbed, "run", str(case.scenario.resolve()), "--out", str(run_dir.resolve())]
    present = [v for v in sets if _parent_present(case.scenario, v.partition("=")[0])]
    flags = ["--no-rrd", "--quiet", "--force", *(x for v in present for x in ("--set", v))]
    start = time.perf_counter()
    used: float | None = duration
    first = None
    with open(log, "wb") as fh:
        cmd = [*base, "--duration", repr(duration), *flags]
        code = subprocess.run(cmd, cwd=tree, stdout=fh, stderr=subprocess.STDOUT).returncode
        if fallback and code == 2 and not (run_dir / SUMMARY).exists():
            fh.write(b"--- rejected at --duration; again at the scenario's own duration_s ---\n")
            fh.flush()
            first, used = code, None
            cmd = [*base, *flags]
            code = subprocess.run(cmd, cwd=tree, stdout=fh, stderr=subprocess.STDOUT).returncode
    elapsed = time.perf_counter() - start
    files, summary = hash_run_dir(run_dir)
    return {
        "scenario": str(case.scenario.relative_to(tree)),
        "log": str(log.relative_to(out_dir)),
        "duration_s": used,
        "first_exit_code": first,
        "exit_code": code,
        "status": summary.get("status") if summary else None,
        "files": files,
        "summary": summary,
        "elapsed_s": round(elapsed, 3),  # informative only, never compared
    }


def cmd_snapshot(args: argparse.Namespace) -> int:
    """``snapshot``: run every case and write the manifest."""
    tree = Path(args.tree).resolve()
    if not (tree / "scenarios").is_dir():
        print(
            f"error: {tree}: no scenarios/ folder (run from a source tree or pass --tree)",
            file=sys.stderr,
        )
        return 2
    testbed = shutil.which(args.testbed)
    if testbed is None:
        print(f"error: --testbed {args.testbed}: not an executable", file=sys.stderr)
        return 2
    out_dir: Path = args.out_dir
    if out_dir.exists() and any(out_dir.iterdir()):
        if not args.force:
            print(
                f"error: {out_dir} is not empty (use --force to replace a snapshot there)",
                file=sys.stderr,
            )
            return 2
        if not (out_dir / MANIFEST).is_file() and not (out_dir / "logs").is_dir():
            print(f"error: {out_dir}: --force replaces only a snapshot folder", file=sys.stderr)
            return 2
        for name in (*(g for g, _ in GROUPS), "logs"):
            shutil.rmtree(out_dir / name, ignore_errors=True)
        (out_dir / MANIFEST).unlink(missing_ok=True)
    (out_dir / "logs").mkdir(parents=True, exist_ok=True)
    cases = discover(tree)
    version = subprocess.run([testbed, "--version"], capture_output=True, text=True, check=False)
    print(f"{len(cases)} runs from {tree} with {testbed}, {args.jobs} at a time", flush=True)
    start = time.perf_counter()
    runs: dict[str, dict] = {}

    def one(case: Case) -> tuple[str, dict]:
        return case.key, run_case(
            case, out_dir, testbed, args.duration, tree, args.fallback, tuple(args.sets)
        )

    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        for key, entry in pool.map(one, cases):
            runs[key] = entry
            note = "" if entry["first_exit_code"] is None else " (at its own duration_s)"
            print(
                f"  {key}: exit {entry['exit_code']}{note}, status {entry['status']}, "
                f"{entry['elapsed_s']:.1f} s",
                flush=True,
            )
    elapsed = time.perf_counter() - start
    manifest = {
        "format": MANIFEST_FORMAT,
        "tree": str(tree),
        "testbed": testbed,
        "testbed_version": (version.stdout or version.stderr).strip(),
        "duration_s": args.duration,
        "elapsed_s": round(elapsed, 1),
        "runs": dict(sorted(runs.items())),
    }
    with open(out_dir / MANIFEST, "w", encoding="utf-8") as fh:
        json.dump(manifest, fh, indent=2, sort_keys=False)
        fh.write("\n")
    print(f"wrote {out_dir / MANIFEST} ({len(runs)} runs, {elapsed:.0f} s)")
    return 0


_MISSING = object()
"""Stands for a key or list item that one side of a JSON diff does not have."""


def json_diff(a: Any, b: Any, path: str = "$") -> Iterator[tuple[str, Any, Any]]:
    """(path, value in a, value in b) for each leaf where ``a`` and ``b`` differ; a side that
    lacks the key or list item gives ``_MISSING``."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            yield from json_diff(a.get(key, _MISSING), b.get(key, _MISSING), f"{path}.{key}")
    elif isinstance(a, list) and isinstance(b, list):
        for i in range(max(len(a), len(b))):
            yield from json_diff(
                a[i] if i < len(a) else _MISSING, b[i] if i < len(b) else _MISSING, f"{path}[{i}]"
            )
    elif type(a) is not type(b) or a != b:
        yield path, a, b


def _show(value: Any) -> str:
    """A JSON value as printed by ``compare`` (``<missing>`` for an absent one)."""
    return "<missing>" if value is _MISSING else json.dumps(value)


def load_manifest(folder: Path) -> dict[str, Any]:
    """The manifest of a snapshot folder; SystemExit(2) when it is missing or unreadable."""
    try:
        manifest = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        print(f"error: {folder / MANIFEST}: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    if manifest.get("format") != MANIFEST_FORMAT:
        print(f"error: {folder / MANIFEST}: not a {MANIFEST_FORMAT} manifest", file=sys.stderr)
        raise SystemExit(2)
    return manifest


def compare_run(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """The differences between two manifest entries of one run, as report lines (none: same)."""
    problems: list[str] = []
    if a.get("duration_s") != b.get("duration_s"):
        problems.append(f"run duration {a.get('duration_s')} != {b.get('duration_s')} s")
    if a["exit_code"] != b["exit_code"]:
        problems.append(f"exit code {a['exit_code']} != {b['exit_code']}")
    fa, fb = a["files"], b["files"]
    for name in sorted(set(fa) | set(fb)):
        if name not in fb:
            problems.append(f"{name} missing in B")
        elif name not in fa:
            problems.append(f"{name} missing in A")
        elif fa[name] != fb[name]:
            problems.append(f"{name} differs")
    return problems


def _last_line(path: Path) -> str:
    """The last non-empty line of a run's log (its error), or a note that there is none."""
    try:
        lines = [ln for ln in path.read_text(encoding="utf-8", errors="replace").splitlines() if ln]
    except OSError:
        return f"({path} not found)"
    return lines[-1] if lines else "(empty)"


def cmd_compare(args: argparse.Namespace) -> int:
    """``compare``: one line per run; exit 0 when all are identical."""
    ma, mb = load_manifest(args.a), load_manifest(args.b)
    ra, rb = ma["runs"], mb["runs"]
    if ma.get("duration_s") != mb.get("duration_s"):
        print(f"note: durations differ: {ma.get('duration_s')} s vs {mb.get('duration_s')} s")
    differing = 0
    width = max((len(k) for k in set(ra) | set(rb)), default=0)
    for key in sorted(set(ra) | set(rb)):
        if key not in rb:
            print(f"{key:<{width}}  missing in B")
            differing += 1
            continue
        if key not in ra:
            print(f"{key:<{width}}  missing in A")
            differing += 1
            continue
        problems = compare_run(ra[key], rb[key])
        if not problems:
            print(f"{key:<{width}}  same")
            continue
        differing += 1
        print(f"{key:<{width}}  DIFFERS: {'; '.join(problems)}")
        for side, folder, entry in (("A", args.a, ra[key]), ("B", args.b, rb[key])):
            if entry["exit_code"] != 0 and entry.get("summary") is None and entry.get("log"):
                print(f"    {side} log: {_last_line(folder / entry['log'])}")
        sa, sb = ra[key].get("summary"), rb[key].get("summary")
        if sa is not None and sb is not None and "summary.json differs" in problems:
            for path, va, vb in json_diff(sa, sb):
                print(f"    {path}: A={_show(va)} B={_show(vb)}")
    total = len(set(ra) | set(rb))
    print(f"{total - differing} of {total} runs identical")
    return 0 if differing == 0 else 1


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    snap = sub.add_parser("snapshot", help="run every scenario and regression case; hash outputs")
    snap.add_argument("out_dir", type=Path, metavar="OUT_DIR", help="snapshot folder")
    snap.add_argument("--duration", type=float, default=60.0, help="sim seconds per run (60)")
    snap.add_argument("--jobs", type=int, default=2, help="runs at a time (2)")
    snap.add_argument(
        "--set", dest="sets", action="append", default=[], metavar="PATH=VALUE",
        help="an override for every run whose scenario has the section it sets (e.g. to switch "
        "a new default back to the old one)",
    )  # fmt: skip
    snap.add_argument(
        "--testbed", default="testbed", help="the testbed executable (default: testbed on PATH)"
    )
    snap.add_argument(
        "--tree",
        default=".",
        help="source tree whose scenarios are run (default: current directory)",
    )
    snap.add_argument(
        "--force", action="store_true", help="replace an existing snapshot in OUT_DIR"
    )
    snap.add_argument(
        "--no-fallback",
        dest="fallback",
        action="store_false",
        help="do not rerun a case rejected at --duration (exit 2) at its own duration_s",
    )
    snap.set_defaults(func=cmd_snapshot)
    cmp_ = sub.add_parser("compare", help="compare two snapshot folders")
    cmp_.add_argument("a", type=Path, metavar="A", help="snapshot folder (e.g. the reference)")
    cmp_.add_argument("b", type=Path, metavar="B", help="snapshot folder (e.g. the work tree)")
    cmp_.set_defaults(func=cmd_compare)
    return p


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    args = _parser().parse_args(argv)
    if getattr(args, "jobs", 1) < 1:
        print("error: --jobs must be >= 1", file=sys.stderr)
        return 2
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
