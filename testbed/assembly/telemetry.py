"""Built scenario -> what its telemetry needs (:class:`testbed.telemetry.info.RunInfo`).

The telemetry sinks know nothing of how a run is assembled; this is where the facts they need
are taken from the built scenario, once, before the run.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from testbed.assembly.params import fbwa_params
from testbed.assembly.params import origin as origin_of
from testbed.assembly.registry import plant_kind
from testbed.telemetry.info import RunInfo

if TYPE_CHECKING:
    from testbed.build import Built


def run_info(built: Built) -> RunInfo:
    """The :class:`RunInfo` of a built scenario (plain data; see its attributes).

    The RC PWM range is the run's FBWA's (``autopilot.params``: RC_MIN_US, RC_MAX_US, us), the
    origin the scenario's ``origin``; the agent ids are the graph's (the scenario's agent order).
    """
    sc = built.scenario
    env = sc.environment
    fbwa = fbwa_params(sc.autopilot.params)
    graph = built.graph
    return RunInfo(
        scenario_name=str(sc.name),
        description=str(sc.description or ""),
        seed=int(sc.seed),
        plant=str(sc.plant),
        aircraft=plant_kind(sc.plant).aircraft,
        dimension=int(sc.dimension),
        duration_s=float(sc.duration_s),
        agent_ids=tuple(str(i) for i in graph.ids),
        offsets_m=tuple(tuple(float(v) for v in row) for row in built.d),
        edge_receiver=tuple(int(e) for e in graph.receiver),
        edge_neighbour=tuple(int(e) for e in graph.neighbour),
        speed_low_mps=tuple(float(v) for v in built.gains.s_low),
        speed_high_mps=tuple(float(v) for v in built.gains.s_high),
        leader_kind=str(sc.leader.kind),
        origin=origin_of(sc.origin),
        physics_hz=float(sc.rates_hz.physics),
        control_hz=float(sc.rates_hz.control),
        control_period_ticks=sc.period_ticks(sc.rates_hz.control),
        rc_min_us=float(fbwa.RC_MIN_US),
        rc_max_us=float(fbwa.RC_MAX_US),
        packet_ages=not env.ideal_sensing or env.network is not None,
        gps=env.gps is not None,
        wind=env.wind is not None,
        scenario_json=sc.model_dump_json(),
        scenario_json_indented=sc.model_dump_json(indent=2),
        source=str(built.source or ""),
        gps_period_ticks=sc.period_ticks(sc.gps_hz),
        gps_accuracy=_gps_accuracy(env.gps),
    )


def _gps_accuracy(spec: object | None) -> tuple[float, float, float]:
    """The 1-sigma accuracy a receiver of GNSS model ``spec`` (``environment.gps``) would claim:
    (horizontal position, radial, m; vertical, m; horizontal velocity, radial, m/s), from the
    Gauss-Markov and white sigmas of :class:`testbed.environment.sensors.gps.GpsParams`; zeros
    without a model."""
    if spec is None:
        return (0.0, 0.0, 0.0)
    from testbed.assembly.params import gps_params

    p = gps_params(spec)
    return (
        math.sqrt(2.0 * (p.position_sigma_m**2 + p.white_sigma_m**2)),
        math.sqrt(p.vertical_sigma_m**2 + p.white_vertical_sigma_m**2),
        math.sqrt(2.0) * p.velocity_sigma_mps,
    )
