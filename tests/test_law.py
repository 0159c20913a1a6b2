"""Equations (6)-(9), (13) and (14) against independent computations.

- (6) against a plain per-agent loop written from the paper's formula;
- (8) and (9) against central differences of (6) and (7) along a smooth trajectory;
- (13) through Proposition 4 i): along the closed loop Z = h^2 (s - s_d)^2 / 2 has
  Z_dot = -gamma h^2 (s - s_d)^2, checked by finite differences;
- (14): Omega is skew-symmetric, and when R v = b_d it turns R v with b_d (R Omega v = b_d');
  away from alignment, against the heading rate of the plane, psi' = eta s_d^2 sin(psi_d - psi)
  + psi_d', and in R^3 the eta term alone turning R v toward b_d in their common plane at
  eta s_d^2 sin(angle between them).
"""

from __future__ import annotations

import numpy as np
from conftest import make_gains, make_graph, random_states
from hypothesis import given, settings
from hypothesis import strategies as st

from testbed.formation import AgentStates, LeaderSignals, NeighbourData
from testbed.formation.barrier import barrier
from testbed.formation.law import (
    FormationLaw,
    angular_velocity_control,
    desired_speed,
    desired_speed_rate,
    desired_velocity,
    desired_velocity_rate,
    speed_control,
)
from testbed.leaders import Circle, RoundedRectangle


def _rho(x, nu1, nu2):
    return x / np.sqrt(nu1 + nu2 * x @ x)


def test_desired_velocity_matches_per_agent_loop(rng):
    n, m = 5, 3
    graph = make_graph(n, m, beta=np.array([3.0, 2.0, 1.0]))
    alpha = np.array([[4.0, 4.0, 2.0], [0, 0, 0], [1.0, 2.0, 3.0], [0, 0, 0], [0, 0, 0]])
    gains = make_gains(n, m, alpha=alpha, nu1=400.0, nu2=2.0)
    d = rng.normal(scale=20, size=(n, m))
    states = random_states(rng, n, m)
    sample = Circle(m, 18.0, 200.0, altitude_m=100).sample(7.3)
    leader = LeaderSignals.broadcast(n, *sample.at(0))
    p_d, _ = desired_velocity(graph, gains, d, states, NeighbourData.ideal(graph, states), leader)
    q_g, q_g_dot, _, R_g, R_g_dot, _ = sample.at(0)
    for i in range(n):
        expected = q_g_dot + R_g_dot @ d[i]
        expected -= alpha[i] * _rho(states.q[i] - q_g - R_g @ d[i], 400.0, 2.0)
        for j in graph.neighbours(i):
            x = states.q[j] - states.q[i] + R_g @ (d[i] - d[j])
            expected += np.array([3.0, 2.0, 1.0]) * _rho(x, 400.0, 2.0)
        assert np.allclose(p_d[i], expected, rtol=1e-13, atol=1e-12)


def _trajectory(rng, n, m):
    """Smooth agent motion q(t) = q0 + v0 t + a0 t^2 / 2 (any motion works for (8))."""
    q0 = rng.normal(scale=40, size=(n, m))
    v0 = rng.normal(scale=10, size=(n, m))
    a0 = rng.normal(scale=2, size=(n, m))

    def at(t):
        q = q0 + v0 * t + 0.5 * a0 * t * t
        q_dot = v0 + a0 * t
        s = np.linalg.norm(q_dot, axis=1)
        R = np.broadcast_to(np.eye(m), (n, m, m))
        return AgentStates(q=q, q_dot=q_dot, s=s, R=R, v=np.eye(m)[[0] * n])

    return at


def _check_rates(rng, m, leader):
    n = 4
    graph = make_graph(n, m, beta=1.5)
    alpha = np.zeros((n, m))
    alpha[0] = 2.0
    alpha[2] = 0.7
    gains = make_gains(n, m, alpha=alpha, nu1=100.0, nu2=1.0)
    d = rng.normal(scale=15, size=(n, m))
    traj = _trajectory(rng, n, m)

    def pd_at(t):
        states = traj(t)
        lead = LeaderSignals.broadcast(n, *leader.sample(t).at(0))
        nb = NeighbourData.ideal(graph, states)
        p_d, zeta = desired_velocity(graph, gains, d, states, nb, lead)
        return p_d, zeta, states, nb, lead

    for t in (3.0, 11.7, 25.2):  # inside segments of the rectangle (smooth there)
        p_d, zeta, states, nb, lead = pd_at(t)
        rate = desired_velocity_rate(graph, gains, d, states, nb, lead, zeta)
        h = 1e-5
        fd = (pd_at(t + h)[0] - pd_at(t - h)[0]) / (2 * h)
        assert np.allclose(rate, fd, rtol=1e-6, atol=1e-7), (m, t)
        s_d = desired_speed(p_d)
        fd_sd = (desired_speed(pd_at(t + h)[0]) - desired_speed(pd_at(t - h)[0])) / (2 * h)
        assert np.allclose(desired_speed_rate(p_d, rate, s_d), fd_sd, rtol=1e-6, atol=1e-7)


def test_desired_velocity_rate_and_speed_rate_match_finite_differences(rng):
    _check_rates(rng, 3, RoundedRectangle(3, 18.0, 800, 400, 80, altitude_m=90))
    _check_rates(rng, 4, Circle(4, 15.0, 120.0))


def test_speed_control_gives_proposition4_lyapunov_decrease(rng):
    """With s_dot = f + g u, Z = h^2 s~^2 / 2 decreases as -gamma h^2 s~^2 (Prop. 4 i)."""
    n = 400
    lo, hi = 12.0, 25.0
    gains = make_gains(n, 3, gamma=1.7, s_low=lo, s_high=hi, f_per_s=-0.4, g_per_s=0.4)
    s = rng.uniform(lo + 0.05, hi - 0.05, n)
    s_d = rng.uniform(lo + 0.5, hi - 0.5, n)
    s_d_dot = rng.normal(scale=2.0, size=n)
    u = speed_control(s, s_d, s_d_dot, gains)
    s_dot = -0.4 * s + 0.4 * u

    def Z(s_, sd_):
        return 0.5 * barrier(s_, sd_, lo, hi) ** 2 * (s_ - sd_) ** 2

    # the step must keep s inside S: scale it by the distance to the nearer bound
    eps = 1e-7 * np.minimum(s - lo, hi - s) / (1 + np.abs(s_dot))
    fd = (Z(s + eps * s_dot, s_d + eps * s_d_dot) - Z(s - eps * s_dot, s_d - eps * s_d_dot)) / (
        2 * eps
    )
    expected = -1.7 * barrier(s, s_d, lo, hi) ** 2 * (s - s_d) ** 2
    assert np.allclose(fd, expected, rtol=1e-5, atol=1e-6)


def test_speed_control_without_limits_is_first_order_tracking():
    gains = make_gains(3, 3, gamma=2.0)
    s = np.array([14.0, 18.0, 21.0])
    s_d = np.array([18.0, 18.0, 17.0])
    s_d_dot = np.array([0.5, 0.0, -1.0])
    u = speed_control(s, s_d, s_d_dot, gains)
    s_dot = -0.4 * s + 0.4 * u
    assert np.allclose(s_dot, -2.0 * (s - s_d) + s_d_dot, rtol=1e-14)


def test_angular_velocity_is_skew_and_tracks_desired_direction(rng):
    n, m = 6, 4
    states = random_states(rng, n, m)
    p_d = rng.normal(scale=10, size=(n, m))
    p_d_dot = rng.normal(scale=3, size=(n, m))
    s_d = np.linalg.norm(p_d, axis=1)
    eta = np.full(n, 0.05)
    Om = angular_velocity_control(states.R, states.v, p_d, p_d_dot, s_d, eta)
    assert np.allclose(Om, -np.swapaxes(Om, 1, 2), atol=1e-14)
    # Aligned case: choose R with R v = b_d; then R Omega v must equal b_d_dot. (The eta term
    # of (14) vanishes here; the two tests below check it away from alignment.)
    from conftest import random_rotation

    b_d = p_d / s_d[:, None]
    b_d_dot = p_d_dot / s_d[:, None] - p_d * (np.einsum("na,na->n", p_d, p_d_dot) / s_d**3)[:, None]
    R = np.empty((n, m, m))
    for i in range(n):
        Q = random_rotation(rng, m)
        # Householder-free construction: rotate so that the first column is b_d
        from testbed.so_m import rotation_taking_e1_to

        R[i] = rotation_taking_e1_to(b_d[i]) @ _fix_e1(Q)
    Om = angular_velocity_control(R, states.v, p_d, p_d_dot, s_d, eta)
    turn = np.einsum("nab,nbc,nc->na", R, Om, states.v)
    assert np.allclose(np.einsum("nab,nb->na", R, states.v), b_d, atol=1e-12)
    assert np.allclose(turn, b_d_dot, rtol=1e-10, atol=1e-12)


def _planar_frames(psi):
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([np.stack([c, -s], axis=1), np.stack([s, c], axis=1)], axis=1)


def test_angular_velocity_in_the_plane_is_the_heading_rate_law(rng):
    """m = 2, v = e1: R = rot(psi) and Omega = [[0, -w], [w, 0]], so R' = R Omega says
    psi' = w. With p_d = s_d (cos psi_d, sin psi_d), (14) is
    w = eta s_d^2 sin(psi_d - psi) + psi_d', where psi_d' = (p_d x p_d') / s_d^2 is the turn rate
    of p_d: the heading error obeys (psi_d - psi)' = -eta s_d^2 sin(psi_d - psi). Checked with
    eta != 0 away from alignment, and with p_d' = 0 (the eta term alone) too."""
    n = 400
    psi = rng.uniform(-np.pi, np.pi, n)
    psi_d = psi + rng.uniform(-3.0, 3.0, n)  # up to 172 deg off, either side
    s_d = rng.uniform(8.0, 30.0, n)
    eta = rng.uniform(1e-4, 0.05, n)
    p_d = s_d[:, None] * np.stack([np.cos(psi_d), np.sin(psi_d)], axis=1)
    v = np.tile([1.0, 0.0], (n, 1))
    R = _planar_frames(psi)
    for p_d_dot in (rng.normal(scale=3.0, size=(n, 2)), np.zeros((n, 2))):
        turn = (p_d[:, 0] * p_d_dot[:, 1] - p_d[:, 1] * p_d_dot[:, 0]) / s_d**2
        expected = eta * s_d**2 * np.sin(psi_d - psi) + turn
        Om = angular_velocity_control(R, v, p_d, p_d_dot, s_d, eta)
        assert np.allclose(Om[:, 1, 0], expected, rtol=1e-12, atol=1e-12)
        assert np.allclose(Om[:, 0, 1], -expected, rtol=1e-12, atol=1e-12)
        assert np.all(Om[:, 0, 0] == 0) and np.all(Om[:, 1, 1] == 0)


def test_eta_term_turns_the_velocity_toward_p_d_on_the_sphere(rng):
    """m = 3, p_d' = 0: (14) leaves the eta term, and R Omega v, the rate of the unit velocity
    direction b = R v, is a rotation of b toward b_d = p_d / s_d in the plane of the two, at
    the angular rate eta s_d^2 sin(theta), theta the angle from b to b_d (Sec. IV, (18) with
    b_d' = 0): perpendicular to b, along the part of b_d perpendicular to b."""
    n, m = 300, 3
    states = random_states(rng, n, m)  # random R, v = e1
    b = np.einsum("nab,nb->na", states.R, states.v)
    p_d = rng.normal(scale=10.0, size=(n, m))
    s_d = np.linalg.norm(p_d, axis=1)
    b_d = p_d / s_d[:, None]
    eta = rng.uniform(1e-4, 0.05, n)
    Om = angular_velocity_control(states.R, states.v, p_d, np.zeros((n, m)), s_d, eta)
    rate = np.einsum("nab,nbc,nc->na", states.R, Om, states.v)
    cos_theta = np.einsum("na,na->n", b, b_d)
    theta = np.arccos(np.clip(cos_theta, -1.0, 1.0))
    toward = b_d - cos_theta[:, None] * b  # Gram-Schmidt: b_d's part perpendicular to b
    toward /= np.linalg.norm(toward, axis=1)[:, None]
    expected = (eta * s_d**2 * np.sin(theta))[:, None] * toward
    assert np.allclose(rate, expected, rtol=1e-10, atol=1e-12)
    assert np.all(np.einsum("na,na->n", rate, b_d) > 0)  # toward b_d, never away


def _fix_e1(Q):
    """A rotation that leaves e1 fixed (block-diagonal with a random SO(m-1) block)."""
    m = Q.shape[0]
    sub = np.linalg.qr(Q[1:, 1:])[0]
    if np.linalg.det(sub) < 0:
        sub[:, 0] = -sub[:, 0]
    out = np.eye(m)
    out[1:, 1:] = sub
    return out


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 7), m=st.integers(2, 5))
def test_law_outputs_are_finite_and_well_formed(seed, n, m):
    rng = np.random.default_rng(seed)
    graph = make_graph(n, m) if n > 1 else make_graph(1, m, edges=[])
    alpha = np.zeros((n, m))
    alpha[0] = rng.uniform(0.1, 5)
    gains = make_gains(n, m, alpha=alpha, nu1=rng.uniform(1, 1e5))
    law = FormationLaw(graph, rng.normal(scale=10, size=(n, m)), gains)
    states = random_states(rng, n, m)
    leader = LeaderSignals.broadcast(n, *Circle(m, 15.0, 150.0).sample(rng.uniform(0, 60)).at(0))
    out = law.evaluate(states, NeighbourData.ideal(graph, states), leader)
    for arr in (out.p_d, out.p_d_dot, out.s_d, out.s_d_dot, out.u, out.Omega):
        assert np.all(np.isfinite(arr))
    assert np.allclose(out.Omega, -np.swapaxes(out.Omega, 1, 2), atol=1e-12)
    assert np.allclose(np.linalg.norm(out.b_d, axis=1), 1.0)
