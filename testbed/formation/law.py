"""The leader-fixed formation law of Heintz & Hoagg, equations (6)-(9), (13) and (14).

Everything is vectorised over agents: per-agent arrays have a leading axis of length n, and the
consensus sums of (6) and (8) run over the 2E directed edges of the :class:`~.graph.Graph` and are
gathered into their receivers with one sparse product, so there is no Python loop over agents.

Frames and units: positions q (m) and velocities (m/s) are resolved in the inertial frame E; R_i
rotates the body frame B_i to E and R_g rotates the leader frame B_g to E; offsets d_i (m) are
resolved in B_g; speeds in m/s; Omega_i (rad/s) is the skew-symmetric angular velocity of B_i
relative to E resolved in B_i.

Gains alpha_i and beta_ij are diagonal m x m matrices stored as their diagonals (the Sec. VI
generalisation; a scalar gain is the same value on every axis).

Two implementations of :meth:`FormationLaw.evaluate`: the numpy functions of this module, which are
the reference, and a compiled kernel (:mod:`.law_kernel`, numba) that performs the same operations
in the same order in one call: about 20 us against 0.7 ms at n = 3 (``scripts/bench_law.py``).
The kernel is the default; ``TESTBED_LAW=numpy`` in the environment (read at import) or
``FormationLaw(..., backend="numpy")`` selects the reference. ``tests/test_law_kernel.py`` holds
the two to agreement at round-off.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from testbed.arrays import clamp, frozen_from
from testbed.formation.barrier import barrier, barrier_denominator, barrier_dsd
from testbed.formation.graph import Graph
from testbed.formation.saturation import rho, rho_prime_apply

Array = NDArray[np.float64]

BACKENDS = ("kernel", "numpy")
#: the default implementation of :meth:`FormationLaw.evaluate` (``TESTBED_LAW``, else the kernel)
BACKEND = os.environ.get("TESTBED_LAW", "kernel").strip().lower() or "kernel"


@dataclass(frozen=True)
class Gains:
    """Per-agent gains and limits of the law, all arrays of length n (or (n, m) per axis).

    Attributes:
        alpha: (n, m) diagonal of alpha_i >= 0 (leader-position feedback; 0 = agent has no q_g).
        gamma: (n,) gamma_i > 0 (speed-error gain of (13), 1/s).
        eta: (n,) eta_i > 0 (pointing gain of (14), s/m^2).
        nu1: nu_1 > 0 of (4), m^2.
        nu2: nu_2 > 0 of (4), dimensionless.
        s_low, s_high: (n,) speed limits of S_i (m/s); -inf / +inf when absent.
        f_per_s, g_per_s: (n,) the speed model (2) assumed by (13): f_i(s) = f_per_s * s,
            g_i = g_per_s (both 1/s; the paper uses -0.4 and 0.4).
    """

    alpha: Array
    gamma: Array
    eta: Array
    nu1: float
    nu2: float
    s_low: Array
    s_high: Array
    f_per_s: Array
    g_per_s: Array


@dataclass(frozen=True)
class LeaderSignals:
    """What each agent knows of the leader: q_g, its first two derivatives, R_g and its two.

    Arrays have a leading agent axis (n, m) / (n, m, m) so every agent may hold its own estimate;
    :meth:`broadcast` shares one true signal among n agents without copying. Rows of ``q_g`` of
    agents with alpha_i = 0 are never used (they may be NaN: such agents do not measure q_g).
    """

    q_g: Array
    q_g_dot: Array
    q_g_ddot: Array
    R_g: Array
    R_g_dot: Array
    R_g_ddot: Array

    @classmethod
    def broadcast(
        cls,
        n: int,
        q_g: Array,
        q_g_dot: Array,
        q_g_ddot: Array,
        R_g: Array,
        R_g_dot: Array,
        R_g_ddot: Array,
    ) -> LeaderSignals:
        """The same leader signals (shapes (m,) and (m, m)) for all n agents."""
        m = len(q_g)
        return cls(
            *(np.broadcast_to(a, (n, m)) for a in (q_g, q_g_dot, q_g_ddot)),
            *(np.broadcast_to(a, (n, m, m)) for a in (R_g, R_g_dot, R_g_ddot)),
        )


@dataclass(frozen=True)
class AgentStates:
    """The states the law feeds back, in E: q (n, m), q_dot (n, m), s (n,), R (n, m, m), v (n, m).

    ``v`` is the unit vector with q_dot = s R v, (1); fixed-wing agents use v_i = e_1 (Sec. VI).
    """

    q: Array
    q_dot: Array
    s: Array
    R: Array
    v: Array


@dataclass(frozen=True)
class NeighbourData:
    """What each receiver knows of each neighbour, one row per directed edge of the graph.

    q: (2E, m) the neighbour's position as the receiver has it; q_dot: (2E, m) its velocity.
    """

    q: Array
    q_dot: Array

    @classmethod
    def ideal(cls, graph: Graph, states: AgentStates) -> NeighbourData:
        """Perfect, instantaneous relative-position feedback (the paper's assumption)."""
        return cls(states.q[graph.neighbour], states.q_dot[graph.neighbour])


@dataclass(frozen=True)
class LawOutput:
    """One evaluation of the law for all agents (shapes (n, m), (n,) or (n, m, m)).

    zeta: position error q_i - q_g - R_g d_i as the agent knows it (NaN rows where alpha_i = 0 and
        q_g is unknown); p_d (6); s_d (7); p_d_dot (8); s_d_dot (9); u (13); Omega (14);
        b_d = p_d / s_d the desired pointing direction; outside_limits: s_i not in S_i;
        a1_violated: s_d,i not in S_i (assumption (A1) fails at this instant).
    """

    zeta: Array
    p_d: Array
    s_d: Array
    p_d_dot: Array
    s_d_dot: Array
    u: Array
    Omega: Array
    b_d: Array
    outside_limits: NDArray[np.bool_]
    a1_violated: NDArray[np.bool_]


def position_error(q: Array, q_g: Array, R_g: Array, d: Array) -> Array:
    """zeta_i = q_i - q_g - R_g d_i (Sec. IV), shape (n, m)."""
    return q - q_g - _apply(R_g, d)


def desired_velocity(
    graph: Graph,
    gains: Gains,
    d: Array,
    states: AgentStates,
    nbrs: NeighbourData,
    leader: LeaderSignals,
    x: Array | None = None,
) -> tuple[Array, Array]:
    """Equation (6), the desired velocity p_d,i in E (m/s); also returns zeta (n, m).

    p_d,i = q_g_dot + R_g_dot d_i - alpha_i rho(q_i - q_g - R_g d_i)
            + sum_{j in N_i} beta_ij rho(q_j - q_i + R_g d_ij).

    ``x`` optionally passes the per-edge arguments q_j - q_i + R_g d_ij already computed.
    """
    p_d = leader.q_g_dot + _apply(leader.R_g_dot, d)
    zeta = _leader_error(gains, d, states, leader)
    has_q_g = np.any(gains.alpha > 0, axis=1, keepdims=True)
    p_d = p_d - np.where(has_q_g, gains.alpha * rho(zeta, gains.nu1, gains.nu2), 0.0)
    if len(graph.receiver):
        if x is None:
            x = _edge_offsets(graph, d, states.q, nbrs.q, leader.R_g)
        p_d = p_d + graph.gather @ (graph.beta_directed * rho(x, gains.nu1, gains.nu2))
    return p_d, zeta


def desired_velocity_rate(
    graph: Graph,
    gains: Gains,
    d: Array,
    states: AgentStates,
    nbrs: NeighbourData,
    leader: LeaderSignals,
    zeta: Array,
    x: Array | None = None,
) -> Array:
    """Equation (8), the time derivative p_d_dot,i of (6) in E (m/s^2).

    p_d_dot,i = q_g_ddot + R_g_ddot d_i - alpha_i rho'(zeta_i)(q_i_dot - q_g_dot - R_g_dot d_i)
                + sum_j beta_ij rho'(q_j - q_i + R_g d_ij)(q_j_dot - q_i_dot + R_g_dot d_ij).
    """
    rate = leader.q_g_ddot + _apply(leader.R_g_ddot, d)
    zeta_dot = states.q_dot - leader.q_g_dot - _apply(leader.R_g_dot, d)
    has_q_g = np.any(gains.alpha > 0, axis=1, keepdims=True)
    term = rho_prime_apply(zeta, zeta_dot, gains.nu1, gains.nu2)
    rate = rate - np.where(has_q_g, gains.alpha * term, 0.0)
    if len(graph.receiver):
        if x is None:
            x = _edge_offsets(graph, d, states.q, nbrs.q, leader.R_g)
        x_dot = _edge_offsets(graph, d, states.q_dot, nbrs.q_dot, leader.R_g_dot)
        y = rho_prime_apply(x, x_dot, gains.nu1, gains.nu2)
        rate = rate + graph.gather @ (graph.beta_directed * y)
    return rate


def desired_speed(p_d: Array) -> Array:
    """Equation (7), s_d,i = ||p_d,i|| (m/s), shape (n,)."""
    return np.sqrt(np.einsum("na,na->n", p_d, p_d))


def desired_speed_rate(p_d: Array, p_d_dot: Array, s_d: Array) -> Array:
    """Equation (9), s_d_dot,i = p_d,i^T p_d_dot,i / s_d,i (m/s^2), shape (n,)."""
    return np.einsum("na,na->n", p_d, p_d_dot) / s_d


def speed_control(s: Array, s_d: Array, s_d_dot: Array, gains: Gains) -> Array:
    """Equation (13), the speed-dynamics input u_i (m/s for the paper's f, g), shape (n,).

    u_i = -1/g_i [ f_i + (gamma_i (s - s_d) h + ((s - s_d) dh/ds_d - h) s_d_dot)
                         / (h + (s - s_d) dh/ds) ].

    With both limits infinite h = 1 and its partials vanish, so (13) becomes
    u = -(f + gamma (s - s_d) - s_d_dot) / g, the limit the paper's flight used.
    """
    lo, hi = gains.s_low, gains.s_high
    h = barrier(s, s_d, lo, hi)
    e = s - s_d
    num = gains.gamma * e * h + (e * barrier_dsd(s, s_d, lo, hi) - h) * s_d_dot
    f = gains.f_per_s * s
    return -(f + num / barrier_denominator(s, s_d, lo, hi)) / gains.g_per_s


def angular_velocity_control(
    R: Array, v: Array, p_d: Array, p_d_dot: Array, s_d: Array, eta: Array
) -> Array:
    """Equation (14), Omega_i in so(m) (rad/s), shape (n, m, m).

    Omega_i = eta_i s_d (R^T p_d v^T - v p_d^T R) + (1/s_d^2) R^T (p_d_dot p_d^T - p_d p_d_dot^T) R.
    With a = R^T p_d and b = R^T p_d_dot both terms are outer-product differences in B_i.
    """
    a = np.einsum("nba,nb->na", R, p_d)
    b = np.einsum("nba,nb->na", R, p_d_dot)
    # Both terms are antisymmetrised outer products with a: Omega = a w^T - w a^T, with
    # w = eta s_d v - b / s_d^2 (one outer product instead of four).
    w = (eta * s_d)[:, None] * v - b / (s_d**2)[:, None]
    M = a[:, :, None] * w[:, None, :]
    return M - np.swapaxes(M, 1, 2)


class FormationLaw:
    """Equations (4)-(14) for a fixed graph, offsets and gains, evaluated for all agents at once.

    ``backend`` chooses the implementation of :meth:`evaluate`: ``"kernel"`` (compiled,
    :mod:`.law_kernel`) or ``"numpy"`` (this module's functions, the reference); None takes the
    module default :data:`BACKEND` (environment variable ``TESTBED_LAW``).
    """

    def __init__(self, graph: Graph, d: Array, gains: Gains, backend: str | None = None) -> None:
        """Args: graph; d (n, m) offsets d_i in B_g (m); gains; backend (see the class)."""
        backend = BACKEND if backend is None else backend
        if backend not in BACKENDS:
            raise ValueError(
                f"unknown formation-law backend {backend!r} (TESTBED_LAW or backend=): "
                f"choose one of {', '.join(BACKENDS)}"
            )
        self.backend = backend
        self.graph = graph
        self.d = np.asarray(d, dtype=float)
        self.gains = gains
        finite_lo = np.isfinite(gains.s_low)
        finite_hi = np.isfinite(gains.s_high)
        span = np.where(finite_lo & finite_hi, gains.s_high - gains.s_low, 1.0)
        # Margin used to keep the barrier's arguments strictly inside S_i when a real plant has
        # already left it (the law is undefined there); such samples are flagged, never hidden.
        self._margin = 1e-6 * span
        self._constants: tuple | None = None  # the kernel's fixed arguments, built on first use

    def __getstate__(self) -> dict:
        """Pickled and copied without the compiled kernel (rebuilt on the next evaluation)."""
        return {**self.__dict__, "_constants": None}

    def evaluate(
        self, states: AgentStates, nbrs: NeighbourData, leader: LeaderSignals
    ) -> LawOutput:
        """Evaluate (6)-(9), (13), (14) for every agent from their feedback."""
        if self.backend == "kernel":
            return self._evaluate_kernel(states, nbrs, leader)
        return self.evaluate_reference(states, nbrs, leader)

    def evaluate_reference(
        self, states: AgentStates, nbrs: NeighbourData, leader: LeaderSignals
    ) -> LawOutput:
        """:meth:`evaluate` with this module's numpy functions (the reference)."""
        g = self.gains
        x = _edge_offsets(self.graph, self.d, states.q, nbrs.q, leader.R_g)
        p_d, zeta = desired_velocity(self.graph, g, self.d, states, nbrs, leader, x)
        p_d_dot = desired_velocity_rate(self.graph, g, self.d, states, nbrs, leader, zeta, x)
        s_d = desired_speed(p_d)
        s_d_dot = desired_speed_rate(p_d, p_d_dot, s_d)
        outside = (states.s <= g.s_low) | (states.s >= g.s_high)
        a1_violated = (s_d <= g.s_low) | (s_d >= g.s_high)
        lo, hi = g.s_low + self._margin, g.s_high - self._margin
        s_in = clamp(states.s, lo, hi)
        s_d_in = clamp(s_d, lo, hi)
        u = speed_control(s_in, s_d_in, s_d_dot, g)
        Omega = angular_velocity_control(states.R, states.v, p_d, p_d_dot, s_d, g.eta)
        return LawOutput(
            zeta=zeta,
            p_d=p_d,
            s_d=s_d,
            p_d_dot=p_d_dot,
            s_d_dot=s_d_dot,
            u=u,
            Omega=Omega,
            b_d=p_d / s_d[:, None],
            outside_limits=outside,
            a1_violated=a1_violated,
        )

    def _kernel_constants(self) -> tuple:
        """The compiled kernel and its fixed arguments: nu1, nu2, the per-agent constants (gains,
        clamp limits, offsets: columns ``law_kernel.PER_AGENT``, alpha, d), the directed edges
        (receiver, neighbour) and their beta."""
        from testbed.formation.law_kernel import evaluate_kernel  # loaded on first use

        g, (n, m) = self.gains, self.d.shape
        columns = (
            g.gamma, g.eta, g.s_low, g.s_high, g.f_per_s, g.g_per_s,
            g.s_low + self._margin, g.s_high - self._margin,
        )  # fmt: skip
        per_agent = np.empty((n, len(columns) + 2 * m))
        for k, value in enumerate(columns):
            per_agent[:, k] = value
        per_agent[:, len(columns) : len(columns) + m] = g.alpha
        per_agent[:, len(columns) + m :] = self.d
        graph = self.graph
        edges = np.ascontiguousarray(np.stack([graph.receiver, graph.neighbour], axis=1))
        beta = np.empty((len(graph.receiver), m))
        beta[:] = graph.beta_directed
        self._constants = (
            evaluate_kernel,
            (float(g.nu1), float(g.nu2), per_agent, edges.astype(np.int64), beta),
        )
        return self._constants

    def _evaluate_kernel(
        self, states: AgentStates, nbrs: NeighbourData, leader: LeaderSignals
    ) -> LawOutput:
        """:meth:`evaluate` by the compiled kernel, into output arrays allocated afresh every
        call (the bus and the recorder keep references to them)."""
        kernel, constants = self._constants or self._kernel_constants()
        n, m = self.d.shape
        empty = np.empty
        out = (
            empty((n, m)), empty((n, m)), empty((n, m)), empty((n, m)),
            empty(n), empty(n), empty(n), empty((n, m, m)),
            empty(n, dtype=np.bool_), empty(n, dtype=np.bool_),
        )  # fmt: skip
        inputs = (
            states.q, states.q_dot, states.s, states.R, states.v, nbrs.q, nbrs.q_dot,
            leader.q_g, leader.q_g_dot, leader.q_g_ddot, leader.R_g, leader.R_g_dot,
            leader.R_g_ddot,
        )  # fmt: skip
        try:
            status = kernel(*inputs, *constants, *out)
        except TypeError:  # not float64 arrays (lists, integers...): convert as the reference does
            inputs = tuple(np.asarray(a, dtype=float) for a in inputs)
            status = kernel(*inputs, *constants, *out)
        if status:
            from testbed.formation.law_kernel import ARGUMENTS

            k = status - 1
            raise ValueError(
                f"formation law: {ARGUMENTS[k]} has shape {np.shape(inputs[k])} "
                f"for n = {n} agents, m = {m}, {len(self.graph.receiver)} directed edges"
            )
        zeta, p_d, p_d_dot, b_d, s_d, s_d_dot, u, Omega, outside, a1_violated = out
        return frozen_from(
            LawOutput,
            zeta=zeta,
            p_d=p_d,
            s_d=s_d,
            p_d_dot=p_d_dot,
            s_d_dot=s_d_dot,
            u=u,
            Omega=Omega,
            b_d=b_d,
            outside_limits=outside,
            a1_violated=a1_violated,
        )


def _leader_error(gains: Gains, d: Array, states: AgentStates, leader: LeaderSignals) -> Array:
    """zeta_i for agents with alpha_i > 0 on some axis; NaN rows for agents that have no q_g."""
    measures = np.any(gains.alpha > 0, axis=1)
    return np.where(measures[:, None], position_error(states.q, leader.q_g, leader.R_g, d), np.nan)


def _apply(R: Array, d: Array) -> Array:
    """R_i d_i for every agent, (n, m); one matrix product when R is shared (broadcast)."""
    if R.strides[0] == 0:  # the same sums in the same order as the per-agent path, bit for bit
        return np.einsum("ab,nb->na", R[0], d)
    return np.einsum("nab,nb->na", R, d)


def _edge_offsets(graph: Graph, d: Array, own: Array, nbr: Array, R: Array) -> Array:
    """Per directed edge (i <- j): nbr_j - own_i + R^{(i)} d_ij, shape (2E, m).

    With (own, nbr, R) = (q, q_j, R_g) this is q_j - q_i + R_g d_ij = zeta_j - zeta_i, the argument
    of rho in (6); with velocities and R_g_dot it is the bracket multiplied by rho' in (8).
    ``R`` (n, m, m) holds each receiver's own leader attitude (or its rate); when all agents share
    one (a broadcast array) a single matrix product serves every edge.
    """
    i, j = graph.receiver, graph.neighbour
    d_ij = d[i] - d[j]
    if R.strides[0] == 0:
        return nbr - own[i] + np.einsum("ab,eb->ea", R[0], d_ij)
    return nbr - own[i] + np.einsum("eab,eb->ea", R[i], d_ij)
