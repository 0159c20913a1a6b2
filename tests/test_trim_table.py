"""The shipped trim table (aircraft/trims.json, testbed.plants.jsbsim_aircraft.trim_table): every
shipped scenario starts from it without a trim search, and what it holds is what a search returns.

Bugs caught: a table written with rounded floats or with trims filed under the wrong key (a run
would start from another trim than a search gives: the entries are compared with fresh searches
bit for bit); a key built differently on reading than on writing (every lookup misses: the
shipped scenarios are assembled with the search disabled); a lookup that ignores the model
digest or the JSBSim version (an edited model or another JSBSim would start from a stale trim);
a shipped scenario edited or added without the table rewritten (when one fails, run
``python scripts/make_trim_table.py``).
"""

from __future__ import annotations

import json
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


def test_the_table_is_for_the_installed_jsbsim():
    data = json.loads((ja.aircraft_root() / ja.TRIM_TABLE_FILE).read_text())
    assert data["jsbsim"] == ja._jsbsim_version(), "JSBSim changed: run make_trim_table.py"
    assert len(ja.read_trim_table(ja.aircraft_root() / ja.TRIM_TABLE_FILE)) == len(data["trims"])


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_scenario_starts_without_a_search(path: Path, no_search) -> None:
    built = load_and_build(str(path))  # its own duration: nothing is run
    if built.scenario.plant != "jsbsim":
        pytest.skip("no aircraft")
    try:
        make_simulation(built, keep_series=False)
    except _SearchedError as exc:
        pytest.fail(f"{path.name}: {exc} (not in aircraft/trims.json: run make_trim_table.py)")


def test_the_default_scenarios_entries_equal_fresh_searches(monkeypatch) -> None:
    """The paper scenario's three trims (leader at 400 m, followers at 390 and 410 m above sea
    level), looked up in the table, and the same three searched afresh: equal bit for bit."""
    built = load_and_build("paper_2019_rectangle", duration_s=1.0)
    monkeypatch.setattr(ja, "_TRIMS", {})
    make_simulation(built, keep_series=False)
    looked_up = dict(ja._TRIMS)
    assert len(looked_up) == 3
    table = ja.trim_table()
    for key, trim in looked_up.items():
        assert table[key] is trim  # it came from the table
        _, lat, lon, alt0, speed, altitude, settle = key
        fresh = ja.JSBSimAircraft(
            "skywalker_x8", built.scenario.dt_s, 0, ja.Origin(lat, lon, alt0),
            systems=fbwa_systems(built.scenario),
        ).trim(speed, altitude, settle)  # fmt: skip
        assert fresh == trim


def test_an_entry_is_used_only_under_its_digest_and_jsbsim(tmp_path: Path, monkeypatch) -> None:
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
    other = dict(data, jsbsim="0.0.0")
    (tmp_path / "version.json").write_text(json.dumps(other))
    assert ja.read_trim_table(tmp_path / "version.json") == {}
    (tmp_path / "broken.json").write_text('{"jsbsim": "1", "trims": [{"key": ')
    assert ja.read_trim_table(tmp_path / "broken.json") == {}
    # an aircraft whose model digest is not the table's is searched, the table's is not
    monkeypatch.setattr(ja, "_TABLE", ja.read_trim_table(tmp_path / "digest.json"))
    origin = ja.Origin(key[1], key[2], key[3])
    a = ja.JSBSimAircraft("skywalker_x8", 1 / 120, 1, origin)
    ja.cached_trim(a, key[4], key[5], key[6])
    assert len(searched) == 1
