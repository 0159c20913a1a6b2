"""The assembler of ``plant: jsbsim``: JSBSim X8s under the FBWA autopilot, a middle loop (the
Sec. VI loop, or the TECS of ``middle_loop: tecs``) and the law, behind a virtual leader or a
leader X8 flying its path under L1 guidance.

Firing order per control tick: leader signals, agents (fleet state -> the law's states), wind,
sensing (ideal, or GNSS + network + sensing), control (eqs. (6)-(14)), middle loop (Sec. VI),
leader guidance, recorder, and the FBWA (the Python one at the autopilot rate, or the RC decoder
of the FBWA that flies inside each FDM). Each aircraft starts trimmed for straight level flight
at its initial speed, heading and altitude; its JSBSim random seed is spawned from the scenario
seed (one per aircraft).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from testbed import bus as keys
from testbed.assembly import Parts, recorder_columns
from testbed.assembly.environment import environment_sensing, wind_block
from testbed.environment.sensing import IdealSensingBlock
from testbed.formation.block import FormationControlBlock
from testbed.leaders.blocks import VirtualLeaderBlock
from testbed.recorder import Recorder
from testbed.seeds import int_seeds


def assemble(built: Any, keep_series: bool = True) -> Parts:
    """The parts of an aircraft run of a built scenario."""
    from testbed.assembly.params import fbwa_params
    from testbed.assembly.params import origin as origin_of
    from testbed.autopilot.fbwa_block import FBWABlock, RcInputBlock, neutral_pwm
    from testbed.autopilot.fbwa_jsbsim import ENGAGED, PWM
    from testbed.build import aircraft_dirs
    from testbed.plants.aircraft_agents import AircraftAgentsBlock
    from testbed.plants.aircraft_fleet import AircraftFleet
    from testbed.plants.jsbsim_aircraft import JSBSimAircraft, cached_trim, start_trimmed

    sc = built.scenario
    dt = sc.dt_s
    origin = origin_of(sc.origin)
    fbwa = fbwa_params(sc.autopilot.params)  # one set for every FBWA, PWM mapping and guidance
    rc_initial = neutral_pwm(fbwa)  # sticks centred, throttle 0
    seeds = int_seeds(sc.seed, "fdm.followers", len(sc.agents))
    dirs = aircraft_dirs(sc, built.source)
    systems = fbwa_systems(sc)
    fleet = []
    for k, agent in enumerate(sc.agents):
        a = JSBSimAircraft(agent.aircraft, dt, seeds[k], origin, dirs, systems)
        altitude = origin.alt_m - agent.initial.position_m[2]
        # every aircraft starts fresh from the trim of its model (computed once per process on
        # a scratch copy), so no aircraft carries the trim's search in its state
        trim = cached_trim(a, agent.initial.speed_mps, altitude)
        heading = float(np.radians(agent.initial.heading_deg))
        start_trimmed(a, trim, np.asarray(agent.initial.position_m), heading)
        fleet.append(a)
    control = sc.period_ticks(sc.rates_hz.control)
    autopilot_hz = sc.autopilot_hz
    n = len(fleet)
    flying_leader = sc.leader.kind == "aircraft"
    leader_blocks: list = [VirtualLeaderBlock(built.leader, control)]
    frame_keys: tuple[str, ...] = (keys.RC_FRAMES,)
    if flying_leader:
        leader_blocks = _aircraft_leader(built, fleet, origin, dirs, control, systems)
        frame_keys = (keys.RC_FRAMES, keys.RC_FRAMES_LEADER)
    sensing: list = [IdealSensingBlock(built.graph, control)]
    handles: dict[str, Any] = {}
    if not sc.environment.ideal_sensing:
        virtual = None if flying_leader else built.leader
        truth = flying_leader and sc.leader.signals == "truth"
        sensing, handles = environment_sensing(
            built, control, virtual, leader_truth=truth, truth_key=keys.AIRCRAFT, aircraft=True
        )
    wind = wind_block(built, fleet, n, sc.period_ticks(sc.wind_hz))
    head = [
        *leader_blocks[:1],
        AircraftAgentsBlock(control, n, flying_leader=flying_leader),
        *([wind] if wind is not None else []),
        *sensing,
        FormationControlBlock(built.law(), control),
        middle_loop_block(sc, n, fbwa, control),
        *leader_blocks[1:],
    ]
    recorder = Recorder(built.d, control, sc.n_ticks // control + 1, sc.rates_hz.physics,
                        keep_series, columns=recorder_columns(head))  # fmt: skip
    gcs = companion_identity(sc)[0]  # the FBWAs take overrides from the companion only
    if systems:  # the FBWA flies inside the FDMs; only the frames are decoded here
        autopilot: Any = RcInputBlock(n + flying_leader, control, rc_initial, frame_keys=frame_keys,
                                      accept_from=gcs)  # fmt: skip
    else:
        ticks = sc.period_ticks(autopilot_hz)
        autopilot = FBWABlock(n + flying_leader, ticks, autopilot_hz, fbwa, rc_initial, frame_keys,
                              accept_from=gcs)  # fmt: skip
    ids = [a.id for a in sc.agents] + (["leader"] if flying_leader else [])
    plant = AircraftFleet(fleet, ids, pwm_properties=(ENGAGED, *PWM) if systems else ())
    handles["fleet"] = plant
    handles["fleet.properties"] = fleet
    blocks = [*head, recorder, autopilot]
    return Parts(sc.rates_hz.physics, sc.n_ticks, plant, blocks, recorder, handles)


def middle_loop_block(sc: Any, n: int, fbwa: Any, control: int) -> Any:
    """The ``middle_loop`` block of scenario ``sc``: the Sec. VI loop (``paper``) or the TECS
    loop (``tecs``, with ``tecs`` parameters), at the control rate."""
    dt = 1.0 / sc.rates_hz.control
    if sc.middle_loop == "tecs":
        from testbed.assembly.params import tecs_params
        from testbed.autopilot.tecs import TECSMiddleLoop
        from testbed.autopilot.tecs_block import TECSMiddleLoopBlock

        loop = TECSMiddleLoop(n, dt, tecs_params(sc.tecs), fbwa, source=companion_identity(sc))
        return TECSMiddleLoopBlock(loop, control, n)
    from testbed.autopilot.middle_loop import MiddleLoop
    from testbed.autopilot.middle_loop_block import MiddleLoopBlock

    return MiddleLoopBlock(MiddleLoop(n, dt, fbwa=fbwa, source=companion_identity(sc)), control, n)


def companion_identity(sc: Any) -> tuple[int, int]:
    """(system, component) ids the RC overrides of scenario ``sc`` are sent as and taken from
    (``telemetry.mavlink``; 255, 190 by default)."""
    ids = sc.telemetry.mavlink
    return int(ids.companion_system_id), int(ids.companion_component_id)


def fbwa_systems(sc: Any) -> tuple[str, ...]:
    """The JSBSim systems every aircraft of scenario ``sc`` flies with: the FBWA of
    :mod:`testbed.autopilot.fbwa_jsbsim` with ``autopilot.params`` for ``autopilot.fbwa:
    jsbsim``, else none."""
    from testbed.assembly.params import fbwa_params
    from testbed.autopilot.fbwa_jsbsim import fbwa_system_xml

    if sc.autopilot.fbwa != "jsbsim":
        return ()
    params = fbwa_params(sc.autopilot.params)
    return (fbwa_system_xml(params, sc.rates_hz.physics, sc.autopilot_hz),)


def _aircraft_leader(built: Any, fleet: list, origin: Any, dirs: Any, control: int,
                     systems: tuple[str, ...] = ()) -> list:  # fmt: skip
    """Append the leader X8 to ``fleet`` (last), started trimmed at the start of its path, and
    return its blocks (signals for the followers first, guidance after)."""
    from testbed.assembly.params import fbwa_params
    from testbed.autopilot.leader_guidance import (
        LeaderGuidance,
        LeaderGuidanceParams,
        PathL1,
        WaypointL1,
        rectangle_waypoints,
    )
    from testbed.autopilot.leader_guidance_block import LeaderGuidanceBlock
    from testbed.leaders.blocks import AircraftLeaderBlock
    from testbed.leaders.estimator import FdmLeaderSignals, LeaderEstimator
    from testbed.plants.jsbsim_aircraft import JSBSimAircraft, cached_trim, start_trimmed
    from testbed.scenario import RectanglePath, WaypointsPath

    sc = built.scenario
    spec = sc.leader
    path = spec.path
    a = JSBSimAircraft(spec.aircraft, sc.dt_s, int_seeds(sc.seed, "fdm.leader", 1)[0], origin,
                       dirs, systems)  # fmt: skip
    trim = cached_trim(a, path.speed_mps, origin.alt_m + path.altitude_m)
    start = built.leader.sample(0.0)
    heading = float(np.arctan2(start.q_g_dot[0, 1], start.q_g_dot[0, 0]))
    start_trimmed(a, trim, start.q_g[0], heading)
    index = len(fleet)
    fleet.append(a)
    T = 1.0 / sc.rates_hz.control
    params = LeaderGuidanceParams(roll_limit_rad=float(np.radians(spec.roll_limit_deg)))
    if isinstance(path, RectanglePath):
        corners = rectangle_waypoints(path.length_m, path.width_m, path.center_m, path.clockwise)
        lateral: WaypointL1 | PathL1 = WaypointL1(corners, params)
    elif isinstance(path, WaypointsPath):
        lateral = WaypointL1(np.asarray(path.points_m, dtype=float), params)
    else:  # circle, figure-eight: follow the lines and arcs themselves
        lateral = PathL1(built.leader.segments(), params)
    guidance = LeaderGuidance(lateral, path.altitude_m, path.speed_mps, trim.theta,
                              trim.throttle, T, params)  # fmt: skip
    if spec.signals == "truth":
        signals = AircraftLeaderBlock(index, control, FdmLeaderSignals(T), fdm=a)
    else:
        signals = AircraftLeaderBlock(index, control, LeaderEstimator(T, spec.estimator_tau_s))
    fbwa = fbwa_params(sc.autopilot.params)  # the leader's stick mapping is its FBWA's
    return [signals, LeaderGuidanceBlock(guidance, index, control, fbwa, companion_identity(sc))]
