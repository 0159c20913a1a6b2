"""The loop's compiled kernels load lazily, one at a time, on first access (issue 17): a run loads
only those its blocks use, and a kernel loaded from numba's on-disk cache computes what a freshly
compiled one does. Each check runs in a fresh interpreter, since this test session may have loaded
kernels already."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from testbed.arrays import row_norms


def _python(code: str, env: dict[str, str] | None = None) -> dict:
    """Run ``code`` in a fresh interpreter; the JSON object its last stdout line prints."""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, check=False, timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_a_run_loads_only_the_kernels_its_blocks_use():
    """Importing the module loads no kernel; a unicycle flight (no middle loop, no sensors, no
    network) loads none; building a GNSS receiver loads its one kernel, on that first access,
    and it stays the same object afterwards."""
    code = (
        "import json\n"
        "import numpy as np\n"
        "from testbed import loop_kernels as lk\n"
        "from testbed.build import load_and_build\n"
        "from testbed.runner import make_simulation\n"
        "from testbed.environment.sensors.gps import GpsParams, GpsReceiver\n"
        "out = {'at_import': sorted(lk.loaded_kernels()), 'declared': sorted(lk._KERNELS)}\n"
        "sim, _ = make_simulation(load_and_build('unicycle_m2', duration_s=0.5))\n"
        "out['status'] = sim.run().status\n"
        "out['after_unicycle'] = sorted(lk.loaded_kernels())\n"
        "rngs = [np.random.default_rng(k) for k in range(2)]\n"
        "gps = GpsReceiver(GpsParams(), 2, rngs, np.random.default_rng(9), 5.0, 120.0,\n"
        "                  kernels='kernel')\n"
        "out['after_gps'] = sorted(lk.loaded_kernels())\n"
        "out['same_object'] = gps._kernel is lk.gps_fix_kernel is lk.gps_fix_kernel\n"
        "out['dispatcher'] = type(lk.gps_fix_kernel).__name__\n"
        "print(json.dumps(out))\n"
    )
    out = _python(code)
    assert len(out["declared"]) >= 10 and "gps_fix_kernel" in out["declared"]
    assert out["at_import"] == []
    assert out["status"] == "completed" and out["after_unicycle"] == []
    assert out["after_gps"] == ["gps_fix_kernel"]
    assert out["same_object"] and out["dispatcher"] == "CPUDispatcher"


_CACHED = """\
import json, sys
import numpy as np
from testbed import loop_kernels as lk
rng = np.random.default_rng(17)
values = rng.normal(size=400) * 10.0 ** rng.uniform(-3, 3, size=400)
values[::37] = np.nan
index = rng.integers(0, 25, size=400)
out = np.full(25, -np.inf)
assert lk.scatter_max_kernel(out, index, values) == 0
a, b = rng.normal(size=(50, 3)) * 100, rng.normal(size=(50, 3)) * 100
norms = np.empty(50)
assert lk.difference_norms_kernel(a, b, norms) == 0
stats = {name: (sum(getattr(lk, name).stats.cache_hits.values()),
                sum(getattr(lk, name).stats.cache_misses.values()))
         for name in ("scatter_max_kernel", "difference_norms_kernel")}
print(json.dumps({"max": out.tobytes().hex(), "norms": norms.tobytes().hex(), "stats": stats,
                  "loaded": sorted(lk.loaded_kernels())}))
"""


def test_a_kernel_loaded_from_the_cache_computes_what_a_compiled_one_does(tmp_path):
    """Into an empty numba cache (``NUMBA_CACHE_DIR``), a first process compiles two kernels and
    stores them; a second loads both from the cache, compiles nothing, and returns the same bits,
    which are numpy's (``np.maximum.at``, the row norms of the difference)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    first = _python(_CACHED, env)
    second = _python(_CACHED, env)
    assert all(stat == [0, 1] for stat in first["stats"].values()), first["stats"]
    assert all(stat == [1, 0] for stat in second["stats"].values()), second["stats"]
    assert first["loaded"] == second["loaded"] == ["difference_norms_kernel", "scatter_max_kernel"]
    assert any(Path(tmp_path / "numba").rglob("*scatter_max_kernel*.nbc"))
    assert first["max"] == second["max"] and first["norms"] == second["norms"]
    rng = np.random.default_rng(17)  # the same draws, in numpy
    values = rng.normal(size=400) * 10.0 ** rng.uniform(-3, 3, size=400)
    values[::37] = np.nan
    index = rng.integers(0, 25, size=400)
    expected = np.full(25, -np.inf)
    with np.errstate(invalid="ignore"):  # the NaNs
        np.maximum.at(expected, index, values)
    a, b = rng.normal(size=(50, 3)) * 100, rng.normal(size=(50, 3)) * 100
    assert bytes.fromhex(first["max"]) == expected.tobytes()
    assert bytes.fromhex(first["norms"]) == row_norms(a - b).tobytes()


def test_an_unknown_name_is_an_attribute_error():
    from testbed import loop_kernels as lk

    try:
        lk.no_such_kernel  # noqa: B018
    except AttributeError as exc:
        assert "no_such_kernel" in str(exc)
    else:
        raise AssertionError("no AttributeError")
    assert "gps_fix_kernel" in dir(lk) and "gps_fix_kernel" in lk._KERNELS


def test_importing_the_kernel_modules_imports_neither_numba_nor_the_mavlink_dialect():
    """The kernels' modules declare their kernels without numba (it comes with the first
    compiled kernel), and the RC override codec builds its layout from pymavlink's dialect at
    its first frame, not at import; an interpreted kernel loaded and called imports no numba
    either."""
    code = (
        "import json, sys\n"
        "import numpy as np\n"
        "from testbed import arrays, loop_kernels\n"
        "from testbed.formation import law_kernel\n"
        "from testbed.plants import fleet_kernel\n"
        "from testbed.environment import wind_kernel\n"
        "from testbed.autopilot import rc_override\n"
        "out = {'numba': 'numba' in sys.modules,\n"
        "       'dialect': 'pymavlink.dialects.v20.common' in sys.modules}\n"
        "arrays.set_kernel_execution('python')\n"
        "a = np.ones((2, 3)); norms = np.empty(2)\n"
        "out['status'] = loop_kernels.difference_norms_kernel(a, a * 2, norms)\n"
        "out['norms'] = norms.tolist()\n"
        "out['numba_after'] = 'numba' in sys.modules\n"
        "frame = rc_override.RcOverrideEncoder(1).encode(1500, 1400, 1100)\n"
        "out['decoded'] = rc_override.RcOverrideDecoder(1).decode(frame).pitch_pwm\n"
        "out['dialect_after'] = 'pymavlink.dialects.v20.common' in sys.modules\n"
        "print(json.dumps(out))\n"
    )
    out = _python(code, {k: v for k, v in os.environ.items() if k != "TESTBED_KERNELS"})
    assert out["numba"] is False and out["dialect"] is False
    assert out["status"] == 0 and out["norms"] == [3**0.5, 3**0.5]
    assert out["numba_after"] is False
    assert out["decoded"] == 1400 and out["dialect_after"] is True
