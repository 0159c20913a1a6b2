"""The blocks of a unicycle run, wired through the bus by :mod:`testbed.sim`.

Bus keys (all arrays resolved in E unless said otherwise):

========================  ===================================================================
``agents``                :class:`AgentStates`, the true states (published by the plant)
``leader``                tuple (q_g, q_g_dot, q_g_ddot, R_g, R_g_dot, R_g_ddot), the truth
``sensed.agents``         what each agent knows of itself (ideal sensing: the truth)
``sensed.neighbours``     :class:`NeighbourData`, per directed edge
``sensed.leader``         :class:`LeaderSignals`, per agent
``law``                   :class:`LawOutput`, held between control steps
``command``               tuple (u (n,), Omega (n, m, m)), held by the plant
========================  ===================================================================

The sensing block is the seam where GPS noise and the packet network will sit; here it is ideal.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from testbed.arrays import row_norms
from testbed.formation import (
    AgentStates,
    FormationLaw,
    Graph,
    LeaderSignals,
    NeighbourData,
)
from testbed.leaders import VirtualLeader
from testbed.plants.unicycle import UnicyclePlant
from testbed.sim import Bus

Array = NDArray[np.float64]


class UnicyclePlantBlock:
    """Adapts :class:`UnicyclePlant` to the loop: publish states, advance under held commands."""

    def __init__(self, plant: UnicyclePlant) -> None:
        self.plant = plant

    def publish(self, t: float, bus: Bus) -> str | None:
        st = self.plant.state
        bus["agents"] = AgentStates(q=st.q, q_dot=self.plant.q_dot, s=st.s, R=st.R, v=self.plant.v)
        if not (np.isfinite(st.q).all() and np.isfinite(st.s).all()):
            return "diverged"
        return None

    def advance(self, dt: float, steps: int, bus: Bus) -> tuple[int, str | None]:
        u, Omega = bus["command"]
        self.plant.advance(dt, steps, u, Omega)
        return steps, None  # a non-finite state is caught when it is next published


class VirtualLeaderBlock:
    """Samples the analytic leader (true signals) at its rate and at the end of the run."""

    name = "leader"
    at_end = True
    outputs = ("leader",)

    def __init__(self, leader: VirtualLeader, period_ticks: int) -> None:
        self.leader = leader
        self.period_ticks = period_ticks

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        bus["leader"] = self.leader.sample(t).at(0)
        return None


class IdealSensingBlock:
    """Perfect feedback: each agent gets its own true state, its neighbours' and the leader's."""

    name = "sensing"
    at_end = False
    outputs = ("sensed.agents", "sensed.neighbours", "sensed.leader")

    def __init__(self, graph: Graph, period_ticks: int) -> None:
        self.graph = graph
        self.period_ticks = period_ticks

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        states: AgentStates = bus["agents"]
        bus["sensed.agents"] = states
        bus["sensed.neighbours"] = NeighbourData.ideal(self.graph, states)
        bus["sensed.leader"] = LeaderSignals.broadcast(self.graph.n, *bus["leader"])
        return None


class FormationControlBlock:
    """Evaluates the law (6)-(14) at the control rate and holds (u, Omega) for the plant."""

    name = "control"
    at_end = False
    # what the plant and the middle loop use (zeta has NaN rows by design where alpha_i = 0)
    outputs = ("command", "law.setpoints")

    def __init__(self, law: FormationLaw, period_ticks: int) -> None:
        self.law = law
        self.period_ticks = period_ticks

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        out = self.law.evaluate(
            bus["sensed.agents"], bus["sensed.neighbours"], bus["sensed.leader"]
        )
        bus["law"] = out
        bus["command"] = (out.u, out.Omega)
        bus["law.setpoints"] = (out.p_d, out.p_d_dot, out.s_d)
        return None  # non-finite outputs: the loop's check of ``outputs`` ends the run


class Recorder:
    """Samples the truth and the held law outputs at the control rate and at the end.

    With ``keep_series`` False only what the summary needs is kept (error norms and speeds).
    """

    name = "recorder"
    at_end = True

    def __init__(
        self, d: Array, period_ticks: int, n_samples: int, physics_hz: float, keep_series: bool
    ) -> None:
        self.d = d
        self.period_ticks = period_ticks
        self.physics_hz = physics_hz
        self.keep_series = keep_series
        n, m = d.shape
        k = n_samples
        self.count = 0
        self._last_tick = -1
        self.t = np.zeros(k)
        self.zeta_norm = np.zeros((k, n))
        self.zeta_sum = np.zeros((k, m))
        self.zeta_sq_sum = np.zeros(k)
        self.s = np.zeros((k, n))
        self.s_d = np.zeros((k, n))
        # Per-agent quantities other blocks put in bus["record.extra"] (name -> (n,) array):
        # packet ages, estimate errors, wind. Columns appear on first sight (NaN before).
        self.extra: dict[str, Array] = {}
        if keep_series:
            self.q = np.zeros((k, n, m))
            self.q_des = np.zeros((k, n, m))
            self.zeta = np.zeros((k, n, m))
            self.zeta_g = np.zeros((k, n, m))
            self.u = np.zeros((k, n))
            self.pointing_error = np.zeros((k, n))
            self.q_g = np.zeros((k, m))
            self.R_g = np.zeros((k, m, m))
            # the leader's attitude (roll, pitch, yaw; rad) when it is an aircraft, and the ages
            # of the newest data per directed graph edge (s), when there is a network
            self.leader_euler = np.full((k, 3), np.nan)
            self.edge_age: Array | None = None

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        if tick == self._last_tick or self.count >= len(self.t):
            return None
        self._last_tick = tick
        k = self.count
        states: AgentStates = bus["agents"]
        q_g, _, _, R_g, _, _ = bus["leader"]
        law = bus.get("law")
        q_des = q_g + self.d @ R_g.T
        zeta = states.q - q_des
        self.t[k] = t
        self.zeta_norm[k] = row_norms(zeta)
        self.zeta_sum[k] = zeta.sum(axis=0)
        self.zeta_sq_sum[k] = float(np.einsum("na,na->", zeta, zeta))
        self.s[k] = states.s
        if law is not None:
            self.s_d[k] = law.s_d
        for name, value in bus.get("record.extra", {}).items():
            column = self.extra.get(name)
            if column is None:
                column = self.extra[name] = np.full((len(self.t), len(self.d)), np.nan)
            column[k] = value
        if self.keep_series:
            self.q[k] = states.q
            self.q_des[k] = q_des
            self.zeta[k] = zeta
            self.zeta_g[k] = zeta @ R_g
            self.q_g[k] = q_g
            self.R_g[k] = R_g
            euler = bus.get("record.leader_euler")
            if euler is not None:
                self.leader_euler[k] = euler
            ages = bus.get("record.edge_age")
            if ages is not None:
                if self.edge_age is None:
                    self.edge_age = np.full((len(self.t), len(ages)), np.nan)
                self.edge_age[k] = ages
            if law is not None:
                self.u[k] = law.u
                pointing = np.einsum("nab,nb->na", states.R, states.v) - law.b_d
                self.pointing_error[k] = row_norms(pointing)
        self.count += 1
        return None
