"""The leader's signals in the lockstep loop: the analytic virtual leader sampled at its rate, or
the leader X8 (the last aircraft of the fleet) with its derivatives by filtered differentiation.
Both write ``leader`` (:mod:`testbed.bus`)."""

from __future__ import annotations

from testbed import bus as keys
from testbed.leaders.virtual import VirtualLeader
from testbed.sim import Bus


class VirtualLeaderBlock:
    """Samples the analytic leader (true signals) at its rate and at the end of the run."""

    name = "leader"
    at_end = True
    inputs = ()
    outputs = (keys.LEADER,)
    checked = (keys.LEADER,)

    def __init__(self, leader: VirtualLeader, period_ticks: int) -> None:
        self.leader = leader
        self.period_ticks = period_ticks

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        bus[keys.LEADER] = self.leader.sample(t).at(0)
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
        # the FDM's own acceleration is read around the bus, through the fleet's aircraft
        self.handles = ("fleet.properties",) if fdm is not None else ()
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
