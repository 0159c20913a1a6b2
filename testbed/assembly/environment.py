"""Factories of the environment: GNSS, the packet network and the sensing blocks; the wind.

Links: every graph edge both ways, and the leader (node n) to every follower. Generators: one per
receiver for GNSS, one per airspeed sensor, one per link, one for the turbulence field and one
JSBSim seed per aircraft for its Dryden filters (:mod:`testbed.seeds`), so a component's random
stream does not depend on which other components a scenario has.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from testbed import bus as keys
from testbed.seeds import generator, generators, int_seeds


def environment_sensing(
    built: Any,
    control: int,
    virtual_leader: Any = None,
    leader_truth: bool = False,
    truth_key: str = keys.AGENTS,
    aircraft: bool = False,
) -> tuple[list, dict[str, Any]]:
    """The GNSS, broadcast and sensing blocks of a scenario with an environment (in firing
    order), and their handles (``gps.receiver`` when there is a GNSS model, ``network``).

    ``truth_key``: the bus entry holding the followers' truth (``agents`` or ``aircraft``);
    ``aircraft``: the plant flies aircraft (airspeed sensors, course frames from the velocity)."""
    from testbed.assembly.params import airspeed_params, gps_params, link_params, origin
    from testbed.environment.network import ExactCodec, Network, StateCodec
    from testbed.environment.sensing import (
        BroadcastBlock,
        EnvironmentSensingBlock,
        GpsBlock,
        NodeTruth,
        Radio,
        StateSource,
    )
    from testbed.environment.sensors import AirspeedSensor, GpsReceiver
    from testbed.scenario import AircraftLeaderSpec

    sc = built.scenario
    env = sc.environment
    seed = sc.component_seed
    n = built.graph.n
    physics = sc.rates_hz.physics
    truth = NodeTruth(n, truth_key, virtual_leader)
    blocks: list = []
    handles: dict[str, Any] = {}
    receiver, gps_block = None, None
    if env.gps is not None:
        params = gps_params(env.gps)
        rngs = generators(seed("gps"), "gps", n + 1)
        common = generator(seed("gps"), "gps.common")
        receiver = GpsReceiver(params, n + 1, rngs, common, sc.gps_hz, physics)
        gps_block = GpsBlock(receiver, truth, physics)
        blocks.append(gps_block)
        handles["gps.receiver"] = receiver
    ins = env.gps is None or env.gps.estimator == "ins"
    source = StateSource(truth, receiver, gps_block, ins=ins)
    net = env.network
    links = [(int(j), int(i)) for i, j in zip(built.graph.receiver, built.graph.neighbour,
                                                 strict=True)]  # fmt: skip
    links += [(n, i) for i in range(n)]
    link = link_params(net)  # None: instant, lossless links carrying exact states
    if net is None:
        codec, rate = ExactCodec(), None
    else:
        codec = StateCodec(origin(sc.origin)) if net.message == "mavlink" else ExactCodec()
        rate = sc.network_hz
    link_rngs = generators(seed("network"), "network", len(links))
    network = Network(n + 1, links, link, physics, link_rngs)
    handles["network"] = network
    needs = link.range_m is not None or link.pdr_range_m is not None
    radio = Radio(network, codec, needs, np.zeros(n + 1, dtype=np.int64))
    net_ticks = control if rate is None else sc.period_ticks(rate)
    blocks.append(BroadcastBlock(radio, source, net_ticks))
    airspeed = None
    if env.airspeed is not None and aircraft:  # the unicycle has no air
        airspeed = AirspeedSensor(airspeed_params(env.airspeed), n,
                                  generators(seed("airspeed"), "airspeed", n))  # fmt: skip
    spec = sc.leader
    # a virtual leader's followers filter its packets with the aircraft leader's default
    default_tau = AircraftLeaderSpec.model_fields["estimator_tau_s"].default
    tau = getattr(spec, "estimator_tau_s", default_tau)
    sensing = EnvironmentSensingBlock(
        built.graph, built.d, radio, source, airspeed, control, 1.0 / sc.rates_hz.control,
        tau, physics, extrapolate=True if net is None else net.extrapolate,
        max_age_s=np.inf if net is None else net.max_age_s,
        use_velocity_frames=aircraft, origin_alt_m=sc.origin.alt_m,
        leader_truth=leader_truth,
        **({} if net is None else {"leader_stale": net.leader_stale,
                                   "leader_stale_after_s": net.leader_stale_after_s,
                                   "leader_decay_s": net.leader_decay_s}),
    )  # fmt: skip
    blocks.append(sensing)
    return blocks, handles


def wind_block(built: Any, fleet: list, n: int, period_ticks: int) -> Any:
    """The wind block of ``environment.wind`` (None without one), with the scenario's gust
    faults as 1-cosine gusts of the same model; configures JSBSim's Dryden turbulence on every
    aircraft for ``turbulence.model: dryden``."""
    from testbed.assembly.params import shear
    from testbed.build import turbulence_setup
    from testbed.environment import (
        JSBSIM_SEVERITY,
        CoherentTurbulenceField,
        Gust1Cos,
        WindModel,
        configure_jsbsim_dryden,
        wind_ned,
    )
    from testbed.environment.wind_block import WindBlock
    from testbed.faults import FAULT_KINDS

    sc = built.scenario
    w = sc.environment.wind
    if w is None:
        return None
    gusts = []
    for g in w.gusts:
        peak = wind_ned(g.speed_mps, g.from_deg)
        peak[2] = g.down_mps
        gusts.append(Gust1Cos(g.start_s, g.duration_s, tuple(peak)))
    for f in sc.faults:  # faults that act on the wind: the same 1-cosine over their window
        if "wind" in FAULT_KINDS[f.kind].acts_on:
            peak = wind_ned(f.speed_mps, f.from_deg)
            peak[2] = f.down_mps
            gusts.append(Gust1Cos(f.start_s, f.end_s - f.start_s, tuple(peak)))
    model = WindModel(wind_ned(w.speed_mps, w.from_deg), shear(w.shear), gusts)
    turb = w.turbulence
    field, dryden = None, False
    setup = turbulence_setup(sc)  # checked when the scenario was built
    if setup is not None:
        w20, params, height = setup
        seed = sc.component_seed("wind")
        if turb.model == "coherent":
            mean = model.wind_at(np.array([height]), 0.0)[0]
            rng = generator(seed, "turbulence")
            extent, spacing = turb.grid_extent_m, turb.grid_spacing_m
            field = CoherentTurbulenceField(params, rng, mean, extent, spacing)
        else:
            dryden = True
            for a, s in zip(fleet, int_seeds(seed, "turbulence", len(fleet)), strict=True):
                configure_jsbsim_dryden(a.fdm, w20, JSBSIM_SEVERITY[turb.level], s % 2**31)
    return WindBlock(fleet, n, model, field, dryden, period_ticks)
