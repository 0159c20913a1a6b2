"""Sensing through the environment: GNSS fixes, state estimates, airspeed, and the packet network
between the followers and the leader, as blocks of :mod:`testbed.sim`.

Nodes are the n followers (0..n-1, MAVLink system ids 1..n) and the leader (node n, id n + 1).
Per tick where they fire, in this order (the order of the block list):

- :class:`GpsBlock` (``rates_hz.gps``): every node's receiver takes a fix of the true state; the
  fix becomes available ``latency`` later.
- :class:`BroadcastBlock` (``rates_hz.network``): every node sends its *estimated* state (the
  newest fix, dead-reckoned to now) on its outgoing links: graph edges both ways, and the leader
  to every follower. Messages are MAVLink v2 frames (or exact doubles, ``message: exact``).
- :class:`EnvironmentSensingBlock` (control rate): takes delivery of everything due, keeps the
  newest sample per (receiver, sender), and hands the law, for each follower, its own estimate
  (``sensed.agents``), age-aware neighbour data (``sensed.neighbours``) and its own estimate of
  the leader's signals (``sensed.leader``: a :class:`~testbed.leaders.estimator.LeaderEstimator`
  per follower, fed the leader packets it received, at their real spacing).

Missing data: a neighbour whose newest sample is older than ``max_age_s`` (or that was never
heard) is replaced by the value that makes its consensus term zero, so the follower simply drops
that edge until data comes back. A follower that has never heard the leader holds its course (its
p_d is its own velocity); one whose leader data is stale keeps dead-reckoning the last estimate.

Bus entries written (:mod:`testbed.bus`): ``estimate.airspeed`` (n,), ``sensed.*``,
``record.edge_age`` and ``columns.sensing`` (per follower, for the time series:
``leader_age_s``, ``neighbour_age_max_s``, ``estimate_error_m``, and the cumulative
``packets_sent_to`` it and ``packets_received`` by it, duplicates included; their difference is
lost or in flight). The GNSS receivers and the network are models shared by the blocks here
(handles ``gps.receiver`` and ``network``), which faults switch through the same handles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from testbed import bus as keys
from testbed.arrays import frozen_from, row_norms, use_kernels
from testbed.environment.network import NeighbourTable, Network, StateSample
from testbed.environment.sensors import AirspeedSensor, GpsReceiver, StateEstimator
from testbed.environment.sensors.airspeed import SCALAR_SENSORS
from testbed.formation import AgentStates, Graph, LeaderSignals, NeighbourData
from testbed.leaders import VirtualLeader
from testbed.leaders.estimator import LeaderEstimatorBank
from testbed.metrics import rms
from testbed.sim import Bus, Report
from testbed.so_m import velocity_frames, velocity_frames_and_speeds

Array = NDArray[np.float64]


def isa_density(altitude_m: Array) -> Array:
    """ISA troposphere air density (kg/m^3) at geometric altitude (m ASL); standard day."""
    h = np.asarray(altitude_m, dtype=float)
    if h.ndim == 1 and len(h) <= _SCALAR_NODES:  # a few aircraft: the same in Python floats
        rho = _isa_density_floats(h.tolist())
        if rho is not None:
            return np.array(rho)
    return 1.225 * np.power(1.0 - 2.25577e-5 * h, 4.25588)


def _isa_density_floats(altitude_m: list[float]) -> list[float] | None:
    """:func:`isa_density` of Python floats, or None where a base is not positive (numpy's
    power of a negative base is NaN, Python's complex: that case, 44 km up, takes numpy)."""
    bases = [1.0 - 2.25577e-5 * a for a in altitude_m]
    for b in bases:
        if not b > 0.0:
            return None
    return [1.225 * b**4.25588 for b in bases]


_SCALAR_NODES = 8
"""Up to this many nodes, :func:`isa_density` computes in Python floats (``x ** y`` and numpy's
``power`` are both the C library's ``pow``: the same bits)."""


class NodeTruth:
    """The true position and velocity (E, NED) of every node, read from the bus at time t.

    ``leader`` is the virtual leader (sampled at t) or None when the leader is the last aircraft
    of the fleet. ``key`` is the entry that holds the followers' truth: ``agents``
    (:class:`AgentStates`, the unicycle plant's) or the fleet state ``aircraft`` (JSBSim,
    published on every tick where any block fires, so it is current).
    """

    def __init__(self, n: int, key: str, leader: VirtualLeader | None) -> None:
        if key not in (keys.AGENTS, keys.AIRCRAFT):
            raise ValueError(f"the truth is read from {keys.AGENTS!r} or {keys.AIRCRAFT!r}")
        self.n = n
        self.key = key
        self.leader = leader

    def read(self, t: float, bus: Bus) -> tuple[Array, Array, Array]:
        """(positions (N, 3) m, velocities (N, 3) m/s, euler (N, 3) rad) of all N = n + 1 nodes."""
        n = self.n
        if self.leader is None and self.key == keys.AIRCRAFT:  # every node an aircraft: copies
            st = bus[keys.AIRCRAFT]
            k = n + 1
            return (np.array(st.position_m[:k], dtype=float),
                    np.array(st.velocity_mps[:k], dtype=float),
                    np.array(st.euler_rad[:k], dtype=float))  # fmt: skip
        pos, vel, euler = np.empty((n + 1, 3)), np.empty((n + 1, 3)), np.zeros((n + 1, 3))
        if self.key == keys.AIRCRAFT:
            st = bus[keys.AIRCRAFT]
            k = n + 1 if self.leader is None else n  # the aircraft leader flies last
            pos[:k], vel[:k], euler[:k] = st.position_m[:k], st.velocity_mps[:k], st.euler_rad[:k]
        else:
            agents = bus[keys.AGENTS]
            pos[:n], vel[:n] = agents.q, agents.q_dot
        if self.leader is not None:
            s = self.leader.sample(t)
            pos[n], vel[n] = s.q_g[0], s.q_g_dot[0]
            euler[n, 2] = np.arctan2(vel[n, 1], vel[n, 0])
        return pos, vel, euler


class StateSource:
    """Each node's estimate of its own state at a tick, or the truth when there is no GNSS model.

    Two estimators (``environment.gps.estimator``):

    - ``ins`` (default): a GNSS-aided inertial estimate, the way an autopilot EKF with delayed
      GNSS fusion (ArduPilot EKF3, PX4 EKF2) behaves: the IMU carries the state between fixes and
      across the fix latency, so the estimate is the true state plus the error of the newest
      fix (its Gauss-Markov bias and white noise, held until the next fix). IMU errors over a
      fraction of a second are neglected.
    - ``gnss``: the newest fix dead-reckoned to now at its own velocity
      (:class:`~testbed.environment.sensors.StateEstimator`): no IMU, so the velocity (and the
      course the middle loop flies) lags by the fix latency plus up to one GNSS period.

    Formation control engages in flight, so until a node's first fix arrives (one GNSS latency
    after t = 0) its estimate is its true state, as an EKF initialised before engagement would
    give. Computed once per tick and shared by the blocks that fire on it.

    The INS estimate runs in a compiled kernel (:func:`testbed.loop_kernels.ins_kernel`, the
    same bits) unless ``kernels="numpy"`` (default :data:`testbed.arrays.KERNELS`)."""

    def __init__(
        self,
        truth: NodeTruth,
        receiver: GpsReceiver | None,
        gps: GpsBlock | None = None,
        ins: bool = True,
        kernels: str | None = None,
    ) -> None:
        self.kernel = use_kernels(kernels)
        self._kernel = None  # the compiled INS estimate
        if self.kernel:  # loaded (or compiled, once) now: not inside the first control period
            from testbed.loop_kernels import ins_kernel  # numba: imported here

            self._kernel = ins_kernel
        self.truth = truth
        self.receiver = receiver
        self.gps = gps
        self.ins = ins
        self.estimator = StateEstimator()
        n_nodes = receiver.n_agents if receiver is not None else 0
        self._err_t = np.full(n_nodes, np.nan)  # per node: the fix time of the cached error,
        self._err_pos = np.zeros((n_nodes, 3))  # the fix's position error (m)
        self._err_vel = np.zeros((n_nodes, 3))  # and velocity error (m/s), E
        self._tick = -1
        self._value: tuple[Array, Array, Array, Array, Array] | None = None

    def at(self, tick: int, t: float, bus: Bus) -> tuple[Array, Array, Array, Array, Array]:
        """(estimated pos, estimated vel, euler, true pos, true vel), all (N, 3)."""
        if tick != self._tick or self._value is None:
            pos, vel, euler = self.truth.read(t, bus)
            if self.receiver is None:
                est_pos, est_vel = pos, vel
            else:
                fix = self.receiver.latest_shared(tick)  # read here only, never kept
                if self.ins and self.gps is not None:
                    est_pos, est_vel = self._ins(t, fix, pos, vel)
                else:
                    est_pos, est_vel = self.estimator.estimate(t, fix)
                if not fix.valid.all():  # before a node's first fix (the first latency after
                    # t = 0) its estimate is the state it was initialised with in flight
                    cold = ~fix.valid
                    est_pos[cold], est_vel[cold] = pos[cold], vel[cold]
            self._value = (est_pos, est_vel, euler, pos, vel)
            self._tick = tick
        return self._value

    def _ins(self, t: float, fix, pos: Array, vel: Array) -> tuple[Array, Array]:
        """Truth now plus each node's newest fix error (fix minus the truth at the fix), the
        position error growing by the fix's velocity error times the fix's age: dead reckoning
        from the last fix with ideal inertial sensors. In a GNSS outage the age grows and the
        estimate drifts at the last fix's velocity error."""
        valid = fix.valid
        t_fix = fix.t_fix_s
        if len(t_fix) <= _SCALAR_NODES:  # a few nodes: find the new fixes in Python
            self._new_errors_scalar(fix)
        else:
            new = valid & (t_fix != self._err_t)
            if new.any():  # new fixes: their errors against the truth at their epochs (one
                # epoch for all nodes but after an outage or at the start), in ascending order
                for epoch in sorted(set(t_fix[new].tolist())):
                    rows = new & (t_fix == epoch)
                    at_pos, at_vel = self.gps.history[round(epoch * self.gps.physics_hz)]
                    self._err_pos[rows] = fix.position[rows] - at_pos[rows]
                    self._err_vel[rows] = fix.velocity[rows] - at_vel[rows]
                self._err_t[new] = t_fix[new]
        if self.kernel:
            est_pos, est_vel = np.empty(pos.shape), np.empty(vel.shape)
            args = (pos, vel, t, t_fix, valid, self._err_pos, self._err_vel, est_pos, est_vel)
            if self._kernel(*args) == 0:
                return est_pos, est_vel
        est_pos, est_vel = pos.copy(), vel.copy()
        if valid.all():
            est_pos += self._err_pos + self._err_vel * (t - t_fix)[:, None]
            est_vel += self._err_vel
        else:
            age = (t - t_fix[valid])[:, None]
            est_pos[valid] = pos[valid] + (self._err_pos[valid] + self._err_vel[valid] * age)
            est_vel[valid] = vel[valid] + self._err_vel[valid]
        return est_pos, est_vel

    def _new_errors_scalar(self, fix) -> None:
        """The new fixes' errors as :meth:`_ins` finds them with numpy (the same rows, epochs
        and subtractions), the search in Python floats; the rows of one epoch that is every
        node's (the usual case) are subtracted as whole arrays."""
        t_fix = fix.t_fix_s.tolist()
        held, valid = self._err_t.tolist(), fix.valid.tolist()
        new = [k for k, tf in enumerate(t_fix) if valid[k] and tf != held[k]]
        if not new:
            return
        for epoch in sorted({t_fix[k] for k in new}):
            rows = [k for k in new if t_fix[k] == epoch]
            at_pos, at_vel = self.gps.history[round(epoch * self.gps.physics_hz)]
            if len(rows) == len(t_fix):
                self._err_pos[:] = fix.position - at_pos
                self._err_vel[:] = fix.velocity - at_vel
            else:
                self._err_pos[rows] = fix.position[rows] - at_pos[rows]
                self._err_vel[rows] = fix.velocity[rows] - at_vel[rows]
        self._err_t[new] = [t_fix[k] for k in new]


class GpsBlock:
    """Every node's GNSS receiver takes a fix of its true state at ``rates_hz.gps``. The truth at
    each fix is kept for a while (``history``), so an INS-aided estimate can tell the fix's error
    from the motion since."""

    name = "gps"
    at_end = False
    outputs = ()
    handles = ("gps.receiver",)

    def __init__(self, receiver: GpsReceiver, truth: NodeTruth, physics_hz: float) -> None:
        self.receiver = receiver
        self.truth = truth
        self.inputs = (truth.key,)
        self.physics_hz = physics_hz
        self.period_ticks = receiver.period_ticks
        self.history: dict[int, tuple[Array, Array]] = {}
        self._keep = receiver.latency_ticks + 4 * receiver.period_ticks

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        pos, vel, _ = self.truth.read(t, bus)
        self.receiver.measure(tick, pos, vel)
        self.history[tick] = (pos, vel)
        for old in [k for k in self.history if k < tick - self._keep]:
            del self.history[old]
        return None


@dataclass
class Radio:
    """The network side shared by the broadcast and sensing blocks: links, codec, decode cache."""

    network: Network
    codec: object  # StateCodec or ExactCodec: encode(sample) -> bytes, decode(bytes) -> samples
    needs_positions: bool
    broadcasts: np.ndarray  # (N,) packets broadcast per node

    def __post_init__(self) -> None:
        self._decoded: dict[bytes, list[StateSample]] = {}
        self._limit = 16 * len(self.broadcasts) + 64
        # encode_fields(sender, t, position, velocity, euler) -> bytes: the codec's prepared
        # variant where it has one (its decode of those bytes then skips parsing them)
        codec = self.codec
        self.encode = getattr(codec, "encode_fields_prepared", None) or codec.encode_fields

    def decode(self, payload: bytes) -> list[StateSample]:
        """Decode once per distinct payload (every receiver of a broadcast gets the same bytes);
        a bounded cache: the oldest entries go first, and a payload that outlives its entry is
        simply decoded again."""
        samples = self._decoded.get(payload)
        if samples is None:
            samples = self.codec.decode(payload)
            self._decoded[payload] = samples
            if len(self._decoded) > self._limit:
                del self._decoded[next(iter(self._decoded))]
        return samples


class BroadcastBlock:
    """Every node sends its estimated state on its outgoing links at ``rates_hz.network``."""

    name = "broadcast"
    at_end = False
    outputs = ()
    handles = ("network",)

    def __init__(self, radio: Radio, source: StateSource, period_ticks: int) -> None:
        self.radio = radio
        self.source = source
        self.inputs = (source.truth.key,)
        self.period_ticks = period_ticks

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        est_pos, est_vel, euler, true_pos, _ = self.source.at(tick, t, bus)
        radio = self.radio
        positions = true_pos if radio.needs_positions else None
        pos_l, vel_l, euler_l = est_pos.tolist(), est_vel.tolist(), euler.tolist()
        encode, send = radio.encode, radio.network.send
        isfinite = math.isfinite
        sent: list[int] = []  # the nodes that broadcast, counted at once (one numpy call)
        try:
            for k, (p, v) in enumerate(zip(pos_l, vel_l, strict=True)):
                if not (isfinite(p[0]) and isfinite(p[1]) and isfinite(p[2]) and isfinite(v[0])
                        and isfinite(v[1]) and isfinite(v[2])):  # fmt: skip
                    continue  # no estimate: nothing to broadcast
                send(tick, k, encode(k + 1, t, p, v, euler_l[k]), positions)
                sent.append(k)
        finally:  # (what was sent before an error is counted)
            if len(sent) == len(radio.broadcasts):
                radio.broadcasts += 1
            elif sent:
                radio.broadcasts[sent] += 1
        return None


STALE_POLICIES = ("hold", "straight", "turn", "decay")
"""What a follower assumes of the leader once its newest packet is older than
``leader_stale_after_s`` (before that, and for ``hold`` always, the position is dead-reckoned
at the last velocity and the other signals are held):

- ``hold``: the last estimate's turn terms (q_g_ddot, R_g_dot, R_g_ddot) stay as they were, so
  the law keeps turning its reference while the extrapolated leader flies straight;
- ``straight``: the leader flies straight at its last velocity; the turn terms are zero;
- ``turn``: the leader keeps turning at its last turn rate (a constant-turn-rate model), every
  signal consistent with that arc;
- ``decay``: the turn rate fades as exp(-age / leader_decay_s), so the predicted heading change
  is at most omega_0 * leader_decay_s.

See :meth:`EnvironmentSensingBlock._stale_leader`.
"""


def stale_leader_signals(
    policy: str, q0: Array, v0: Array, R0: Array, R0_dot: Array, age: Array, tau_s: float
) -> tuple[Array, Array, Array, Array, Array, Array]:
    """The leader's signals ``age`` (k,) s after its last estimate (q0, v0 (k, 3) m, m/s in E;
    R0, R0_dot (k, 3, 3)) under a stale policy of :data:`STALE_POLICIES` other than ``hold``:
    a horizontal turn at rate omega(s) from the last sample at the same horizontal and vertical
    speed. omega(0) = omega_0 is the last estimate's turn rate, read from R0_dot R0^T (a yaw
    rate about the NED down axis, rad/s); omega(s) is 0 (``straight``), omega_0 (``turn``, a
    constant-turn-rate model) or omega_0 exp(-s / tau_s) (``decay``). Returns (q_g, q_g_dot,
    q_g_ddot, R_g, R_g_dot, R_g_ddot) consistent with that motion: q_g_ddot = omega S v,
    R_g_dot = omega S R_g, R_g_ddot = (omega_dot S + omega^2 S^2) R_g, S the cross product by e3.
    The heading is integrated by Simpson's rule on 33 points (exact to ~1e-7 m here)."""
    if policy not in STALE_POLICIES or policy == "hold":
        raise ValueError(f"no stale-leader motion for policy {policy!r}")
    W = np.einsum("kab,kcb->kac", R0_dot, R0)
    omega0 = 0.5 * (W[:, 1, 0] - W[:, 0, 1])
    if policy == "straight":
        omega0 = np.zeros_like(omega0)
    K = 33
    s = age[:, None] * np.linspace(0.0, 1.0, K)[None, :]
    if policy == "decay":
        theta = omega0[:, None] * tau_s * (1.0 - np.exp(-s / tau_s))
        omega = omega0 * np.exp(-age / tau_s)
        omega_dot = -omega / tau_s
    else:
        theta = omega0[:, None] * s
        omega, omega_dot = omega0, np.zeros_like(omega0)
    psi = np.arctan2(v0[:, 1], v0[:, 0])[:, None] + theta
    v_h = np.hypot(v0[:, 0], v0[:, 1])
    weights = np.ones(K)
    weights[1:-1:2], weights[2:-1:2] = 4.0, 2.0
    h = age / (K - 1) / 3.0
    q = np.array(q0, dtype=float, copy=True)
    q[:, 0] += v_h * h * (np.cos(psi) @ weights)
    q[:, 1] += v_h * h * (np.sin(psi) @ weights)
    q[:, 2] += v0[:, 2] * age
    v = np.stack([v_h * np.cos(psi[:, -1]), v_h * np.sin(psi[:, -1]), v0[:, 2]], axis=1)
    R = velocity_frames(v)
    S = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    SR = np.einsum("ab,kbc->kac", S, R)
    acc = omega[:, None] * (v @ S.T)
    R_dot = omega[:, None, None] * SR
    R_ddot = omega_dot[:, None, None] * SR + (omega**2)[:, None, None] * np.einsum(
        "ab,kbc->kac", S, SR
    )
    return q, v, acc, R, R_dot, R_ddot


class EnvironmentSensingBlock:
    """What each follower knows at the control rate, through its receiver and the network."""

    name = "sensing"
    at_end = False
    handles = ("network",)

    def __init__(
        self,
        graph: Graph,
        d: Array,
        radio: Radio,
        source: StateSource,
        airspeed: AirspeedSensor | None,
        period_ticks: int,
        control_period_s: float,
        estimator_tau_s: float,
        physics_hz: float,
        extrapolate: bool,
        max_age_s: float,
        use_velocity_frames: bool,
        origin_alt_m: float,
        leader_truth: bool = False,
        leader_stale: str = "hold",
        leader_stale_after_s: float = 0.5,
        leader_decay_s: float = 2.5,
        kernels: str | None = None,
    ) -> None:
        self.kernel = use_kernels(kernels)
        self._kernels: tuple | None = None  # (leader, scatter-max, difference norms)
        if self.kernel:  # loaded (or compiled, once) now: not inside the first control period
            self._load_kernels()
        self.graph = graph
        self.d = d
        self.radio = radio
        self.source = source
        self.airspeed = airspeed
        self.period_ticks = period_ticks
        self.physics_hz = physics_hz
        self.extrapolate = extrapolate
        self.max_age_s = max_age_s
        self.use_velocity_frames = use_velocity_frames
        self.origin_alt_m = origin_alt_m
        self.leader_truth = leader_truth  # leader.signals: truth bypasses the network
        if leader_stale not in STALE_POLICIES:
            raise ValueError(f"leader_stale must be one of {', '.join(STALE_POLICIES)}")
        self.leader_stale = leader_stale
        self.leader_stale_after_s = float(leader_stale_after_s)
        self.leader_decay_s = float(leader_decay_s)
        sensed = (keys.SENSED_AGENTS, keys.SENSED_NEIGHBOURS, keys.SENSED_LEADER)
        own = () if airspeed is None else (keys.ESTIMATE_AIRSPEED,)
        self.inputs = tuple(dict.fromkeys(
            (source.truth.key,)
            + (() if use_velocity_frames else (keys.AGENTS,))
            + ((keys.LEADER,) if leader_truth else ())
            + ((keys.AIRCRAFT,) if airspeed is not None else ())
        ))  # fmt: skip
        self.optional_inputs = (keys.AGENTS,)
        self.outputs = (*sensed, *own, keys.RECORD_EDGE_AGE, keys.columns(self.name))
        self.checked = (*sensed, *own)
        self._columns: dict[str, Array] = {}
        n = graph.n
        self.n = n
        self.table = NeighbourTable(n, n + 1, kernels=kernels)
        self.leader_bank = LeaderEstimatorBank(n, control_period_s, estimator_tau_s, kernels)
        self._leader_t = np.full(n, -np.inf)  # send time of the last leader sample used
        self.received = np.zeros(n + 1, dtype=np.int64)  # packets delivered per receiving node
        # which senders each follower hears (its graph neighbours and the leader), to count the
        # packets sent to it: sent - received = lost or still in flight
        self._hears = np.zeros((n, n + 1))
        for sender, receiver in radio.network.links:
            if receiver < n:
                self._hears[receiver, sender] = 1.0
        # the same, as lists of senders (the packet counts are whole numbers: any order of
        # summation gives the matrix product's value)
        self._heard = [np.flatnonzero(row).tolist() for row in self._hears]
        self._edge_receiver = np.ascontiguousarray(graph.receiver, dtype=np.int64)
        self.edge_age = np.zeros(len(graph.receiver))  # age of the newest data per directed edge
        self.leader_age = np.full(n, np.inf)

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        radio, n = self.radio, self.n
        update, decode = self.table.update, radio.decode
        arrived = radio.network.deliver(tick)
        if arrived:
            counts = [0] * len(self.received)  # packets per receiving node, added at once
            try:
                for receiver, _sender, payload in arrived:
                    counts[receiver] += 1
                    for sample in decode(payload):
                        update(receiver, sample, t)
            finally:  # (what arrived before an error is counted)
                self.received += counts
        est_pos, est_vel, _, true_pos, _ = self.source.at(tick, t, bus)
        q, q_dot = est_pos[:n], est_vel[:n]
        if self.use_velocity_frames:  # aircraft: course angles from the velocity (Sec. VI)
            R, s = velocity_frames_and_speeds(q_dot)
        else:  # unicycle: its attitude is known (an AHRS); only position and velocity are sensed
            s = row_norms(q_dot)
            R = bus[keys.AGENTS].R
        agents = bus.get(keys.AGENTS)
        v = agents.v if agents is not None else np.tile(np.eye(3)[0], (n, 1))
        own = frozen_from(AgentStates, q=q, q_dot=q_dot, s=s, R=R, v=v)
        if self.leader_truth:
            leader = LeaderSignals.broadcast(n, *bus[keys.LEADER])
            self.leader_age = np.zeros(n)
        else:
            leader = self._leader(t, own)
        bus[keys.SENSED_AGENTS] = own
        bus[keys.SENSED_LEADER] = leader
        bus[keys.SENSED_NEIGHBOURS] = self._neighbours(t, own, leader)
        if self.airspeed is not None:
            st = bus[keys.AIRCRAFT]
            rho = None
            if n <= _SCALAR_NODES and n <= SCALAR_SENSORS:  # in Python floats, the same bits
                origin_alt = self.origin_alt_m
                rho = _isa_density_floats([origin_alt - z for z in st.position_m[:n, 2].tolist()])
            if rho is not None:
                airspeed = self.airspeed.measure_floats(st.airspeed_mps[:n].tolist(), rho)
            else:
                alt = self.origin_alt_m - st.position_m[:n, 2]
                airspeed = self.airspeed.measure(st.airspeed_mps[:n], isa_density(alt))
            bus[keys.ESTIMATE_AIRSPEED] = airspeed
        bus[keys.RECORD_EDGE_AGE] = self.edge_age
        extra = bus[keys.columns(self.name)] = self._columns
        extra["leader_age_s"] = self.leader_age  # a new array every step (never written to)
        extra["packets_received"] = self.received[:n].astype(float)
        sent = self.radio.broadcasts.tolist()
        extra["packets_sent_to"] = np.array([float(sum([sent[j] for j in senders]))
                                             for senders in self._heard])  # fmt: skip
        if self.kernel:
            _, scatter_max, difference_norms = self._kernels or self._load_kernels()
            if len(self.edge_age):  # the stalest neighbour data each follower holds (inf: never)
                oldest = np.zeros(n)
                scatter_max(oldest, self._edge_receiver, self.edge_age)
                extra["neighbour_age_max_s"] = oldest
            error = np.empty(n)
            difference_norms(q, true_pos[:n], error)
            extra["estimate_error_m"] = error
            return None
        if len(self.edge_age):  # the stalest neighbour data each follower holds (inf: never heard)
            oldest = np.zeros(n)
            np.maximum.at(oldest, self.graph.receiver, self.edge_age)
            extra["neighbour_age_max_s"] = oldest
        extra["estimate_error_m"] = row_norms(q - true_pos[:n])
        return None

    def _load_kernels(self) -> tuple:
        from testbed import loop_kernels as lk  # numba: imported here, not at module import

        self._kernels = (lk.leader_kernel, lk.scatter_max_kernel, lk.difference_norms_kernel)
        return self._kernels

    def report(self, record) -> Report:
        """The summary's packet counts, delays and ages, and estimate errors: per agent
        ``packets_sent``, ``packets_received``, ``rms_estimate_error_m``, ``leader_age_mean_s``,
        and the ``network`` section. ``record``: the run's :class:`~testbed.recorder.Recorder`."""
        k = record.count
        agents: dict[int, dict] = {}
        gps = record.extra.get("estimate_error_m")
        age = record.extra.get("leader_age_s")
        for i in range(self.n):
            row: dict = {
                "packets_sent": int(self.radio.broadcasts[i]),
                "packets_received": int(self.received[i]),
            }
            if gps is not None and k:
                row["rms_estimate_error_m"] = float(rms(gps[:k, i]))
            if age is not None and k:
                finite = age[:k, i][np.isfinite(age[:k, i])]
                row["leader_age_mean_s"] = float(finite.mean()) if len(finite) else None
            agents[i] = row
        stats = self.radio.network.stats()
        delays = np.concatenate([st.delays_s for st in stats]) if stats else np.zeros(0)
        sent = sum(st.sent for st in stats)
        delivered = sum(st.delivered for st in stats)
        lost = sum(st.lost for st in stats)
        network = {
            "links": len(stats),
            "packets_broadcast": int(self.radio.broadcasts.sum()),
            "link_packets_sent": sent,
            "link_packets_delivered": delivered,
            "link_packets_lost": lost,
            "loss_fraction": lost / (lost + delivered) if lost + delivered else None,
            "duplicates": sum(st.duplicated for st in stats),
            "delay_mean_ms": float(1000 * delays.mean()) if len(delays) else None,
            "delay_p95_ms": float(1000 * np.quantile(delays, 0.95)) if len(delays) else None,
            "stale_dropped": self.table.counters.stale,
        }
        return Report("network", network, agents)

    def _leader(self, t: float, own: AgentStates) -> LeaderSignals:
        """Each follower's estimate of the leader's signals (its bank row fed the leader packets
        it received); the compiled kernel unless ``kernels="numpy"`` (:meth:`_leader_reference`,
        the same bits)."""
        if not self.kernel:
            return self._leader_reference(t, own)
        n, bank = self.n, self.leader_bank
        kernel = (self._kernels or self._load_kernels())[0]
        t_send, pos, vel = self.table.column(n)
        snap_age, age = np.empty(n), np.empty(n)
        vectors, frames = np.empty((3, n, 3)), np.empty((3, n, 3, 3))
        stale_after = math.inf if self.leader_stale == "hold" else self.leader_stale_after_s
        flags = kernel(
            t_send, pos, vel, self._leader_t, t, self.physics_hz, bool(self.extrapolate),
            stale_after, bank.T, bank.a, bank.tau, *bank.state(), snap_age, age, vectors, frames,
            np.empty((n, 3, 3)),
        )  # fmt: skip
        if flags < 0:
            raise RuntimeError(f"leader estimate: the kernel's shapes do not fit n = {n}")
        self.leader_age = snap_age
        if flags == 0:  # no stale row, none that never heard the leader
            return frozen_from(
                LeaderSignals, q_g=vectors[0], q_g_dot=vectors[1], q_g_ddot=vectors[2],
                R_g=frames[0], R_g_dot=frames[1], R_g_ddot=frames[2],
            )  # fmt: skip
        signals = [vectors[0], vectors[1], vectors[2], frames[0], frames[1], frames[2]]
        return self._leader_replacements(signals, age, own)

    def _leader_reference(self, t: float, own: AgentStates) -> LeaderSignals:
        """:meth:`_leader` in numpy (the reference)."""
        n, bank = self.n, self.leader_bank
        snap = self.table.snapshot_reference(np.arange(n), np.full(n, n), t)
        self.leader_age = snap.age_s.copy()
        t_send = snap.t_send_s
        rows = np.flatnonzero(np.isfinite(t_send) & (t_send > self._leader_t))
        if len(rows):
            # the real spacing of each row's samples, on whole ticks (lost packets widen it)
            gap = t_send[rows] - self._leader_t[rows]
            dt = np.where(np.isfinite(gap), np.round(gap * self.physics_hz) / self.physics_hz, 0)
            bank.update(rows, snap.position_ned_m[rows], snap.velocity_ned_mps[rows], dt)
            self._leader_t[rows] = t_send[rows]
        age = np.maximum(t - self._leader_t, 0.0)
        q_g = bank.q_g.copy()
        if self.extrapolate:
            moving = np.isfinite(age) & (age != 0.0)
            q_g[moving] = bank.q_g[moving] + bank.q_g_dot[moving] * age[moving, None]
        signals = [q_g, bank.q_g_dot.copy(), bank.q_g_ddot.copy(), bank.R_g.copy(),
                   bank.R_g_dot.copy(), bank.R_g_ddot.copy()]  # fmt: skip
        return self._leader_replacements(signals, age, own)

    def _leader_replacements(self, signals: list[Array], age: Array, own: AgentStates):
        """The leader's signals after the stale policy (rows whose newest sample is older than
        ``leader_stale_after_s``) and for the followers that never heard it (hold course)."""
        bank = self.leader_bank
        if self.leader_stale != "hold":
            stale = np.isfinite(age) & (age > self.leader_stale_after_s)
            if stale.any():
                for k, value in enumerate(self._stale_leader(stale, age[stale])):
                    signals[k][stale] = value
        deaf = bank.seen == 0
        if deaf.any():  # never heard the leader: hold course (p_d = own velocity)
            R_i = own.R[deaf]
            signals[0][deaf] = own.q[deaf] - np.einsum("kab,kb->ka", R_i, self.d[deaf])
            signals[1][deaf] = own.q_dot[deaf]
            signals[2][deaf] = 0.0
            signals[3][deaf] = R_i
            signals[4][deaf] = 0.0
            signals[5][deaf] = 0.0
        return LeaderSignals(*signals)

    def _stale_leader(self, rows: NDArray, age: Array) -> tuple[Array, ...]:
        """The leader's signals for ``rows`` whose newest sample is ``age`` (k,) s old, under
        the stale policy (:func:`stale_leader_signals` of the bank's last estimate)."""
        bank = self.leader_bank
        return stale_leader_signals(
            self.leader_stale, bank.q_g[rows], bank.q_g_dot[rows], bank.R_g[rows],
            bank.R_g_dot[rows], age, self.leader_decay_s,
        )  # fmt: skip

    def _neighbours(self, t: float, own: AgentStates, leader: LeaderSignals) -> NeighbourData:
        g = self.graph
        if len(g.receiver) == 0:
            empty = np.zeros((0, 3))
            return NeighbourData(empty, empty)
        snap = self.table.snapshot(
            g.receiver, g.neighbour, t, extrapolate=self.extrapolate, max_age_s=self.max_age_s
        )
        self.edge_age = snap.age_s
        q_j, q_dot_j = snap.position_ned_m, snap.velocity_ned_mps
        if self.table.last_invalid:  # stale or never heard: the edge term vanishes
            bad = ~snap.valid
            i, j = g.receiver[bad], g.neighbour[bad]
            d_ij = self.d[i] - self.d[j]
            q_j = q_j.copy()
            q_dot_j = q_dot_j.copy()
            q_j[bad] = own.q[i] - np.einsum("eab,eb->ea", leader.R_g[i], d_ij)
            q_dot_j[bad] = own.q_dot[i] - np.einsum("eab,eb->ea", leader.R_g_dot[i], d_ij)
        return frozen_from(NeighbourData, q=q_j, q_dot=q_dot_j)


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
