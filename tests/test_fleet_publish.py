"""AircraftFleet.publish: the compiled kernel (testbed/plants/fleet_kernel.py) against the numpy
code it replaces, and both against the per-aircraft JSBSimAircraft.state/status they stand for.

No JSBSim here: the aircraft are JSBSimAircraft's own reading methods over property nodes whose
values the test sets, so every branch of the flying check can be put exactly on its limit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from testbed import bus as keys
from testbed.geodesy import Origin
from testbed.plants.aircraft_fleet import _PUBLISH_KEYS, AircraftFleet
from testbed.plants.jsbsim_aircraft import READ, JSBSimAircraft
from testbed.units import FT

ORIGIN = Origin(38.05, -84.60, 300.0)


class Node:
    """A property node: get_double_value / set_double_value of one float."""

    def __init__(self, value: float = 0.0) -> None:
        self.value = value

    def get_double_value(self) -> float:
        return self.value

    def set_double_value(self, value: float) -> None:
        self.value = value


class FakeAircraft:
    """JSBSimAircraft's reading methods (getter, state, status, contact) over settable nodes."""

    getter = JSBSimAircraft.getter
    state = JSBSimAircraft.state
    status = JSBSimAircraft.status
    contact = JSBSimAircraft.contact
    command_setters = JSBSimAircraft.command_setters

    def __init__(self, values: dict[str, float], origin: Origin = ORIGIN) -> None:
        self.origin = origin
        self.fdm = self  # the fleet binds fdm.run, never called here
        self._read = {k: Node(values.get(k, 0.0)) for k in READ}
        self._cmd = [Node(), Node(), Node()]

    def system_nodes(self, names):
        return None

    def run(self) -> bool:
        raise AssertionError("publish never steps")

    def set(self, **values: float) -> None:
        for k, v in values.items():
            self._read[k].value = v


def flying_values(rng: np.random.Generator, origin: Origin = ORIGIN) -> dict[str, float]:
    """A random state well inside every limit (JSBSim units: deg, m, ft/s, rad, rad/s, ft)."""
    return {
        "lat": origin.lat_deg + rng.uniform(-0.01, 0.01),
        "lon": origin.lon_deg + rng.uniform(-0.01, 0.01),
        "h": origin.alt_m + rng.uniform(20.0, 200.0),
        "vn": rng.uniform(-60, 60), "ve": rng.uniform(-60, 60), "vd": rng.uniform(-10, 10),
        "phi": rng.uniform(-1, 1), "theta": rng.uniform(-0.5, 0.5), "psi": rng.uniform(-3, 3),
        "p": rng.uniform(-2, 2), "q": rng.uniform(-2, 2), "r": rng.uniform(-2, 2),
        "vt": rng.uniform(40, 80), "alpha": rng.uniform(-0.1, 0.2), "beta": rng.uniform(-.1, .1),
        "h_agl": rng.uniform(60.0, 600.0), "wow": 0.0,
    }  # fmt: skip


def fleets(aircraft: list[FakeAircraft]) -> tuple[AircraftFleet, AircraftFleet]:
    return AircraftFleet(aircraft, kernels="kernel"), AircraftFleet(aircraft, kernels="numpy")


def published(fleet: AircraftFleet) -> tuple[str | None, object]:
    bus: dict = {}
    status = fleet.publish(0.0, bus)
    return status, bus.get(keys.AIRCRAFT)


def kernel_flag(fleet: AircraftFleet) -> int:
    """The publish kernel's own verdict on the fleet's current values (1: every aircraft flying
    or frozen): it decides whether the per-aircraft check runs, so it must be exact, not only
    safe (a stricter one would cost a check of every aircraft at every publish)."""
    n = len(fleet.aircraft)
    raw = np.array([g() for g in fleet._getters]).reshape(n, -1)
    out = np.empty((n, 3)), np.empty((n, 3)), np.empty(n)
    return fleet._kernel(raw, fleet._origin, fleet.frozen, *out)


FIELDS = ("position_m", "velocity_mps", "euler_rad", "rates_rps", "airspeed_mps", "alpha_rad",
          "beta_rad")  # fmt: skip


def assert_same_state(a, b) -> None:
    """The same bits in arrays of the same shapes and layouts (views stay views)."""
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape and x.strides == y.strides, name
        assert x.flags.c_contiguous == y.flags.c_contiguous, name
        assert (x.base is None) == (y.base is None), name
        assert x.tobytes() == y.tobytes(), name


def test_the_publish_kernel_is_the_numpy_code_bit_for_bit():
    rng = np.random.default_rng(17)
    for n in (1, 2, 3, 7):
        for _ in range(20):
            # origins of their own too: every aircraft converts about its own
            origins = [Origin(rng.uniform(-60, 60), rng.uniform(-180, 180), rng.uniform(0, 2e3))
                       for _ in range(n)]  # fmt: skip
            aircraft = [FakeAircraft(flying_values(rng, o), o) for o in origins]
            kernel, numpy_ = fleets(aircraft)
            assert kernel._kernel is not None and numpy_._kernel is None
            (s1, st1), (s2, st2) = published(kernel), published(numpy_)
            assert s1 is None and s2 is None
            assert_same_state(st1, st2)


def test_published_rows_are_each_aircraft_s_own_state():
    # Origin.to_ned in scalar math, per aircraft: an independent statement of the conversion
    rng = np.random.default_rng(3)
    aircraft = [FakeAircraft(flying_values(rng)) for _ in range(4)]
    for fleet in fleets(aircraft):
        _, st = published(fleet)
        for k, a in enumerate(aircraft):
            one = a.state()
            for name in FIELDS:
                got, want = np.asarray(getattr(st, name)[k]), np.asarray(getattr(one, name))
                assert got.tobytes() == want.tobytes(), (k, name)
        # and the physics of it: 0.001 deg of latitude north is about 111 m
        a = aircraft[0]
        a.set(lat=ORIGIN.lat_deg + 0.001, lon=ORIGIN.lon_deg, h=ORIGIN.alt_m + 50.0, vn=10.0)
        _, st = published(fleet)
        assert st.position_m[0, 0] == pytest.approx(111.0, abs=0.3)
        assert st.position_m[0, 1] == 0.0 and st.position_m[0, 2] == -50.0
        assert st.velocity_mps[0, 0] == 10.0 * FT


def _limits() -> list[tuple[str, dict[str, float]]]:
    """States on and just past each limit of the flying check, and non-finite ones."""
    theta_max = math.radians(85)
    vt_min = 3.0 / FT  # FT * vt_min is 3 + 1 ulp: no vt makes the airspeed exactly 3 m/s
    assert FT * vt_min > 3.0 > FT * math.nextafter(vt_min, 0.0)
    cases = [
        ("wow at 0.5", {"wow": 0.5}),
        ("wow past 0.5", {"wow": math.nextafter(0.5, 1.0)}),
        ("h_agl 0", {"h_agl": 0.0}),
        ("h_agl tiny", {"h_agl": 5e-324}),
        ("h_agl negative", {"h_agl": -1.0}),
        ("theta at the limit", {"theta": theta_max}),
        ("theta past the limit", {"theta": math.nextafter(theta_max, 2.0)}),
        ("theta past the limit, nose down", {"theta": -math.nextafter(theta_max, 2.0)}),
        ("p at 20", {"p": -20.0}),
        ("p past 20", {"p": math.nextafter(20.0, 21.0)}),
        ("vt at 3 m/s", {"vt": vt_min}),
        ("vt under 3 m/s", {"vt": math.nextafter(vt_min, 0.0)}),
    ]
    for key in ("lat", "lon", "h", "vt", "phi", "theta", "p", "h_agl", "wow"):
        cases.append((f"{key} nan", {key: math.nan}))
        cases.append((f"{key} inf", {key: -math.inf}))
    return cases


@pytest.mark.parametrize("values", [c[1] for c in _limits()], ids=[c[0] for c in _limits()])
def test_the_flying_check_is_the_aircraft_s_status_at_every_limit(values):
    rng = np.random.default_rng(5)
    for index in (0, 2):  # the odd aircraft first or last of three
        aircraft = [FakeAircraft(flying_values(rng)) for _ in range(3)]
        aircraft[index].set(**values)
        want = aircraft[index].status()
        kernel, numpy_ = fleets(aircraft)
        (s1, st1), (s2, st2) = published(kernel), published(numpy_)
        assert s1 == s2 == want
        assert_same_state(st1, st2)
        assert kernel.failed == numpy_.failed == ((index, want) if want else None)
        # flying: no status, and a height and gear reading that are numbers (status() reads
        # neither when they are NaN; the per-step check of advance() stops on them)
        readable = not any(math.isnan(values.get(k, 0.0)) for k in ("h_agl", "wow"))
        assert kernel_flag(kernel) == (want is None and readable)
        # a frozen (lost) aircraft is no longer checked
        for fleet in (kernel, numpy_):
            fleet.failed = None
            fleet.frozen[index] = True
            assert fleet.publish(0.0, {}) is None and fleet.failed is None
        assert kernel_flag(kernel) == 1


def test_a_ground_contact_reports_the_impact_either_way():
    rng = np.random.default_rng(9)
    aircraft = [FakeAircraft(flying_values(rng)) for _ in range(2)]
    aircraft[1].set(wow=1.0, vd=5.0, phi=0.1, theta=0.05)  # 1.5 m/s sink: landed
    for fleet in fleets(aircraft):
        assert published(fleet)[0] == "landed"
        assert fleet.failed == (1, "landed")
        assert fleet.impact["sink_rate_mps"] == 5.0 * FT


def test_publish_keys_are_read_in_the_order_the_kernel_indexes_them():
    # the kernel reads raw columns by position: lat lon h vn ve vd phi theta psi p q r vt alpha
    # beta h_agl wow
    assert _PUBLISH_KEYS == ("lat", "lon", "h", "vn", "ve", "vd", "phi", "theta", "psi", "p",
                             "q", "r", "vt", "alpha", "beta", "h_agl", "wow")  # fmt: skip
