"""Blocks that put JSBSim aircraft under the formation law (Sec. VI), for ``plant: jsbsim``.

Per control period: :class:`AircraftAgentsBlock` turns the fleet's state into the law's
:class:`~testbed.formation.AgentStates` (q, q_dot in E; s the inertial speed |q_dot|; R_i with
R_i e1 along the velocity, zero roll, as Sec. VI converts between the unicycle and the aircraft);
the unicycle run's sensing and control blocks evaluate the law; :class:`MiddleLoopBlock` turns
(p_d, p_d_dot, s_d, u) into RC override frames for the FBWA block, which runs at its own rate.
Bus keys as in :mod:`testbed.blocks`, plus ``aircraft`` (fleet state), ``rc.frames``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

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
    outputs = ("agents",)

    def __init__(self, period_ticks: int, n: int) -> None:
        """``n`` followers: the first n aircraft of the fleet (a flying leader comes after)."""
        self.period_ticks = period_ticks
        self.n = n

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        st = bus["aircraft"]
        n = self.n
        v = st.velocity_mps[:n]
        e1 = np.zeros((n, 3))
        e1[:, 0] = 1.0
        bus["agents"] = AgentStates(
            q=st.position_m[:n], q_dot=v, s=row_norms(v), R=velocity_frames(v), v=e1
        )
        extra = bus.setdefault("record.extra", {})
        extra["roll_rad"], extra["pitch_rad"], extra["yaw_rad"] = st.euler_rad[:n].T.copy()
        extra["airspeed_mps"] = st.airspeed_mps[:n].copy()
        if len(st.euler_rad) > n:  # a flying leader is the last aircraft
            bus["record.leader_euler"] = st.euler_rad[-1].copy()
        return None


class MiddleLoopBlock:
    """Sec. VI middle loop at the control rate: law outputs -> RC_CHANNELS_OVERRIDE frames."""

    name = "middle_loop"
    at_end = False
    outputs = ("middle_loop",)

    def __init__(self, loop: MiddleLoop, period_ticks: int, n: int) -> None:
        self.loop = loop
        self.period_ticks = period_ticks
        self.n = n

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        law = bus["law"]
        st = bus["aircraft"]
        n = self.n
        # The follower's own estimates (its velocity as sensed, its airspeed sensor when there is
        # one); attitude comes from the AHRS, taken as exact.
        velocity = bus["sensed.agents"].q_dot
        airspeed = bus.get("estimate.airspeed")
        if airspeed is None:
            airspeed = st.airspeed_mps[:n]
        out = self.loop.step(
            law.p_d, law.p_d_dot, law.s_d, law.u, velocity, airspeed,
            st.euler_rad[:n, 0], st.euler_rad[:n, 1],
        )  # fmt: skip
        bus["rc.frames"] = out.frames
        bus["middle_loop"] = out
        extra = bus.setdefault("record.extra", {})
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
    outputs = ("leader",)

    def __init__(self, index: int, period_ticks: int, estimator, fdm=None) -> None:
        self.index = index
        self.period_ticks = period_ticks
        self.estimator = estimator
        self.fdm = fdm
        self._last_tick = -1

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        st = bus["aircraft"]
        k = self.index
        if tick != self._last_tick:  # the final sample must not count as another period
            if self.fdm is None:
                bus["leader"] = self.estimator.update(st.position_m[k], st.velocity_mps[k])
            else:
                bus["leader"] = self.estimator.update(
                    st.position_m[k], st.velocity_mps[k], self.fdm.acceleration_ned()
                )
            self._last_tick = tick
        return None


class LeaderGuidanceBlock:
    """L1 path following with altitude and speed hold for the leader, as RC override frames."""

    name = "leader_guidance"
    at_end = False
    outputs = ("leader_guidance",)  # (roll, pitch targets (rad), throttle): checked finite

    def __init__(self, guidance, index: int, period_ticks: int, params) -> None:
        from testbed.autopilot.rc_override import RcOverrideEncoder

        self.guidance = guidance
        self.index = index
        self.period_ticks = period_ticks
        self.params = params
        self.encoder = RcOverrideEncoder(target_system=index + 1)

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        from testbed.autopilot.fbwa import pitch_pwm, roll_pwm, throttle_pwm

        st = bus["aircraft"]
        k = self.index
        roll, pitch, thr = self.guidance.step(
            st.position_m[k], st.velocity_mps[k], float(st.airspeed_mps[k]),
            float(st.euler_rad[k, 1]),
        )  # fmt: skip
        p = self.params
        bus["leader_guidance"] = targets = (float(roll), float(pitch), float(thr))
        if not all(math.isfinite(x) for x in targets):
            bus["rc.frames.leader"] = [None]  # nothing to encode; the loop ends the run
            return None
        pwm = [round(float(x)) for x in (roll_pwm(roll, p), pitch_pwm(pitch, p),
                                          throttle_pwm(thr, p))]  # fmt: skip
        bus["rc.frames.leader"] = [self.encoder.encode(*pwm)]
        return None
