"""testbed falsify: a search that breaks a spec, its counterexample, its baseline, its resume and
its bad input (issue 20).

Small and fast: the ideal unicycle (m = 3) for 8 s behind a rectangle leader, over a lossy,
late link and GNSS noise, budgets of 6; the figures each test checks come from the runs' own
summary.json files (what the runs recorded), not from the search's table.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from testbed.batch.runner import flatten
from testbed.cli import main

ROOT = Path(__file__).resolve().parents[1]
TESTBED = [sys.executable, "-m", "testbed"]
BASE_SEED = 1
SPACE = {
    "name": "uni_link",
    "space": {
        "environment.network.latency_ms": {"uniform": [0, 1500]},
        "environment.network.loss": {"uniform": [0.0, 0.6]},
        "seed": {"integer": [2, 50]},  # never the scenario's own seed (1)
    },
}
# uav1's steady RMS over this space is about 22 m with a prompt link and 37 m with a late one
# (a random search of 12 points): a bound of 28 m holds on part of the space only
BREAKABLE = "agents.uav1.rms_position_error_steady_m <= 28"
# ... and nowhere near 1000 m
HOLDS = "rms_position_error_steady_m <= 1000"
# what differs between two runs of the same scenario besides the figures
NOT_FIGURES = ("wall_time_s", "real_time_factor", "scenario")


@pytest.fixture()
def files(tmp_path: Path) -> tuple[Path, Path]:
    """The scenario (unicycle_m3 for 8 s with a link and GNSS noise) and the space file."""
    data = yaml.safe_load((ROOT / "scenarios" / "unicycle_m3.yaml").read_text())
    data.update(name="uni_link", seed=BASE_SEED, duration_s=8)
    data["metrics"] = {"convergence_threshold_m": 10, "steady_after_s": 4}
    data["environment"] = {"network": {"latency_ms": 20, "loss": 0.0, "burst": None},
                           "gps": {"position_sigma_m": 1.5}}  # fmt: skip
    scenario = tmp_path / "uni_link.yaml"
    scenario.write_text(yaml.safe_dump(data, sort_keys=False))
    space = tmp_path / "space.yaml"
    space.write_text(yaml.safe_dump(SPACE, sort_keys=False))
    return scenario, space


def _falsify(scenario: Path, space: Path, out: Path, spec: str, *extra: str,
             budget: int = 6) -> subprocess.CompletedProcess:  # fmt: skip
    args = [*TESTBED, "falsify", str(scenario), "--space", str(space), "--spec", spec,
            "--budget", str(budget), "--out", str(out), *extra]  # fmt: skip
    return subprocess.run(args, capture_output=True, text=True, timeout=600)


def _rows(out: Path) -> list[dict]:
    rows = pq.read_table(out / "results.parquet").to_pylist()
    return sorted(rows, key=lambda r: r["search.eval"])


def _summary(row: dict) -> dict:
    return json.loads((Path(row["run_dir"]) / "summary.json").read_text())


def _uav1_margin(summary: dict) -> float:
    """The margin of BREAKABLE, computed here: bound - value (m)."""
    (uav1,) = [a for a in summary["agents"] if a["id"] == "uav1"]
    return 28.0 - uav1["rms_position_error_steady_m"]


def test_a_breakable_spec_is_falsified_and_its_counterexample_reproduces_the_run(files, tmp_path):
    scenario, space = files
    out = tmp_path / "out"
    done = _falsify(scenario, space, out, BREAKABLE, "--workers", "2", "--sampler", "tpe")
    assert done.returncode == 1, done.stderr  # falsified: exit 1
    rows = _rows(out)
    assert [r["search.eval"] for r in rows] == list(range(6))
    # every row's margin is the spec's, from the run's own summary; violated is its sign
    for row in rows:
        margin = _uav1_margin(_summary(row))
        assert row["search.margin"] == margin
        assert row["search.violated"] == (margin < 0)
        assert row["search.sampler"] == "tpe"
    best = [min(r["search.margin"] for r in rows[: k + 1]) for k in range(len(rows))]
    assert [r["search.best_margin"] for r in rows] == best
    violated = [r for r in rows if r["search.violated"]]
    assert violated, "no evaluation broke the spec"
    worst = min(violated, key=lambda r: r["search.margin"])
    report = json.loads((out / "falsify.json").read_text())
    assert report["falsified"] is True
    assert report["first_violation"]["eval"] == violated[0]["search.eval"]
    assert report["best"]["run_id"] == worst["run_id"]
    assert f"falsified at evaluation {violated[0]['search.eval']} of 6" in done.stdout

    # the counterexample: a standalone scenario, its seed the point's (not the scenario's own)
    (path,) = report["counterexamples"]
    assert Path(path).parent == out / "counterexamples"
    case = yaml.safe_load(Path(path).read_text())
    assert case["name"] == Path(path).stem
    assert case["seed"] == worst["seed"] != BASE_SEED
    assert case["environment"]["network"]["latency_ms"] == (
        worst["swept.environment.network.latency_ms"])  # fmt: skip
    # testbed run FILE repeats the search's run bit for bit (every figure of the summary)
    again = tmp_path / "again"
    run = subprocess.run([*TESTBED, "run", path, "--out", str(again), "--no-rrd", "--quiet"],
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert run.returncode == 1, run.stderr  # it fails its spec, which it carries
    figures = flatten(json.loads((again / "summary.json").read_text()))
    recorded = flatten(_summary(worst))
    assert figures.keys() == recorded.keys()
    differ = [
        k
        for k in figures
        if k not in NOT_FIGURES
        and figures[k] != recorded[k]
        and not (figures[k] != figures[k] and recorded[k] != recorded[k])
    ]  # NaN == NaN
    assert differ == []
    assert figures["spec.0.passed"] is False and figures["spec.0.margin"] == worst["search.margin"]
    for key in recorded:  # ... and the table's row holds the same figures
        if key not in NOT_FIGURES and isinstance(recorded[key], float) and key in worst:
            assert worst[key] == recorded[key] or (math.isnan(worst[key])
                                                   and math.isnan(recorded[key]))  # fmt: skip


def test_a_spec_that_holds_everywhere_is_not_falsified_and_reports_its_smallest_margin(
    files, tmp_path
):
    scenario, space = files
    out = tmp_path / "out"
    done = _falsify(scenario, space, out, HOLDS, "--workers", "1", "--sampler", "random",
                    budget=5)  # fmt: skip
    assert done.returncode == 0, done.stderr
    rows = _rows(out)
    assert len(rows) == 5 and not any(r["search.violated"] for r in rows)
    # the smallest margin over every agent of every run, from the summaries
    margins = [min(1000.0 - a["rms_position_error_steady_m"] for a in _summary(r)["agents"])
               for r in rows]  # fmt: skip
    smallest = min(margins)
    at = margins.index(smallest)
    assert [r["search.margin"] for r in rows] == margins
    assert (f"not falsified within 5 evaluations; smallest margin {smallest:+.4g} at "
            f"evaluation {at}") in done.stdout  # fmt: skip
    report = json.loads((out / "falsify.json").read_text())
    assert report["falsified"] is False and report["counterexamples"] == []
    assert report["best"]["eval"] == at and report["best"]["margin"] == smallest
    assert not (out / "counterexamples").exists()
    # the same OUT with another spec, or another sampler, is refused before anything runs
    for extra in (["--sampler", "random"], ["--sampler", "tpe"]):
        spec = BREAKABLE if extra[1] == "random" else HOLDS
        again = _falsify(scenario, space, out, spec, "--workers", "1", *extra, budget=5)
        assert again.returncode == 2
        (line,) = again.stderr.strip().splitlines()
        assert line.startswith(f"error: --out {out} holds a different search")
        assert ("--spec" if spec == BREAKABLE else "--sampler") in line
    assert len(_rows(out)) == 5


# the search killed (SIGKILL) right after it asked its 4th point: three runs finished, the
# fourth asked (in search.jsonl) but never started
_KILL_AFTER_ASKS = """
import os, signal, sys
from testbed.batch import falsify
append = falsify.Ledger.append
def killing(self, record):
    append(self, record)
    if len(self.records) == 4:
        os.kill(os.getpid(), signal.SIGKILL)
falsify.Ledger.append = killing
from testbed.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_a_killed_search_resumes_without_repeating_finished_evaluations(files, tmp_path):
    scenario, space = files
    args = ["falsify", str(scenario), "--space", str(space), "--spec", BREAKABLE,
            "--budget", "6", "--workers", "1"]  # fmt: skip
    out = tmp_path / "out"
    killed = subprocess.run([sys.executable, "-c", _KILL_AFTER_ASKS, *args, "--out", str(out)],
                            capture_output=True, text=True, timeout=600)  # fmt: skip
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    finished = sorted((out / "runs").glob("*/summary.json"))
    assert len(finished) == 3
    stamps = {p: (p.stat().st_ino, p.stat().st_mtime_ns) for p in finished}

    resumed = subprocess.run([*TESTBED, *args, "--out", str(out)], capture_output=True,
                             text=True, timeout=600)  # fmt: skip
    assert resumed.returncode in (0, 1), resumed.stderr
    assert "3 evaluation(s) now, 3 from before" in resumed.stdout
    for p, stamp in stamps.items():  # the finished runs were not run again
        assert (p.stat().st_ino, p.stat().st_mtime_ns) == stamp
    rows = _rows(out)
    assert [r["search.eval"] for r in rows] == list(range(6))
    assert len({r["run_id"] for r in rows}) == 6

    # one worker: the resumed search asked what an uninterrupted one asks, in the same order
    whole = tmp_path / "whole"
    subprocess.run([*TESTBED, *args, "--out", str(whole)], capture_output=True, text=True,
                   timeout=600, check=False)  # fmt: skip
    asks = [[(r["eval"], r["run_id"], r["params"])
             for r in map(json.loads, (o / "search.jsonl").read_text().splitlines())]
            for o in (out, whole)]  # fmt: skip
    assert asks[0] == asks[1]
    assert [r["search.margin"] for r in _rows(whole)] == [r["search.margin"] for r in rows]


def _bad(tmp_path: Path, capsys, argv: list[str]) -> str:
    """Run ``testbed falsify`` in this process; it must exit 2 with one line and create no
    --out (so nothing ran)."""
    out = tmp_path / "never"
    code = main(["falsify", *argv, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("error: "), err
    assert not out.exists()
    return err[0]


@pytest.mark.parametrize(
    ("axis", "spec", "expect"),
    [
        ({"environment.network.loss": {"uniform": [0.0, 1.5]}}, None,
         "space.environment.network.loss: the high end 1.5 is not valid"),
        ({"environment.network.latency_ms": {"uniform": [-100, 500]}}, None,
         "space.environment.network.latency_ms: the low end -100.0 is not valid"),
        ({"faults.0.start_s": {"uniform": [1, 5]}}, None, "has no faults list to index"),
        ({"environment.network.latncy_ms": {"uniform": [0, 5]}}, None, "unknown field"),
        ({"environment.network.loss": {"normal": [0.1, 0.1]}}, None, "normal has none"),
        ({"seed": {"uniform": [1, 5]}}, None, "the run seed is an integer axis"),
        ({"environment.network.loss": {"uniform": [0.0, 0.5]}}, "rms_positon_error_m <= 3",
         "is not a summary field (did you mean rms_position_error_m?"),
        ({"environment.network.loss": {"uniform": [0.0, 0.5]}},
         "agents.uav9.rms_position_error_m < 3", "the scenario has no agent 'uav9'"),
    ],
)  # fmt: skip
def test_bad_axes_and_specs_exit_2_with_one_line_and_run_nothing(files, tmp_path, capsys, axis,
                                                                 spec, expect):  # fmt: skip
    scenario, space = files
    space.write_text(yaml.safe_dump({"space": axis}))
    line = _bad(tmp_path, capsys, [str(scenario), "--space", str(space), "--spec",
                                   spec or HOLDS, "--budget", "3"])  # fmt: skip
    assert expect in line


@pytest.mark.parametrize(
    ("flags", "expect"),
    [
        (["--budget", "0"], "error: --budget: must be 1..100000 evaluations, got 0"),
        (["--budget", "-4"], "error: --budget: must be 1..100000 evaluations, got -4"),
        (["--budget", "3", "--sampler", "annealing"], "error: --sampler: unknown sampler"),
        (["--budget", "3", "--workers", "0"], "error: --workers 0"),
    ],
)
def test_bad_options_exit_2_with_one_line_and_run_nothing(files, tmp_path, capsys, flags,
                                                          expect):  # fmt: skip
    scenario, space = files
    line = _bad(tmp_path, capsys, [str(scenario), "--space", str(space), "--spec", HOLDS, *flags])
    assert line.startswith(expect)


@pytest.mark.parametrize(
    ("text", "expect"),
    [
        ("space: {environment.network.loss: {uniform: [0, 0.5]}\n", "YAML syntax error"),
        ("grid: {environment.network.loss: [0, 0.5]}\n", "unknown field"),
        ("space: []\n", "space: expected a mapping of scenario paths"),
    ],
)
def test_a_space_file_that_does_not_parse_exits_2(files, tmp_path, capsys, text, expect):
    scenario, space = files
    space.write_text(text)
    line = _bad(tmp_path, capsys, [str(scenario), "--space", str(space), "--spec", HOLDS,
                                   "--budget", "3"])  # fmt: skip
    assert line.startswith(f"error: {space}") and expect in line


def test_the_axes_of_the_issue_are_checked_against_the_scenario(files, tmp_path):
    """Gusts, fault start times, initial positions, integer and choice axes: each end built."""
    from testbed.batch.space import check_space, load_space, point_spec, read_base

    scenario, _ = files
    data = yaml.safe_load(scenario.read_text())
    data["environment"]["wind"] = {"speed_mps": 2, "gusts": [{"start_s": 2, "duration_s": 2}]}
    data["faults"] = [{"kind": "leader_link_loss", "start_s": 2, "end_s": 6}]
    scenario.write_text(yaml.safe_dump(data, sort_keys=False))
    space = tmp_path / "axes.yaml"
    space.write_text(yaml.safe_dump({"space": {
        "environment.wind.speed_mps": {"uniform": [0, 10]},
        "environment.wind.from_deg": {"uniform": [0, 360]},
        "environment.wind.gusts.0.start_s": {"uniform": [0, 5]},
        "environment.wind.gusts.0.speed_mps": {"uniform": [0, 8]},
        "environment.wind.gusts.0.from_deg": {"uniform": [-180, 180]},
        "faults.0.start_s": {"uniform": [0, 5]},
        "agents.uav1.initial.position_m.0": {"uniform": [-420, -380]},
        "environment.network.duplicate_lag_ticks": {"integer": [1, 4]},
        "environment.network.leader_stale": {"choice": ["hold", "decay"]},
        "seed": {"integer": [0, 100]},
    }}))  # fmt: skip
    s = load_space(space)
    base = read_base(str(scenario), [])
    check_space(s, base, [])
    spec = point_spec(
        base,
        {
            "environment.wind.speed_mps": 3.5,
            "faults.0.start_s": 1.25,
            "agents.uav1.initial.position_m.0": -401.0,
            "seed": 7,
        },
        [],
        0,
    )
    assert spec.seed == 7 and "faults.0.start_s=1.25" in spec.overrides
    from testbed.build import load_and_build

    built = load_and_build(spec.scenario, list(spec.overrides), spec.seed)
    assert built.scenario.faults[0].start_s == 1.25
    assert built.scenario.agents[0].initial.position_m[0] == -401.0
    # a fault start past its end is refused at the axis's high end
    space.write_text(yaml.safe_dump({"space": {"faults.0.start_s": {"uniform": [0, 7]}}}))
    from testbed.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"space.faults.0.start_s: the high end 7.0 is not"):
        check_space(load_space(space), base, [])


def test_the_shipped_space_file_builds_on_the_paper_scenario():
    from testbed.batch.space import check_space, load_space, read_base
    from testbed.scenario import shipped_scenarios

    path = shipped_scenarios() / "spaces" / "paper_link_wind.yaml"
    s = load_space(path)
    assert s.paths == ("environment.network.latency_ms", "environment.network.loss",
                       "environment.network.burst", "environment.wind.speed_mps",
                       "environment.wind.from_deg")  # fmt: skip
    by = {a.path: a.args for a in s.axes}
    assert by["environment.network.latency_ms"] == (0.0, 3000.0)  # 0-3 s
    assert by["environment.network.loss"] == (0.0, 0.9)
    assert by["environment.wind.speed_mps"] == (0.0, 10.0)
    assert by["environment.wind.from_deg"] == (0.0, 360.0)
    check_space(s, read_base("paper_2019_rectangle", []), [])


def test_the_stream_asks_a_point_only_when_a_worker_is_free():
    """Parallel asks: at most `workers` points out at once, each result told (on_done) before
    the freed worker's next point is asked, every job reported once (a raising one as an
    error)."""
    from testbed.batch.executors import LocalExecutor
    from testbed.batch.stream import stream

    values = [4.0, 9.0, -1.0, 16.0, 25.0, 36.0]
    asked: list[float] = []
    told: list[tuple[float, float | None, str | None]] = []

    def next_job() -> float | None:
        assert len(asked) - len(told) < 2  # a worker is free
        if len(asked) == len(values):
            return None
        asked.append(values[len(asked)])
        return asked[-1]

    stream(LocalExecutor(2), math.sqrt, next_job, lambda j, r, e: told.append((j, r, e)))
    assert sorted(j for j, _, _ in told) == sorted(values)
    for job, result, error in told:
        if job < 0:
            assert result is None and error.startswith("ValueError: math domain error")
        else:
            assert result == math.sqrt(job) and error is None
