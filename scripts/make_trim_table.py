"""Write ``aircraft/trims.json``: every trim the shipped scenarios ask for, computed here.

    python scripts/make_trim_table.py [--check]

Each shipped scenario (``scenarios/*.yaml`` and ``scenarios/regression/*.yaml``) is assembled as
``testbed run`` assembles it, with the table switched off, so each of its aircraft's trims is
searched (:func:`testbed.plants.jsbsim_aircraft.cached_trim`, about 0.8 s each); the file then
holds every trim under its key and the JSBSim version. A run then looks its trims up instead of
searching; a key the file lacks (another speed, altitude, origin, model or JSBSim) is searched
as before. The file also records what else a trim's bits depend on (``trim_search_stamp``): the
JSBSim version and a digest of the search's code, under which alone the file is used
(``TRIM_TABLE_CONDITIONS``), and the scipy and numpy versions, recorded as information
(``TRIM_TABLE_RECORDED``: another version may end a search a few bits away, within its
convergence; the table then keeps every installation on the same start). Rerun this after
changing a model, the FBWA system, a shipped scenario's initial state, the trim search or
JSBSim: tests/test_trim_table.py fails when the file's JSBSim or search digest is not this
installation's, or its entries are not what the shipped scenarios' searches return (bit for
bit under the recorded scipy and numpy, to ``trim_differences``' tolerances under others).

``--check`` writes nothing: it says which trims the shipped scenarios ask for are missing from
the file and whether every entry equals a fresh search (bit for bit, or to tolerance with the
versions that differ named, as the test; exit 1 when not).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

from testbed.build import load_and_build
from testbed.plants import jsbsim_aircraft as ja
from testbed.runner import make_simulation

ROOT = Path(__file__).resolve().parents[1]


def shipped_scenarios() -> list[Path]:
    """The scenario files whose trims the table holds."""
    return sorted((ROOT / "scenarios").glob("*.yaml")) + sorted(
        (ROOT / "scenarios" / "regression").glob("*.yaml")
    )


def searched_trims(files: list[Path]) -> dict[tuple, ja.Trim]:
    """Every trim the aircraft of ``files`` start from, each searched afresh in this process."""
    saved_table, saved_trims = ja._TABLE, dict(ja._TRIMS)
    ja._TABLE, ja._TRIMS = {}, {}
    try:
        for path in files:
            built = load_and_build(str(path))
            if built.scenario.plant == "jsbsim":
                make_simulation(built, keep_series=False)
        return dict(ja._TRIMS)
    finally:
        ja._TABLE, ja._TRIMS = saved_table, saved_trims


def table_json(trims: dict[tuple, ja.Trim]) -> dict:
    """The file's content for ``trims``, entries in key order."""
    entries = [
        {"key": dict(zip(ja.TRIM_KEY_FIELDS, key, strict=True)), "trim": asdict(trim)}
        for key, trim in sorted(trims.items())
    ]
    return {**ja.trim_search_stamp(), "trims": entries}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare, write nothing")
    args = parser.parse_args()
    path = ja.aircraft_root() / ja.TRIM_TABLE_FILE
    trims = searched_trims(shipped_scenarios())
    if args.check:
        stored = ja.read_trim_table(path)
        try:
            libraries = ja.trim_table_library_differences(json.loads(path.read_text()))
        except (OSError, ValueError):
            libraries = {}
        missing = [k for k in trims if k not in stored]
        if libraries:
            said = ", ".join(f"{k} {rec} recorded, {inst} installed"
                             for k, (rec, inst) in libraries.items())  # fmt: skip
            print(f"{said}: entries compared to tolerance (jsbsim_aircraft.trim_differences)")
            differ = [k for k in trims if k in stored and ja.trim_differences(stored[k], trims[k])]
        else:
            differ = [k for k in trims if k in stored and stored[k] != trims[k]]
        print(f"{len(trims)} trims asked for, {len(missing)} missing, {len(differ)} differ")
        return 1 if missing or differ else 0
    path.write_text(json.dumps(table_json(trims), indent=1) + "\n")
    print(f"wrote {path}: {len(trims)} trims")
    return 0


if __name__ == "__main__":
    sys.exit(main())
