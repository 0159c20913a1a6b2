"""The Sec. VI middle loop: course angles from velocity, wrap-around, limits, feedforwards, and
the RC override frames that carry its targets to the FBWA stub."""

from __future__ import annotations

import math

import numpy as np
import pytest

from testbed.autopilot.fbwa import FBWA
from testbed.autopilot.middle_loop import (
    G,
    MiddleLoop,
    course_angles,
    desired_course_rate,
    wrap_pi,
)
from testbed.autopilot.rc_override import RcOverrideDecoder


def _loop(n=1):
    return MiddleLoop(n, 0.1)


def test_wrap_and_course_angles():
    assert np.allclose(wrap_pi(np.radians([358.0, -358.0, 180.0, 10.0])),
                       np.radians([-2.0, 2.0, 180.0, 10.0]))  # fmt: skip
    v = np.array([[10.0, 10.0, -2.0], [0.0, -5.0, 0.0]])
    theta, psi = course_angles(v)
    assert np.allclose(psi, [math.pi / 4, -math.pi / 2])
    assert np.isclose(theta[0], math.asin(2.0 / np.linalg.norm(v[0]))) and theta[1] == 0.0
    # the course rate of a velocity turning at 0.1 rad/s
    p = np.array([[18.0, 0.0, 0.0]])
    p_dot = np.array([[0.0, 1.8, 0.0]])
    assert np.allclose(desired_course_rate(p, p_dot), 0.1)


def test_feedforward_terms_with_zero_errors():
    loop = _loop()
    p_d = np.array([[15.0, 9.0, -1.5]])
    s_d = np.linalg.norm(p_d, axis=1)
    p_d_dot = np.array([[-0.9, 1.5, 0.0]])
    velocity = p_d.copy()  # flying exactly along p_d: pitch and roll errors are zero
    s = s_d.copy()
    airspeed = np.array([18.0])  # a headwind: airspeed above ground speed
    u = s.copy()  # u'' = u + s_a - s = 18 = s_a: zero speed error
    phi_hat, theta_hat = np.array([0.2]), np.array([0.05])
    out = loop.step(p_d, p_d_dot, s_d, u, velocity, airspeed, phi_hat, theta_hat)
    theta_d = math.asin(1.5 / s_d[0])
    assert out.pitch_target[0] == pytest.approx(theta_d)
    psi_rate = desired_course_rate(p_d, p_d_dot)[0]
    assert out.roll_target[0] == pytest.approx(math.atan(psi_rate * s[0] / G) * math.cos(0.05))
    p = loop.p
    expected = (
        p.TRIM_THROTTLE + p.T1 * (18.0 - 18.0) + p.TECS_RLL2THR * (1 / math.cos(0.2) ** 2 - 1)
    )
    assert out.throttle[0] == pytest.approx(expected)
    assert out.airspeed_demand[0] == pytest.approx(18.0)


def test_course_comes_from_velocity_not_attitude():
    """A nose-up attitude with level velocity (high alpha) must not change the pitch command."""
    a, b = _loop(), _loop()
    p_d = np.array([[18.0, 0.0, 0.0]])
    args = (p_d, np.zeros((1, 3)), np.array([18.0]), np.array([18.0]), p_d.copy(),
            np.array([18.0]), np.zeros(1))  # fmt: skip
    level = a.step(*args, np.array([0.0]))
    nose_up = b.step(*args, np.array([0.15]))
    assert level.pitch_target[0] == nose_up.pitch_target[0] == 0.0


def test_wraparound_turns_the_short_way_and_limits_hold():
    loop = _loop(2)
    # desired course 179 deg, actual -179 deg: a 2 deg error to the left (negative roll)
    p_d = np.array([[-18.0, 18.0 * math.tan(math.radians(1.0)), 0.0], [0.0, 18.0, 0.0]])
    vel = np.array([[-18.0, -18.0 * math.tan(math.radians(1.0)), 0.0], [0.0, -18.0, 0.0]])
    out = loop.step(p_d, np.zeros((2, 3)), np.linalg.norm(p_d, axis=1), np.full(2, 18.0),
                    vel, np.full(2, 18.0), np.zeros(2), np.zeros(2))  # fmt: skip
    err = -math.radians(2.0)
    g = loop.p.roll
    assert out.roll_target[0] == pytest.approx(g.kp * err + g.ki * err * 0.1, rel=1e-6)
    # opposite course: the roll target saturates at the FBWA limit exactly
    assert abs(out.roll_target[1]) == pytest.approx(math.radians(50.0), rel=1e-3)
    # a steep climb demand saturates pitch at the limit
    out = _loop().step(np.array([[5.0, 0.0, -17.0]]), np.zeros((1, 3)), np.array([17.72]),
                       np.array([18.0]), np.array([[18.0, 0, 0]]), np.array([18.0]),
                       np.zeros(1), np.zeros(1))  # fmt: skip
    assert out.pitch_target[0] == pytest.approx(math.radians(20.0), rel=1e-3)


def test_airspeed_demand_is_saturated_to_the_fbw_envelope():
    loop = _loop(3)
    v = np.tile([18.0, 0.0, 0.0], (3, 1))
    out = loop.step(v.copy(), np.zeros((3, 3)), np.full(3, 18.0), np.array([5.0, 20.0, 40.0]),
                    v, np.full(3, 18.0), np.zeros(3), np.zeros(3))  # fmt: skip
    assert np.allclose(out.airspeed_demand, [12.0, 20.0, 25.0])


def test_frames_carry_the_targets_to_fbwa():
    loop = _loop(2)
    p_d = np.array([[15.0, 6.0, -2.0], [17.0, -3.0, 1.0]])
    out = loop.step(p_d, np.zeros((2, 3)), np.linalg.norm(p_d, axis=1), np.full(2, 18.0),
                    np.array([[18.0, 0, 0], [18.0, 0, 0]]), np.full(2, 18.5), np.zeros(2),
                    np.zeros(2))  # fmt: skip
    fbwa = FBWA(2)
    for k in range(2):
        msg = RcOverrideDecoder(system_id=k + 1).decode(out.frames[k])
        roll, pitch = fbwa.targets(np.array([msg.roll_pwm]), np.array([msg.pitch_pwm]))
        assert abs(roll[0] - out.roll_target[k]) <= math.radians(50) / 500 + 1e-12  # 1 us
        assert abs(pitch[0] - out.pitch_target[k]) <= math.radians(20) / 500 + 1e-12
