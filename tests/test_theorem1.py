"""The paper's closed-loop results, checked numerically on the ideal unicycle (1)-(3).

- Theorem 1: from random initial conditions in Q, ||zeta||, |s - s_d| and ||R v - b_d|| fall below
  1e-3 of their initial size, for m = 2, 3, 4 on connected graphs with one alpha_l > 0;
- Proposition 3 i): with s R v = p_d, V_0 = sum ||zeta_i||^2 never increases and its rate is (16);
- Proposition 3 iii)/iv): with every alpha_i = 0, (O1) and (O2) hold but (O3) does not;
- (O4): with tight speed limits, every sampled speed stays strictly inside them, where the same
  gains without the barrier leave them.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_gains, make_graph, random_rotation

from testbed.assembly.unicycle import unicycle_simulation
from testbed.build import initial_rotation
from testbed.formation import AgentStates, FormationLaw, LeaderSignals, NeighbourData
from testbed.formation.law import desired_velocity
from testbed.leaders import Circle, StraightLine
from testbed.plants.unicycle import UnicycleState


def _errors(law: FormationLaw, states, leader_signals, t: float):
    """(||zeta||, |s - s_d|, ||R v - b_d||) over all agents, from a fresh law evaluation."""
    n = law.graph.n
    lead = LeaderSignals.broadcast(n, *leader_signals.sample(t).at(0))
    out = law.evaluate(states, NeighbourData.ideal(law.graph, states), lead)
    q_g, _, _, R_g, _, _ = leader_signals.sample(t).at(0)
    zeta = states.q - q_g - law.d @ R_g.T
    pointing = np.einsum("nab,nb->na", states.R, states.v) - out.b_d
    return (
        float(np.linalg.norm(zeta)),
        float(np.linalg.norm(states.s - out.s_d)),
        float(np.linalg.norm(pointing)),
        out,
    )


def _random_connected_edges(rng, n):
    """A random spanning tree plus a few extra edges: connected, undirected, no self-loops."""
    ids = [f"a{k}" for k in range(n)]
    order = rng.permutation(n)
    edges = {tuple(sorted((order[k], order[rng.integers(0, k)]))) for k in range(1, n)}
    for _ in range(n // 2):
        i, j = rng.choice(n, 2, replace=False)
        edges.add(tuple(sorted((i, j))))
    return [(ids[i], ids[j]) for i, j in sorted(edges)]


CASES = [
    (2, "line", 11),
    (2, "circle", 12),
    (3, "line", 21),
    (3, "circle", 22),
    (4, "line", 31),
    (4, "circle", 32),
]


@pytest.mark.parametrize(("m", "path", "seed"), CASES)
def test_theorem1_convergence_from_random_initial_conditions(m, path, seed):
    rng = np.random.default_rng(seed)
    n = 5
    graph = make_graph(n, m, beta=2.0, edges=_random_connected_edges(rng, n))
    alpha = np.zeros((n, m))
    alpha[rng.integers(n)] = 3.0  # exactly one agent measures q_g
    gains = make_gains(n, m, alpha=alpha, nu1=9.0, nu2=1.0, eta=0.01, gamma=1.0)
    d = rng.normal(scale=15.0, size=(n, m))
    law = FormationLaw(graph, d, gains)
    if path == "line":
        direction = rng.normal(size=m)
        leader = StraightLine(m, 15.0, np.zeros(m), direction)
    else:
        leader = Circle(m, 15.0, 250.0)
    smp = leader.sample(0.0)
    slots = smp.q_g[0] + d @ smp.R_g[0].T
    q0 = slots + rng.uniform(-60.0, 60.0, size=(n, m))
    s0 = rng.uniform(8.0, 22.0, size=n)
    R0 = np.array([random_rotation(rng, m) for _ in range(n)])
    v = np.zeros((n, m))
    v[:, 0] = 1.0
    physics_hz, duration = 50.0, 150.0
    sim, _ = unicycle_simulation(
        law, leader, UnicycleState(q0, s0, R0), v, physics_hz, 1, int(duration * physics_hz)
    )
    st0 = AgentStates(q=q0, q_dot=s0[:, None] * np.einsum("nab,nb->na", R0, v), s=s0, R=R0, v=v)
    z0, s_err0, b0, out0 = _errors(law, st0, leader, 0.0)
    # initial conditions are in Q: R_i(0) v_i is not exactly opposite b_d,i(0)
    assert np.all(np.einsum("nab,nb,na->n", R0, v, out0.b_d) > -1 + 1e-9)
    result = sim.run()
    assert result.status == "completed"
    z1, s_err1, b1, _ = _errors(law, sim.bus["agents"], leader, result.sim_time_s)
    assert z1 < 1e-3 * z0, (z0, z1)
    assert s_err1 < 1e-3 * s_err0, (s_err0, s_err1)
    assert b1 < 1e-3 * b0, (b0, b1)


def _kinematic_run(law, leader, q0, duration, dt):
    """Integrate (15) with s_i R_i v_i = p_d,i exactly (RK4); returns times and zeta (K, n, m)."""
    n, m = q0.shape

    def p_d(t, q):
        lead = LeaderSignals.broadcast(n, *leader.sample(t).at(0))
        # (6) needs only positions; the other state fields are unused placeholders here
        st = AgentStates(q=q, q_dot=np.zeros_like(q), s=np.ones(n), R=eye, v=eye[:, 0])
        nb = NeighbourData.ideal(law.graph, st)
        return desired_velocity(law.graph, law.gains, law.d, st, nb, lead)[0]

    def zeta(t, q):
        q_g, _, _, R_g, _, _ = leader.sample(t).at(0)
        return q - q_g - law.d @ R_g.T

    eye = np.broadcast_to(np.eye(m), (n, m, m))
    steps = round(duration / dt)
    q = q0.copy()
    out = [zeta(0.0, q)]
    for k in range(steps):
        t = k * dt
        k1 = p_d(t, q)
        k2 = p_d(t + dt / 2, q + dt / 2 * k1)
        k3 = p_d(t + dt / 2, q + dt / 2 * k2)
        k4 = p_d(t + dt, q + dt * k3)
        q = q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(zeta(t + dt, q))
    return np.arange(steps + 1) * dt, np.array(out)


def test_proposition3_V0_non_increasing_and_rate_is_eq16():
    rng = np.random.default_rng(5)
    n, m = 6, 3
    graph = make_graph(n, m, beta=2.0)
    alpha = np.zeros((n, m))
    alpha[0] = 1.5
    nu1, nu2 = 25.0, 1.0
    gains = make_gains(n, m, alpha=alpha, nu1=nu1, nu2=nu2)
    d = rng.normal(scale=10.0, size=(n, m))
    law = FormationLaw(graph, d, gains)
    leader = Circle(m, 15.0, 200.0, altitude_m=50.0)
    q_slot = leader.sample(0.0).q_g[0] + d @ leader.sample(0.0).R_g[0].T
    q0 = q_slot + rng.normal(scale=40.0, size=(n, m))
    dt = 0.02
    _, zeta = _kinematic_run(law, leader, q0, 40.0, dt)
    V0 = np.einsum("kna,kna->k", zeta, zeta)
    assert np.all(np.diff(V0) <= 1e-9 * V0[:-1]), np.diff(V0).max()
    assert V0[-1] < 0.2 * V0[0]  # and it does fall
    # (16), written independently of the law:
    #   -sum_i [2 alpha sigma ||z_i||^2 + sum_j beta sigma ||z_i - z_j||^2]
    for k in (0, 100, 1000):
        z = zeta[k]
        rate = 0.0
        for i in range(n):
            rate -= 2 * 1.5 * (i == 0) * z[i] @ z[i] / np.sqrt(nu1 + nu2 * z[i] @ z[i])
            for j in graph.neighbours(i):
                w = z[i] - z[j]
                rate -= 2.0 * (w @ w) / np.sqrt(nu1 + nu2 * w @ w)
        fd = (V0[k + 1] - V0[k - 1]) / (2 * dt) if k else (V0[1] - V0[0]) / dt
        tol = 1e-3 if k else 2e-2
        assert np.isclose(fd, rate, rtol=tol), (k, fd, rate)


def test_all_alpha_zero_forms_the_shape_but_not_at_the_leader():
    """(O1), (O2) hold and (O3) fails when no agent measures q_g (Prop. 3 iii, iv)."""
    rng = np.random.default_rng(9)
    n, m = 4, 3
    graph = make_graph(n, m, beta=3.0)
    gains = make_gains(n, m, alpha=0.0, nu1=9.0, eta=0.01)
    d = np.array([[-10.0, 10, 0], [-10, -10, 0], [-20, 0, 5], [0, 0, -5]])
    law = FormationLaw(graph, d, gains)
    leader = StraightLine(m, 15.0, np.zeros(m), [1.0, 0.5, 0.0])
    smp = leader.sample(0.0)
    q0 = (
        smp.q_g[0]
        + d @ smp.R_g[0].T
        + np.array([[40.0, 30, -10]])
        + rng.normal(scale=20, size=(n, m))
    )
    s0 = rng.uniform(12, 18, n)
    R0 = np.array([initial_rotation(20.0 * k, 0.0, m) for k in range(n)])
    v = np.eye(m)[[0] * n]
    sim, _ = unicycle_simulation(law, leader, UnicycleState(q0, s0, R0), v, 50.0, 1, 7500)
    assert sim.run().status == "completed"
    st = sim.bus["agents"]
    t_end = 150.0
    q_g, q_g_dot, _, R_g, R_g_dot, _ = leader.sample(t_end).at(0)
    # (O1): R_g^T (q_i - q_j) -> d_ij
    for i in range(n):
        for j in range(n):
            assert np.allclose(R_g.T @ (st.q[i] - st.q[j]), d[i] - d[j], atol=1e-3)
    # (O2): q_i_dot - q_g_dot - R_g_dot d_i -> 0
    assert np.allclose(st.q_dot - q_g_dot - d @ R_g_dot.T, 0.0, atol=1e-3)
    # (O3) fails: the common offset stays well away from zero
    zeta = st.q - q_g - d @ R_g.T
    assert np.allclose(zeta, zeta.mean(axis=0), atol=1e-3)
    assert np.linalg.norm(zeta.mean(axis=0)) > 10.0


def _circle_with_limits(limits, gamma=0.05):
    m, n = 3, 2
    leader = Circle(m, 16.0, 150.0, altitude_m=100)
    # clockwise circle: the centre is to the right, so the left (-y) offset is the outer slot
    d = np.array([[0.0, -30.0, 0.0], [0.0, 30.0, 0.0]])
    alpha = np.zeros((n, m))
    alpha[0] = 4.0
    gains = make_gains(
        n, m, alpha=alpha, nu1=400.0, gamma=gamma, eta=0.01, s_low=limits[0], s_high=limits[1]
    )
    law = FormationLaw(make_graph(n, m, beta=0.5), d, gains)
    smp = leader.sample(0.0)
    q0 = smp.q_g[0] + d @ smp.R_g[0].T + np.array([[60.0, 0, 0], [40.0, 0, 0]])
    R0 = np.array([np.eye(m)] * n)
    state = UnicycleState(q0, np.array([19.9, 12.3]), R0)
    sim, rec = unicycle_simulation(law, leader, state, np.eye(m)[[0, 0]], 50.0, 1, 6000)
    assert sim.run().status == "completed"
    return rec


def test_speed_barrier_keeps_speeds_strictly_inside_limits():
    lo, hi = 12.0, 20.0
    free = _circle_with_limits((-np.inf, np.inf))
    assert free.s[: free.count].max() > hi + 0.1  # without the barrier the same gains leave S
    rec = _circle_with_limits((lo, hi))
    s = rec.s[: rec.count]
    s_d = rec.s_d[1 : rec.count]
    assert np.all((s_d > lo) & (s_d < hi))  # (A1) holds along this run
    assert np.all((s > lo) & (s < hi)), (s.min(), s.max())  # (O4)
