"""Input the testbed cannot handle in bounded time or memory is refused up front, in one
``error:`` line with exit code 2 (docs/scenarios.md, "Limits"; the values in testbed/limits.py).

Each test tests a bound without reaching the resource it protects: files are sized (sparse or
padded) rather than filled, an alias bomb is refused before it expands, limits are lowered by
monkeypatching where reaching the real one would cost memory. Long-running commands that a
limit must stop before they start (a suite run, a benchmark) are replaced by a stub that fails
the test when called.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from testbed import limits
from testbed.cli import main
from testbed.errors import show
from testbed.limits import MAX_MAVLINK_AGENTS, MAX_SCENARIO_BYTES, YamlLimitError, check_yaml_tree
from testbed.scenario import load_scenario, shipped_scenarios

M2 = shipped_scenarios() / "unicycle_m2.yaml"
TIMEOUT_S = 30


def error_line(code: int, err: str) -> str:
    """The one ``error:`` line of a refused command (exit 2, no traceback, nothing else)."""
    assert code == 2, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith("error: ")]
    assert len(errors) == 1 and all(line.startswith(("error: ", "warning: ")) for line in lines), (
        err
    )
    return errors[0]


def cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """``testbed ARGS`` in this process: (exit code, stdout, stderr)."""
    capsys.readouterr()
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def refused(capsys: pytest.CaptureFixture[str], *args: str) -> str:
    """The one error line of ``testbed ARGS`` run in this process, which must be refused."""
    code, _, err = cli(capsys, *args)
    return error_line(code, err)


def cli_process(*args: str) -> tuple[int, str, str]:
    """``testbed ARGS`` in a child process, which must finish within TIMEOUT_S (a command that
    would block or run for minutes fails the test instead of hanging it)."""
    proc = subprocess.run([sys.executable, "-m", "testbed", *args], capture_output=True,
                          text=True, timeout=TIMEOUT_S, check=False)  # fmt: skip
    return proc.returncode, proc.stdout, proc.stderr


def scenario_data(n: int = 3, network: bool = False) -> dict:
    """A valid unicycle scenario with ``n`` agents on a path graph (3-D with a network)."""
    m = 3 if network else 2
    agents = []
    for k in range(n):
        pos = [-10.0 * k, -330.0] + ([-100.0] if network else [])
        agents.append({"id": f"a{k}", "offset_m": [-10.0 * k, 0.0] + [0.0] * (m - 2),
                       "initial": {"position_m": pos, "speed_mps": 14}})  # fmt: skip
    data = {
        "name": f"limits_{n}",
        "duration_s": 2,
        "plant": "unicycle",
        "dimension": m,
        "rates_hz": {"physics": 100, "control": 10},
        "leader": {"path": {"type": "circle", "radius_m": 300, "speed_mps": 15}},
        "agents": agents,
        "formation": {"edges": [[f"a{k}", f"a{k + 1}"] for k in range(n - 1)]},
        "warnings": {"ignore": ["proposition1", "no_leader_gain"]},
    }
    if network:
        data["leader"]["path"]["altitude_m"] = 100
        data["environment"] = {"network": {"latency_ms": 20}}
    return data


def write(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data, default_flow_style=None, sort_keys=False))
    return path


# -- files ---------------------------------------------------------------------------------------


def test_dev_zero_is_refused_without_reading(capsys):
    """Was a MemoryError traceback: the whole endless file was read."""
    line = refused(capsys, "validate", "/dev/zero")
    assert line == "error: /dev/zero: not a regular file (a character device)"


def test_a_fifo_is_refused_without_blocking(tmp_path):
    """Was a hang: reading a FIFO waits for a writer."""
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    code, _, err = cli_process("validate", str(fifo))
    assert error_line(code, err) == f"error: {fifo}: not a regular file (a FIFO (named pipe))"


def _padded(path: Path, size: int) -> Path:
    """The shipped planar scenario padded with a trailing comment to exactly ``size`` bytes."""
    text = M2.read_bytes() + b"\n#"
    path.write_bytes(text + b"x" * (size - len(text)))
    assert path.stat().st_size == size
    return path


def test_a_scenario_of_1_mib_validates_and_one_byte_more_is_refused(tmp_path, capsys):
    """A 100 MB scenario was parsed twice (352 s); now the size is checked before reading."""
    at = _padded(tmp_path / "at.yaml", MAX_SCENARIO_BYTES)
    code, out, err = cli(capsys, "validate", str(at))
    assert code == 0 and out.startswith("ok: "), err
    over = _padded(tmp_path / "over.yaml", MAX_SCENARIO_BYTES + 1)
    line = refused(capsys, "validate", str(over))
    assert line.startswith(f"error: {over}: is ") and "more than the 1 MiB allowed" in line


def test_a_100000_agent_scenario_is_refused_fast(tmp_path):
    """Did not validate in 400 s. Written out it is far beyond the file size limit; written with
    aliases it is beyond the node limit; either is refused within seconds."""
    agent = "- {id: a%d, offset_m: [0, 0], initial: {position_m: [0, -330], speed_mps: 14}}\n"
    head = M2.read_text().split("agents:")[0]
    plain = tmp_path / "plain.yaml"
    with plain.open("w") as f:
        f.write(head + "agents:\n")
        for k in range(100_000):
            f.write(agent % k)
    aliased = tmp_path / "aliased.yaml"
    first = "- &a {id: a0, offset_m: [0, 0], initial: {position_m: [0, -330], speed_mps: 14}}\n"
    aliased.write_text(head + "agents:\n" + first + "- *a\n" * 99_999)
    t0 = time.perf_counter()
    code, _, err = cli_process("validate", str(plain), str(aliased))
    assert time.perf_counter() - t0 < 20
    lines = err.splitlines()
    assert code == 2 and len(lines) == 2 and "Traceback" not in err, err
    assert lines[0].startswith(f"error: {plain}: is ") and "more than the 1 MiB" in lines[0]
    assert lines[1].startswith(f"error: {aliased}:") and "agents" in lines[1]
    assert "expands to more than" in lines[1]


# -- YAML ----------------------------------------------------------------------------------------


def _bomb(levels: int) -> str:
    """Nested aliases: 9 ** levels leaves in a few hundred bytes."""
    parts = ["&a0 [x, x, x, x, x, x, x, x, x]"]
    parts += [f"&a{k} [" + ", ".join([f"*a{k - 1}"] * 9) + "]" for k in range(1, levels + 1)]
    return "[" + ", ".join(parts) + "]"


def test_an_alias_bomb_in_a_set_value_is_refused(capsys):
    """The bomb of the corpus case yaml_alias_bomb_in_number, through --set."""
    line = refused(capsys, "validate", str(M2), "--set", f"duration_s={_bomb(8)}")
    assert line.startswith("error: --set: duration_s: value refused: YAML expands to more than")


def test_the_expanded_size_counts_each_alias_use_and_the_bound_is_exact():
    node = yaml.compose("a: &x [1, 2]\nb: *x\nc: *x\n")
    # root, 3 keys, and 3 uses of a 3-node sequence
    assert check_yaml_tree(node) == 1 + 3 + 3 * 3
    assert check_yaml_tree(node, max_nodes=13) == 13
    with pytest.raises(YamlLimitError, match="more than 12 nodes") as err:
        check_yaml_tree(node, max_nodes=12)
    # met at the last use of the alias, reported where its anchor is defined
    assert err.value.line == 1 and err.value.loc == ("a",)


def test_a_recursive_alias_and_deep_nesting_are_refused():
    with pytest.raises(YamlLimitError, match="recursive") as err:
        check_yaml_tree(yaml.compose("a: [1, &x [2, *x]]"))
    assert err.value.loc == ("a", 1, 1)
    deep = yaml.compose("a: " + "[" * 12 + "]" * 12)
    assert check_yaml_tree(deep, max_depth=13) == 1 + 1 + 12
    with pytest.raises(YamlLimitError, match="deeper than 12 levels"):
        check_yaml_tree(deep, max_depth=12)


def test_show_is_bounded_whatever_the_value():
    value: list = ["x"] * 9
    for _ in range(12):  # 9 ** 13 leaves, shared: repr() would never end
        value = [value] * 9
    t0 = time.perf_counter()
    texts = [show(value), show("y" * 10**6), show(10**5000), show({"k" * 10**5: [1] * 10**5})]
    assert time.perf_counter() - t0 < 0.5
    assert all(len(text) <= 80 for text in texts), texts
    assert show("speed_mps") == "'speed_mps'" and show([1, 2.5]) == "[1, 2.5]"


@pytest.mark.parametrize("where", ["duplicate key", "unknown key"])
def test_an_error_quoting_a_huge_key_stays_short(where, tmp_path, capsys):
    """A 100 kB key was printed whole in the error line."""
    key = "k" * 100_000
    text = M2.read_text()
    entry = f"? {key}\n: 1\n"  # an explicit key: YAML allows an implicit one 1024 characters
    text += entry * (2 if where == "duplicate key" else 1)
    path = tmp_path / "key.yaml"
    path.write_text(text)
    line = refused(capsys, "validate", str(path))
    assert len(line) < 400 + len(str(path)), len(line)
    assert ("duplicate key 'kkk" if where == "duplicate key" else "unknown field") in line


# -- what a run could not do ---------------------------------------------------------------------


@pytest.mark.parametrize("sensing", ["network", "gps", "jsbsim"])
def test_254_followers_validate_and_255_are_refused_with_mavlink(sensing, tmp_path, capsys):
    """300 agents with a network validated, then the run raised ValueError (system id <= 255)."""
    files = []
    for n in (MAX_MAVLINK_AGENTS, MAX_MAVLINK_AGENTS + 1):
        data = scenario_data(n, network=True)
        if sensing == "gps":
            data["environment"] = {"gps": {}}
        if sensing == "jsbsim":
            del data["environment"]
            data.update(plant="jsbsim", rates_hz={"physics": 120, "control": 10})
        files.append(write(tmp_path / f"n{n}.yaml", data))
    code, out, err = cli(capsys, "validate", *map(str, files))
    assert out.startswith(f"ok: {files[0]}") and "254 agents" in out
    line = error_line(code, err)
    assert line.startswith(f"error: {files[1]}:") and ": agents: 255 agents with " in line
    assert "at most 254" in line


def test_the_mavlink_bound_is_the_one_the_run_has():
    """254 followers and the leader fit MAVLink's system ids; one more does not."""
    from testbed.autopilot.rc_override import RcOverrideEncoder
    from testbed.environment.network.receiver import NeighbourTable

    NeighbourTable(MAX_MAVLINK_AGENTS, MAX_MAVLINK_AGENTS + 1)
    RcOverrideEncoder(target_system=MAX_MAVLINK_AGENTS + 1).encode(1500, 1500, 1500)
    with pytest.raises(ValueError, match="255"):
        NeighbourTable(MAX_MAVLINK_AGENTS + 1, MAX_MAVLINK_AGENTS + 2)


def test_more_than_1000_agents_are_refused(tmp_path, capsys):
    path = write(tmp_path / "many.yaml", scenario_data(limits.MAX_AGENTS + 1))
    line = refused(capsys, "validate", str(path))
    assert ": agents: " in line and "at most 1000" in line


def test_a_recording_beyond_memory_is_refused_and_the_bound_is_exact(capsys, monkeypatch):
    """100 agents at 100 Hz for 1e6 s validated, then the recorder could not allocate 74.5 GiB."""
    import testbed.scenario as scenario_module

    sc = load_scenario(M2)  # 60 s at 10 Hz: 601 samples; ideal sensing: no block columns
    assert (len(sc.agents), sc.rates_hz.control, sc.environment.ideal_sensing) == (5, 10, True)
    need = limits.record_bytes(601, 5, sc.dimension, 2 * len(sc.formation.edges), 0)
    monkeypatch.setattr(scenario_module, "MAX_RECORD_BYTES", need)
    code, out, err = cli(capsys, "validate", str(M2), "--set", "duration_s=60")
    assert code == 0 and out.startswith("ok: "), err
    monkeypatch.setattr(scenario_module, "MAX_RECORD_BYTES", need - 1)
    line = refused(capsys, "validate", str(M2), "--set", "duration_s=60")
    assert ": duration_s: 60 s at 10 Hz control for 5 agents needs about " in line
    assert "to record, more than the" in line


def test_the_issue_recording_is_refused(tmp_path, capsys):
    data = scenario_data(100)
    data.update(duration_s=1_000_000, rates_hz={"physics": 100, "control": 100})
    line = refused(capsys, "validate", str(write(tmp_path / "rec.yaml", data)))
    assert ": duration_s: 1e+06 s at 100 Hz control for 100 agents needs about " in line
    assert " GB to record, more than the 4 GB allowed" in line


# -- aircraft folders ----------------------------------------------------------------------------


@pytest.fixture
def x8_copy(tmp_path) -> Path:
    """A copy of the shipped X8 folder: ``ROOT/skywalker_x8``; returns ROOT."""
    from testbed.plants.jsbsim_aircraft import aircraft_root

    root = tmp_path / "ac"
    (root / "skywalker_x8").mkdir(parents=True)
    for src in (aircraft_root() / "skywalker_x8").iterdir():
        (root / "skywalker_x8" / src.name).write_bytes(src.read_bytes())
    return root


def _load(root: Path, name: str = "skywalker_x8"):
    """Load with the JSBSim FBWA added: the path that copies the folder."""
    from testbed.autopilot.fbwa_jsbsim import fbwa_system_xml
    from testbed.plants.jsbsim_aircraft import JSBSimAircraft

    return JSBSimAircraft(name, search_dirs=(root,), systems=(fbwa_system_xml(),))


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: os.symlink("/dev/zero", d / "zero"), "zero is a link to a character device"),
        (lambda d: os.mkfifo(d / "pipe.xml"), r"pipe.xml is a FIFO \(named pipe\)"),
        (lambda d: os.symlink("..", d / "up"), "up is a link to a directory"),
        (lambda d: os.symlink("nowhere", d / "dangling"), "dangling is a link to nothing"),
    ],
    ids=["link-to-dev-zero", "fifo", "link-to-folder", "dangling-link"],
)
def test_an_aircraft_folder_with_a_special_entry_is_refused(make, message, x8_copy):
    """A link to /dev/zero was followed by the folder copy until the disk filled."""
    from testbed.plants.jsbsim_aircraft import AircraftError

    make(x8_copy / "skywalker_x8")
    with pytest.raises(AircraftError, match=message) as err:
        _load(x8_copy)
    assert str(err.value).startswith("aircraft 'skywalker_x8': ") and "\n" not in str(err.value)


def test_validate_names_the_agent_of_a_folder_with_a_link_to_dev_zero(x8_copy, tmp_path, capsys):
    os.symlink("/dev/zero", x8_copy / "skywalker_x8" / "zero")
    data = scenario_data(2, network=True)
    data["aircraft_dirs"] = [str(x8_copy)]
    line = refused(capsys, "validate", str(write(tmp_path / "s.yaml", data)))
    assert ": agents[0].aircraft: aircraft 'skywalker_x8': " in line
    assert "zero is a link to a character device" in line


def test_links_to_files_load_and_are_copied_not_written_through(x8_copy, tmp_path):
    """The model XML, a link to a file elsewhere, gets the FBWA added in the copy only."""
    folder = x8_copy / "skywalker_x8"
    elsewhere = tmp_path / "model.xml"
    (folder / "skywalker_x8.xml").rename(elsewhere)
    os.symlink(elsewhere, folder / "skywalker_x8.xml")
    before = elsewhere.read_bytes()
    _load(x8_copy)
    assert elsewhere.read_bytes() == before


def _with_table(root: Path, rows: int) -> None:
    """An X8 whose aerodynamics has one more function, a 1-D table of ``rows`` rows."""
    xml = root / "skywalker_x8" / "skywalker_x8.xml"
    data = "\n".join(f"{k * 1e-3:.4f} 0.0" for k in range(rows))
    table = (f"<function name='aero/big'><table><independentVar>aero/alpha-rad</independentVar>"
             f"<tableData>\n{data}\n</tableData></table></function>")  # fmt: skip
    xml.write_text(xml.read_text().replace("<aerodynamics>", "<aerodynamics>\n" + table, 1))


@pytest.mark.parametrize("rows", [limits.MAX_TABLE_ROWS, limits.MAX_TABLE_ROWS + 1])
def test_a_table_of_10000_rows_loads_and_10001_are_refused(rows, x8_copy):
    """A 2e6-row table loaded for more than 15 min, deaf to Ctrl-C (quadratic in the rows)."""
    from testbed.plants.jsbsim_aircraft import AircraftError

    _with_table(x8_copy, rows)
    if rows <= limits.MAX_TABLE_ROWS:
        _load(x8_copy)
        return
    with pytest.raises(AircraftError, match="has 10001 rows, more than the 10000 allowed"):
        _load(x8_copy)


def test_an_aircraft_folder_beyond_its_size_is_refused(x8_copy, monkeypatch):
    import testbed.plants.jsbsim_aircraft as adapter
    from testbed.plants.jsbsim_aircraft import AircraftError

    size = sum(p.stat().st_size for p in (x8_copy / "skywalker_x8").iterdir())
    monkeypatch.setattr(adapter, "MAX_AIRCRAFT_BYTES", size)
    _load(x8_copy)
    monkeypatch.setattr(adapter, "MAX_AIRCRAFT_BYTES", size - 1)
    with pytest.raises(AircraftError, match="holds more than"):
        _load(x8_copy)


# -- regression baselines ------------------------------------------------------------------------


class SuiteRanError(AssertionError):
    """The suite ran although a check should have stopped it first."""


@pytest.fixture
def tiny_suite(tmp_path, monkeypatch):
    """A one-case suite (``tiny``) with a valid stored baseline; running it fails the test."""
    import testbed.batch.runner

    def no_run(*args, **kwargs):
        raise SuiteRanError("the suite ran")

    monkeypatch.setattr(testbed.batch.runner, "run_batch", no_run)
    folder = tmp_path / "suite"
    (folder / "baselines").mkdir(parents=True)
    write(folder / "tiny.yaml", scenario_data(2) | {"name": "tiny"})
    figures = {"rms_position_error_m": 1.5, "rms_position_error_steady_m": 0.1,
               "converged_at_s": None}  # fmt: skip
    baseline = {"schema": "testbed.baseline/1", "scenario": "tiny", "status": "completed",
                "agents": {"a0": dict(figures), "a1": dict(figures)}}  # fmt: skip
    (folder / "baselines" / "tiny.json").write_text(json.dumps(baseline))
    return folder


def test_a_valid_baseline_lets_the_suite_run(tiny_suite):
    with pytest.raises(SuiteRanError):
        main(["regress", str(tiny_suite), "--workers", "1", "--quiet"])


def _set_figure(value):
    def tamper(baseline):
        baseline["agents"]["a0"]["rms_position_error_m"] = value
        return baseline

    return tamper


def _set(key, value):
    def tamper(baseline):
        baseline[key] = value
        return baseline

    return tamper


def _drop_metric(baseline):
    del baseline["agents"]["a0"]["converged_at_s"]
    return baseline


def _figures_list(baseline):
    baseline["agents"]["a0"] = [baseline["agents"]["a0"]]
    return baseline


FIGURE = "agents.a0.rms_position_error_m"


@pytest.mark.parametrize(
    ("tamper", "field", "message"),
    [
        (_set_figure(float("nan")), FIGURE, "expected a finite number or null, got NaN"),
        (_set_figure(float("inf")), FIGURE, "got Infinity"),
        (_set_figure(float("-inf")), FIGURE, "got -Infinity"),
        (lambda b: json.dumps(b).replace("1.5", "1e999", 1), FIGURE, "got inf"),
        (_set_figure("1.5"), FIGURE, "got '1.5'"),
        (_set_figure(True), FIGURE, "got True"),
        (_set("schema", "testbed.baseline/2"), "schema", "expected 'testbed.baseline/1'"),
        (_set("scenario", "other"), "scenario", "expected 'tiny'"),
        (_set("status", None), "status", "expected a run status"),
        (lambda b: [b], "", "a baseline is a JSON object, got list"),
        (lambda b: _set("agents", list(b["agents"].values()))(b), "agents", "expected an object"),
        (_figures_list, "agents.a0", "expected an object of figures"),
        (_drop_metric, "agents.a0", "expected exactly the figures"),
        (_set("extra", 1), "'extra'", "unknown field"),
        (lambda b: json.dumps(b)[:-1], "", "not a readable baseline"),
    ],
    ids=["nan", "infinity", "minus-infinity", "overflow", "string", "bool", "schema", "scenario",
         "status", "list", "agents-list", "figures-list", "metric-missing", "extra", "not-json"],
)  # fmt: skip
def test_a_tampered_baseline_is_refused_before_the_suite_runs(
    tamper, field, message, tiny_suite, capsys
):
    """NaN or Infinity gave 'ok' and exit 0; schema and scenario were never read; a list where a
    mapping belongs was a traceback; all of it only after the whole suite had run."""
    file = tiny_suite / "baselines" / "tiny.json"
    changed = tamper(json.loads(file.read_text()))
    file.write_text(changed if isinstance(changed, str) else json.dumps(changed))
    line = refused(capsys, "regress", str(tiny_suite), "--workers", "1", "--quiet")
    prefix = f"error: {file}: {field}: " if field else f"error: {file}: "
    assert line.startswith(prefix), line
    assert message in line, line


def test_a_tampered_baseline_is_rewritten_by_update(tiny_suite, capsys):
    """--update replaces a broken baseline (it runs: the stub says so) instead of refusing it."""
    file = tiny_suite / "baselines" / "tiny.json"
    file.write_text("NaN")
    with pytest.raises(SuiteRanError):
        main(["regress", str(tiny_suite), "--update", "--workers", "1", "--quiet"])


def test_two_cases_with_one_name_are_refused(tiny_suite, capsys):
    """Both shared baselines/tiny.json: one of them was never gated."""
    write(tiny_suite / "twin.yaml", scenario_data(2) | {"name": "tiny", "seed": 7})
    line = refused(capsys, "regress", str(tiny_suite), "--workers", "1", "--quiet")
    assert line.startswith(f"error: {tiny_suite / 'twin.yaml'}: name: 'tiny' is also the name of")


def test_a_nan_baseline_never_compares_ok():
    from testbed.regress import compare

    base = {"status": "completed", "agents": {"a": {"rms_position_error_m": float("nan"),
            "rms_position_error_steady_m": 1.0, "converged_at_s": 3.0}}}  # fmt: skip
    now = {"status": "completed", "agents": [{"id": "a", "rms_position_error_m": 1.0,
           "rms_position_error_steady_m": 1.0, "converged_at_s": 3.0}]}  # fmt: skip
    verdicts = {r.metric: r.verdict for r in compare("x", base, now)}
    assert verdicts["rms_position_error_m"] == "WORSE"


# -- testbed bench -------------------------------------------------------------------------------


@pytest.fixture
def no_bench(monkeypatch):
    """``run_bench`` replaced: the options must be refused before it is called."""
    import testbed.bench

    calls = []
    monkeypatch.setattr(testbed.bench, "run_bench", lambda *a, **k: calls.append(a) or [])
    return calls


@pytest.mark.parametrize("value", ["inf", "1e300", "nan", "3601"])
def test_bench_refuses_a_duration_it_could_not_finish(value, no_bench, capsys):
    """``--duration 1e300`` never ended and ``inf`` was an OverflowError traceback."""
    line = refused(capsys, "bench", "--sizes", "1", "--duration", value)
    assert line.startswith(f"error: --duration {float(value):g}: must be a number of seconds")
    assert not no_bench


def test_bench_accepts_its_longest_duration(no_bench, capsys):
    assert cli(capsys, "bench", "--sizes", "1", "--duration", "3600")[0] == 0
    assert len(no_bench) == 1


@pytest.mark.parametrize("target", ["folder", "missing-parent"])
def test_bench_json_to_a_folder_is_one_line_before_measuring(target, tmp_path, no_bench, capsys):
    """``--json DIR`` was an IsADirectoryError traceback, after the whole benchmark."""
    path = tmp_path if target == "folder" else tmp_path / "nowhere" / "bench.json"
    line = refused(capsys, "bench", "--sizes", "1", "--json", str(path))
    assert line.startswith(f"error: --json {path}: ")
    assert not no_bench


def test_bench_refuses_a_recording_its_scenario_would_refuse(no_bench, capsys):
    """Measurement (c) records: 250 followers for an hour need about 5 GB, beyond the limit
    the bench's own scenario is validated against; refused before (a) and (b) are measured."""
    line = refused(capsys, "bench", "--sizes", "250", "--duration", "3600")
    assert line.startswith("error: --duration 3600: recording 250 followers for that long needs")
    assert not no_bench
    assert cli(capsys, "bench", "--sizes", "250", "--duration", "2000")[0] == 0
