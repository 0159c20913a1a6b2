"""Write ``aircraft/known_good.json``: each shipped model loaded in JSBSim (with every property
the adapter uses) and, when it loads, its digest, with the JSBSim version it loaded under.

    python scripts/known_good_aircraft.py

``testbed validate`` then skips loading a shipped model whose files still have that digest
under that JSBSim (testbed.plants.jsbsim_aircraft.check_loads), so it starts no JSBSim;
tests/test_startup.py fails when the file is out of date (a model edited, JSBSim upgraded).
"""

from __future__ import annotations

import json

from testbed.plants.jsbsim_aircraft import (
    KNOWN_GOOD_FILE,
    JSBSimAircraft,
    _jsbsim_version,
    aircraft_root,
    available_aircraft,
    load_digest,
)


def manifest() -> dict:
    """The manifest for the shipped models as they are now (each one loaded to prove it)."""
    models = {}
    for name in available_aircraft():
        JSBSimAircraft(name)  # raises AircraftError for a model that does not load
        models[name] = load_digest(name)
    return {"jsbsim": _jsbsim_version(), "models": models}


if __name__ == "__main__":
    path = aircraft_root() / KNOWN_GOOD_FILE
    path.write_text(json.dumps(manifest(), indent=2, sort_keys=True) + "\n")
    print(f"wrote {path}")
