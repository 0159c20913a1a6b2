"""PID of Sec. VI: anti-windup only in the saturating direction; feedforward alone tracks."""

from __future__ import annotations

import numpy as np
import pytest

from testbed.autopilot.pid import PID, PIDGains


def test_integrator_holds_only_when_saturated_and_pushing_further():
    pid = PID(1, PIDGains(kp=0.0, ki=1.0, kd=0.0, lo=-1.0, hi=1.0), dt=0.1)
    for _ in range(30):  # large positive error: the output saturates at +1
        out = pid.step(5.0)
    assert out[0] == 1.0
    held = pid.integral.copy()
    assert held[0] == pytest.approx(1.0, abs=0.5 + 1e-12)  # it stopped growing at saturation
    pid.step(5.0)
    assert np.array_equal(pid.integral, held)  # still pushing up: held
    pid.step(-2.0)  # error reverses: integrating down is allowed at once
    assert pid.integral[0] == pytest.approx(held[0] - 0.2)


def test_lower_saturation_is_symmetric():
    pid = PID(2, PIDGains(kp=1.0, ki=2.0, kd=0.0, lo=-0.5, hi=0.5), dt=0.05)
    for _ in range(50):
        out = pid.step(np.array([-3.0, 0.01]))
    assert out[0] == -0.5 and -0.5 < out[1] < 0.5
    held = pid.integral[0]
    pid.step(np.array([-3.0, 0.01]))
    assert pid.integral[0] == held
    assert pid.integral[1] > 0  # the unsaturated loop integrates normally


def test_feedforward_alone_tracks_a_constant_reference_on_the_ideal_plant():
    """Ideal plant y_k = u_{k-1}: with feedforward = reference the error is zero at every sample
    and the feedback terms never act; without feedforward the integrator must carry it."""
    gains = PIDGains(kp=0.7, ki=0.3, kd=0.05, lo=-10, hi=10)
    ref = 2.5
    pid, y, errors = PID(1, gains, dt=0.1), ref, []
    for _ in range(50):
        errors.append(ref - y)
        y = float(pid.step(ref - y, feedforward=ref)[0])
    assert all(e == 0.0 for e in errors) and pid.integral[0] == 0.0
    pid, y = PID(1, PIDGains(kp=0.3, ki=2.0, kd=0.0, lo=-10, hi=10), dt=0.1), 0.0
    for _ in range(400):
        y = float(pid.step(ref - y)[0])
    assert abs(ref - y) < 1e-6 and pid.integral[0] == pytest.approx(ref, abs=1e-6)


def test_derivative_is_filtered_backward_euler():
    dt, tau = 0.1, 0.2
    pid = PID(1, PIDGains(kp=0.0, ki=0.0, kd=1.0, lo=-100, hi=100, tau_d=tau), dt=dt)
    pid.step(0.0)
    out = [pid.step(1.0 * k * dt)[0] for k in range(1, 40)]  # a unit ramp: derivative 1
    a = dt / (dt + tau)
    assert out[0] == pytest.approx(a)  # first filtered sample
    assert out[-1] == pytest.approx(1.0, abs=1e-6)


def test_bad_limits_are_rejected():
    with pytest.raises(ValueError, match="lo < hi"):
        PID(1, PIDGains(kp=1, ki=0, kd=0, lo=1.0, hi=-1.0), 0.1)
