"""The blocks of a unicycle run, wired through the bus by :mod:`testbed.sim` (entries in
:mod:`testbed.bus`).

The ideal sensing block is the seam where GPS noise and the packet network sit
(:mod:`testbed.sensing_blocks` replaces it when the scenario has an environment).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from testbed import bus as keys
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

    inputs = (keys.COMMAND,)
    outputs = (keys.AGENTS,)

    def __init__(self, plant: UnicyclePlant) -> None:
        self.plant = plant

    def publish(self, t: float, bus: Bus) -> str | None:
        st = self.plant.state
        bus[keys.AGENTS] = AgentStates(
            q=st.q, q_dot=self.plant.q_dot, s=st.s, R=st.R, v=self.plant.v
        )
        if not (np.isfinite(st.q).all() and np.isfinite(st.s).all()):
            return "diverged"
        return None

    def advance(self, dt: float, steps: int, bus: Bus) -> tuple[int, str | None]:
        u, Omega = bus[keys.COMMAND]
        self.plant.advance(dt, steps, u, Omega)
        return steps, None  # a non-finite state is caught when it is next published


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


class IdealSensingBlock:
    """Perfect feedback: each agent gets its own true state, its neighbours' and the leader's."""

    name = "sensing"
    at_end = False
    inputs = (keys.AGENTS, keys.LEADER)
    outputs = (keys.SENSED_AGENTS, keys.SENSED_NEIGHBOURS, keys.SENSED_LEADER)
    checked = outputs

    def __init__(self, graph: Graph, period_ticks: int) -> None:
        self.graph = graph
        self.period_ticks = period_ticks

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        states: AgentStates = bus[keys.AGENTS]
        bus[keys.SENSED_AGENTS] = states
        bus[keys.SENSED_NEIGHBOURS] = NeighbourData.ideal(self.graph, states)
        bus[keys.SENSED_LEADER] = LeaderSignals.broadcast(self.graph.n, *bus[keys.LEADER])
        return None


class FormationControlBlock:
    """Evaluates the law (6)-(14) at the control rate and holds (u, Omega) for the plant."""

    name = "control"
    at_end = False
    inputs = (keys.SENSED_AGENTS, keys.SENSED_NEIGHBOURS, keys.SENSED_LEADER)
    outputs = (keys.LAW, keys.COMMAND, keys.LAW_SETPOINTS)
    # what the plant and the middle loop use (zeta has NaN rows by design where alpha_i = 0)
    checked = (keys.COMMAND, keys.LAW_SETPOINTS)

    def __init__(self, law: FormationLaw, period_ticks: int) -> None:
        self.law = law
        self.period_ticks = period_ticks

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        out = self.law.evaluate(
            bus[keys.SENSED_AGENTS], bus[keys.SENSED_NEIGHBOURS], bus[keys.SENSED_LEADER]
        )
        bus[keys.LAW] = out
        bus[keys.COMMAND] = (out.u, out.Omega)
        bus[keys.LAW_SETPOINTS] = (out.p_d, out.p_d_dot, out.s_d)
        return None  # non-finite outputs: the loop's check of ``outputs`` ends the run


class Recorder:
    """Samples the truth and the held law outputs at the control rate and at the end.

    With ``keep_series`` False only what the summary needs is kept (error norms and speeds).
    ``columns``: the ``columns.<block>`` entries (:func:`testbed.bus.columns`) whose per-agent
    series join the time series, in the order of the blocks that write them.
    """

    name = "recorder"
    at_end = True
    inputs = (keys.AGENTS, keys.LEADER)
    outputs = ()

    def __init__(
        self,
        d: Array,
        period_ticks: int,
        n_samples: int,
        physics_hz: float,
        keep_series: bool,
        columns: tuple[str, ...] = (),
    ) -> None:
        self.d = d
        self.period_ticks = period_ticks
        self.physics_hz = physics_hz
        self.keep_series = keep_series
        self.columns = tuple(columns)
        self.optional_inputs = (
            keys.LAW, keys.RECORD_LEADER_EULER, keys.RECORD_EDGE_AGE, *self.columns
        )  # fmt: skip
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
        # Per-agent quantities other blocks put in their ``columns.<block>`` entries (name ->
        # (n,) array): packet ages, estimate errors, wind. Columns appear on first sight (NaN
        # before), in the order first seen.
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
        states: AgentStates = bus[keys.AGENTS]
        q_g, _, _, R_g, _, _ = bus[keys.LEADER]
        law = bus.get(keys.LAW)
        q_des = q_g + self.d @ R_g.T
        zeta = states.q - q_des
        self.t[k] = t
        self.zeta_norm[k] = row_norms(zeta)
        self.zeta_sum[k] = zeta.sum(axis=0)
        self.zeta_sq_sum[k] = float(np.einsum("na,na->", zeta, zeta))
        self.s[k] = states.s
        if law is not None:
            self.s_d[k] = law.s_d
        for entry in self.columns:
            for name, value in bus.get(entry, {}).items():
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
            euler = bus.get(keys.RECORD_LEADER_EULER)
            if euler is not None:
                self.leader_euler[k] = euler
            ages = bus.get(keys.RECORD_EDGE_AGE)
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
