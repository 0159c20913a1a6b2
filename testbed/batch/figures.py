"""``testbed plot DIR``: the figures of a run directory or of a batch directory.

A *batch directory* is one that holds ``batch.json``, a results table (``results.parquet``,
``results.csv`` or the journal of a running or killed batch: :mod:`testbed.batch.table`) or
``falsify.json`` (a falsification search's, whose table has ``search.*`` columns). Its figures
(:mod:`testbed.telemetry.batch_plots`) go to ``DIR/plots/`` unless ``--out`` says otherwise.
Anything else is a run directory (:func:`testbed.telemetry.plots.make_plots`); a directory that
is neither, a missing one, and a batch directory without rows are a ValueError (one line: the
command line's exit 2). Nothing is written outside the output folder.

What kind of axis each swept path is comes from the sweep file ``batch.json`` records: its
``random.params`` are random parameters (drawn as points), its ``grid`` and ``zip`` paths
are axes (medians and bands over the seeds); a batch without a sweep, or with random parameters
only, is a Monte Carlo batch (histograms). When the sweep file is gone or has changed since the
batch ran, every swept path is taken as an axis, with a warning.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from testbed.batch.table import RESULTS, TABLE_FILES, read_results, short_line

__all__ = ["FALSIFY_MANIFEST", "is_batch_dir", "plot_batch", "plot_dir"]

MANIFEST = "batch.json"  # testbed.batch.runner.MANIFEST (not imported: it pulls in numpy)
#: The manifest ``testbed falsify`` writes into its output directory.
FALSIFY_MANIFEST = "falsify.json"

Warn = Callable[[str], None]


def is_batch_dir(path: Path) -> bool:
    """Whether ``path`` holds a batch (``batch.json``, a results table or ``falsify.json``)."""
    return any((path / name).exists() for name in (MANIFEST, FALSIFY_MANIFEST, *TABLE_FILES))


def plot_dir(path: Path, out: Path | None = None, warn: Warn | None = None) -> list[Path]:
    """The figures of ``path``, a batch directory (:func:`plot_batch`) or a run directory
    (:func:`testbed.telemetry.plots.make_plots`); the paths written. ValueError (one line)
    when ``path`` is neither."""
    path = Path(path)
    if not path.is_dir():
        what = "no such directory" if not path.exists() else "not a directory"
        raise ValueError(f"{path}: not a run or batch directory ({what})")
    if is_batch_dir(path):
        return plot_batch(path, out, warn)
    if not (path / "summary.json").exists() and not (path / "timeseries.parquet").exists():
        raise ValueError(
            f"{path}: neither a run directory (no summary.json) nor a batch directory (no "
            f"{MANIFEST} or {RESULTS}), nothing to plot"
        )
    from testbed.telemetry.plots import make_plots

    return make_plots(path, out)


def plot_batch(path: Path, out: Path | None = None, warn: Warn | None = None) -> list[Path]:
    """Write the batch's figures into ``out`` (default ``path / "plots"``); the paths written
    (see :mod:`testbed.telemetry.batch_plots` for what each shows). ValueError when the table
    cannot be read or has no rows; ``warn`` is told of what is read with a fallback (a damaged
    parquet replaced by the CSV, a sweep file that is gone)."""
    from testbed.telemetry.batch_plots import make_batch_plots
    from testbed.telemetry.batch_series import axes_of, is_falsification

    path = Path(path)
    rows = read_results(path, warn)
    if not rows:
        if not any((path / name).exists() for name in TABLE_FILES):
            raise ValueError(f"{path}: a batch directory without a results table ({RESULTS}: "
                             "no run has finished yet), nothing to plot")  # fmt: skip
        raise ValueError(f"{path / RESULTS}: the results table has no rows, nothing to plot")
    swept = {k.removeprefix("swept.") for r in rows for k in r if k.startswith("swept.")}
    falsification = is_falsification(rows) or (path / FALSIFY_MANIFEST).exists()
    if falsification:
        sampled = swept  # search axes: every evaluation its own point
    else:
        kinds = sweep_kinds(path, warn if swept else None)
        sampled = set() if kinds is None else kinds[1] & swept
    axes = axes_of(rows, sampled)
    monte_carlo = not falsification and all(a.sampled for a in axes)
    name = path.resolve().name
    return make_batch_plots(rows, path / "plots" if out is None else Path(out), name=name,
                            sampled=sorted(sampled), monte_carlo=monte_carlo,
                            falsification=falsification,
                            specs=_searched_specs(path) if falsification else ())  # fmt: skip


def _searched_specs(path: Path) -> list[str]:
    """The spec texts ``falsify.json`` records (``specs``), for the figure's title; none when
    it is missing or does not read (the figure is drawn from the table either way)."""
    try:
        report = json.loads((path / FALSIFY_MANIFEST).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return []
    specs = report.get("specs") if isinstance(report, dict) else None
    return [s for s in specs if isinstance(s, str)] if isinstance(specs, list) else []


def sweep_kinds(path: Path, warn: Warn | None = None) -> tuple[set[str], set[str]] | None:
    """(grid and zip paths, random parameter paths) of the batch in ``path``, from the sweep
    file its ``batch.json`` names (both empty for a batch without a sweep); None, after telling
    ``warn``, when that cannot be told (no or unreadable ``batch.json``, a sweep file that is
    gone or whose SHA-256 differs from the recorded one)."""
    import yaml

    manifest_path = path / MANIFEST

    def unknown(why: str) -> None:
        if warn is not None:
            warn(f"{why}: cannot tell random parameters from grid axes, every swept path is "
                 "drawn as a grid axis (no histograms)")  # fmt: skip

    try:
        manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return unknown(f"{path}: no {MANIFEST}")
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        return unknown(f"{manifest_path}: unreadable ({short_line(exc)})")
    sweep = manifest.get("sweep") if isinstance(manifest, dict) else None
    if isinstance(manifest, dict) and "sweep" in manifest and sweep is None:
        return set(), set()
    if not isinstance(sweep, dict) or not isinstance(sweep.get("path"), str):
        return unknown(f"{manifest_path}: sweep: not a recorded sweep file")
    sweep_path = Path(sweep["path"])
    try:
        data = sweep_path.read_bytes()
    except OSError as exc:
        return unknown(f"{sweep_path}: the batch's sweep file cannot be read "
                       f"({exc.strerror or exc})")  # fmt: skip
    if hashlib.sha256(data).hexdigest() != sweep.get("sha256"):
        return unknown(f"{sweep_path}: the batch's sweep file changed since the batch ran")
    try:
        doc = yaml.safe_load(data)
    except yaml.YAMLError as exc:
        return unknown(f"{sweep_path}: unreadable ({short_line(exc)})")
    doc = doc if isinstance(doc, dict) else {}
    axes = set(_keys(doc.get("grid")))
    groups = doc.get("zip")
    for group in groups if isinstance(groups, list) else [groups]:
        axes |= set(_keys(group))
    random = doc.get("random")
    params = random.get("params") if isinstance(random, dict) else None
    return axes, set(_keys(params))


def _keys(section: Any) -> list[str]:
    return [str(k) for k in section] if isinstance(section, dict) else []
