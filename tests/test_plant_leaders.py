"""The unicycle plant (1)-(3) and the virtual leaders against analytic solutions."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_rotation

from testbed.leaders import Circle, RoundedRectangle, StraightLine
from testbed.plants.unicycle import UnicyclePlant, UnicycleState
from testbed.so_m import expm_reference, expm_so


@pytest.mark.parametrize("m", [2, 3, 4, 6])
def test_expm_so_matches_scipy(m, rng):
    for scale in (1e-12, 1e-3, 0.5, 4.0, 40.0):
        A = rng.normal(scale=scale, size=(5, m, m))
        W = A - np.swapaxes(A, 1, 2)
        assert np.allclose(expm_so(W), expm_reference(W), rtol=1e-11, atol=1e-13)


@pytest.mark.parametrize("m", [2, 3, 4])
def test_rotation_stays_on_SO_m_over_1e5_steps(m, rng):
    n = 3
    R0 = np.array([random_rotation(rng, m) for _ in range(n)])
    plant = UnicyclePlant(
        UnicycleState(np.zeros((n, m)), np.full(n, 15.0), R0),
        np.eye(m)[[0] * n],
        np.full(n, -0.4),
        np.full(n, 0.4),
    )
    u = np.full(n, 15.0)
    for k in range(100_000):
        if k % 10 == 0:  # a new held Omega every ten steps, as from a sampled controller
            A = rng.normal(scale=0.5, size=(n, m, m))
            Omega = A - np.swapaxes(A, 1, 2)
        plant.step(0.01, u, Omega)
    R = plant.state.R
    err = np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(m)).max()
    assert err < 1e-9, err
    assert np.allclose(np.linalg.det(R), 1.0, atol=1e-9)


def test_speed_dynamics_exact_first_order_solution():
    plant = UnicyclePlant(
        UnicycleState(np.zeros((2, 3)), np.array([10.0, 20.0]), np.array([np.eye(3)] * 2)),
        np.eye(3)[[0, 0]],
        np.array([-0.4, 0.0]),
        np.array([0.4, 0.5]),
    )
    u = np.array([18.0, 2.0])
    for _ in range(250):
        plant.step(0.02, u, np.zeros((2, 3, 3)))
    t = 5.0
    expected0 = 18.0 + (10.0 - 18.0) * np.exp(-0.4 * t)  # low-pass with unity dc gain
    expected1 = 20.0 + 0.5 * 2.0 * t  # f = 0: a ramp
    assert np.allclose(plant.state.s, [expected0, expected1], rtol=1e-12)


def test_position_on_a_held_turn_is_an_exact_circle():
    """Constant s and Omega (a coordinated turn): q traces a circle of radius s / omega."""
    s, omega, dt = 18.0, 0.2, 1 / 120
    W = np.zeros((1, 3, 3))
    W[0, 1, 0], W[0, 0, 1] = omega, -omega  # yaw rate about the down axis
    # f = 0 and g u = 0 keep the speed constant
    plant = UnicyclePlant(
        UnicycleState(np.zeros((1, 3)), np.array([s]), np.eye(3)[None]),
        np.eye(3)[[0]],
        np.zeros(1),
        np.ones(1),
    )
    steps = 1200
    for _ in range(steps):
        plant.step(dt, np.zeros(1), W)
    t = steps * dt
    r = s / omega
    expected = np.array([r * np.sin(omega * t), r * (1 - np.cos(omega * t)), 0.0])
    assert np.allclose(plant.state.q[0], expected, atol=1e-7)


LEADERS = [
    StraightLine(3, 18.0, [0.0, 0.0, -100.0], [1.0, 2.0, -0.3]),
    StraightLine(4, 12.0, np.zeros(4), [0.0, 1.0, 1.0, 1.0]),
    Circle(2, 15.0, 120.0, clockwise=False),
    Circle(3, 18.0, 200.0, center_m=(50, -20), altitude_m=100),
    Circle(5, 10.0, 80.0),
    RoundedRectangle(3, 18.0, 800, 400, 80, altitude_m=100),
    RoundedRectangle(2, 14.0, 300, 300, 150, clockwise=False),  # corner radius = half side
]


@pytest.mark.parametrize("leader", LEADERS, ids=lambda lead: f"{type(lead).__name__}-m{lead.m}")
def test_leader_signals_are_consistent(leader, rng):
    t = rng.uniform(0.5, 200.0, size=40)
    h = 1e-5
    a, b, c = leader.sample(t + h), leader.sample(t - h), leader.sample(t)
    m = leader.m
    # R_g in SO(m), first column along the velocity, speed constant
    RtR = np.einsum("kba,kbc->kac", c.R_g, c.R_g)
    assert np.allclose(RtR, np.eye(m), atol=1e-12)
    assert np.allclose(np.linalg.det(c.R_g), 1.0)
    assert np.allclose(c.R_g[:, :, 0] * leader.speed_mps, c.q_g_dot, atol=1e-10)
    # analytic derivatives against central differences (away from segment joins)
    joins = _near_join(leader, t, 2 * h)
    ok = ~joins
    assert ok.sum() > 30
    for fd, exact in (
        ((a.q_g - b.q_g) / (2 * h), c.q_g_dot),
        ((a.q_g_dot - b.q_g_dot) / (2 * h), c.q_g_ddot),
        ((a.R_g - b.R_g) / (2 * h), c.R_g_dot),
        ((a.R_g_dot - b.R_g_dot) / (2 * h), c.R_g_ddot),
    ):
        assert np.allclose(fd[ok], exact[ok], rtol=1e-5, atol=1e-6)


def _near_join(leader, t, tol):
    if not hasattr(leader, "_start_s"):
        return np.zeros(len(t), dtype=bool)
    arc = np.mod(leader.speed_mps * t, leader._length)
    starts = np.append(leader._start_s, leader._length)
    return np.any(np.abs(arc[:, None] - starts[None, :]) < leader.speed_mps * tol * 10, axis=1)


def test_rectangle_geometry_and_continuity():
    rect = RoundedRectangle(3, 18.0, 800, 400, 80, altitude_m=100)
    assert np.isclose(rect.period_s * 18.0, 2 * (800 - 160) + 2 * (400 - 160) + 2 * np.pi * 80)
    t = np.linspace(0, rect.period_s, 20001)
    s = rect.sample(t)
    assert np.allclose(s.q_g[0], s.q_g[-1], atol=1e-8)  # closed
    assert np.all(np.abs(s.q_g[:, 0]) <= 400 + 1e-9) and np.all(np.abs(s.q_g[:, 1]) <= 200 + 1e-9)
    assert np.allclose(s.q_g[:, 2], -100.0)
    step = np.linalg.norm(np.diff(s.q_g, axis=0), axis=1)
    assert step.max() < 18.0 * (t[1] - t[0]) * 1.0001  # no jumps in position
    assert np.allclose(s.q_g_dot[0], [18.0, 0, 0])  # starts heading north, turns right (east)
    later = rect.sample((800 - 160) / 18.0 + 0.5 * np.pi * 80 / 18.0 + 1.0)
    assert later.q_g_dot[0, 1] > 17.9


def test_speed_envelope_of_offsets_on_a_circle():
    circle = Circle(3, 16.0, 160.0)
    d = np.array([[0.0, -40.0, 0.0], [0.0, 40.0, 0.0], [-30.0, 0.0, 0.0]])
    lo, hi = circle.speed_envelope(d, 1000.0)
    # clockwise: the centre is to the right, so a slot 40 m to the left flies a 200 m radius
    assert np.allclose(lo, [20.0, 12.0, 16.0 * np.hypot(160.0, 30.0) / 160.0])
    assert np.allclose(lo, hi)


def test_line_direction_is_scaled_before_normalising():
    for direction in ([1e-320, 0.0, 0.0], [1e200, 1e200, 0.0]):
        line = StraightLine(3, 10.0, np.zeros(3), direction)
        assert np.all(np.isfinite(line.c)) and np.isclose(np.linalg.norm(line.c), 1.0)
