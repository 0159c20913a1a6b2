"""PID of Sec. VI: anti-windup only in the saturating direction; feedforward alone tracks."""

from __future__ import annotations

import numpy as np
import pytest

from testbed.autopilot.pid import PID, PIDGains


@pytest.mark.parametrize("n", [1, 8])  # one loop, and a bank of loops (vectorised)
def test_integrator_holds_only_when_saturated_and_pushing_further(n):
    """A pure integrator (kp = kd = 0) on a constant error e = 5: the integral term grows by
    ki e dt = 0.5 per step (0.5 is exact in binary, 5 x 0.1 rounding to it), so it reaches the
    limit 1.0 exactly on the second step; the third step would take it to 1.5, past the limit,
    so from then on it is held at exactly 1.0, and the output with it."""
    ki, e, dt = 1.0, 5.0, 0.1
    pid = PID(n, PIDGains(kp=0.0, ki=ki, kd=0.0, lo=-1.0, hi=1.0), dt=dt)
    outs, integrals = [], []
    for _ in range(30):  # large positive error: the output saturates at +1
        outs.append(pid.step(e).tolist())
        integrals.append(pid.integral.tolist())
    step = ki * e * dt
    assert step == 0.5
    expected = [[min(k * step, 1.0)] * n for k in range(1, 31)]  # 0.5, 1.0, 1.0, ...
    assert integrals == expected and outs == expected  # exact: no rounding on the way
    held = pid.integral.copy()
    pid.step(e)
    assert np.array_equal(pid.integral, held)  # still pushing up: held
    pid.step(-2.0)  # error reverses: integrating down is allowed at once
    np.testing.assert_allclose(pid.integral, 1.0 - ki * 2.0 * dt, rtol=0, atol=1e-15)  # 0.8


@pytest.mark.parametrize("n", [1, 8])
def test_output_reaches_the_limit_when_the_error_demands_it(n):
    """PI with kp e = 0.6 and ki e dt = 0.3 per step on a constant error e = 3: the command is
    0.6 + 0.3 k before the clamp, inside (lo, hi) = (-1, 1) for k = 0, 1, so the integrator
    steps twice and the output reaches the limit on the second step and stays there. A hold
    decided on the *next* command (0.6 + 0.6 = 1.2 > 1) would stall the output at 0.9 for good,
    below the limit, with the error still demanding more (the fault this test catches)."""
    pid = PID(n, PIDGains(kp=0.2, ki=1.0, kd=0.0, lo=-1.0, hi=1.0), dt=0.1)
    outs = [pid.step(3.0).tolist() for _ in range(20)]
    assert outs[0] == [pytest.approx(0.9, abs=1e-15)] * n
    assert all(o == [1.0] * n for o in outs[1:])
    # held once the command is at the limit: the integral stopped after two steps of 0.3
    np.testing.assert_allclose(pid.integral, 0.6, rtol=0, atol=1e-15)
    # the error reverses: out of saturation at once, no wound-up integral to unwind
    # (kp e + integral - ki |e| dt = -0.2 + 0.6 - 0.1)
    out = pid.step(-1.0)
    np.testing.assert_allclose(out, 0.3, rtol=0, atol=1e-15)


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
