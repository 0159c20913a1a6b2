"""The recorder: samples the truth and the held law outputs at the control rate and at the end of
the run, for the summary and ``timeseries.parquet`` (bus entries in :mod:`testbed.bus`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from testbed import bus as keys
from testbed.arrays import row_norms
from testbed.formation import AgentStates
from testbed.sim import Bus

Array = NDArray[np.float64]


class Recorder:
    """Samples the truth and the held law outputs at the control rate and at the end.

    With ``keep_series`` False only what the summary needs is kept (error norms, speeds, and
    the true positions q_i and q_g of the safety figures, :func:`testbed.metrics.safety_metrics`).
    ``columns``: the ``columns.<block>`` entries (:func:`testbed.bus.columns`) whose per-agent
    series join the time series, in the order of the blocks that write them. Their values are
    copied at each sample, so a block may hand over new arrays or views of values nobody writes
    afterwards (the fleet state is new at every publish) without copying them itself; never an
    array it writes in place later.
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
            keys.LAW, keys.RECORD_LEADER_EULER, keys.RECORD_EDGE_AGE, keys.RECORD_LOST_AT,
            *self.columns,
        )  # fmt: skip
        n, m = d.shape
        k = n_samples
        self.count = 0
        self._last_tick = -1
        self.t = np.zeros(k)
        self.zeta_norm = np.zeros((k, n))
        self.zeta_sum = np.zeros((k, m))
        self.zeta_sq_sum = np.zeros(k)
        # agent_lost faults: when each follower was lost (inf: never), and how many followers
        # the two sums above count at each sample (None while every one is counted)
        self.lost_at_s = np.full(n, np.inf)
        self.counted: NDArray[np.int_] | None = None
        self.s = np.zeros((k, n))
        self.s_d = np.zeros((k, n))
        # true positions (E, m) of the followers and the leader: the summary's safety figures
        self.q = np.zeros((k, n, m))
        self.q_g = np.zeros((k, m))
        # Per-agent quantities other blocks put in their ``columns.<block>`` entries (name ->
        # (n,) array): packet ages, estimate errors, wind. Columns appear on first sight (NaN
        # before), in the order first seen.
        self.extra: dict[str, Array] = {}
        if keep_series:
            self.q_des = np.zeros((k, n, m))
            self.zeta = np.zeros((k, n, m))
            self.zeta_g = np.zeros((k, n, m))
            self.u = np.zeros((k, n))
            self.pointing_error = np.zeros((k, n))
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
        lost_at = bus.get(keys.RECORD_LOST_AT)
        kept = zeta  # the agents the formation's sums count: every one not yet lost
        if lost_at is not None:
            self.lost_at_s = np.array(lost_at, dtype=float)
            gone = t > self.lost_at_s
            if np.any(gone):
                if self.counted is None:
                    self.counted = np.full(len(self.t), len(self.d), dtype=np.int_)
                kept = zeta[~gone]
                self.counted[k] = len(kept)
        self.zeta_sum[k] = kept.sum(axis=0)
        self.zeta_sq_sum[k] = float(np.einsum("na,na->", kept, kept))
        self.s[k] = states.s
        self.q[k] = states.q
        self.q_g[k] = q_g
        if law is not None:
            self.s_d[k] = law.s_d
        extra, get = self.extra, bus.get
        for entry in self.columns:
            values = get(entry)
            if not values:
                continue
            for name, value in values.items():
                column = extra.get(name)
                if column is None:
                    column = extra[name] = np.full((len(self.t), len(self.d)), np.nan)
                column[k] = value
        if self.keep_series:
            self.q_des[k] = q_des
            self.zeta[k] = zeta
            self.zeta_g[k] = zeta @ R_g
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
