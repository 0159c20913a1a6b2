"""The shipped trim table (aircraft/trims.json, testbed.plants.jsbsim_aircraft.trim_table): every
shipped scenario starts from it without a trim search, and what it holds is what a search returns.

Bugs caught: a table written with rounded floats or with trims filed under the wrong key (a run
would start from another trim than a search gives: the entries are compared with fresh searches
bit for bit); a key built differently on reading than on writing (every lookup misses: the
shipped scenarios are assembled with the search disabled); a lookup that ignores the model
digest or the stamp (an edited model, another JSBSim, scipy or numpy, or an edited search would
start from a stale trim);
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


def test_the_table_is_for_this_installation():
    """Written under the installed JSBSim, scipy and numpy and the search's current code."""
    data = json.loads((ja.aircraft_root() / ja.TRIM_TABLE_FILE).read_text())
    stamp = ja.trim_search_stamp()
    assert stamp["search"] is not None
    assert {k: data[k] for k in stamp} == stamp, "run python scripts/make_trim_table.py"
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


def test_every_entry_is_what_the_shipped_scenarios_searches_return(monkeypatch) -> None:
    """Every shipped scenario assembled with the table off (each trim searched afresh): the
    trims searched are the table's entries, the same keys and the same bits, no more, no fewer."""
    monkeypatch.setattr(ja, "_TABLE", {})
    monkeypatch.setattr(ja, "_TRIMS", {})
    for path in SHIPPED:
        built = load_and_build(str(path))
        if built.scenario.plant == "jsbsim":
            make_simulation(built, keep_series=False)
    assert ja._TRIMS == ja.read_trim_table(ja.aircraft_root() / ja.TRIM_TABLE_FILE)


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
    for field in ("jsbsim", "scipy", "numpy", "search"):
        other = dict(data, **{field: "0.0.0"})  # another library, or an edited search
        (tmp_path / "stamp.json").write_text(json.dumps(other))
        assert ja.read_trim_table(tmp_path / "stamp.json") == {}, field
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
