"""``testbed plot BATCH_DIR``: the batch figures draw what an independent computation from the
results table gives (medians, interquartile and min-max bands over the completed runs, failed
runs apart), Monte Carlo batches get histograms with their percentiles, a falsification search
its margin against evaluations; the closing table has the same statistics; a directory that is
neither a run nor a batch, or a batch without rows, is one error line and exit 2.

The batches are real (the unicycle plant, 10 s, in this process); one run of the grid raises (an
``error`` row, no metrics) and one completed run is relabelled ``crashed`` in the table (a
failed run that has values: a unicycle cannot crash). The falsification table is made up
(``search.*`` columns as ``testbed falsify`` writes them)."""

from __future__ import annotations

import json
import math
import statistics
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from batch_helpers import Inline

from testbed.batch.figures import plot_dir, sweep_kinds
from testbed.batch.runner import closing_table, manifest_of, read_results, run_batch, run_job
from testbed.batch.sweep import expand, load_sweep
from testbed.batch.table import write_results
from testbed.cli import main
from testbed.telemetry.batch_plots import (
    FALSIFICATION,
    HISTOGRAMS,
    falsification_figure,
    histogram_figure,
    sweep_figure,
)
from testbed.telemetry.batch_series import (
    axes_of,
    falsification_series,
    histogram_series,
    metrics_of,
    sweep_series,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
LOSS = "swept.environment.network.loss"
BETA = "swept.formation.beta"
GRID = """\
grid:
  environment.network.loss: [0.2, 0.6]
  formation.beta: [[50, 50, 15], [25, 25, 7.5]]
"""
SEEDS = 4
RMS = "formation.rms_position_error_m"


def _batch(tmp: Path, sweep_text: str | None, seeds: int, overrides=(), raising=()) -> Path:
    """A real batch of unicycle_m3 (10 s runs) into ``tmp / "batch"`` with its batch.json;
    the runs at the indices ``raising`` raise instead of running."""
    sweep = None
    if sweep_text is not None:
        sweep = tmp / "sweep.yaml"
        sweep.write_text(sweep_text)
    base = ["duration_s=10", *overrides]
    specs = expand(["unicycle_m3"], load_sweep(sweep) if sweep else None, seeds, base)
    bad = {specs[i].run_id for i in raising}

    def job(j):
        if j.spec.run_id in bad:
            raise RuntimeError("injected failure")
        return run_job(j)

    out = tmp / "batch"
    manifest = manifest_of(["unicycle_m3"], sweep, seeds, list(overrides), None)
    run_batch(specs, out, Inline(), job_fn=job, manifest=manifest)
    return out


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    """2 losses x 2 betas x 4 seeds: one run raised (error row), one relabelled crashed."""
    out = _batch(tmp_path_factory.mktemp("grid"), GRID, SEEDS, raising=(5,))
    rows = read_results(out)
    crashed = next(r for r in rows if r["index"] == 9)
    assert crashed["status"] == "completed" and math.isfinite(crashed[RMS])
    crashed["status"] = "crashed"
    write_results(out, rows)
    return out, read_results(out)


def _completed_groups(rows, keys, metric):
    """{group key: (completed values, failed values)}: an independent group-by."""
    out = defaultdict(lambda: ([], []))
    for r in rows:
        key = tuple(json.dumps(r.get(k)) for k in keys)
        v = r.get(metric)
        v = float(v) if isinstance(v, int | float) and math.isfinite(v) else math.nan
        out[key][0 if r["status"] == "completed" else 1].append(v)
    return out


def _stats(values):
    """(median, q25, q75, min, max) by Python's statistics module (the "inclusive" quantiles
    are the linear interpolation the figures document)."""
    xs = [v for v in values if math.isfinite(v)]
    q25, _, q75 = statistics.quantiles(xs, n=4, method="inclusive")
    return statistics.median(xs), q25, q75, min(xs), max(xs)


def test_the_grid_batch_has_the_runs_the_test_needs(grid):
    _, rows = grid
    assert len(rows) == 2 * 2 * SEEDS
    assert sorted(r["status"] for r in rows).count("completed") == 2 * 2 * SEEDS - 2
    assert {r["status"] for r in rows} == {"completed", "error", "crashed"}
    # the seeds differ (lossy links), so a median is not a mean in some group
    groups = _completed_groups(rows, [LOSS, BETA], RMS)
    assert any(abs(_stats(done)[0] - np.mean(done)) > 1e-6 for done, _ in groups.values())


def test_plot_writes_one_figure_per_axis_byte_identical_each_time(grid, capsys, tmp_path):
    out, _ = grid
    assert main(["plot", str(out)]) == 0
    printed = capsys.readouterr().out.split()
    names = ["sweep_environment.network.loss.png", "sweep_formation.beta.png"]
    assert [Path(p).name for p in printed] == names
    for name in names:
        data = (out / "plots" / name).read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 20_000
    assert not (out / "plots" / HISTOGRAMS).exists()  # a grid: no histograms
    again = plot_dir(out, tmp_path / "again")  # --out: there, and the same bytes
    assert [p.parent for p in again] == [tmp_path / "again"] * 2
    for path in again:
        assert path.read_bytes() == (out / "plots" / path.name).read_bytes(), path.name


@pytest.mark.parametrize("column", [LOSS, BETA])
def test_medians_and_bands_equal_an_independent_group_by(grid, column):
    """Each line of each panel: the other axis (2 values) makes the lines, the seeds are pooled;
    the statistics are of the completed runs, the failed runs' values listed apart."""
    _, rows = grid
    axes = axes_of(rows)
    axis = next(a for a in axes if a.column == column)
    other = BETA if column == LOSS else LOSS
    for metric in metrics_of(rows):
        series = sweep_series(rows, axis, metric, axes)
        assert series.pooled == () and len(series.lines) == 2
        expected = _completed_groups(rows, [column, other], metric)
        assert len(series.groups) == len(expected) == 4
        for g in series.groups:
            matches = [k for k in expected
                       if _same(k[0], g.x) and g.line.endswith("=" + _shown(k[1]))]  # fmt: skip
            assert len(matches) == 1, (g.x, g.line)
            done, failed = expected[matches[0]]
            s = g.spread
            assert (s.median, s.q25, s.q75, s.min, s.max) == pytest.approx(_stats(done))
            assert sorted(g.failed, key=str) == sorted(failed, key=str)
            assert s.n == len([v for v in done if math.isfinite(v)])


def test_pooled_over_the_other_axis_when_it_has_too_many_combinations(grid):
    _, rows = grid
    axes = axes_of(rows)
    axis = next(a for a in axes if a.column == LOSS)
    series = sweep_series(rows, axis, RMS, axes, max_lines=1)
    assert series.pooled == ("formation.beta",) and series.lines == ("",)
    expected = _completed_groups(rows, [LOSS], RMS)
    assert [g.x for g in series.groups] == [0.2, 0.6]
    for g in series.groups:
        done, failed = expected[(json.dumps(g.x),)]
        assert (g.spread.median, g.spread.q25, g.spread.q75) == pytest.approx(_stats(done)[:3])
        assert len(g.failed) == len(failed) == 1


def _same(json_value: str, x) -> bool:
    value = json.loads(json_value)
    return float(value) == x if isinstance(x, float) else value == x


def _shown(json_value: str) -> str:
    value = json.loads(json_value)
    return f"{value:g}" if isinstance(value, float) else str(value)


def test_the_figure_draws_the_series_and_marks_the_failed_runs(grid):
    """The artists of the numeric axis's figure: the median line, the IQR and min-max bands
    are the series' numbers; each failed run is a red cross (at its value, or on the bottom
    edge when it has none), so no run is missing from the figure."""
    _, rows = grid
    axes = axes_of(rows)
    axis = next(a for a in axes if a.column == LOSS)
    metrics = metrics_of(rows)
    fig = sweep_figure(rows, axis, axes, metrics, "grid")
    for ax, metric in zip(fig.axes, metrics, strict=True):
        series = sweep_series(rows, axis, metric, axes)
        medians = [ln for ln in ax.lines if ln.get_gid() == "median"]
        assert len(medians) == 2
        for ln, label in zip(medians, series.lines, strict=True):
            groups = series.line(label)
            np.testing.assert_allclose(ln.get_xdata(), [g.x for g in groups])
            np.testing.assert_allclose(ln.get_ydata(), [g.spread.median for g in groups])
        for gid, lo, hi in (("iqr", "q25", "q75"), ("range", "min", "max")):
            bands = [c for c in ax.collections if c.get_gid() == gid]
            assert len(bands) == 2
            for band, label in zip(bands, series.lines, strict=True):
                ys = band.get_paths()[0].vertices[:, 1]
                want = [getattr(g.spread, k) for g in series.line(label) for k in (lo, hi)]
                np.testing.assert_allclose(sorted(set(np.round(ys, 9))),
                                           sorted(set(np.round(want, 9))))  # fmt: skip
        dots = sum(len(ln.get_ydata()) for ln in ax.lines if ln.get_gid() == "run")
        crosses = [ln for ln in ax.lines if ln.get_gid() in ("failed", "failed-no-value")]
        failed = [r for r in rows if r["status"] != "completed"]
        assert sum(len(ln.get_xdata()) for ln in crosses) == len(failed) == 2
        valued = [ln for ln in crosses if ln.get_gid() == "failed"]
        with_value = sorted(r[metric] for r in failed if isinstance(r.get(metric), float))
        assert sorted(y for ln in valued for y in ln.get_ydata()) == pytest.approx(with_value)
        completed = [r for r in rows if r["status"] == "completed"
                     and isinstance(r.get(metric), float)]  # fmt: skip
        assert dots == len(completed)


def test_the_closing_table_has_the_same_statistics_and_names_the_failures(grid):
    _, rows = grid
    text = closing_table(rows, metrics=(RMS,))
    body = text.splitlines()[1:]
    for column in (LOSS, BETA):
        expected = _completed_groups(rows, [column], RMS)
        assert len(expected) == 2
        for (key,), (done, _) in expected.items():
            path, value = column.removeprefix("swept."), str(json.loads(key))
            (line,) = [ln for ln in body if ln.startswith(path + " ") and f" {value} " in ln]
            med, q25, q75, lo, hi = _stats(done)
            assert f"{med:.2f} ({q25:.2f}-{q75:.2f}) [{lo:.2f}, {hi:.2f}]" in line, line
            statuses = sorted(r["status"] for r in rows if json.dumps(r[column]) == key
                              and r["status"] != "completed")  # fmt: skip
            tail = line.split("]")[-1]
            if statuses:
                assert tail.startswith("  failed (not in the statistics): "), line
                assert all(f"1 {status}" in tail for status in statuses), line
            else:
                assert tail.strip() == "", line


# -- Monte Carlo -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def monte_carlo(tmp_path_factory):
    """Seeds only (8 seeds of a lossy link): one raised, one relabelled crashed (it has
    values, which must stay out of the histogram)."""
    tmp = tmp_path_factory.mktemp("mc")
    out = _batch(tmp, None, 8, ["environment.network.loss=0.5"], raising=(3,))
    rows = read_results(out)
    crashed = next(r for r in rows if r["index"] == 6)
    assert crashed["status"] == "completed"
    crashed["status"] = "crashed"
    write_results(out, rows)
    return out, read_results(out)


def test_a_monte_carlo_batch_gets_histograms_with_its_percentiles(monte_carlo):
    out, rows = monte_carlo
    paths = plot_dir(out)
    assert [p.name for p in paths] == [HISTOGRAMS]
    assert paths[0].read_bytes()[:8] == PNG_MAGIC
    metrics = metrics_of(rows)
    fig = histogram_figure(rows, metrics, "mc")
    for ax, metric in zip(fig.axes, metrics, strict=True):
        h = histogram_series(rows, metric)
        values = [r[metric] for r in rows if r["status"] == "completed"]
        assert len(values) == 6 and sorted(h.values) == sorted(values)
        cuts = statistics.quantiles(values, n=20, method="inclusive")
        assert (h.p5, h.median, h.p95) == pytest.approx(
            (cuts[0], statistics.median(values), cuts[-1]))  # fmt: skip
        marks = {ln.get_gid(): ln.get_xdata()[0] for ln in ax.lines
                 if ln.get_gid() in ("p5", "median", "p95")}  # fmt: skip
        assert marks == pytest.approx({"p5": h.p5, "median": h.median, "p95": h.p95})
        crosses = [x for ln in ax.lines if ln.get_gid() == "failed" for x in ln.get_xdata()]
        assert crosses == pytest.approx([v for v in h.failed if math.isfinite(v)])
        assert len(crosses) == 1  # the crashed run, at its value; the error row has none
        assert len(h.failed) == 2 and h.missing == 0
        bars = sum(p.get_height() for p in ax.patches)
        assert bars == len(values)  # every completed run in the histogram, the failed one not


def test_random_parameters_make_a_monte_carlo_batch_and_are_not_grouped(tmp_path):
    """Told from the sweep file batch.json records (the table alone cannot tell a grid of
    single points from random draws); a sweep file that changed is a warning, not a guess."""
    sweep = tmp_path / "random.yaml"
    sweep.write_text("random:\n  samples: 3\n  params:\n    formation.gamma: {uniform: [0.5, 2]}\n")
    batch = tmp_path / "batch"
    batch.mkdir()
    manifest = manifest_of(["unicycle_m3"], sweep, 2, [], None)
    (batch / "batch.json").write_text(json.dumps(manifest))
    rows = [{"run_id": f"r{i}", "index": i, "scenario": "unicycle_m3", "seed": 1 + i % 2,
             "swept.formation.gamma": 0.5 + i // 2 * 0.37, "status": "completed",
             RMS: 3.0 + i} for i in range(6)]  # fmt: skip
    write_results(batch, rows)
    assert sweep_kinds(batch) == (set(), {"formation.gamma"})
    names = [p.name for p in plot_dir(batch)]
    assert names == ["sweep_formation.gamma.png", HISTOGRAMS]
    sweep.write_text(sweep.read_text() + "# changed\n")
    warnings: list[str] = []
    names = [p.name for p in plot_dir(batch, tmp_path / "again", warn=warnings.append)]
    assert names == ["sweep_formation.gamma.png"]  # taken as a grid axis: no histograms
    assert len(warnings) == 1 and "changed since the batch ran" in warnings[0]


def test_zipped_columns_are_one_axis_and_random_ones_never_merge():
    rows = [{"run_id": f"r{i}", "swept.a": i % 3, "swept.b": ["x", "y", "z"][i % 3],
             "swept.u": 0.1 * i, "swept.v": 0.2 * i + 0.05, "status": "completed"}
            for i in range(6)]  # fmt: skip
    axes = axes_of(rows, sampled=("u", "v"))
    assert [(a.column, a.tied) for a in axes] == [("swept.a", ("swept.b",)),
                                                  ("swept.u", ()), ("swept.v", ())]  # fmt: skip
    assert axes[0].numeric and axes[1].sampled
    assert [(a.column, a.tied) for a in axes_of(rows)][1] == ("swept.u", ("swept.v",))


# -- Falsification ---------------------------------------------------------------------------


def _search_rows(margins_by_sampler: dict[str, list[float]]) -> list[dict]:
    """Rows as testbed falsify writes them (testbed.batch.falsify.COLUMNS): evaluations of the
    samplers interleaved (the search.eval order differs from the row order); a margin of -inf:
    a run that did not complete (status error, violated)."""
    rows, k = [], 0
    for step in range(max(len(m) for m in margins_by_sampler.values())):
        for sampler, margins in margins_by_sampler.items():
            if step < len(margins):
                m = margins[step]
                rows.append({
                    "run_id": f"{sampler}-{step}", "index": 100 - k, "scenario": "s", "seed": 1,
                    "swept.environment.wind.speed_mps": 1.0 + step,
                    "status": "completed" if math.isfinite(m) else "error",
                    RMS: 10.0 - m if math.isfinite(m) else None,
                    "search.eval": k, "search.margin": m, "search.sampler": sampler,
                    "search.violated": bool(m < 0),
                })  # fmt: skip
                k += 1
    return rows


def _running_min(values):
    """The smallest finite value so far (NaN before the first)."""
    best, out = math.inf, []
    for v in values:
        if math.isfinite(v):
            best = min(best, v)
        out.append(best if best != math.inf else math.nan)
    return out


def test_the_falsification_figure_shows_margins_running_best_and_violations(tmp_path):
    margins = {"tpe": [3.0, 1.5, -math.inf, 2.0, -0.5, 0.7, -1.2, 0.1],
               "random": [2.5, 4.0, 1.0, 1.2, 0.4, 3.0, 0.9, 0.6]}  # fmt: skip
    batch = tmp_path / "search"
    batch.mkdir()
    write_results(batch, _search_rows(margins))
    (batch / "falsify.json").write_text(json.dumps({"specs": ["rms_position_error_m <= 8"]}))
    names = [p.name for p in plot_dir(batch)]
    assert names == ["sweep_environment.wind.speed_mps.png", FALSIFICATION]
    rows = read_results(batch)
    series = {s.sampler: s for s in falsification_series(rows)}
    assert list(series) == ["tpe", "random"]
    for sampler, ms in margins.items():
        s = series[sampler]
        assert s.evals == tuple(range(1, len(ms) + 1))
        np.testing.assert_array_equal(s.margins, ms)
        np.testing.assert_array_equal(s.best, _running_min(ms))
        assert s.violated == tuple(m < 0 for m in ms)
        assert s.failed == tuple(not math.isfinite(m) for m in ms)
    assert series["tpe"].unbounded == 1 and series["tpe"].best_margin == -1.2
    fig = falsification_figure(rows, "search", ["rms_position_error_m <= 8"])
    ax = fig.axes[0]
    best = [ln for ln in ax.lines if ln.get_gid() == "best"]
    assert len(best) == 2
    for ln, sampler in zip(best, ["tpe", "random"], strict=True):
        np.testing.assert_array_equal(ln.get_ydata(), _running_min(margins[sampler]))
    violations = [y for ln in ax.lines if ln.get_gid() == "violation" for y in ln.get_ydata()]
    assert sorted(violations) == [-1.2, -0.5]
    missing = [x for ln in ax.lines if ln.get_gid() == "failed-no-value" for x in ln.get_xdata()]
    assert missing == [3]
    title = fig._suptitle.get_text()
    assert "falsified" in title and "not falsified" not in title
    assert "rms_position_error_m <= 8" in title


def test_a_search_without_violations_says_not_falsified_with_the_smallest_margin():
    rows = _search_rows({"tpe": [3.0, 0.25, 1.0]})
    rows[1]["search.best_margin"] = 0.25  # testbed falsify's own column, not read
    fig = falsification_figure(rows, "search")
    title = fig._suptitle.get_text()
    assert "not falsified within the budget (smallest margin 0.25)" in title
    assert not [ln for ln in fig.axes[0].lines if ln.get_gid() == "violation"]
    only_unfinished = falsification_figure(_search_rows({"tpe": [3.0, -math.inf]}), "s")
    assert "falsified" in only_unfinished._suptitle.get_text()  # a run that did not complete
    assert "not falsified" not in only_unfinished._suptitle.get_text()


# -- Bad input ---------------------------------------------------------------------------------


def _bad_dirs(tmp: Path) -> dict[str, tuple[Path, str]]:
    empty = tmp / "empty"
    empty.mkdir()
    (tmp / "file").write_text("x")
    manifest_only = tmp / "manifest_only"
    manifest_only.mkdir()
    (manifest_only / "batch.json").write_text("{}")
    no_rows = tmp / "no_rows"
    no_rows.mkdir()
    (no_rows / "results.journal.jsonl").write_text("")  # a batch killed before any run ended
    damaged = tmp / "damaged"
    damaged.mkdir()
    (damaged / "results.parquet").write_text("not parquet")
    return {
        "missing": (tmp / "missing", "no such directory"),
        "file": (tmp / "file", "not a directory"),
        "empty": (empty, "neither a run directory"),
        "manifest_only": (manifest_only, "without a results table"),
        "no_rows": (no_rows, "has no rows"),
        "damaged": (damaged, "not a readable results table"),
    }


@pytest.mark.parametrize("what", ["missing", "file", "empty", "manifest_only", "no_rows",
                                  "damaged"])  # fmt: skip
def test_a_directory_that_is_neither_or_has_no_rows_is_one_error_line(tmp_path, capsys, what):
    path, message = _bad_dirs(tmp_path)[what]
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    assert main(["plot", str(path)]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert str(path) in lines[0] and message in lines[0], lines[0]
    assert "Traceback" not in err
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before
