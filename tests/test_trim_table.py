"""The shipped trim table (aircraft/trims.json, testbed.plants.jsbsim_aircraft.trim_table): every
shipped scenario starts from it without a trim search, and what it holds is what a search returns.

Bugs caught: a table written with rounded floats or with trims filed under the wrong key (a run
would start from another trim than a search gives: the entries are compared with fresh searches
bit for bit under the scipy and numpy the table recorded, to the stated physical tolerances of
``jsbsim_aircraft.trim_differences`` under others); a key built differently on reading than on
writing (every lookup misses: the shipped scenarios are assembled with the search disabled); a
lookup that ignores the model digest or the conditions of the stamp (an edited model, another
JSBSim or an edited search would start from a stale trim); a table refused for another scipy or
numpy, which are recorded as information only (``TRIM_TABLE_RECORDED``: CI installs the newest
ones, and every run would search again); a shipped scenario edited or added without the table
rewritten (when one fails, run ``python scripts/make_trim_table.py``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
from pathlib import Path

import pytest

from testbed.assembly.aircraft import fbwa_systems
from testbed.build import load_and_build
from testbed.plants import jsbsim_aircraft as ja
from testbed.runner import make_simulation

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted((ROOT / "scenarios").glob("*.yaml")) + sorted(
    (ROOT / "scenarios" / "regression").glob("*.yaml")
)


class _SearchedError(Exception):
    pass


@pytest.fixture()
def no_search(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any trim search raises; the process cache starts empty (only the table can answer)."""

    def search(self, airspeed_mps, altitude_m, settle_s=1.25):
        raise _SearchedError(f"trim searched at {airspeed_mps} m/s, {altitude_m} m")

    monkeypatch.setattr(ja, "_TRIMS", {})
    monkeypatch.setattr(ja.JSBSimAircraft, "trim", search)


TABLE = ja.aircraft_root() / ja.TRIM_TABLE_FILE


def _differing_libraries(data: dict) -> dict:
    """The recorded scipy / numpy versions that are not the installed ones, with a warning
    naming them (the test still passes: they are information, not conditions)."""
    differ = ja.trim_table_library_differences(data)
    if differ:
        said = ", ".join(f"{k} {rec} in the table, {inst} installed" for k, (rec, inst) in
                         differ.items())  # fmt: skip
        warnings.warn(f"{ja.TRIM_TABLE_FILE}: {said}: entries compared to tolerance", stacklevel=2)
    return differ


def test_the_table_is_for_this_installation():
    """Written under the installed JSBSim and the search's current code (the conditions), with
    the scipy and numpy it was computed with recorded; every entry is read."""
    data = json.loads(TABLE.read_text())
    stamp = ja.trim_search_stamp()
    assert stamp["search"] is not None
    assert set(stamp) == {*ja.TRIM_TABLE_CONDITIONS, *ja.TRIM_TABLE_RECORDED}
    conditions = {k: data[k] for k in ja.TRIM_TABLE_CONDITIONS}
    assert conditions == {k: stamp[k] for k in ja.TRIM_TABLE_CONDITIONS}, (
        "run python scripts/make_trim_table.py"
    )
    assert all(isinstance(data[k], str) for k in ja.TRIM_TABLE_RECORDED)
    _differing_libraries(data)
    assert len(ja.read_trim_table(TABLE)) == len(data["trims"])


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_scenario_starts_without_a_search(path: Path, no_search) -> None:
    built = load_and_build(str(path))  # its own duration: nothing is run
    if built.scenario.plant != "jsbsim":
        pytest.skip("no aircraft")
    try:
        make_simulation(built, keep_series=False)
    except _SearchedError as exc:
        pytest.fail(f"{path.name}: {exc} (not in aircraft/trims.json: run make_trim_table.py)")


@pytest.fixture(scope="module")
def searched() -> dict[tuple, ja.Trim]:
    """Every shipped scenario assembled with the table off: each trim searched afresh (about
    0.8 s each, once for the module), by key."""
    saved_table, saved_trims = ja._TABLE, ja._TRIMS
    ja._TABLE, ja._TRIMS = {}, {}
    try:
        for path in SHIPPED:
            built = load_and_build(str(path))
            if built.scenario.plant == "jsbsim":
                make_simulation(built, keep_series=False)
        return dict(ja._TRIMS)
    finally:
        ja._TABLE, ja._TRIMS = saved_table, saved_trims


def entry_problems(searched: dict, table: dict, differ: dict) -> list[str]:
    """What is wrong with ``table`` against the fresh searches: keys missing or extra, and
    entries that differ: in any bit when ``differ`` (the libraries that are not the recorded
    ones) is empty, beyond ``trim_differences``' tolerances when it is not."""
    problems = [f"not in the table: {k}" for k in searched.keys() - table.keys()]
    problems += [f"no shipped scenario asks for: {k}" for k in table.keys() - searched.keys()]
    for key in searched.keys() & table.keys():
        stored, fresh = table[key], searched[key]
        if differ:
            problems += [f"{key}: {line}" for line in ja.trim_differences(stored, fresh)]
        elif dataclasses.astuple(stored) != dataclasses.astuple(fresh):
            problems.append(f"{key}: table {stored}, search {fresh} (bit for bit)")
    return problems


def test_every_entry_is_what_the_shipped_scenarios_searches_return(searched) -> None:
    """The trims the shipped scenarios' searches return are the table's entries, the same keys,
    no more, no fewer, and the same bits (to tolerance, with a warning naming the versions, under
    another scipy or numpy than the recorded ones)."""
    data = json.loads(TABLE.read_text())
    differ = _differing_libraries(data)
    problems = entry_problems(searched, ja.read_trim_table(TABLE), differ)
    assert not problems, "\n".join(problems)


def _installed(monkeypatch: pytest.MonkeyPatch, **versions: str) -> None:
    """As if the distributions named were installed at these versions (the rest as they are)."""
    real = ja._installed_version
    monkeypatch.setattr(ja, "_installed_version", lambda name: versions.get(name) or real(name))


def _nudged(trim: ja.Trim, **steps: float) -> ja.Trim:
    """``trim`` with each named field moved by its step (a number) or one ulp up ("ulp")."""
    moved = {k: math.nextafter(getattr(trim, k), math.inf) if v == "ulp" else getattr(trim, k) + v
             for k, v in steps.items()}  # fmt: skip
    return dataclasses.replace(trim, **moved)


def test_under_the_recorded_libraries_one_bit_is_a_difference(searched, monkeypatch) -> None:
    """The bit-for-bit branch (the installed scipy and numpy monkeypatched to the table's): no
    library differs, the searches themselves pass, one ulp of one entry's bank does not."""
    data = json.loads(TABLE.read_text())
    _installed(monkeypatch, scipy=data["scipy"], numpy=data["numpy"])
    differ = ja.trim_table_library_differences(data)
    assert differ == {}
    assert entry_problems(searched, dict(searched), differ) == []
    key = next(iter(searched))
    for field in ("alpha", "phi", "throttle", "thrust_n"):
        nudged = {**searched, key: _nudged(searched[key], **{field: "ulp"})}
        (problem,) = entry_problems(searched, nudged, differ)
        assert "bit for bit" in problem, field


def test_under_other_libraries_the_table_is_used_and_compared_to_tolerance(
    searched, monkeypatch, tmp_path: Path
) -> None:
    """Another scipy and numpy installed (monkeypatched versions): the table is still read, the
    versions are named, and its entries are compared with the searches to the stated tolerances:
    a last-bit difference passes, 10 x a tolerance in an angle, a command or the thrust, a
    residual above the convergence limit or another airspeed do not; the conditions (JSBSim, the
    search) still refuse the table."""
    data = json.loads(TABLE.read_text())
    _installed(monkeypatch, scipy="0.0.0", numpy="0.0.0")
    differ = ja.trim_table_library_differences(data)
    assert differ == {"scipy": (data["scipy"], "0.0.0"), "numpy": (data["numpy"], "0.0.0")}
    table = ja.read_trim_table(TABLE)
    assert len(table) == len(data["trims"])  # used, not searched again
    with pytest.warns(UserWarning, match="scipy .* in the table, 0.0.0 installed"):
        assert entry_problems(searched, table, _differing_libraries(data)) == []
    key = next(iter(table))
    ok = _nudged(table[key], alpha="ulp", throttle=0.1 * ja.TRIM_COMMAND_TOL,
                 phi=-0.1 * ja.TRIM_ANGLE_TOL_RAD, thrust_n=0.1 * ja.TRIM_THRUST_TOL_N)  # fmt: skip
    assert entry_problems(searched, {**table, key: ok}, differ) == []
    angle, command = ja.TRIM_ANGLE_TOL_RAD, ja.TRIM_COMMAND_TOL
    thrust, residual = ja.TRIM_THRUST_TOL_N, ja.TRIM_RESIDUAL_MAX
    for field, step in [("alpha", 10 * angle), ("beta", -10 * angle), ("phi", 10 * angle),
                        ("elevator", 10 * command), ("aileron", -10 * command),
                        ("throttle", 10 * command), ("thrust_n", 10 * thrust),
                        ("residual", 10 * residual), ("airspeed_mps", 1e-9)]:  # fmt: skip
        (problem,) = entry_problems(searched, {**table, key: _nudged(table[key], **{field: step})},
                                    differ)  # fmt: skip
        assert problem.startswith(f"{key}: {field}"), problem
    nan = dataclasses.replace(table[key], alpha=math.nan)
    assert entry_problems(searched, {**table, key: nan}, differ)
    missing = dict(table)
    del missing[key]
    assert entry_problems(searched, missing, differ) == [f"not in the table: {key}"]
    for field in ja.TRIM_TABLE_CONDITIONS:
        (tmp_path / "stamp.json").write_text(json.dumps(dict(data, **{field: "0.0.0"})))
        assert ja.read_trim_table(tmp_path / "stamp.json") == {}, field


def test_an_entry_is_used_only_under_its_digest_and_stamp(tmp_path: Path, monkeypatch) -> None:
    path = ja.aircraft_root() / ja.TRIM_TABLE_FILE
    data = json.loads(path.read_text())
    key = next(iter(ja.read_trim_table(path)))
    monkeypatch.setattr(ja, "_TRIMS", {})
    searched = []
    real = ja.JSBSimAircraft.trim
    monkeypatch.setattr(
        ja.JSBSimAircraft, "trim", lambda self, *a: searched.append(a) or real(self, *a)
    )
    other = json.loads(json.dumps(data))
    for entry in other["trims"]:
        entry["key"]["model_digest"] = "0" * 64  # as if the model had been edited
    (tmp_path / "digest.json").write_text(json.dumps(other))
    assert key not in ja.read_trim_table(tmp_path / "digest.json")
    for field in ("jsbsim", "search"):
        other = dict(data, **{field: "0.0.0"})  # another JSBSim, or an edited search
        (tmp_path / "stamp.json").write_text(json.dumps(other))
        assert ja.read_trim_table(tmp_path / "stamp.json") == {}, field
    for field in ("scipy", "numpy"):  # recorded, not conditions: the table is still used
        other = dict(data, **{field: "0.0.0"})
        (tmp_path / "stamp.json").write_text(json.dumps(other))
        assert ja.read_trim_table(tmp_path / "stamp.json") == ja.read_trim_table(path), field
    (tmp_path / "broken.json").write_text('{"jsbsim": "1", "trims": [{"key": ')
    assert ja.read_trim_table(tmp_path / "broken.json") == {}
    # an aircraft of the paper scenario (its systems and step): the real table answers, a table
    # whose entries carry other digests does not
    built = load_and_build("paper_2019_rectangle")
    origin = ja.Origin(key[1], key[2], key[3])
    a = ja.JSBSimAircraft("skywalker_x8", built.scenario.dt_s, 1, origin,
                          systems=fbwa_systems(built.scenario))  # fmt: skip
    shipped = ja.read_trim_table(path)
    keys = [k for k in shipped if k[0] == ja.model_digest(a)]
    assert keys, "the paper's followers' model has entries"
    speed, altitude, settle = keys[0][4:]
    monkeypatch.setattr(ja, "_TABLE", shipped)
    assert ja.cached_trim(a, speed, altitude, settle) is shipped[keys[0]]
    assert searched == []
    monkeypatch.setattr(ja, "_TRIMS", {})
    monkeypatch.setattr(ja, "_TABLE", ja.read_trim_table(tmp_path / "digest.json"))
    ja.cached_trim(a, speed, altitude, settle)
    assert len(searched) == 1
