"""The process's trim cache (testbed.plants.jsbsim_aircraft.cached_trim) and the turbulence
amplitude cache: a run's start and field never depend on what the process computed before.

Bugs caught: a cache key that leaves out the altitude or the speed (a second trim returns the
first one's answer); a trim computed on the aircraft being started (it then carries the search in
its FDM state and clock); a cached spectrum that is not the one a fresh synthesis computes; a
batch worker whose second run differs from a fresh process's run of the same scenario.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from testbed.geodesy import Origin
from testbed.plants import jsbsim_aircraft as ja

ORIGIN = Origin(38.05, -84.60, 300.0)


@pytest.fixture()
def empty_cache(monkeypatch: pytest.MonkeyPatch) -> None:
    """No trim remembered and no shipped table: every trim is searched."""
    monkeypatch.setattr(ja, "_TRIMS", {})
    monkeypatch.setattr(ja, "_TABLE", {})


def test_cached_trim_is_a_fresh_trim_and_leaves_the_aircraft_unstepped(empty_cache) -> None:
    a = ja.JSBSimAircraft("skywalker_x8", 1 / 120, seed=7, origin=ORIGIN)
    trim = ja.cached_trim(a, 18.0, 400.0)
    # the aircraft handed in is the one to start: not a step of the trim's search ran on it
    assert a.fdm.get_sim_time() == 0.0
    fresh = ja.JSBSimAircraft("skywalker_x8", 1 / 120, seed=3, origin=ORIGIN).trim(18.0, 400.0)
    assert trim == fresh  # bit for bit: the seed does not enter a trim in calm air
    assert trim.residual < 1e-6
    b = ja.JSBSimAircraft("skywalker_x8", 1 / 120, seed=8, origin=ORIGIN)
    assert ja.cached_trim(b, 18.0, 400.0) is trim  # remembered, not searched again
    assert len(ja._TRIMS) == 1


def test_cache_key_separates_speed_and_altitude(empty_cache) -> None:
    a = ja.JSBSimAircraft("skywalker_x8", 1 / 120, seed=1, origin=ORIGIN)
    base = ja.cached_trim(a, 18.0, 400.0)
    higher = ja.cached_trim(a, 18.0, 1400.0)
    faster = ja.cached_trim(a, 22.0, 400.0)
    # thinner air needs more alpha at the same true airspeed; faster flight needs less
    assert higher.alpha > base.alpha
    assert faster.alpha < base.alpha
    assert len(ja._TRIMS) == 3


def test_turbulence_amplitudes_cached_equal_fresh(monkeypatch: pytest.MonkeyPatch) -> None:
    from testbed.environment import turbulence as tu

    monkeypatch.setattr(tu, "_AMPLITUDES", {})
    monkeypatch.setattr(tu, "MAX_FIELD_BYTES", 0)  # no field kept: every call synthesises
    args = (tu.transverse_correlation, 100.0, 1.5, 64, 8.0)
    first = tu._synthesise(*args, np.random.default_rng(5))
    assert len(tu._AMPLITUDES) == 1
    again = tu._synthesise(*args, np.random.default_rng(5))  # from the cache
    monkeypatch.setattr(tu, "_AMPLITUDES", {})
    fresh = tu._synthesise(*args, np.random.default_rng(5))
    assert np.array_equal(again[0], fresh[0]) and again[1] == fresh[1]
    assert np.array_equal(first[0], fresh[0])
    other = tu._synthesise(tu.transverse_correlation, 100.0, 3.0, 64, 8.0,
                           np.random.default_rng(5))  # fmt: skip
    assert np.allclose(other[0], 2.0 * fresh[0], rtol=1e-12)  # sigma is in the key


def test_turbulence_fields_remembered_by_generator_state(monkeypatch: pytest.MonkeyPatch) -> None:
    """A field synthesised again from a generator in the same state is the one kept (not drawn
    again), equal to a fresh synthesis, and leaves the generator where the draws leave it; a
    generator in another state, or another intensity, is not served the kept field; the kept
    fields stay within MAX_FIELD_BYTES."""
    from testbed.environment import turbulence as tu

    monkeypatch.setattr(tu, "_FIELDS", {})
    args = (tu.transverse_correlation, 100.0, 1.5, 64, 8.0)
    first_rng = np.random.default_rng(5)
    first = tu._synthesise(*args, first_rng)
    hit_rng = np.random.default_rng(5)
    hit = tu._synthesise(*args, hit_rng)
    assert hit[0] is first[0]  # the kept field, not drawn again
    assert hit_rng.standard_normal(4).tolist() == first_rng.standard_normal(4).tolist()
    monkeypatch.setattr(tu, "_FIELDS", {})
    fresh = tu._synthesise(*args, np.random.default_rng(5))
    assert np.array_equal(hit[0], fresh[0]) and hit[1] == fresh[1]
    other_seed = tu._synthesise(*args, np.random.default_rng(6))
    assert not np.array_equal(other_seed[0], fresh[0])
    moved = np.random.default_rng(5)
    moved.standard_normal()  # the same seed one draw on: another state
    assert not np.array_equal(tu._synthesise(*args, moved)[0], fresh[0])
    louder = tu._synthesise(tu.transverse_correlation, 100.0, 3.0, 64, 8.0,
                            np.random.default_rng(5))  # fmt: skip
    assert np.allclose(louder[0], 2.0 * fresh[0], rtol=1e-12)  # sigma is in the key
    monkeypatch.setattr(tu, "MAX_FIELD_BYTES", 2 * fresh[0].nbytes)
    for seed in range(10, 14):
        tu._synthesise(*args, np.random.default_rng(seed))
    assert sum(f.nbytes for f, _, _ in tu._FIELDS.values()) <= 2 * fresh[0].nbytes
    assert len(tu._FIELDS) == 2  # the two most recent


def test_second_run_of_a_process_equals_a_fresh_process(tmp_path: Path) -> None:
    """A worker that ran another scenario (other trims, another field) first, then the paper
    scenario twice (the second run takes the turbulence field the first one synthesised), writes
    the paper run a fresh ``testbed run`` process writes, byte for byte."""
    from testbed.batch.runner import Job, run_job
    from testbed.batch.sweep import RunSpec
    from testbed.environment import turbulence as tu

    def job(name: str, seed: int, *overrides: str) -> Job:
        sc = "paper_2019_rectangle"
        spec = RunSpec(name, sc, sc, seed, ("duration_s=3", *overrides), {}, 0)
        return Job(spec, str(tmp_path / name), "none")

    # every aircraft of the first run at another height: other trims, cached first
    run_job(
        job(
            "other",
            4,
            "agents.uav1.initial.position_m=[-380, -150, -140]",
            "agents.uav2.initial.position_m=[-340, -250, -60]",
            "leader.path.altitude_m=130",
        )
    )
    run_job(job("paper_first", 2))
    kept = len(tu._FIELDS)
    run_job(job("paper", 2))
    assert len(tu._FIELDS) == kept  # its three components were served, none synthesised
    subprocess.run(
        [sys.executable, "-m", "testbed", "run", "paper_2019_rectangle", "--seed", "2",
         "--duration", "3", "--no-rrd", "--no-tlog", "--quiet", "--out", str(tmp_path / "fresh")],
        check=True, capture_output=True,
    )  # fmt: skip
    fresh = json.loads((tmp_path / "fresh" / "summary.json").read_text())
    in_worker = json.loads((tmp_path / "paper" / "summary.json").read_text())
    assert in_worker["agents"] == fresh["agents"]
    assert in_worker["formation"] == fresh["formation"]
    a = (tmp_path / "paper" / "timeseries.parquet").read_bytes()
    b = (tmp_path / "fresh" / "timeseries.parquet").read_bytes()
    assert a == b
