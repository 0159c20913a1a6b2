"""One run: wire the blocks for a built scenario, run the loop, and write the run directory.

Run directory (contract, DESIGN.md): ``summary.json`` (schema ``testbed.summary/1``) and
``timeseries.parquet`` (one row per agent per recorded sample). The directory is written under a
temporary name beside the target and renamed when complete, so a reader never sees half a run.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from testbed import __version__
from testbed.blocks import (
    FormationControlBlock,
    IdealSensingBlock,
    Recorder,
    UnicyclePlantBlock,
    VirtualLeaderBlock,
)
from testbed.build import Built
from testbed.formation import FormationLaw
from testbed.leaders import VirtualLeader
from testbed.metrics import agent_metrics, interagent_rms, rms
from testbed.plants.unicycle import UnicyclePlant, UnicycleState
from testbed.seeds import generator, generators, int_seeds
from testbed.sim import RunResult, Simulation
from testbed.telemetry.session import TELEMETRY_BLOCKS, TelemetrySession

SUMMARY_SCHEMA = "testbed.summary/1"


@dataclass
class RunOutput:
    """The loop's result, its recorder and the summary dictionary."""

    result: RunResult
    recorder: Recorder
    summary: dict[str, Any]


def make_simulation(built: Built, keep_series: bool = True) -> tuple[Simulation, Recorder]:
    """Wire plant, leader, sensing, control and recorder for the scenario's plant, and the
    scenario's faults (:func:`add_faults`)."""
    sim, recorder = _make_simulation(built, keep_series)
    add_faults(built, sim)
    return sim, recorder


def add_faults(built: Built, sim: Simulation) -> None:
    """Put the fault block first in the loop and wrap the blocks of ``nan`` faults
    (:mod:`testbed.faults`; gusts are part of the wind model)."""
    from testbed.faults import FaultBlock, NanInjector, windows
    from testbed.sensing_blocks import BroadcastBlock, GpsBlock

    sc = built.scenario
    if not sc.faults:
        return
    control = sc.period_ticks(sc.rates_hz.control)
    for w in windows(sc.faults, sc.rates_hz.physics, control):
        if w.spec.kind == "nan":
            k = next(k for k, b in enumerate(sim.blocks) if b.name == w.spec.block)
            sim.blocks[k] = NanInjector(sim.blocks[k], w.start_tick)
    gps = next((b for b in sim.blocks if isinstance(b, GpsBlock)), None)
    broadcast = next((b for b in sim.blocks if isinstance(b, BroadcastBlock)), None)
    block = FaultBlock(
        sc.faults, built.graph.ids, control, sc.rates_hz.physics,
        receiver=gps.receiver if gps is not None else None,
        network=broadcast.radio.network if broadcast is not None else None,
        fleet=sim.plant if sc.plant == "jsbsim" else None,
    )  # fmt: skip
    sim.blocks.insert(0, block)


def _make_simulation(built: Built, keep_series: bool) -> tuple[Simulation, Recorder]:
    sc = built.scenario
    if sc.plant == "jsbsim":
        return aircraft_simulation(built, keep_series)
    control = sc.period_ticks(sc.rates_hz.control)
    sensing = None
    if not sc.environment.ideal_sensing:
        sensing = environment_sensing(built, control, virtual_leader=built.leader)
    return unicycle_simulation(
        built.law(),
        built.leader,
        UnicycleState(built.q0, built.s0, built.R0),
        built.v,
        physics_hz=sc.rates_hz.physics,
        control_ticks=control,
        n_ticks=sc.n_ticks,
        keep_series=keep_series,
        sensing=sensing,
    )


def environment_sensing(
    built: Built, control: int, virtual_leader=None, leader_truth: bool = False
) -> list:
    """The GNSS, broadcast and sensing blocks of a scenario with an environment (in firing order).

    Links: every graph edge both ways, and the leader (node n) to every follower. Generators:
    one per receiver for GNSS, one per airspeed sensor, one per link (testbed.seeds).
    """
    from testbed.environment.network import ExactCodec, LinkParams, Network, StateCodec
    from testbed.environment.sensors import AirspeedParams, AirspeedSensor, GpsParams, GpsReceiver
    from testbed.plants.jsbsim_aircraft import Origin
    from testbed.sensing_blocks import (
        BroadcastBlock,
        EnvironmentSensingBlock,
        GpsBlock,
        NodeTruth,
        Radio,
        StateSource,
    )

    sc = built.scenario
    env = sc.environment
    seed = sc.component_seed
    n = built.graph.n
    physics = sc.rates_hz.physics
    truth = NodeTruth(n, sc.plant, virtual_leader)
    blocks: list = []
    receiver, gps_block = None, None
    if env.gps is not None:
        g = env.gps
        params = GpsParams(
            position_sigma_m=g.position_sigma_m,
            vertical_sigma_m=g.vertical_sigma_m,
            correlation_time_s=g.correlation_time_s,
            white_sigma_m=g.white_sigma_m,
            white_vertical_sigma_m=2.0 * g.white_sigma_m,
            velocity_sigma_mps=g.velocity_sigma_mps,
            vertical_velocity_sigma_mps=g.vertical_velocity_sigma_mps,
            latency_s=g.latency_ms / 1000.0,
            common_mode_fraction=g.common_mode_fraction,
        )
        rngs = generators(seed("gps"), "gps", n + 1)
        common = generator(seed("gps"), "gps.common")
        receiver = GpsReceiver(params, n + 1, rngs, common, sc.gps_hz, physics)
        gps_block = GpsBlock(receiver, truth, physics)
        blocks.append(gps_block)
    ins = env.gps is None or env.gps.estimator == "ins"
    source = StateSource(truth, receiver, gps_block, ins=ins)
    net = env.network
    links = [(int(j), int(i)) for i, j in zip(built.graph.receiver, built.graph.neighbour,
                                                 strict=True)]  # fmt: skip
    links += [(n, i) for i in range(n)]
    if net is None:  # instant, lossless links carrying exact states
        link = LinkParams(latency_ms=0.0, jitter_ms=0.0, burst=None)
        codec, rate = ExactCodec(), None
    else:
        link = LinkParams(
            latency_ms=net.latency_ms, jitter_ms=net.jitter_ms, jitter_dist=net.jitter,
            loss=net.loss, burst=net.burst, range_m=net.range_m, pdr_range_m=net.pdr_range_m,
            reorder=net.reorder, duplicate=net.duplicate,
        )  # fmt: skip
        origin = Origin(sc.origin.lat_deg, sc.origin.lon_deg, sc.origin.alt_m)
        codec = StateCodec(origin) if net.message == "mavlink" else ExactCodec()
        rate = sc.network_hz
    link_rngs = generators(seed("network"), "network", len(links))
    network = Network(n + 1, links, link, physics, link_rngs)
    needs = link.range_m is not None or link.pdr_range_m is not None
    radio = Radio(network, codec, needs, np.zeros(n + 1, dtype=np.int64))
    net_ticks = control if rate is None else sc.period_ticks(rate)
    blocks.append(BroadcastBlock(radio, source, net_ticks))
    airspeed = None
    if env.airspeed is not None and sc.plant == "jsbsim":  # the unicycle has no air
        a = env.airspeed
        airspeed = AirspeedSensor(AirspeedParams(a.sigma_pa, a.offset_sigma_pa), n,
                                  generators(seed("airspeed"), "airspeed", n))  # fmt: skip
    spec = sc.leader
    tau = getattr(spec, "estimator_tau_s", 0.3)
    sensing = EnvironmentSensingBlock(
        built.graph, built.d, radio, source, airspeed, control, 1.0 / sc.rates_hz.control,
        tau, physics, extrapolate=True if net is None else net.extrapolate,
        max_age_s=np.inf if net is None else net.max_age_s,
        use_velocity_frames=sc.plant == "jsbsim", origin_alt_m=sc.origin.alt_m,
        leader_truth=leader_truth,
    )  # fmt: skip
    blocks.append(sensing)
    return blocks


def unicycle_simulation(
    law: FormationLaw,
    leader: VirtualLeader,
    initial: UnicycleState,
    v: np.ndarray,
    physics_hz: float,
    control_ticks: int,
    n_ticks: int,
    keep_series: bool = True,
    sensing: list | None = None,
) -> tuple[Simulation, Recorder]:
    """The unicycle loop from its parts: the law's speed model is also the plant's (2).
    ``sensing`` replaces the ideal sensing block (see :func:`environment_sensing`)."""
    gains = law.gains
    plant = UnicyclePlant(initial, v, gains.f_per_s, gains.g_per_s)
    recorder = Recorder(law.d, control_ticks, n_ticks // control_ticks + 1, physics_hz, keep_series)
    blocks = [
        VirtualLeaderBlock(leader, control_ticks),
        *(sensing or [IdealSensingBlock(law.graph, control_ticks)]),
        FormationControlBlock(law, control_ticks),
        recorder,
    ]
    return Simulation(physics_hz, n_ticks, UnicyclePlantBlock(plant), blocks), recorder


def aircraft_simulation(built: Built, keep_series: bool = True) -> tuple[Simulation, Recorder]:
    """JSBSim X8s under FBWA, the Sec. VI middle loop and the law (ideal sensing, instant links).

    Each aircraft starts trimmed for straight level flight at its initial speed, heading and
    altitude; its JSBSim random seed is spawned from the scenario seed (one per aircraft).
    """
    from testbed.aircraft_blocks import AircraftAgentsBlock, MiddleLoopBlock
    from testbed.autopilot.fbwa_block import FBWABlock, RcInputBlock
    from testbed.autopilot.middle_loop import MiddleLoop
    from testbed.build import aircraft_dirs
    from testbed.plants.aircraft_fleet import AircraftFleet
    from testbed.plants.jsbsim_aircraft import JSBSimAircraft, Origin, Trim, start_trimmed

    sc = built.scenario
    dt = sc.dt_s
    origin = Origin(sc.origin.lat_deg, sc.origin.lon_deg, sc.origin.alt_m)
    seeds = int_seeds(sc.seed, "fdm.followers", len(sc.agents))
    dirs = aircraft_dirs(sc, built.source)
    systems = fbwa_systems(sc)
    trims: dict[tuple[str, float, float], Trim] = {}
    fleet = []
    for k, agent in enumerate(sc.agents):
        a = JSBSimAircraft(agent.aircraft, dt, seeds[k], origin, dirs, systems)
        altitude = origin.alt_m - agent.initial.position_m[2]
        key = (agent.aircraft, agent.initial.speed_mps, altitude)
        if key not in trims:
            trims[key] = a.trim(agent.initial.speed_mps, altitude)
        heading = float(np.radians(agent.initial.heading_deg))
        start_trimmed(a, trims[key], np.asarray(agent.initial.position_m), heading)
        fleet.append(a)
    control = sc.period_ticks(sc.rates_hz.control)
    autopilot_hz = sc.autopilot_hz
    n = len(fleet)
    recorder = Recorder(built.d, control, sc.n_ticks // control + 1, sc.rates_hz.physics,
                        keep_series)  # fmt: skip
    leader_blocks: list = [VirtualLeaderBlock(built.leader, control)]
    frame_keys: tuple[str, ...] = ("rc.frames",)
    if sc.leader.kind == "aircraft":
        leader_blocks, frame_keys = _aircraft_leader(built, fleet, origin, dirs, control,
                                                     systems)  # fmt: skip
    sensing: list = [IdealSensingBlock(built.graph, control)]
    if not sc.environment.ideal_sensing:
        virtual = built.leader if sc.leader.kind == "virtual" else None
        truth = sc.leader.kind == "aircraft" and sc.leader.signals == "truth"
        sensing = environment_sensing(built, control, virtual, leader_truth=truth)
    wind = _wind_block(built, fleet, n, sc.period_ticks(sc.wind_hz))
    blocks = [
        *leader_blocks[:1],
        AircraftAgentsBlock(control, n),
        *([wind] if wind is not None else []),
        *sensing,
        FormationControlBlock(built.law(), control),
        MiddleLoopBlock(MiddleLoop(n, 1.0 / sc.rates_hz.control), control, n),
        *leader_blocks[1:],
        recorder,
        FBWABlock(len(fleet), sc.period_ticks(autopilot_hz), autopilot_hz, frame_keys=frame_keys)
        if not systems  # else the FBWA flies inside the FDMs; only the frames are decoded here
        else RcInputBlock(len(fleet), control, frame_keys=frame_keys),
    ]
    return Simulation(sc.rates_hz.physics, sc.n_ticks, AircraftFleet(fleet), blocks), recorder


def _wind_block(built: Built, fleet: list, n: int, period_ticks: int):
    """The wind block of ``environment.wind`` (None without one); configures JSBSim's Dryden
    turbulence on every aircraft for ``turbulence.model: dryden``."""
    from testbed.build import turbulence_setup
    from testbed.environment import (
        JSBSIM_SEVERITY,
        CoherentTurbulenceField,
        Gust1Cos,
        Shear,
        WindModel,
        configure_jsbsim_dryden,
        wind_ned,
    )
    from testbed.wind_blocks import WindBlock

    sc = built.scenario
    w = sc.environment.wind
    if w is None:
        return None
    shear = None
    if w.shear is not None:
        shear = Shear(w.shear.kind, w.shear.reference_height_m, w.shear.exponent,
                      w.shear.roughness_m)  # fmt: skip
    gusts = []
    for g in w.gusts:
        peak = wind_ned(g.speed_mps, g.from_deg)
        peak[2] = g.down_mps
        gusts.append(Gust1Cos(g.start_s, g.duration_s, tuple(peak)))
    for f in sc.faults:  # severe gusts injected as faults: the same 1-cosine over their window
        if f.kind == "gust":
            peak = wind_ned(f.speed_mps, f.from_deg)
            peak[2] = f.down_mps
            gusts.append(Gust1Cos(f.start_s, f.end_s - f.start_s, tuple(peak)))
    model = WindModel(wind_ned(w.speed_mps, w.from_deg), shear, gusts)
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


def fbwa_systems(sc) -> tuple[str, ...]:
    """The JSBSim systems every aircraft of scenario ``sc`` flies with: the FBWA of
    :mod:`testbed.autopilot.fbwa_jsbsim` for ``autopilot.fbwa: jsbsim``, else none."""
    from testbed.autopilot.fbwa import FBWAParams
    from testbed.autopilot.fbwa_jsbsim import fbwa_system_xml

    if sc.autopilot.fbwa != "jsbsim":
        return ()
    return (fbwa_system_xml(FBWAParams(), sc.rates_hz.physics, sc.autopilot_hz),)


def _aircraft_leader(built: Built, fleet: list, origin, dirs, control: int,
                     systems: tuple[str, ...] = ()):  # fmt: skip
    """Append the leader X8 to ``fleet`` (last), started trimmed at the start of its path, and
    return its blocks (signals for the followers first, guidance after) and the frame keys."""
    from testbed.aircraft_blocks import AircraftLeaderBlock, LeaderGuidanceBlock
    from testbed.autopilot.fbwa import FBWAParams
    from testbed.autopilot.leader_guidance import (
        LeaderGuidance,
        LeaderGuidanceParams,
        PathL1,
        WaypointL1,
        rectangle_waypoints,
    )
    from testbed.leaders.estimator import FdmLeaderSignals, LeaderEstimator
    from testbed.plants.jsbsim_aircraft import JSBSimAircraft, start_trimmed
    from testbed.scenario import RectanglePath, WaypointsPath

    sc = built.scenario
    spec = sc.leader
    path = spec.path
    a = JSBSimAircraft(spec.aircraft, sc.dt_s, int_seeds(sc.seed, "fdm.leader", 1)[0], origin,
                       dirs, systems)  # fmt: skip
    trim = a.trim(path.speed_mps, origin.alt_m + path.altitude_m)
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
    blocks = [signals, LeaderGuidanceBlock(guidance, index, control, FBWAParams())]
    return blocks, ("rc.frames", "rc.frames.leader")


class _ProgressBar:
    """A tqdm bar in simulated seconds with the real-time factor (wall clock used for display
    only; it never reaches the simulation)."""

    def __init__(self, name: str, duration_s: float, physics_hz: float, start: float) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=duration_s, unit="sim s", desc=name, leave=False,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} sim s "
                        "[{elapsed}<{remaining}{postfix}]")  # fmt: skip
        self.physics_hz = physics_hz
        self.start = start
        self.ticks = 0
        self._shown = start

    def update(self, ticks: int) -> None:
        self.ticks += ticks
        now = time.perf_counter()
        if now - self._shown < 0.25:
            return
        self._shown = now
        sim_s = self.ticks / self.physics_hz
        self.bar.set_postfix_str(f"{sim_s / max(now - self.start, 1e-9):.0f}x real time",
                                 refresh=False)  # fmt: skip
        self.bar.update(sim_s - self.bar.n)

    def close(self) -> None:
        self.bar.close()


def run_built(
    built: Built,
    keep_series: bool = True,
    progress: bool = False,
    telemetry: TelemetrySession | None = None,
    run_name: str = "",
) -> RunOutput:
    """Run a built scenario to its end (or its first failure) and summarise it.

    ``telemetry`` (Rerun recording, tlogs) is attached after every other block and only reads;
    the summary's block counts leave its blocks out, so recording never changes the outputs."""
    sim, recorder = make_simulation(built, keep_series)
    if telemetry is not None:
        telemetry.attach(sim, recorder, run_name)
    bar = None
    start = time.perf_counter()
    if progress:
        bar = _ProgressBar(built.scenario.name, built.scenario.duration_s,
                           built.scenario.rates_hz.physics, start)  # fmt: skip
    summary = None
    try:
        try:
            result = sim.run(progress=bar.update if bar is not None else None)
        finally:
            if bar is not None:
                bar.close()
        wall = time.perf_counter() - start
        for name in TELEMETRY_BLOCKS:
            result.fire_counts.pop(name, None)
        summary = summarise(built, result, recorder, wall)
        add_environment_summary(summary, sim, recorder)
        _add_failure(summary, sim, built, result)
        _add_faults(summary, sim, built, recorder)
    finally:
        if telemetry is not None:
            telemetry.finish(summary)
    return RunOutput(result, recorder, summary)


def _add_failure(summary: dict[str, Any], sim: Simulation, built: Built, result: RunResult) -> None:
    """Name the aircraft whose FDM ended the run, when one did."""
    if result.stopped_by not in (None, "plant"):  # a block's outputs were not finite
        summary["failed"] = {"block": result.stopped_by, "status": result.status,
                             "at_s": result.sim_time_s}  # fmt: skip
        return
    failed = getattr(sim.plant, "failed", None)
    if failed is not None:  # which aircraft ended the run (the leader flies last in the fleet)
        index, status = failed
        ids = [a.id for a in built.scenario.agents]
        summary["failed"] = {"aircraft": ids[index] if index < len(ids) else "leader",
                             "status": status, "at_s": result.sim_time_s}  # fmt: skip


def _add_faults(summary: dict[str, Any], sim: Simulation, built: Built, rec: Recorder) -> None:
    """``faults``: each fault's window, peak error and recovery time (testbed.faults); a lost
    agent's metrics are those of its flight up to the loss, with ``lost_at_s``."""
    from testbed.faults import FaultBlock, fault_report

    sc = built.scenario
    if not sc.faults:
        return
    block = next((b for b in sim.blocks if isinstance(b, FaultBlock)), None)
    summary["faults"] = fault_report(sc, rec, block)
    if block is None:
        return
    t = rec.t[: rec.count]
    for i, lost_s in sorted(block.lost_at_s.items()):
        k = max(1, int(np.searchsorted(t, lost_s + 1e-9)))
        row = summary["agents"][i]
        row.update(agent_metrics(
            t[:k], rec.zeta_norm[:k, i], rec.s[:k, i], float(built.gains.s_low[i]),
            float(built.gains.s_high[i]), sc.metrics.convergence_threshold_m,
            sc.metrics.steady_after_s,
        ))  # fmt: skip
        row["lost_at_s"] = lost_s


def add_environment_summary(summary: dict[str, Any], sim: Simulation, rec: Recorder) -> None:
    """Packet counts, delays and ages, and estimate errors, when the run has an environment."""
    from testbed.sensing_blocks import EnvironmentSensingBlock

    blocks = [getattr(b, "block", b) for b in sim.blocks]  # NanInjector wraps a block
    sensing = next((b for b in blocks if isinstance(b, EnvironmentSensingBlock)), None)
    if sensing is None:
        return
    k = rec.count
    for i, row in enumerate(summary["agents"]):
        row["packets_sent"] = int(sensing.radio.broadcasts[i])
        row["packets_received"] = int(sensing.received[i])
        gps = rec.extra.get("estimate_error_m")
        if gps is not None and k:
            row["rms_estimate_error_m"] = float(rms(gps[:k, i]))
        age = rec.extra.get("leader_age_s")
        if age is not None and k:
            finite = age[:k, i][np.isfinite(age[:k, i])]
            row["leader_age_mean_s"] = float(finite.mean()) if len(finite) else None
    stats = sensing.radio.network.stats()
    delays = np.concatenate([st.delays_s for st in stats]) if stats else np.zeros(0)
    sent = sum(st.sent for st in stats)
    delivered = sum(st.delivered for st in stats)
    lost = sum(st.lost for st in stats)
    summary["network"] = {
        "links": len(stats),
        "packets_broadcast": int(sensing.radio.broadcasts.sum()),
        "link_packets_sent": sent,
        "link_packets_delivered": delivered,
        "link_packets_lost": lost,
        "loss_fraction": lost / (lost + delivered) if lost + delivered else None,
        "duplicates": sum(st.duplicated for st in stats),
        "delay_mean_ms": float(1000 * delays.mean()) if len(delays) else None,
        "delay_p95_ms": float(1000 * np.quantile(delays, 0.95)) if len(delays) else None,
        "stale_dropped": sensing.table.counters.stale,
    }


def summarise(built: Built, result: RunResult, rec: Recorder, wall_s: float) -> dict[str, Any]:
    """The ``summary.json`` dictionary of the run-directory contract."""
    sc = built.scenario
    k = rec.count
    t = rec.t[:k]
    lows, highs = built.gains.s_low, built.gains.s_high
    agents = []
    for i, agent_id in enumerate(built.graph.ids):
        row: dict[str, Any] = {"id": agent_id}
        row.update(
            agent_metrics(
                t,
                rec.zeta_norm[:k, i],
                rec.s[:k, i],
                float(lows[i]),
                float(highs[i]),
                sc.metrics.convergence_threshold_m,
                sc.metrics.steady_after_s,
            )
        )
        row["final_speed_error_mps"] = float(abs(rec.s[k - 1, i] - rec.s_d[k - 1, i]))
        # [low, high] of S_i (m/s); an infinite bound is written as null
        row["speed_limits_mps"] = [float(lows[i]), float(highs[i])]
        if rec.keep_series:
            row["final_pointing_error"] = float(rec.pointing_error[k - 1, i])
        row["packets_sent"] = None  # no network model in this plant: links are ideal
        row["packets_received"] = None
        agents.append(row)
    zeta_all = rec.zeta_norm[:k]
    return {
        "schema": SUMMARY_SCHEMA,
        "testbed_version": __version__,
        "scenario": sc.name,
        "seed": sc.seed,
        "status": result.status,
        "plant": sc.plant,
        "dimension": sc.dimension,
        "n_agents": built.graph.n,
        "sim_time_s": result.sim_time_s,
        "duration_s": sc.duration_s,
        "wall_time_s": wall_s,
        "real_time_factor": result.sim_time_s / wall_s if wall_s > 0 else None,
        "agents": agents,
        "formation": {
            "rms_position_error_m": float(rms(zeta_all.ravel())) if k else None,
            "rms_interagent_error_m": interagent_rms(
                rec.zeta_sq_sum[:k], rec.zeta_sum[:k], built.graph.n
            ),
        },
        "blocks": result.fire_counts,
        "warnings": list(built.warnings),
    }


WALL_CLOCK_FIELDS = ("wall_time_s", "real_time_factor")


def timeseries_table(built: Built, rec: Recorder) -> pa.Table:
    """One row per agent per sample: time, agent and the recorded quantities (see DESIGN.md)."""
    k, n = rec.count, built.graph.n
    m = built.scenario.dimension
    cols: dict[str, Any] = {
        "time_s": np.repeat(rec.t[:k], n),
        "agent": pa.array(np.tile(np.array(built.graph.ids, dtype=object), k), pa.string()),
    }
    vectors = {"q_m": rec.q, "q_des_m": rec.q_des, "zeta_m": rec.zeta, "zeta_g_m": rec.zeta_g}
    for name, arr in vectors.items():
        flat = arr[:k].reshape(k * n, m)
        stem = name.removesuffix("_m")
        for a in range(m):
            cols[f"{stem}_{a + 1}_m"] = flat[:, a]
    cols["zeta_norm_m"] = rec.zeta_norm[:k].ravel()
    cols["s_mps"] = rec.s[:k].ravel()
    cols["s_d_mps"] = rec.s_d[:k].ravel()
    cols["u_mps"] = rec.u[:k].ravel()
    cols["pointing_error"] = rec.pointing_error[:k].ravel()
    q_g = np.repeat(rec.q_g[:k], n, axis=0)
    for a in range(m):
        cols[f"q_g_{a + 1}_m"] = q_g[:, a]
    for name, column in rec.extra.items():
        cols[name] = column[:k].ravel()
    return pa.table(cols)


def write_run_dir(
    built: Built, out: RunOutput, out_dir: Path, force: bool = False, staged: Path | None = None
) -> Path:
    """Write summary.json and timeseries.parquet to ``out_dir`` atomically (temp dir + rename).

    ``staged``: a directory whose contents (recordings, tlogs written during the run) move into
    the run directory with the rest, before the rename; it is removed afterwards."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not force:
        raise FileExistsError(str(out_dir))
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_dir.parent / f".{out_dir.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        with open(tmp / "summary.json", "w", encoding="utf-8") as fh:
            json.dump(_finite(out.summary), fh, indent=2, allow_nan=False, default=_json_default)
            fh.write("\n")
        if out.recorder.keep_series:
            pq.write_table(timeseries_table(built, out.recorder), tmp / "timeseries.parquet")
        if staged is not None and staged.is_dir():
            for item in sorted(staged.iterdir()):
                item.rename(tmp / item.name)
        if out_dir.exists():
            shutil.rmtree(out_dir)
        tmp.rename(out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        if staged is not None:
            shutil.rmtree(staged, ignore_errors=True)
    return out_dir


def _finite(value: Any) -> Any:
    """Replace NaN and infinities (a diverged run's metrics) by None, recursively."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if isinstance(value, float | np.floating) and not np.isfinite(value):
        return None
    return value


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
