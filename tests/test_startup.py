"""Start-up: what the command line imports, the shared model copy and the manifest of the
shipped models known to load (issue 17). Functional assertions only: the start-up times are
figures of ``testbed bench`` (its start-up rows), never asserted here."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from testbed.plants import jsbsim_aircraft as ja

HEAVY = ("jsbsim", "rerun", "pandas", "dask")
"""What ``testbed --help`` and ``testbed validate`` must not import (issue 17)."""
NOT_TO_VALIDATE = ("numba", "llvmlite", "scipy", "pyarrow", "matplotlib")
"""Nor does ``testbed validate`` need these, which cost it 0.5-1 s of start-up when they came in
with the graph check (scipy.sparse), SO(m)'s test reference (scipy.linalg) or the kernels."""


def _modules_after(args: list[str], env: dict[str, str] | None = None) -> tuple[set[str], str]:
    """The top-level modules loaded in a fresh interpreter after ``testbed ARGS``, and its
    stderr."""
    code = (
        "import json, sys\n"
        "from testbed.cli import main\n"
        "try:\n"
        f"    code = main({args!r})\n"
        "except SystemExit as exc:\n"
        "    code = exc.code\n"
        "assert code in (0, None), code\n"
        "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, check=False, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    return set(json.loads(proc.stdout.strip().splitlines()[-1])), proc.stderr


def _env(tmp_path: Path) -> dict[str, str]:
    return dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"), CI="1")


def test_help_imports_no_third_party_package(tmp_path):
    modules, _ = _modules_after(["--help"], _env(tmp_path))
    third_party = modules - set(sys.stdlib_module_names) - {"testbed", "__main__"}
    third_party = {m for m in third_party if not m.startswith(("_", "__editable__"))}
    assert not modules & set(HEAVY)
    assert third_party == set(), third_party  # not even numpy: --help is argparse alone


def test_validate_imports_neither_jsbsim_rerun_pandas_nor_dask(tmp_path):
    """The shipped models are known to load (aircraft/known_good.json), so ``testbed validate``
    of a shipped scenario starts no JSBSim, from the first call on, and writes nothing (the
    home and cache folders are empty afterwards)."""
    env = dict(_env(tmp_path), HOME=str(tmp_path / "home"))
    (tmp_path / "home").mkdir()
    modules, err = _modules_after(["validate", "paper_2019_rectangle"], env)
    assert not modules & set(HEAVY), modules & set(HEAVY)
    assert not modules & set(NOT_TO_VALIDATE), modules & set(NOT_TO_VALIDATE)
    assert "error" not in err
    assert not (tmp_path / "cache").exists() and not any((tmp_path / "home").iterdir())


def test_validate_does_not_load_pymavlinks_dialect(tmp_path):
    """Its message classes (about 50 ms to import) are needed by the first frame a run packs or
    parses, not by a scenario: the network codec and the frame layouts load them then."""
    code = (
        "import sys\n"
        "from testbed.cli import main\n"
        "assert main(['validate', 'paper_2019_rectangle']) == 0\n"
        "print(sorted(m for m in sys.modules if m.startswith('pymavlink.dialects')))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=_env(tmp_path), check=False, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip().splitlines()[-1] == "[]"


def test_the_help_text_names_the_default_scenario():
    from testbed.cli import DEFAULT_SCENARIO_HELP
    from testbed.scenario import DEFAULT_SCENARIO

    assert DEFAULT_SCENARIO_HELP == DEFAULT_SCENARIO


def _copy_of_x8(tmp_path: Path) -> Path:
    """A copy of the shipped X8 folder under ``tmp_path/ac`` (an ``aircraft_dirs`` entry)."""
    src = ja.aircraft_root() / "skywalker_x8"
    dst = tmp_path / "ac" / "skywalker_x8"
    dst.mkdir(parents=True)
    for path in src.iterdir():
        if path.is_file():
            (dst / path.name).write_bytes(path.read_bytes())
    return tmp_path / "ac"


def test_the_known_good_manifest_is_current():
    """aircraft/known_good.json lists every shipped model with the digest of its files as they
    are, under the JSBSim installed; when it fails, a model or JSBSim changed: rerun
    ``python scripts/known_good_aircraft.py`` (which loads each model in JSBSim first)."""
    known = json.loads((ja.aircraft_root() / ja.KNOWN_GOOD_FILE).read_text())
    assert known["jsbsim"] == ja._jsbsim_version()
    assert known["models"] == {name: ja.load_digest(name) for name in ja.available_aircraft()}
    for name in known["models"]:  # and each really loads (the manifest vouches for it)
        ja.JSBSimAircraft(name)


def test_check_loads_trusts_only_a_shipped_model_with_its_recorded_bytes(tmp_path, monkeypatch):
    loads = []
    real = ja.JSBSimAircraft
    monkeypatch.setattr(ja, "JSBSimAircraft", lambda *a, **k: loads.append(a) or real(*a, **k))
    ja.check_loads("skywalker_x8")
    assert loads == []  # shipped, bytes as recorded: no JSBSim
    dirs = (_copy_of_x8(tmp_path),)
    ja.check_loads("skywalker_x8", dirs)  # the same bytes in the user's folder: loaded
    assert len(loads) == 1
    xml = dirs[0] / "skywalker_x8" / "skywalker_x8.xml"
    xml.write_text(xml.read_text().replace("</fdm_config>", ""))  # broken
    with pytest.raises(ja.AircraftError, match="skywalker_x8"):
        ja.check_loads("skywalker_x8", dirs)
    monkeypatch.setattr(ja, "_jsbsim_version", lambda: "0.0.0")  # another JSBSim: loaded
    ja.check_loads("skywalker_x8")
    assert len(loads) == 3
    with pytest.raises(ja.AircraftError, match="unknown aircraft"):
        ja.check_loads("no_such_model")


def test_aircraft_with_the_same_systems_share_one_model_copy(tmp_path):
    from testbed.autopilot.fbwa_jsbsim import ENGAGED, fbwa_system_xml

    dirs = (_copy_of_x8(tmp_path),)
    system = (fbwa_system_xml(), f"<!-- {tmp_path.name} -->")  # content no other test loads
    before = dict(ja._MODEL_COPIES)
    a = ja.JSBSimAircraft("skywalker_x8", search_dirs=dirs, systems=system)
    b = ja.JSBSimAircraft("skywalker_x8", search_dirs=dirs, systems=system)
    made = [p for k, p in ja._MODEL_COPIES.items() if k not in before]
    assert len(made) == 1 and (made[0] / "skywalker_x8" / "skywalker_x8.xml").is_file()
    assert a.system_nodes((ENGAGED,)) is not None and b.system_nodes((ENGAGED,)) is not None
    xml = dirs[0] / "skywalker_x8" / "skywalker_x8.xml"  # an edited model: a copy of its own
    xml.write_text(xml.read_text() + "<!-- edited -->\n")
    ja.JSBSimAircraft("skywalker_x8", search_dirs=dirs, systems=system)
    made = [p for k, p in ja._MODEL_COPIES.items() if k not in before]
    assert len(made) == 2
    assert "edited" in (made[1] / "skywalker_x8" / "skywalker_x8.xml").read_text()
    assert "edited" not in (made[0] / "skywalker_x8" / "skywalker_x8.xml").read_text()


def test_model_copies_are_bounded_and_removed_at_exit(tmp_path):
    code = (
        "import tempfile\n"
        "from pathlib import Path\n"
        "from testbed.autopilot.fbwa_jsbsim import fbwa_system_xml\n"
        "from testbed.plants import jsbsim_aircraft as ja\n"
        "for k in range(ja.MAX_MODEL_COPIES + 2):  # other systems each: a copy each\n"
        "    ja.JSBSimAircraft('skywalker_x8', systems=(fbwa_system_xml(), f'<!-- {k} -->'))\n"
        "made = list(Path(tempfile.gettempdir()).glob('testbed-model-*'))\n"
        "assert len(ja._MODEL_COPIES) == len(made) == ja.MAX_MODEL_COPIES, made\n"
    )
    env = dict(os.environ, TMPDIR=str(tmp_path))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          check=False, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]  # the oldest went as new ones came
    assert list(tmp_path.glob("testbed-model-*")) == []  # and the rest at exit


def test_the_bench_start_up_rows_report_each_command_s_own_cpu_time(monkeypatch):
    """``cpu_s`` is each process's own user + system time, not the wall time nor a running total:
    on stand-in commands, one that sleeps (wall, no CPU) and one that spins for 0.3 s of CPU."""
    from testbed import bench

    spin = "import time\nwhile time.process_time() < 0.3:\n    pass\n"
    fake = {name: [sys.executable, "-c", spin] for name in bench.STARTUP}
    fake["run_1s"] = [sys.executable, "-c", "import time; time.sleep(0.4)"]
    monkeypatch.setattr(bench, "startup_commands", lambda folder: fake)
    rows = {r["startup"]: r for r in bench.run_startup(repeats=2, out=lambda *a: None)}
    sleeper, spinner = rows["run_1s"], rows["python_c_jsbsim"]
    assert all(len(r["samples_cpu_s"]) == 2 for r in rows.values())
    assert all(s >= 0.3 for r in rows.values() if r is not sleeper for s in r["samples_cpu_s"])
    assert sleeper["wall_s"] >= 0.4 and max(sleeper["samples_cpu_s"]) < 0.3  # its own, no more
    assert all(c <= w for c, w in zip(spinner["samples_cpu_s"], spinner["samples_s"], strict=True))
    assert sleeper["cpu_over_python_c"] < 1 and sleeper["over_python_c"] > 0
    compiled = rows["run_1s_compiled"]  # a spinner: its CPU beyond the sleeper's, pairwise
    assert compiled["numba_start_cpu_s"] == pytest.approx(float(np.median(
        [c - r for c, r in zip(compiled["samples_cpu_s"], sleeper["samples_cpu_s"],
                               strict=True)])))  # fmt: skip
    assert compiled["numba_start_cpu_s"] >= 0.3 - max(sleeper["samples_cpu_s"])


def test_the_kernel_cost_row_compares_the_interpreted_loop_with_the_compiled_one(monkeypatch):
    """(f) on a 1 s flight, once each: both modes' loop CPU times (the loop alone, a fresh
    process each) and their difference per aircraft-second, of the scenario's 3 aircraft."""
    from testbed import bench

    monkeypatch.setattr(bench, "KERNEL_COST_DURATION_S", 1.0)
    lines: list[str] = []
    row = bench.run_kernel_cost(repeats=1, out=lines.append)
    assert row["startup"] == "kernel_cost" and row["aircraft"] == 3 and row["duration_s"] == 1.0
    (p,), (k,) = row["samples_interpreted_cpu_s"], row["samples_compiled_cpu_s"]
    assert p > 0 and k > 0
    assert row["interpreted_s_per_aircraft_s"] == pytest.approx((p - k) / 3.0)
    assert "ms per aircraft-second" in lines[-1]
