"""Blocks that put JSBSim aircraft under the formation law (Sec. VI), for ``plant: jsbsim``.

Per control period: :class:`AircraftAgentsBlock` turns the fleet's state into the law's
:class:`~testbed.formation.AgentStates` (q, q_dot in E; s the inertial speed |q_dot|; R_i with
R_i e1 along the velocity, zero roll, as Sec. VI converts between the unicycle and the aircraft);
the unicycle run's sensing and control blocks evaluate the law; :class:`MiddleLoopBlock` turns
(p_d, p_d_dot, s_d, u) into RC override frames for the FBWA block, which runs at its own rate.
Bus entries: :mod:`testbed.bus`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from testbed import bus as keys
from testbed.arrays import row_norms
from testbed.autopilot.middle_loop import MiddleLoop
from testbed.formation import AgentStates
from testbed.sim import Bus
from testbed.so_m import velocity_frames

Array = NDArray[np.float64]


class AircraftAgentsBlock:
    """Fleet state -> the law's agent states, at the control rate and at the end of the run."""

    name = "agents"
    at_end = True
    inputs = (keys.AIRCRAFT,)
    checked = (keys.AGENTS,)

    def __init__(self, period_ticks: int, n: int, flying_leader: bool = False) -> None:
        """``n`` followers: the first n aircraft of the fleet (a flying leader comes after, and
        its attitude goes to ``record.leader_euler``)."""
        self.period_ticks = period_ticks
        self.n = n
        self.flying_leader = flying_leader
        self.outputs = (keys.AGENTS, keys.columns(self.name)) + (
            (keys.RECORD_LEADER_EULER,) if flying_leader else ()
        )
        self._columns: dict[str, Array] = {}

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        st = bus[keys.AIRCRAFT]
        n = self.n
        v = st.velocity_mps[:n]
        e1 = np.zeros((n, 3))
        e1[:, 0] = 1.0
        bus[keys.AGENTS] = AgentStates(
            q=st.position_m[:n], q_dot=v, s=row_norms(v), R=velocity_frames(v), v=e1
        )
        extra = bus[keys.columns(self.name)] = self._columns
        extra["roll_rad"], extra["pitch_rad"], extra["yaw_rad"] = st.euler_rad[:n].T.copy()
        extra["airspeed_mps"] = st.airspeed_mps[:n].copy()
        if self.flying_leader:  # a flying leader is the last aircraft
            bus[keys.RECORD_LEADER_EULER] = st.euler_rad[-1].copy()
        return None


class MiddleLoopBlock:
    """Sec. VI middle loop at the control rate: law outputs -> RC_CHANNELS_OVERRIDE frames."""

    name = "middle_loop"
    at_end = False
    inputs = (keys.LAW, keys.AIRCRAFT, keys.SENSED_AGENTS)
    optional_inputs = (keys.ESTIMATE_AIRSPEED,)
    outputs = (keys.RC_FRAMES, keys.MIDDLE_LOOP, keys.columns("middle_loop"))
    checked = (keys.MIDDLE_LOOP,)

    def __init__(self, loop: MiddleLoop, period_ticks: int, n: int) -> None:
        self.loop = loop
        self.period_ticks = period_ticks
        self.n = n
        self._columns: dict[str, Array] = {}

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        law = bus[keys.LAW]
        st = bus[keys.AIRCRAFT]
        n = self.n
        # The follower's own estimates (its velocity as sensed, its airspeed sensor when there is
        # one); attitude comes from the AHRS, taken as exact.
        velocity = bus[keys.SENSED_AGENTS].q_dot
        airspeed = bus.get(keys.ESTIMATE_AIRSPEED)
        if airspeed is None:
            airspeed = st.airspeed_mps[:n]
        out = self.loop.step(
            law.p_d, law.p_d_dot, law.s_d, law.u, velocity, airspeed,
            st.euler_rad[:n, 0], st.euler_rad[:n, 1],
        )  # fmt: skip
        bus[keys.RC_FRAMES] = out.frames
        bus[keys.MIDDLE_LOOP] = out
        extra = bus[keys.columns(self.name)] = self._columns
        extra["roll_cmd_rad"] = out.roll_target.copy()
        extra["pitch_cmd_rad"] = out.pitch_target.copy()
        extra["throttle_cmd"] = out.throttle.copy()
        extra["airspeed_demand_mps"] = out.airspeed_demand.copy()
        return None


class AircraftLeaderBlock:
    """The leader is the last aircraft of the fleet: publish its signals for the followers.

    ``leader`` carries the leader's true position, velocity and R_g (from its velocity, phi_g = 0)
    with q_g_ddot, R_g_dot and R_g_ddot by filtered differentiation
    (:class:`~testbed.leaders.estimator.LeaderEstimator`): the broadcast a follower would get.
    With ``fdm`` (the leader's :class:`JSBSimAircraft`) the estimator is a
    :class:`~testbed.leaders.estimator.FdmLeaderSignals` fed the FDM's own acceleration.
    """

    name = "leader"
    at_end = True
    inputs = (keys.AIRCRAFT,)
    outputs = (keys.LEADER,)
    checked = (keys.LEADER,)

    def __init__(self, index: int, period_ticks: int, estimator, fdm=None) -> None:
        self.index = index
        self.period_ticks = period_ticks
        self.estimator = estimator
        self.fdm = fdm
        self._last_tick = -1

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        st = bus[keys.AIRCRAFT]
        k = self.index
        if tick != self._last_tick:  # the final sample must not count as another period
            if self.fdm is None:
                bus[keys.LEADER] = self.estimator.update(st.position_m[k], st.velocity_mps[k])
            else:
                bus[keys.LEADER] = self.estimator.update(
                    st.position_m[k], st.velocity_mps[k], self.fdm.acceleration_ned()
                )
            self._last_tick = tick
        return None


class LeaderGuidanceBlock:
    """L1 path following with altitude and speed hold for the leader, as RC override frames."""

    name = "leader_guidance"
    at_end = False
    inputs = (keys.AIRCRAFT,)
    outputs = (keys.LEADER_GUIDANCE, keys.RC_FRAMES_LEADER)
    checked = (keys.LEADER_GUIDANCE,)  # (roll, pitch targets (rad), throttle)

    def __init__(self, guidance, index: int, period_ticks: int, params) -> None:
        from testbed.autopilot.rc_override import RcOverrideEncoder

        self.guidance = guidance
        self.index = index
        self.period_ticks = period_ticks
        self.params = params
        self.encoder = RcOverrideEncoder(target_system=index + 1)

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        from testbed.autopilot.fbwa import pitch_pwm, roll_pwm, throttle_pwm

        st = bus[keys.AIRCRAFT]
        k = self.index
        roll, pitch, thr = self.guidance.step(
            st.position_m[k], st.velocity_mps[k], float(st.airspeed_mps[k]),
            float(st.euler_rad[k, 1]),
        )  # fmt: skip
        p = self.params
        bus[keys.LEADER_GUIDANCE] = targets = (float(roll), float(pitch), float(thr))
        if not all(math.isfinite(x) for x in targets):
            bus[keys.RC_FRAMES_LEADER] = [None]  # nothing to encode; the loop ends the run
            return None
        pwm = [round(float(x)) for x in (roll_pwm(roll, p), pitch_pwm(pitch, p),
                                          throttle_pwm(thr, p))]  # fmt: skip
        bus[keys.RC_FRAMES_LEADER] = [self.encoder.encode(*pwm)]
        return None
