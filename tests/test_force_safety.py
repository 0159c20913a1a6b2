"""``testbed run`` never writes or deletes outside its run directory, never loses a finished run.

Every case of the issue "--force can delete what is not a run" runs here against a scratch tree of
canary files (a working directory with files, a folder holding only a ``summary.json``, a symlink
to a run, a home directory, ...), which must come out byte for byte as it went in: ``--force``
replaces only a run directory (``summary.json`` of its schema and the writer's marker), and only
one whose path is safely below the current directory's level. Beside them: one run at a time per
``--out`` (a lock), staging folders removed on SIGTERM and, after a SIGKILL, by the next run into
the same ``--out``; OS problems with the outputs are one ``error:`` line before the run.

The bad-input runs go through :func:`testbed.cli.main` in-process; the signal cases use real
processes.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

import testbed.run_dir as run_dir
from testbed.cli import main
from testbed.scenario import shipped_scenarios
from testbed.telemetry.tlog import tlog_names

SMALL = """\
name: small
duration_s: 2
plant: unicycle
dimension: 2
rates_hz: {physics: 100, control: 10}
leader:
  path: {type: circle, radius_m: 300, speed_mps: 15}
agents:
  - {id: uav1, offset_m: [0, 20], alpha: 20, initial: {position_m: [-30, -330], speed_mps: 14}}
  - {id: uav2, offset_m: [-20, 40], initial: {position_m: [-80, -360], speed_mps: 16}}
formation:
  edges: [[uav1, uav2]]
"""

LONG_S = "6000"  # about 100 s of wall time: long enough to be caught running, never waited for
CANARY = b"canary: must survive every --force"


@pytest.fixture(autouse=True)
def _no_rerun_analytics(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CI", os.environ.get("CI", "1"))


def tree(root: Path) -> dict[str, object]:
    """Everything below ``root``: file bytes, ``dir`` for folders, ``("link", target)`` for
    symbolic links (not followed), by relative path."""
    out: dict[str, object] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            path = Path(dirpath, name)
            rel = str(path.relative_to(root))
            if path.is_symlink():
                out[rel] = ("link", os.readlink(path))
            elif path.is_dir():
                out[rel] = "dir"
            else:
                out[rel] = path.read_bytes()
    return out


def cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    """``testbed ARGS`` in-process: (exit code, stderr)."""
    capsys.readouterr()
    try:
        code = main(list(args))
    except SystemExit as exc:
        code = int(exc.code or 0)
    return code, capsys.readouterr().err


def one_error(err: str) -> str:
    assert "Traceback" not in err, err
    errors = [line for line in err.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1, err
    return errors[0]


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real run directory (copied into each scratch tree)."""
    base = tmp_path_factory.mktemp("finished")
    (base / "small.yaml").write_text(SMALL, encoding="utf-8")
    os.environ.setdefault("CI", "1")
    assert main(["run", str(base / "small.yaml"), "--quiet", "--out", str(base / "run")]) == 0
    return base / "run"


@pytest.fixture
def scratch(tmp_path: Path, finished_run: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """``tmp_path``: ``small.yaml``, a canary beside the working directory ``work`` (the cwd)
    that holds canaries, a project folder with only a ``summary.json``, one with a summary of the
    right schema but no marker, a real run, a symlink to it, and the home directory ``home``
    (itself a real run directory with a canary, so only the home rule protects it)."""
    (tmp_path / "small.yaml").write_text(SMALL, encoding="utf-8")
    (tmp_path / "outside.txt").write_bytes(CANARY)
    work = tmp_path / "work"
    (work / "src").mkdir(parents=True)
    (work / "keep").write_bytes(CANARY)
    (work / "src" / "code.py").write_bytes(CANARY)
    (work / "runs" / "other").mkdir(parents=True)
    (work / "runs" / "other" / "notes.txt").write_bytes(CANARY)
    for name, summary in (("fake", {}), ("schema_only", {"schema": "testbed.summary/1"})):
        (work / name / "src").mkdir(parents=True)
        (work / name / "summary.json").write_text(json.dumps(summary))
        (work / name / "src" / "code.py").write_bytes(CANARY)
    shutil.copytree(finished_run, work / "real_run", symlinks=True)
    (work / "run_link").symlink_to("real_run")
    shutil.copytree(finished_run, tmp_path / "home", symlinks=True)
    (tmp_path / "home" / "canary.txt").write_bytes(CANARY)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.chdir(work)
    return tmp_path


WIPES = {
    "name_dot_dot": ["--set", "name=.."],  # runs/.. is the working directory
    "name_dot": ["--set", "name=."],
    "name_hidden": ["--set", "name=.hidden"],
    "out_new_dot_dot": ["--out", "new/.."],  # the parent does not exist yet
    "out_runs_dot_dot": ["--out", "runs/.."],
    "out_dot": ["--out", "."],
    "out_parent": ["--out", ".."],
    "out_cwd_absolute": ["--out", "{work}"],
    "out_new_dot_dot_src": ["--out", "new/../src"],
    "summary_only": ["--out", "fake"],  # {} as summary.json and src/code.py
    "schema_without_marker": ["--out", "schema_only"],
    "symlink_to_a_run": ["--out", "run_link"],
    "not_a_run": ["--out", "runs/other"],
    "a_file": ["--out", "keep"],
    "home": ["--out", "{home}"],
}


@pytest.mark.parametrize("case", list(WIPES))
def test_force_never_deletes_what_is_not_a_run(case: str, scratch: Path, capsys):
    before = tree(scratch)
    args = [a.format(work=scratch / "work", home=scratch / "home") for a in WIPES[case]]
    code, err = cli(capsys, "run", str(scratch / "small.yaml"), "--quiet", "--force", *args)
    assert tree(scratch) == before, "files outside the run directory changed"
    assert code == 2, err
    line = one_error(err)
    assert line.startswith(("error: --out ", f"error: {scratch / 'small.yaml'}: name: ")), line


def test_force_replaces_a_run_and_only_it(scratch: Path, capsys):
    before = tree(scratch)
    code, err = cli(capsys, "run", str(scratch / "small.yaml"), "--quiet", "--force",
                    "--duration", "1", "--out", "real_run")  # fmt: skip
    assert code == 0, err
    after = tree(scratch)
    run = "work/real_run"
    assert {k: v for k, v in after.items() if not k.startswith(run)} == {
        k: v for k, v in before.items() if not k.startswith(run)
    }
    assert json.loads((scratch / run / "summary.json").read_text())["duration_s"] == 1
    assert run_dir.is_run_dir(scratch / run)


def test_a_run_directory_carries_its_marker(finished_run: Path):
    assert (finished_run / ".testbed-run").is_file()
    assert run_dir.is_run_dir(finished_run)
    assert not run_dir.is_run_dir(finished_run.parent)


# Names that become paths ------------------------------------------------------------------------


def test_leader_and_leader_aircraft_are_refused(tmp_path: Path, capsys):
    """Agents ``leader`` and ``leader.aircraft`` behind a flying leader gave two tlogs for three
    aircraft (one log lost, exit 0)."""
    edges = "formation.edges=[[leader, leader.aircraft]]"
    code, err = cli(capsys, "run", "paper_2019_rectangle", "--set", "agents.uav1.id=leader",
                    "--set", "agents.uav2.id=leader.aircraft", "--set", edges, "--duration", "1",
                    "--no-rrd", "--quiet", "--out", str(tmp_path / "r"))  # fmt: skip
    assert code == 2, err
    assert "agents[1].id" in one_error(err)
    assert list(tmp_path.iterdir()) == []


def test_tlog_names_are_distinct_ignoring_case():
    info = SimpleNamespace(agent_ids=("Leader", "uav1"), leader_kind="aircraft")
    names = tlog_names(info)  # type: ignore[arg-type]
    assert len({n.casefold() for n in names}) == len(names) == 3
    assert names[:2] == ["Leader", "uav1"]


def test_tlog_names_refuse_clashing_ids():
    with pytest.raises(ValueError, match="tlog"):
        tlog_names(SimpleNamespace(agent_ids=("a", "A"), leader_kind="virtual"))  # type: ignore[arg-type]


# OS problems with the outputs: one error line, before the run ------------------------------------


def _small(tmp_path: Path) -> str:
    path = tmp_path / "small.yaml"
    path.write_text(SMALL, encoding="utf-8")
    return str(path)


def test_out_under_proc(tmp_path: Path, capsys):
    code, err = cli(capsys, "run", _small(tmp_path), "--quiet", "--out", "/proc/testbed-run")
    assert code == 2, err
    assert one_error(err).startswith("error: --out /proc/testbed-run: ")


def test_out_below_a_file_creates_nothing(tmp_path: Path, capsys):
    (tmp_path / "f").write_bytes(CANARY)
    code, err = cli(capsys, "run", _small(tmp_path), "--quiet", "--out", str(tmp_path / "f/a/b"))
    assert code == 2, err
    assert one_error(err).startswith(f"error: --out {tmp_path / 'f/a/b'}: ")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f", "small.yaml"]


@pytest.mark.parametrize("out", ["a" * 250, "new/" + "a" * 256 + "/run"], ids=["name", "folder"])
def test_out_name_over_the_file_system_limit(out: str, tmp_path: Path, capsys):
    code, err = cli(capsys, "run", _small(tmp_path), "--quiet", "--out", str(tmp_path / out))
    assert code == 2, err
    assert "bytes" in one_error(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.yaml"]  # not even new/


M3 = str(shipped_scenarios() / "unicycle_m3.yaml")  # m = 3: the run records a .rrd


@pytest.mark.parametrize("rrd", ["r", "r/inside.rrd", "."], ids=["equal", "inside", "dot"])
def test_rrd_in_the_run_directory_is_refused(rrd: str, tmp_path: Path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, err = cli(capsys, "run", M3, "--duration", "1", "--quiet", "--out", "r", "--rrd", rrd)
    assert code == 2, err
    assert one_error(err).startswith(f"error: --rrd {rrd}: ")
    assert list(tmp_path.iterdir()) == []


def test_rrd_name_over_the_file_system_limit(tmp_path: Path, capsys):
    rrd = str(tmp_path / ("b" * 300)) + ".rrd"
    code, err = cli(capsys, "run", M3, "--duration", "1", "--quiet",
                    "--out", str(tmp_path / "r"), "--rrd", rrd)  # fmt: skip
    assert code == 2, err
    assert one_error(err).startswith(f"error: --rrd {rrd}: ")
    assert list(tmp_path.iterdir()) == []


def test_unresolvable_mavlink_host_is_refused_before_the_run(tmp_path: Path, capsys):
    udp = "no-such-host.invalid:14550"
    code, err = cli(capsys, "run", "x8_virtual_circle", "--duration", "1", "--quiet", "--no-rrd",
                    "--out", str(tmp_path / "r"), "--mavlink-udp", udp)  # fmt: skip
    assert code == 2, err
    assert one_error(err).startswith(f"error: --mavlink-udp {udp}: ")
    assert list(tmp_path.iterdir()) == []


# One run per --out, and no staging left behind by a signal -------------------------------------


def _start(tmp_path: Path, out: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "testbed", "run", _small(tmp_path), "--quiet", "--out", str(out),
         "--duration", LONG_S],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _wait_for_staging(parent: Path, name: str, proc: subprocess.Popen[str]) -> Path:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        found = sorted(parent.glob(f".{name}.staging-{proc.pid}-*"))
        if found:
            return found[0]
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.1)
    proc.kill()
    raise AssertionError("the run made no staging directory")


def _cli_process(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "testbed", *args], capture_output=True,
                          text=True, timeout=120, check=False)  # fmt: skip


def test_second_run_into_one_out_is_refused_at_once_and_sigterm_cleans_up(tmp_path: Path):
    out = tmp_path / "runs" / "r"
    first = _start(tmp_path, out)
    try:
        _wait_for_staging(out.parent, "r", first)
        for force in ([], ["--force"]):
            started = time.monotonic()
            second = _cli_process("run", _small(tmp_path), "--quiet", "--out", str(out), *force)
            assert second.returncode == 2, second.stderr
            assert "another testbed run" in one_error(second.stderr)
            assert time.monotonic() - started < 60
        assert not out.exists()
        first.send_signal(signal.SIGTERM)
        _, err = first.communicate(timeout=60)
    finally:
        first.kill()
    assert first.returncode == 128 + signal.SIGTERM, err
    assert "Traceback" not in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.yaml"]  # no staging, lock, runs/


def test_a_later_run_removes_what_a_killed_run_left(tmp_path: Path):
    out = tmp_path / "r"
    first = _start(tmp_path, out)
    try:
        staging = _wait_for_staging(tmp_path, "r", first)
    finally:
        first.kill()
        first.communicate(timeout=60)
    assert staging.is_dir()
    dead = first.pid
    # Not this run's to remove: another target's, a live process's, not our naming pattern.
    keep = [f".other.staging-{dead}-0123abcd", f".r.staging-{os.getpid()}-0123abcd",
            ".r.staging-notes"]  # fmt: skip
    for name in keep:
        (tmp_path / name).mkdir()
        (tmp_path / name / ".testbed-staging").write_text("")
        (tmp_path / name / "canary.txt").write_bytes(CANARY)
    proc = _cli_process("run", _small(tmp_path), "--quiet", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert not staging.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([*keep, "r", "small.yaml"])
    for name in keep:
        assert (tmp_path / name / "canary.txt").read_bytes() == CANARY


def _dead_pid() -> int:
    proc = subprocess.run([sys.executable, "-c", "pass"], check=True)
    del proc
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_a_run_moved_aside_by_a_killed_force_is_put_back(finished_run: Path, tmp_path: Path,
                                                          capsys):  # fmt: skip
    """Killed between moving the old run aside and moving the new one in: the old run is the
    only copy, so the next run into that --out restores it (and, without --force, keeps it)."""
    aside = tmp_path / f".r.old-{_dead_pid()}-0123abcd"
    shutil.copytree(finished_run, aside)
    before = tree(aside)
    code, err = cli(capsys, "run", _small(tmp_path), "--quiet", "--out", str(tmp_path / "r"))
    assert code == 2, err
    assert "--force" in one_error(err)
    assert tree(tmp_path / "r") == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r", "small.yaml"]
