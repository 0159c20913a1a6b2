"""The fleet steps each aircraft's stretch back to back (``order="aircraft"``, the default) and
gets what stepping every aircraft tick by tick (``order="tick"``) gets: the same trajectories
(real JSBSim flights, JSBSim's own Dryden turbulence included, whose random draws would show any
state the FDMs share), and the same end of a stretch that meets a failure (the step it stops on,
the aircraft named, its status and contact), checked against the tick-by-tick loop over random
scripted failures, several aircraft failing in one stretch, in any order.

Bugs these catch: a shared state between FDMs that makes the order matter; the aircraft stepped
first to last (the status check then reads an aircraft that ran past the failing step); later
aircraft not stopped at the earliest failure; a NaN height above ground that the full status
check lets through (the stretch could not then stop consistently)."""

from __future__ import annotations

import math
import random
from types import SimpleNamespace

import numpy as np
import pytest

from testbed.build import load_and_build
from testbed.geodesy import Origin
from testbed.plants.aircraft_fleet import AircraftFleet
from testbed.plants.jsbsim_aircraft import STATUS_KEYS, flight_status
from testbed.runner import make_simulation
from testbed.units import FT

# -- real flights ---------------------------------------------------------------------------


def _fly(scenario: str, sets: list[str], order: str):
    built = load_and_build(scenario, sets, duration_s=8.0)
    sim, rec = make_simulation(built, keep_series=True)
    assert isinstance(sim.plant, AircraftFleet)
    sim.plant.order = order
    result = sim.run()
    finals = [a.state() for a in sim.plant.aircraft]
    return result, rec, finals


@pytest.mark.parametrize(
    ("scenario", "sets"),
    [
        ("paper_2019_rectangle", []),
        ("paper_2019_rectangle", ["environment.wind.turbulence={level: light, model: dryden}"]),
        ("x8_four_follower_v", []),
    ],
    ids=["paper", "paper-dryden", "five-aircraft"],
)
def test_both_orders_fly_the_same_bits(scenario: str, sets: list[str]) -> None:
    (res_a, rec_a, fin_a), (res_t, rec_t, fin_t) = (
        _fly(scenario, sets, o) for o in ("aircraft", "tick")
    )
    assert res_a == res_t and res_a.status == "completed"
    for name in ("q", "s", "q_g", "s_d", "u", "leader_euler"):
        assert np.array_equal(getattr(rec_a, name), getattr(rec_t, name), equal_nan=True), name
    assert rec_a.extra.keys() == rec_t.extra.keys() and rec_a.extra  # wind, estimates, ages
    for name in rec_a.extra:
        assert np.array_equal(rec_a.extra[name], rec_t.extra[name], equal_nan=True), name
    for a, t in zip(fin_a, fin_t, strict=True):
        for field in ("position_m", "velocity_mps", "euler_rad", "rates_rps"):
            assert np.array_equal(getattr(a, field), getattr(t, field)), field


# -- scripted failures ----------------------------------------------------------------------

HEALTHY = {
    "lat": 38.0, "lon": -84.6, "h": 1300.0, "vn": 50.0, "ve": 0.0, "vd": 0.0, "phi": 0.0,
    "theta": 0.05, "psi": 0.0, "p": 0.0, "q": 0.0, "r": 0.0, "vt": 55.0, "alpha": 0.05,
    "beta": 0.0, "h_agl": 300.0, "wow": 0.0,
}  # fmt: skip


class Scripted:
    """An aircraft whose properties follow a script: ``rows[k]`` is what it reads after k steps
    (the fleet's interface of :class:`~testbed.plants.jsbsim_aircraft.JSBSimAircraft`)."""

    origin = Origin(38.0, -84.6, 300.0)

    def __init__(self, rows: list[dict[str, float]]) -> None:
        self.rows = rows
        self.k = 0
        self.fdm = SimpleNamespace(run=self._run)

    def _run(self) -> bool:
        self.k += 1
        return True

    def getter(self, key: str):
        return lambda: self.rows[self.k][key]

    def command_setters(self):
        return [lambda value: None] * 3

    def system_nodes(self, names):
        return None

    def status(self) -> str | None:
        return flight_status([self.rows[self.k][key] for key in STATUS_KEYS], self.contact)

    def contact(self) -> tuple[float, float, float]:
        row = self.rows[self.k]
        return FT * row["vd"], row["phi"], row["theta"]


def _script(rng: random.Random, steps: int) -> list[dict[str, float]]:
    """``steps`` + 1 rows: healthy, with at most a few events at random steps: ground contact
    (gentle or not, through the height or the wheels), a NaN in a status value (the height
    above ground included), an attitude or airspeed out of limits for a few steps."""
    rows = [dict(HEALTHY) for _ in range(steps + 1)]
    for _ in range(rng.choice((0, 0, 1, 1, 2, 3))):
        start = rng.randint(1, steps)
        event = rng.choice(("ground", "wheels", "nan", "pitch", "slow", "roll_rate"))
        end = steps + 1 if event in ("ground", "wheels", "nan") else rng.randint(start, steps + 1)
        for row in rows[start:end]:
            if event in ("ground", "wheels"):
                row["h_agl" if event == "ground" else "wow"] = (
                    rng.choice((0.0, -0.5)) if event == "ground" else 1.0
                )
                row["vd"] = rng.choice((2.0, 40.0))
                row["phi"] = rng.choice((0.1, 0.9))
            elif event == "nan":
                row[rng.choice((*STATUS_KEYS[:7], "h_agl"))] = math.nan
            elif event == "pitch":
                row["theta"] = 1.6
            elif event == "slow":
                row["vt"] = 5.0
            else:
                row["p"] = 25.0
    return rows


def _advance(scripts, steps: int, order: str, frozen: tuple[int, ...]):
    aircraft = [Scripted(rows) for rows in scripts]
    fleet = AircraftFleet(aircraft, kernels="numpy", order=order)
    for k in frozen:
        fleet.freeze(k)
    done, status = fleet.advance(1 / 120, steps, {})
    return done, status, fleet.failed, fleet.impact, [a.k for a in aircraft]


def test_a_failure_ends_the_stretch_as_tick_by_tick_stepping_does() -> None:
    rng = random.Random(20261218)
    failures = 0
    for case in range(3000):
        n, steps = rng.randint(1, 7), rng.choice((1, 2, 6, 12))
        scripts = [_script(rng, steps) for _ in range(n)]
        frozen = tuple(k for k in range(n) if n > 1 and rng.random() < 0.15)
        by_aircraft = _advance(scripts, steps, "aircraft", frozen)
        tick = _advance(scripts, steps, "tick", frozen)
        assert by_aircraft[:4] == tick[:4], (case, by_aircraft, tick)
        done, status, failed = tick[:3]
        if status is None:
            assert done == steps and by_aircraft[4] == tick[4]
            continue
        failures += 1
        # tick by tick every live aircraft stands at the failing step; by aircraft, every one
        # up to the one named does (those after it may have run on: nothing reads them again)
        live = [k for k in range(n) if k not in frozen]
        assert [tick[4][k] for k in live] == [done] * len(live)
        assert [by_aircraft[4][k] for k in live if k <= failed[0]] == [
            done for k in live if k <= failed[0]
        ]
    assert failures > 1000  # the failing stretches are most of the cases, not a few


def test_a_nan_height_above_ground_is_diverged() -> None:
    values = [38.0, -84.6, 1300.0, 55.0, 0.0, 0.05, 0.0, 0.0, math.nan]
    assert flight_status(values, lambda: (0.0, 0.0, 0.0)) == "diverged"
