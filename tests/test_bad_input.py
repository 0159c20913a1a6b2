"""Bad input never crashes: exit code 2 and one line ``error: FILE[:LINE]: FIELD: MESSAGE``.

Every file in ``tests/bad_inputs`` is a small broken scenario. Its first line is

    # expect: FIELD_SUBSTRING | MESSAGE_SUBSTRING

(case-insensitive; an empty FIELD_SUBSTRING means the error names no field, e.g. a YAML syntax
error). A second line ``# xfail: REASON`` marks a known package bug: the test is expected to fail
(strictly) until the bug is fixed.

Each bad file, the mandated ``--set`` cases, a missing file, ``run`` on a bad file and the shipped
scenarios go through a real ``python -m testbed`` process (about 1 s each, mostly imports); the
other CLI cases call :func:`testbed.cli.main` in-process to keep this file near a minute.
"""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from testbed.cli import main
from testbed.scenario import shipped_scenarios

BAD_INPUTS = Path(__file__).parent / "bad_inputs"
BAD_FILES = sorted(BAD_INPUTS.glob("*.yaml"))
SHIPPED = sorted(shipped_scenarios().glob("*.yaml"))
TIMEOUT_S = 60


@dataclass(frozen=True)
class Expect:
    field: str
    message: str
    xfail: str | None


def read_expect(path: Path) -> Expect:
    lines = path.read_bytes().decode("utf-8", errors="replace").splitlines()
    match = re.fullmatch(r"# expect:(.*)\|(.*)", lines[0])
    assert match, f"{path.name}: first line must be '# expect: FIELD | MESSAGE'"
    xfail = None
    if len(lines) > 1 and lines[1].startswith("# xfail:"):
        xfail = lines[1].removeprefix("# xfail:").strip()
    return Expect(match.group(1).strip(), match.group(2).strip(), xfail)


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "testbed", *args],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        cwd=cwd,
        check=False,
    )


def in_process(capsys: pytest.CaptureFixture[str], *args: str) -> subprocess.CompletedProcess[str]:
    """``testbed ARGS`` through :func:`testbed.cli.main` (fast; exceptions propagate)."""
    capsys.readouterr()
    try:
        code = main(list(args))
    except SystemExit as exc:  # argparse
        code = exc.code
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(["testbed", *args], code, out, err)


def the_error_line(proc: subprocess.CompletedProcess[str]) -> str:
    """Check the bad-input contract on a finished process and return its one error line."""
    output = proc.stdout + proc.stderr
    assert "Traceback" not in output, output
    assert proc.returncode == 2, output
    lines = proc.stderr.splitlines()
    errors = [line for line in lines if line.startswith("error: ")]
    assert len(errors) == 1, proc.stderr
    # Besides the error only warnings may appear: a multi-line message breaks the contract.
    others = [
        line for line in lines if not line.startswith(("error: ", "warning: ")) and line.strip()
    ]
    assert not others, proc.stderr
    return errors[0]


def split_error(line: str, source: str) -> tuple[int | None, str]:
    """``error: SOURCE[:LINE]: REST`` -> (LINE, REST)."""
    prefix = f"error: {source}"
    assert line.startswith(prefix), f"error line does not start with {prefix!r}: {line!r}"
    match = re.match(r"(?::(\d+))?: (.*)", line[len(prefix) :])
    assert match, f"no ': ' after the source in {line!r}"
    return (int(match.group(1)) if match.group(1) else None), match.group(2)


def _param(path: Path):
    expect = read_expect(path)
    marks = [pytest.mark.xfail(strict=True, reason=expect.xfail)] if expect.xfail else []
    return pytest.param(path, expect, id=path.stem, marks=marks)


def test_there_are_enough_bad_inputs():
    assert len(BAD_FILES) >= 30


@pytest.mark.parametrize(("path", "expect"), [_param(p) for p in BAD_FILES])
def test_validate_rejects_bad_input(path: Path, expect: Expect):
    proc = run_cli("validate", str(path))
    line = the_error_line(proc)
    assert path.name in line
    lineno, rest = split_error(line, str(path))
    if lineno is not None:
        n_lines = len(path.read_bytes().splitlines())
        assert 1 <= lineno <= n_lines + 1, line
    if expect.field:
        field, sep, message = rest.partition(": ")
        assert sep, f"no 'FIELD: MESSAGE' in {line!r}"
        assert expect.field.lower() in field.lower(), f"field {field!r} in {line!r}"
    else:
        message = rest
    assert expect.message.lower() in message.lower(), f"message {message!r} in {line!r}"
    assert "ok:" not in proc.stdout


def test_run_rejects_bad_input_and_writes_nothing(tmp_path: Path):
    path = BAD_INPUTS / "negative_duration.yaml"
    out = tmp_path / "runs" / "bad"
    proc = run_cli("run", str(path), "--out", str(out), "--quiet", cwd=tmp_path)
    line = the_error_line(proc)
    _, rest = split_error(line, str(path))
    assert rest.startswith("duration_s: ")
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # no runs/, no hidden temporary directory


def test_run_rejects_graph_error_and_writes_nothing(tmp_path: Path, capsys):
    path = BAD_INPUTS / "disconnected_graph.yaml"
    out = tmp_path / "bad"
    proc = in_process(capsys, "run", str(path), "--out", str(out))
    line = the_error_line(proc)
    assert "formation.edges" in line
    assert list(tmp_path.iterdir()) == []


def test_validate_several_files_reports_each(capsys):
    good = SHIPPED[0]
    bad = BAD_INPUTS / "self_loop.yaml"
    proc = in_process(capsys, "validate", str(good), str(bad))
    line = the_error_line(proc)
    assert str(bad) in line
    assert f"ok: {good}" in proc.stdout


# --set -----------------------------------------------------------------------------------------

M2 = shipped_scenarios() / "unicycle_m2.yaml"


@pytest.mark.parametrize(
    ("override", "named"),
    [
        ("agents.nosuch.alpha=1", "agents.nosuch"),
        ("duration_s", "duration_s"),
        ("formation.gamma=-1", "formation.gamma"),
    ],
)
def test_set_errors(override: str, named: str):
    proc = run_cli("validate", str(M2), "--set", override)
    line = the_error_line(proc)
    assert line.startswith(("error: --set: ", f"error: {M2}")), line
    assert named in line


@pytest.mark.parametrize(
    ("override", "named"),
    [
        ("=1", "--set"),
        ("formation..gamma=1", "--set"),
        ("name.first=1", "name.first"),
        ("agents.7.alpha=1", "agents.7"),
        ("agents.uav1.initial.position_m.9=1", "agents.uav1.initial.position_m.9"),
        ("formation.gamma=true", "formation.gamma"),
        ("formation.colour=red", "formation.colour"),
        ("agents.uav2.alpha=[1, 2, 3]", "agents[1].alpha"),
        ("dimension=3", "agents[0].offset_m"),
    ],
)
def test_more_set_errors(override: str, named: str, capsys):
    proc = in_process(capsys, "validate", str(M2), "--set", override)
    line = the_error_line(proc)
    assert line.startswith(("error: --set: ", f"error: {M2}")), line
    assert named in line


def test_set_error_on_run_writes_nothing(tmp_path: Path, capsys):
    out = tmp_path / "run"
    proc = in_process(capsys, "run", str(M2), "--set", "duration_s", "--out", str(out), "--quiet")
    line = the_error_line(proc)
    assert line.startswith("error: --set: duration_s: ")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["--seed", "-1"], "seed"),
        (["--duration", "0"], "duration_s"),
        (["--duration", "nan"], "duration_s"),
        (["--duration", "0.05"], "duration_s"),
    ],
)
def test_run_option_errors(args: list[str], named: str, tmp_path: Path, capsys):
    proc = in_process(capsys, "run", str(M2), *args, "--out", str(tmp_path / "run"), "--quiet")
    line = the_error_line(proc)
    assert f": {named}: " in line
    assert list(tmp_path.iterdir()) == []


def test_set_value_not_yaml_is_one_line(capsys):
    """PyYAML's error text spans several lines; the message must not."""
    proc = in_process(capsys, "validate", str(M2), "--set", "duration_s=[1")
    line = the_error_line(proc)
    assert line.startswith("error: --set: duration_s: ")
    assert "not valid YAML" in line


# Files and arguments ---------------------------------------------------------------------------


def test_missing_file(tmp_path: Path):
    missing = tmp_path / "no_such_scenario.yaml"
    proc = run_cli("validate", str(missing))
    line = the_error_line(proc)
    assert line.startswith(f"error: {missing}: ")
    assert "not found" in line


def test_missing_file_on_run(tmp_path: Path, capsys):
    missing = tmp_path / "no_such_scenario.yaml"
    proc = in_process(capsys, "run", str(missing), "--out", str(tmp_path / "run"))
    line = the_error_line(proc)
    assert line.startswith(f"error: {missing}: ")
    assert list(tmp_path.iterdir()) == []


def test_unknown_shipped_name(capsys):
    proc = in_process(capsys, "validate", "no_such_shipped_scenario")
    line = the_error_line(proc)
    assert "no_such_shipped_scenario" in line


def test_directory_instead_of_file(tmp_path: Path, capsys):
    proc = in_process(capsys, "validate", str(tmp_path))
    line = the_error_line(proc)
    assert line.startswith(f"error: {tmp_path}: ")


@pytest.mark.parametrize(
    "args",
    [
        ["run", "--seed", "seven"],
        ["run", "--duration", "long"],
        ["run", "--nosuch"],
        ["validate"],
        ["frobnicate"],
        [],
    ],
    ids=["seed-not-int", "duration-not-float", "unknown-option", "no-file", "command", "none"],
)
def test_argument_errors(args: list[str], capsys):
    proc = in_process(capsys, *args)
    assert proc.returncode == 2, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1, proc.stderr
    assert proc.stderr.splitlines()[-1] == errors[0]  # after argparse's (wrapped) usage text


# Valid input -----------------------------------------------------------------------------------


def test_shipped_scenarios_validate():
    proc = run_cli("validate", *map(str, SHIPPED))
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    assert proc.stdout.splitlines() == [
        line for line in proc.stdout.splitlines() if line.startswith("ok: ")
    ]
    for path in SHIPPED:
        assert f"ok: {path}: '{path.stem}'" in proc.stdout
    assert all(line.startswith("warning: ") for line in proc.stderr.splitlines()), proc.stderr


def test_shipped_scenario_by_name(capsys):
    proc = in_process(capsys, "validate", "unicycle_m3")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("ok: ")


MERGE_KEYS = """\
name: merge_keys
duration_s: 2
plant: unicycle
dimension: 2
rates_hz: {physics: 100, control: 10}
leader:
  path: {type: circle, radius_m: 300, speed_mps: 15}
agents:
  - id: uav1
    offset_m: [0, 20]
    alpha: 20
    initial: &start {position_m: [-30, -330], speed_mps: 14, heading_deg: 10}
  - id: uav2
    offset_m: [-20, 40]
    initial: {<<: *start, position_m: [-80, -360]}
formation:
  edges: [[uav1, uav2]]
"""


def test_anchors_and_aliases_are_accepted(tmp_path: Path, capsys):
    path = tmp_path / "aliases.yaml"
    path.write_text(MERGE_KEYS.replace("{<<: *start, position_m: [-80, -360]}", "*start"))
    proc = in_process(capsys, "validate", str(path))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("ok: ")


def test_yaml_merge_keys_are_accepted(tmp_path: Path, capsys):
    """``<<: *anchor`` merge keys are YAML (yaml.safe_load reads them); explicit keys override."""
    path = tmp_path / "merge_keys.yaml"
    path.write_text(MERGE_KEYS)
    proc = in_process(capsys, "validate", str(path))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("ok: ")


def test_yaml_merge_keys_still_catch_duplicates(tmp_path: Path, capsys):
    path = tmp_path / "merge_dup.yaml"
    text = MERGE_KEYS.replace(
        "position_m: [-80, -360]}", "position_m: [-80, -360], speed_mps: 1, speed_mps: 2}"
    )
    path.write_text(text)
    line = the_error_line(in_process(capsys, "validate", str(path)))
    assert "duplicate key 'speed_mps'" in line
