"""Fleet state -> the law's agent states, for ``plant: jsbsim`` (a block of :mod:`testbed.sim`).

:class:`AircraftAgentsBlock` turns the fleet's state into the law's
:class:`~testbed.formation.AgentStates` (q, q_dot in E; s the inertial speed |q_dot|; R_i with
R_i e1 along the velocity, zero roll, as Sec. VI converts between the unicycle and the aircraft).
Bus entries: :mod:`testbed.bus`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from testbed import bus as keys
from testbed.arrays import frozen_from
from testbed.formation import AgentStates
from testbed.sim import Bus
from testbed.so_m import velocity_frames_and_speeds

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
        R, s = velocity_frames_and_speeds(v)  # (velocity_frames, row_norms): the same bits
        e1 = np.zeros((n, 3))
        e1[:, 0] = 1.0
        bus[keys.AGENTS] = frozen_from(AgentStates, q=st.position_m[:n], q_dot=v, s=s, R=R, v=e1)
        extra = bus[keys.columns(self.name)] = self._columns
        # views of the fleet state, which is new at every publish and never written to (the
        # recorder copies the columns' values)
        extra["roll_rad"], extra["pitch_rad"], extra["yaw_rad"] = st.euler_rad[:n].T
        extra["airspeed_mps"] = st.airspeed_mps[:n]
        if self.flying_leader:  # a flying leader is the last aircraft
            bus[keys.RECORD_LEADER_EULER] = st.euler_rad[-1].copy()
        return None
