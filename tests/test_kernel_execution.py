"""Compiled or interpreted kernels (issue 17, start-up): ``TESTBED_KERNELS=python`` runs every
kernel as its own Python function and never imports numba; ``auto`` (the default) lets ``testbed
run`` interpret a run too short for numba to pay; the choice never changes a run's bytes.

Whole runs go in fresh interpreters (this session may have imported numba already), one per mode,
each running every shipped scenario for a few seconds."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from testbed import arrays
from testbed.scenario import shipped_scenarios

DURATION_S = "3"

_RUN_ALL = """\
import json, sys
from testbed import arrays
from testbed.cli import main
modes = []  # the mode each run ran its kernels in
enter = arrays.KernelChoice.__enter__
arrays.KernelChoice.__enter__ = lambda self: modes.append(self.mode) or enter(self)
out = {}
for name, path in json.loads(sys.argv[1]).items():
    code = main(["run", path, "--duration", sys.argv[2], "--no-rrd", "--out",
                 sys.argv[3] + "/" + name, "--quiet", "--force"])
    out[name] = [code, modes[-1] if modes else None]
print(json.dumps({"runs": out, "numba": "numba" in sys.modules, "after": arrays._execution,
                  "llvmlite": "llvmlite" in sys.modules}))
"""


def _python(code: str, args: list[str], env: dict[str, str]) -> dict:
    proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                          env=env, check=False, timeout=900)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("TESTBED_KERNELS", "TESTBED_LAW")}
    return {**env, **extra}


def _summary(path: Path) -> dict:
    summary = json.loads(path.read_text())
    for key in ("wall_time_s", "real_time_factor"):  # the wall clock's (scripts/compare_outputs)
        summary.pop(key)
    return summary


def test_every_shipped_scenario_writes_the_same_bytes_interpreted_and_compiled(tmp_path):
    """Every scenario of scenarios/*.yaml for 3 s, once with every kernel interpreted (numba
    never imported, checked at the end of that process) and once compiled: the same exit code,
    the same bytes of timeseries.parquet and of every tlog, the same summary but for its
    wall-clock fields."""
    scenarios = {path.stem: str(path) for path in sorted(shipped_scenarios().glob("*.yaml"))}
    assert len(scenarios) >= 8
    result = {}
    for mode in ("python", "kernel"):
        args = [json.dumps(scenarios), DURATION_S, str(tmp_path / mode)]
        result[mode] = _python(_RUN_ALL, args, _env(TESTBED_KERNELS=mode))
    assert not result["python"]["numba"] and not result["python"]["llvmlite"]
    assert result["kernel"]["numba"]
    compared = tlogs_compared = 0
    for name in scenarios:
        (code_p, mode_p), (code_k, mode_k) = result["python"]["runs"][name], \
            result["kernel"]["runs"][name]  # fmt: skip
        assert code_p == code_k, name
        if code_p == 2:  # bad input at this duration (a fault after the end): nothing written
            assert not (tmp_path / "python" / name).exists()
            assert not (tmp_path / "kernel" / name).exists()
            continue
        assert (mode_p, mode_k) == ("python", "compiled")
        a, b = tmp_path / "python" / name, tmp_path / "kernel" / name
        assert (a / "timeseries.parquet").read_bytes() == (b / "timeseries.parquet").read_bytes()
        assert _summary(a / "summary.json") == _summary(b / "summary.json"), name
        tlogs = sorted(p.relative_to(a) for p in a.rglob("*.tlog"))
        assert tlogs == sorted(p.relative_to(b) for p in b.rglob("*.tlog"))
        for tlog in tlogs:
            assert (a / tlog).read_bytes() == (b / tlog).read_bytes(), (name, tlog)
            tlogs_compared += 1
        compared += 1
    assert compared >= 6 and tlogs_compared >= 10


_RUN_BAD = """\
import json, sys
from testbed.cli import main
out = {}
for name, fault in json.loads(sys.argv[1]).items():
    out[name] = main(["run", "paper_2019_rectangle", "--duration", "6", "--no-rrd", "--out",
                      sys.argv[2] + "/" + name, "--quiet", "--force", "--set", fault])
print(json.dumps({"codes": out, "numba": "numba" in sys.modules}))
"""


def test_runs_that_go_wrong_end_alike_interpreted_and_compiled(tmp_path):
    """How the interpreted kernels behave when a run goes wrong: as the compiled ones, IEEE
    values and no exception. A NaN fault (the sensing block's outputs NaN from 1.5 s: the run
    ends ``diverged``) and a 100 m/s gust that throws the aircraft out of the flight envelope
    (``lost_control``): the same exit code, status and bytes both ways."""
    faults = {
        "nan": "faults=[{kind: nan, block: sensing, start_s: 1.5}]",
        "gust": "faults=[{kind: gust, speed_mps: 100, down_mps: -100, start_s: 1.0, end_s: 3.0}]",
    }
    result = {mode: _python(_RUN_BAD, [json.dumps(faults), str(tmp_path / mode)],
                            _env(TESTBED_KERNELS=mode))
              for mode in ("python", "kernel")}  # fmt: skip
    assert not result["python"]["numba"] and result["kernel"]["numba"]
    assert result["python"]["codes"] == result["kernel"]["codes"] == {"nan": 1, "gust": 1}
    statuses = {}
    for name in faults:
        a, b = tmp_path / "python" / name, tmp_path / "kernel" / name
        statuses[name] = _summary(a / "summary.json")["status"]
        assert _summary(a / "summary.json") == _summary(b / "summary.json"), name
        assert (a / "timeseries.parquet").read_bytes() == (b / "timeseries.parquet").read_bytes()
    assert statuses == {"nan": "diverged", "gust": "lost_control"}


def test_auto_interprets_a_short_run_and_never_imports_numba(tmp_path):
    """The default (no TESTBED_KERNELS): a 1 s run of the paper scenario is interpreted, and the
    whole process never imports numba; the same process deciding for a 600 s run would compile
    (the decision is tested without flying it)."""
    code = _RUN_ALL.replace('print(json.dumps({"runs"', 'long = arrays.interpreted_pays(600.0, 3)\n'
                            'print(json.dumps({"long": long, "runs"')  # fmt: skip
    path = str(shipped_scenarios() / "paper_2019_rectangle.yaml")
    out = _python(code, [json.dumps({"paper": path}), "1", str(tmp_path)], _env())
    assert out["runs"]["paper"] == [0, "python"]
    assert not out["numba"] and not out["llvmlite"]
    assert out["long"] is False
    assert out["after"] is None  # the choice was the run's: the process is undecided again


def test_the_rule_weighs_the_interpreted_cost_against_numba_s_start_up():
    """interpreted_pays: duration x aircraft x the interpreted cost against numba's fixed cost,
    from the module's measured figures (not restated here)."""
    per_s = arrays.INTERPRETED_S_PER_AIRCRAFT_S
    limit = arrays.NUMBA_START_S / per_s  # aircraft-seconds where the two cost the same
    assert 10 < limit < 1000  # a few seconds of a small formation, not a whole paper flight
    assert arrays.interpreted_pays(0.9 * limit / 3, 3)
    assert not arrays.interpreted_pays(1.1 * limit / 3, 3)
    assert arrays.interpreted_pays(0.9 * limit, 1) and not arrays.interpreted_pays(1.1 * limit, 1)
    assert not arrays.interpreted_pays(600.0, 3)  # the paper's flight compiles


def test_explicit_choices_are_kept_and_switching_unbinds_loaded_kernels(monkeypatch):
    """TESTBED_KERNELS=kernel or python overrides the rule; set_kernel_execution drops the
    kernels loaded in the other mode, so the next access loads the chosen one."""
    from testbed import loop_kernels as lk

    monkeypatch.setattr(arrays, "_execution", arrays._execution)
    cases = (("kernel", 1.0, "compiled"), ("python", 600.0, "python"), ("auto", 1.0, "python"),
             ("numpy", 600.0, "compiled"))  # fmt: skip
    for env, duration, expected in cases:
        monkeypatch.setattr(arrays, "_ENV", env)
        with arrays.kernels_for_run(duration, 3) as mode:
            assert mode == expected
            assert arrays.kernel_execution() == expected
    arrays.set_kernel_execution("python")
    first = lk.ins_kernel
    assert getattr(first, "interpreted", False) and "ins_kernel" in lk.loaded_kernels()
    arrays.set_kernel_execution("compiled")
    assert "ins_kernel" not in lk.loaded_kernels()
    assert type(lk.ins_kernel).__name__ == "CPUDispatcher"
    arrays.set_kernel_execution("python")
    assert lk.ins_kernel is first  # each mode's kernel is made once
    with pytest.raises(ValueError, match="unknown kernel execution"):
        arrays.set_kernel_execution("jit")
    monkeypatch.setattr(arrays, "_ENV", "bogus")
    with pytest.raises(ValueError, match="TESTBED_KERNELS='bogus'"):
        arrays.kernels_for_run(1.0, 3)
    arrays.set_kernel_execution("compiled")


def test_a_run_s_choice_is_its_own_and_the_process_gets_its_previous_one_back(monkeypatch):
    """kernels_for_run: the chosen mode inside (kernels loaded there are that mode's), the
    previous choice after (an undecided process undecided again, its kernels unbound), also
    when the run raises; nested choices unwind in order."""
    from testbed import loop_kernels as lk

    monkeypatch.setattr(arrays, "_ENV", "auto")
    monkeypatch.setattr(arrays, "_execution", None)
    for kernel_set in arrays._SETS:
        kernel_set.forget()
    with arrays.kernels_for_run(1.0, 3) as mode:
        assert mode == "python" == arrays.kernel_execution()
        assert getattr(lk.snapshot_kernel, "interpreted", False)
        with arrays.kernels_for_run(600.0, 3) as inner:
            assert inner == "compiled" and type(lk.snapshot_kernel).__name__ == "CPUDispatcher"
        assert arrays._execution == "python" and getattr(lk.snapshot_kernel, "interpreted", False)
    assert arrays._execution is None and "snapshot_kernel" not in lk.loaded_kernels()
    arrays.set_kernel_execution("compiled")
    with pytest.raises(RuntimeError), arrays.kernels_for_run(1.0, 3):
        raise RuntimeError("the run failed")
    assert arrays._execution == "compiled"


def test_an_unknown_testbed_kernels_is_one_error_line_and_exit_2(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "testbed", "run", "unicycle_m2", "--duration", "1", "--no-rrd",
         "--out", str(tmp_path / "run")],
        capture_output=True, text=True, env=_env(TESTBED_KERNELS="fast"), check=False,
        timeout=300,
    )  # fmt: skip
    assert proc.returncode == 2
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error")]
    assert errors == [
        "error: TESTBED_KERNELS='fast': unknown; choose one of auto, kernel, python, numpy"
    ], proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "run").exists()
