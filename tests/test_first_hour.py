"""A new user's first hour: which file a shipped name is, every problem of a file, sweeps and
``testbed list``, one Proposition 1 warning per scenario and how to silence it, the steady window,
and progress lines when stderr is a log.

Everything goes through :func:`testbed.cli.main` in-process on the unicycle plant (a few seconds
in all); stderr under pytest's capture is not a terminal, as in CI or under nohup.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from testbed import runner
from testbed.build import load_and_build
from testbed.cli import MAX_ERRORS, main
from testbed.data_files import checkout_root, installed_folder
from testbed.metrics import STEADY_MIN_SAMPLES, agent_metrics, steady_window
from testbed.scenario import Scenario, load_scenario, shipped_names, shipped_scenarios

# The folder a shipped name resolves in from here (the checkout's scenarios/ when pytest runs in
# the clone, even after a non-editable ``pip install``, as in CI), not site-packages' copy.
SHIPPED = shipped_scenarios()
M2 = SHIPPED / "unicycle_m2.yaml"
M3 = SHIPPED / "unicycle_m3.yaml"
SWEEPS = SHIPPED / "sweeps"


def cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """``testbed ARGS`` in-process: (exit code, stdout, stderr)."""
    capsys.readouterr()
    try:
        code = main(list(args))
    except SystemExit as exc:  # argparse
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def lines(text: str, prefix: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith(prefix)]


# -- which file a shipped name is --------------------------------------------------------------


@pytest.fixture
def checkout(tmp_path: Path) -> Path:
    """A clone of the project being edited: its unicycle_m3 runs 20 s instead of 600 s."""
    root = tmp_path / "clone"
    (root / "scenarios").mkdir(parents=True)
    (root / "pyproject.toml").write_text('[project]\nname = "formation-testbed"\n')
    text = M3.read_text().replace("duration_s: 600", "duration_s: 20")
    assert text != M3.read_text()
    (root / "scenarios" / "unicycle_m3.yaml").write_text(text)
    (root / "docs").mkdir()
    return root


def test_a_name_resolves_to_the_working_trees_copy(checkout, monkeypatch, capsys):
    monkeypatch.chdir(checkout / "docs")  # anywhere inside the clone
    assert checkout_root() == checkout.resolve()
    code, out, _ = cli(capsys, "validate", "unicycle_m3")
    assert code == 0
    assert out.startswith(f"ok: {checkout.resolve() / 'scenarios' / 'unicycle_m3.yaml'}: ")
    assert out.rstrip().endswith(", 20 s")


def test_outside_a_checkout_a_name_is_the_installed_copy(tmp_path, monkeypatch, capsys):
    other = tmp_path / "other_project"  # a scenarios/ folder, but not this project's checkout
    (other / "scenarios").mkdir(parents=True)
    (other / "pyproject.toml").write_text('[project]\nname = "something-else"\n')
    (other / "scenarios" / "unicycle_m3.yaml").write_text("name: unicycle_m3\n")
    monkeypatch.chdir(other)
    assert checkout_root() is None
    code, out, _ = cli(capsys, "validate", "unicycle_m3")
    assert code == 0
    assert out.startswith(f"ok: {installed_folder('scenarios') / 'unicycle_m3.yaml'}: ")


def test_run_says_which_file_a_name_is(checkout, monkeypatch, capsys):
    monkeypatch.chdir(checkout)
    code, _, err = cli(capsys, "run", "unicycle_m3", "--duration", "2", "--no-rrd", "--out",
                       str(checkout / "run"))  # fmt: skip
    assert code == 0, err
    source = checkout.resolve() / "scenarios" / "unicycle_m3.yaml"
    assert f"scenario: unicycle_m3 is {source} (working tree)" in err.splitlines()


def test_a_set_mistake_is_blamed_on_the_set_not_a_line_of_the_file(capsys):
    code, _, err = cli(capsys, "validate", str(M2), "--set", "formation.gamma=-1")
    assert code == 2
    [line] = lines(err, "error: ")
    assert line.startswith(f"error: {M2}: formation.gamma: "), line  # no :LINE of the file
    assert line.endswith("(from --set formation.gamma=-1)")


def test_a_set_by_agent_id_is_blamed_too(capsys):
    code, _, err = cli(capsys, "validate", str(M2), "--set", "agents.uav2.alpha=-3")
    assert code == 2
    [line] = lines(err, "error: ")
    assert line.startswith(f"error: {M2}: agents[1].alpha"), line
    assert "(from --set agents.uav2.alpha=-3)" in line


def test_an_unknown_name_lists_the_shipped_names(capsys):
    code, _, err = cli(capsys, "validate", "unicycle_m5")
    assert code == 2
    [line] = lines(err, "error: ")
    assert line.startswith("error: unicycle_m5: ")
    assert "not found" not in line
    for name in shipped_names():
        assert name in line


# -- every problem of a file -------------------------------------------------------------------


def _broken(tmp_path: Path, extra: int) -> Path:
    data = yaml.safe_load(M2.read_text())
    data["seed"] = "one"
    data["formation"]["gamma"] = -1
    data["agents"][0]["alpha"] = "x"
    for k in range(extra):
        data[f"unknown_{k:02d}"] = k
    path = tmp_path / "broken.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_validate_prints_every_problem(tmp_path, capsys):
    path = _broken(tmp_path, 0)
    code, out, err = cli(capsys, "validate", str(path))
    assert code == 2 and "ok:" not in out
    errors = lines(err, "error: ")
    assert len(errors) == 3, err
    assert all(e.startswith(f"error: {path}:") for e in errors)
    fields = " ".join(errors)
    for field in ("seed", "formation.gamma", "agents[0].alpha"):
        assert f": {field}: " in fields


def test_validate_bounds_the_problems_it_prints(tmp_path, capsys):
    path = _broken(tmp_path, 25)
    code, _, err = cli(capsys, "validate", str(path))
    assert code == 2
    errors = lines(err, "error: ")
    assert len(errors) == MAX_ERRORS + 1, err
    assert errors[-1] == f"error: {path}: and {3 + 25 - MAX_ERRORS} more problems"


def test_run_keeps_one_error_line_and_counts_the_rest(tmp_path, capsys):
    path = _broken(tmp_path, 0)
    code, _, err = cli(capsys, "run", str(path), "--out", str(tmp_path / "run"))
    assert code == 2
    [line] = lines(err, "error: ")
    assert line.endswith("(and 2 more problems: testbed validate lists them)")
    assert not (tmp_path / "run").exists()


# -- sweeps and testbed list -------------------------------------------------------------------


def test_validate_checks_a_sweep_file(capsys):
    path = SWEEPS / "latency_loss.yaml"
    code, out, err = cli(capsys, "validate", str(path), "wind_turbulence")
    assert code == 0, err
    assert out.startswith(f"ok: {path}: sweep 'latency_loss', 15 points")
    assert f"ok: {SWEEPS / 'wind_turbulence.yaml'}: sweep 'wind_turbulence', 12 points" in out


def test_validate_reports_a_bad_sweep_as_a_sweep(tmp_path, capsys):
    path = tmp_path / "typo.yaml"
    path.write_text("name: typo\ngrids:\n  formation.gamma: [1, 2]\n")
    code, _, err = cli(capsys, "validate", str(path))
    assert code == 2
    [line] = lines(err, "error: ")
    assert re.match(rf"error: {re.escape(str(path))}:\d+: grids: unknown field \(expected one of "
                    r"name, description, seeds, grid, zip, random\)", line), line  # fmt: skip


def test_validate_with_a_sweep_checks_every_run(capsys):
    code, out, err = cli(capsys, "validate", "unicycle_m3", str(M2), "--sweep", "latency_loss")
    assert code == 2
    [ok] = lines(out, "ok: ")
    assert ok.startswith(f"ok: {M3}: ") and ok.endswith(", sweep 'latency_loss': 15 runs")
    [line] = lines(err, "error: ")  # m = 2 has no network model to sweep
    assert line.startswith(f"error: {SWEEPS / 'latency_loss.yaml'}:")
    assert "grid.environment.network.latency_ms" in line and str(M2) in line


def test_list_shows_scenarios_sweeps_and_aircraft(capsys):
    code, out, _ = cli(capsys, "list")
    assert code == 0
    rows = {line.split()[0]: line for line in out.splitlines() if line.startswith("  ")}
    for path in sorted(SHIPPED.glob("*.yaml")):
        description = yaml.safe_load(path.read_text())["description"]
        assert description in rows[path.stem]
    for path in sorted(SWEEPS.glob("*.yaml")):
        assert yaml.safe_load(path.read_text())["description"] in rows[path.stem]
    assert "Gryte et al. 2018" in rows["skywalker_x8_gryte2018"]
    assert "Loew-Hansen et al. 2025" in rows["skywalker_x8"]


# -- Proposition 1: one line per scenario, and silenced by name --------------------------------


def test_proposition1_is_one_line_naming_every_agent(capsys):
    code, _, err = cli(capsys, "validate", str(M2))
    assert code == 0
    [line] = lines(err, "warning: ")
    assert line.startswith(f"warning: {M2}: Proposition 1 does not guarantee (A1) for uav1, "
                           "uav2, uav3, uav4, uav5: ")  # fmt: skip
    assert "(sufficient, not necessary; warnings: {ignore: [proposition1]} silences this)" in line


def test_the_scenario_can_silence_proposition1(tmp_path, capsys):
    path = tmp_path / "quiet.yaml"
    path.write_text(M3.read_text() + "warnings: {ignore: [proposition1]}\n")
    code, out, err = cli(capsys, "validate", str(path))
    assert code == 0 and out.startswith("ok: ")
    assert lines(err, "warning: ") == []
    code, _, err = cli(capsys, "run", str(path), "--duration", "70", "--no-rrd", "--quiet",
                       "--out", str(tmp_path / "run"))  # fmt: skip
    assert code == 0 and lines(err, "warning: ") == []
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["warnings"] == []
    written = yaml.safe_load((tmp_path / "run" / "scenario.yaml").read_text())
    assert written["warnings"] == {"ignore": ["proposition1"]}  # the run can be repeated as is


def test_an_unknown_warning_id_is_bad_input(capsys):
    code, _, err = cli(capsys, "validate", str(M3), "--set", "warnings.ignore=[prop1]")
    assert code == 2
    [line] = lines(err, "error: ")
    assert "warnings.ignore[0]" in line and "'proposition1'" in line


def test_without_ignores_the_dump_is_unchanged():
    """Run ids (a hash of the dump) and scenario.yaml of scenarios without the section stay."""
    scenario = load_scenario(M3)
    assert "warnings" not in scenario.model_dump()
    assert '"warnings"' not in scenario.model_dump_json()
    assert Scenario.model_validate(scenario.model_dump()) == scenario


# -- the steady window ---------------------------------------------------------------------------


def test_a_steady_window_of_one_sample_is_null():
    t = np.arange(0.0, 60.05, 0.1)
    err = np.linspace(30.0, 1.0, len(t))
    s = np.full(len(t), 18.0)
    row = agent_metrics(t, err, s, -np.inf, np.inf, 10.0, 60.0)
    assert row["rms_position_error_steady_m"] is None
    _, problem = steady_window(t, 60.0)
    assert problem is not None and "leaves 1 sample over 0 s" in problem
    enough = agent_metrics(t, err, s, -np.inf, np.inf, 10.0, 60.0 - STEADY_MIN_SAMPLES * 0.1)
    assert enough["rms_position_error_steady_m"] is not None
    assert steady_window(t, 59.0)[1] is None  # 11 samples over 1 s


def test_a_short_steady_window_is_null_with_a_warning(tmp_path, capsys):
    out = tmp_path / "run"
    code, _, err = cli(capsys, "run", str(M3), "--duration", "60", "--no-rrd", "--out",
                       str(out))  # fmt: skip
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [a["rms_position_error_steady_m"] for a in summary["agents"]] == [None, None]
    [steady] = [w for w in summary["warnings"] if w.startswith("metrics.steady_after_s")]
    assert "rms_position_error_steady_m is null" in steady
    assert f"warning: {M3}: {steady}" in err.splitlines()


def test_a_long_enough_steady_window_has_no_warning(tmp_path, capsys):
    out = tmp_path / "run"
    code, _, err = cli(capsys, "run", str(M3), "--duration", "61", "--no-rrd", "--quiet",
                       "--out", str(out))  # fmt: skip
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert all(a["rms_position_error_steady_m"] is not None for a in summary["agents"])
    assert not [w for w in summary["warnings"] if "steady" in w]


# -- progress when stderr is a log ---------------------------------------------------------------


def test_progress_lines_when_stderr_is_not_a_terminal(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(runner._ProgressLines, "interval_s", 0.0)
    code, _, err = cli(capsys, "run", str(M3), "--duration", "5", "--no-rrd", "--out",
                       str(tmp_path / "run"))  # fmt: skip
    assert code == 0
    progress = [line for line in err.splitlines() if line.startswith("unicycle_m3: ")]
    assert progress, err
    pattern = r"unicycle_m3: \d+/5 sim s, \d+x real time, \d+ s elapsed"
    assert all(re.fullmatch(pattern, line) for line in progress), progress
    assert "\r" not in err  # no terminal bar in a log


def test_no_progress_lines_when_quiet(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(runner._ProgressLines, "interval_s", 0.0)
    code, _, err = cli(capsys, "run", str(M3), "--duration", "5", "--no-rrd", "--quiet",
                       "--out", str(tmp_path / "run"))  # fmt: skip
    assert code == 0
    assert not [line for line in err.splitlines() if line.startswith("unicycle_m3: ")]


def test_the_warnings_of_a_build_are_ids_the_schema_knows():
    built = load_and_build(str(M2), ["warnings.ignore=[proposition1, no_leader_gain]"])
    assert built.warnings == []
    assert not all(c.guaranteed for c in built.a1_checks)  # the check still ran
