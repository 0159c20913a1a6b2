"""WindBlock: what it writes into the FDMs and records, from the compiled kernel
(testbed/environment/wind_kernel.py) and from the numpy code it replaces, bit for bit, and
against the wind model computed here on its own.

No JSBSim: the aircraft are property managers whose nodes log every write, so the test sees the
values, their order and how often they are written.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from testbed import bus as keys
from testbed.environment.turbulence import CoherentTurbulenceField, MilSpecParams
from testbed.environment.wind import Gust1Cos, Shear, WindModel, wind_ned
from testbed.environment.wind_block import GUST, WIND, WindBlock
from testbed.units import FT


class Node:
    def __init__(self, name: str, log: list) -> None:
        self.name, self.log, self.value = name, log, 0.0

    def set_double_value(self, value: float) -> None:
        self.log.append((self.name, value))
        self.value = value

    def get_double_value(self) -> float:
        return self.value


class FakeAircraft:
    """``fdm.get_property_manager().get_node(name, False)``, every write logged in order."""

    def __init__(self, index: int, log: list) -> None:
        self.index, self.log, self.nodes = index, log, {}
        self.fdm = self

    def get_property_manager(self):
        return self

    def get_node(self, name: str, create: bool) -> Node:
        return self.nodes.setdefault(name, Node(f"{self.index}:{name}", self.log))


@functools.cache
def field() -> CoherentTurbulenceField:
    """A small coherent field (L = 32 m: 256^2 nodes at 1 m over 256 m), cheap to synthesise
    (positions beyond it wrap)."""
    p = MilSpecParams(1.1, 1.1, 0.8, 32.0, 32.0, 32.0)
    return CoherentTurbulenceField(p, np.random.default_rng(1), wind_ned(2.0, 225.0), 256.0)


SHEARS = {"none": None, "power": Shear("power"), "log": Shear("log", 10.0, roughness_m=0.1)}
GUSTS = {"none": (), "two": (Gust1Cos(0.5, 2.0, (3.0, -1.0, 0.5)), Gust1Cos(1.0, 4.0, (0, 2, 0)))}


def flight(block: WindBlock, positions, times) -> list:
    """Steps at ticks 0, 6, 12, ... (and the last one twice, as at the end of a run): the
    columns of every step."""
    out = []
    tick = 0
    for pos, t in zip(positions, times, strict=True):
        bus = {keys.AIRCRAFT: type("S", (), {"position_m": pos})()}
        assert block.step(tick, t, bus) is None
        out.append(dict(bus[keys.columns("wind")]))
        tick += 6
    bus = {keys.AIRCRAFT: type("S", (), {"position_m": positions[-1]})()}
    block.step(tick - 6, times[-1], bus)  # the same tick again: nothing written
    out.append(dict(bus[keys.columns("wind")]))
    return out


def fly_both(shear, gusts, with_field: bool, k: int = 3, n: int = 2):
    rng = np.random.default_rng(11)
    positions = [rng.uniform(-300, 300, (k, 3)) - [0, 0, 100] for _ in range(8)]
    times = [0.05 * i for i in range(8)]
    results = []
    for kernels in ("kernel", "numpy"):
        log: list = []
        aircraft = [FakeAircraft(i, log) for i in range(k)]
        model = WindModel(wind_ned(2.0, 225.0), shear, gusts)
        block = WindBlock(aircraft, n, model, field() if with_field else None, False, 6, kernels)
        assert (block._kernel is not None) == (kernels == "kernel")
        results.append((log, flight(block, positions, times)))
    return results, positions, times


@pytest.mark.parametrize("with_field", [True, False], ids=["field", "no field"])
@pytest.mark.parametrize("gusts", list(GUSTS), ids=lambda g: f"gusts {g}")
@pytest.mark.parametrize("shear", list(SHEARS), ids=lambda s: f"shear {s}")
def test_the_wind_kernel_writes_and_records_what_the_numpy_code_does(shear, gusts, with_field):
    ((log1, cols1), (log2, cols2)), _, _ = fly_both(SHEARS[shear], GUSTS[gusts], with_field)
    assert len(log1) == len(log2) == 8 * 3 * 6  # each new tick, never the repeated one
    assert [name for name, _ in log1] == [name for name, _ in log2]
    assert np.array([v for _, v in log1]).tobytes() == np.array([v for _, v in log2]).tobytes()
    for c1, c2 in zip(cols1, cols2, strict=True):
        assert list(c1) == list(c2) == ["wind_n_mps", "wind_e_mps", "wind_d_mps"]
        for name in c1:
            a, b = c1[name], c2[name]
            assert a.shape == b.shape == (2,) and a.flags.c_contiguous and b.flags.c_contiguous
            assert a.tobytes() == b.tobytes(), name


@pytest.mark.parametrize("kernels", ["kernel", "numpy"])
def test_the_block_writes_the_model_s_wind_per_aircraft_in_ft_per_s(kernels):
    # no turbulence: steady wind with shear at each aircraft's height, and the gusts, from the
    # model's own formulas here (not the block's code)
    shear = Shear("power", 10.0, 1.0 / 7.0)
    gust = Gust1Cos(0.0, 2.0, (3.0, -1.0, 0.5))
    log: list = []
    aircraft = [FakeAircraft(i, log) for i in range(3)]
    block = WindBlock(aircraft, 2, WindModel(wind_ned(2.0, 225.0), shear, (gust,)), None, False,
                      6, kernels)  # fmt: skip
    pos = np.array([[0.0, 0.0, -10.0], [50.0, 0.0, -40.0], [0.0, 80.0, -160.0]])
    bus = {keys.AIRCRAFT: type("S", (), {"position_m": pos})()}
    block.step(0, 1.0, bus)  # mid-gust: 1 - cos(pi) = 2, the full amplitude
    written = dict(log)
    for i, height in enumerate((10.0, 40.0, 160.0)):
        factor = (height / 10.0) ** (1.0 / 7.0)
        steady = 2.0 / np.sqrt(2.0) * factor  # from the south-west: north and east equal
        for axis, want in zip(WIND, (steady, steady, 0.0), strict=True):
            assert written[f"{i}:{axis}"] == pytest.approx(want / FT, rel=1e-12, abs=1e-12)
        for axis, want in zip(GUST, (3.0, -1.0, 0.5), strict=True):
            assert written[f"{i}:{axis}"] == pytest.approx(want / FT, rel=1e-12)
    cols = bus[keys.columns("wind")]
    assert len(cols["wind_n_mps"]) == 2  # followers only
    assert cols["wind_n_mps"][1] == pytest.approx(2.0 / np.sqrt(2) * 4.0 ** (1 / 7) + 3.0)
    assert cols["wind_d_mps"][0] == pytest.approx(0.5)


def test_dryden_records_jsbsim_s_turbulence_and_keeps_the_numpy_code():
    log: list = []
    aircraft = [FakeAircraft(i, log) for i in range(2)]
    block = WindBlock(aircraft, 2, WindModel(wind_ned(2.0, 0.0)), None, True, 6, "kernel")
    assert block._kernel is None  # the turbulence is read back from the FDMs
    for i, a in enumerate(aircraft):
        for c, name in enumerate(("north", "east", "down")):
            a.get_node(f"atmosphere/turb-{name}-fps", False).value = (i + 1) * (c + 1) / FT
    bus = {keys.AIRCRAFT: type("S", (), {"position_m": np.zeros((2, 3)) - [0, 0, 100]})()}
    block.step(0, 0.0, bus)
    cols = bus[keys.columns("wind")]
    np.testing.assert_allclose(cols["wind_n_mps"], [-2.0 + 1.0, -2.0 + 2.0], atol=1e-12)
    np.testing.assert_allclose(cols["wind_d_mps"], [3.0, 6.0], atol=1e-12)
