"""One parameter vocabulary: each spec section's defaults are its runtime type's, and
:mod:`testbed.assembly.params` is the one translation between them."""

from __future__ import annotations

import dataclasses

import pytest

from testbed.assembly import params
from testbed.autopilot.fbwa import FBWAParams
from testbed.environment.network import LinkParams
from testbed.environment.network.channel import gilbert_elliott_problem
from testbed.environment.sensors import AirspeedParams, GpsParams
from testbed.environment.sensors.gps import GNSS_VERTICAL_RATIO
from testbed.environment.wind import Shear
from testbed.errors import ScenarioError
from testbed.geodesy import Origin
from testbed.scenario import (
    AirspeedSpec,
    FBWAParamsSpec,
    GpsSpec,
    NetworkSpec,
    OriginSpec,
    ShearSpec,
    load_scenario,
    shipped_scenarios,
)


@pytest.mark.parametrize(
    ("convert", "spec", "runtime"),
    [
        (params.origin, OriginSpec, Origin),
        (params.gps_params, GpsSpec, GpsParams),
        (params.link_params, NetworkSpec, LinkParams),
        (params.airspeed_params, AirspeedSpec, AirspeedParams),
        (params.shear, ShearSpec, Shear),
        (params.fbwa_params, FBWAParamsSpec, FBWAParams),
    ],
)
def test_a_default_spec_converts_to_the_default_runtime_type(convert, spec, runtime):
    assert convert(spec()) == runtime()


def test_every_link_and_fbwa_parameter_is_a_scenario_field():
    links = {f.name for f in dataclasses.fields(LinkParams)}
    renamed = {"jitter_dist": "jitter"}
    assert {renamed.get(n, n) for n in links} <= set(NetworkSpec.model_fields)
    assert set(FBWAParamsSpec.model_fields) == set(FBWAParams.names())


def test_units_and_names_are_translated():
    gps = params.gps_params(GpsSpec(latency_ms=250.0, white_sigma_m=0.4))
    assert gps.latency_s == 0.25
    assert gps.white_vertical_sigma_m == GNSS_VERTICAL_RATIO * 0.4 == 0.8  # left out: 2 x
    assert params.gps_params(GpsSpec(white_vertical_sigma_m=0.1)).white_vertical_sigma_m == 0.1
    assert params.airspeed_params(AirspeedSpec(sigma_pa=2.0)).diff_pressure_sigma_pa == 2.0
    assert params.link_params(NetworkSpec(jitter="uniform", burst=None)).jitter_dist == "uniform"
    assert params.fbwa_params(FBWAParamsSpec(ROLL_LIMIT_DEG=30)).ROLL_LIMIT_DEG == 30.0
    assert params.shear(None) is None


def test_no_network_section_is_the_instant_lossless_link():
    link = params.link_params(None)
    assert link == LinkParams.ideal() and link.ideal_link and link.burst is None


def test_one_gilbert_elliott_check_for_both_vocabularies(tmp_path):
    problem = gilbert_elliott_problem(0.8, 2.0)
    assert problem is not None and "burst/(1 + burst)" in problem
    assert gilbert_elliott_problem(0.8, None) is None and gilbert_elliott_problem(0.5, 1.0) is None
    with pytest.raises(ValueError) as runtime:
        LinkParams(loss=0.8, burst=2.0)
    assert str(runtime.value) == problem
    source = shipped_scenarios() / "paper_2019_rectangle.yaml"
    with pytest.raises(ScenarioError) as spec:
        load_scenario(source, ["environment.network.loss=0.8"])
    assert spec.value.field == "environment.network.loss" and problem in str(spec.value)


def test_shipped_scenarios_set_the_network_fields_whose_defaults_moved():
    """The network defaults are LinkParams' (6.5 ms, 3.9 ms, bursts of 2); the scenario's used
    to be 20 ms, 5 ms, Bernoulli. Every shipped scenario with a network sets all four, so no
    shipped output depends on which set is the default."""
    folders = [shipped_scenarios(), shipped_scenarios() / "regression"]
    for path in sorted(p for folder in folders for p in folder.glob("*.yaml")):
        net = load_scenario(path).environment.network
        if net is None:
            continue
        given = set(net.model_fields_set)
        assert {"latency_ms", "jitter_ms", "loss", "burst"} <= given, path.name
