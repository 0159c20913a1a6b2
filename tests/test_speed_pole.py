"""The X8's closed-loop speed pole under the Sec. VI middle loop, for a speed step up and down.

The law models the speed dynamics as s_dot = -0.4 s + 0.4 u (Sec. VI-VII: f = -0.4 s, g = 0.4,
"a first-order low-pass filter with pole at -0.4", estimated from a closed-loop step response).
One X8 is trimmed once at 18 m/s and flown twice from that trim, the middle loop started
bumpless, with u stepped by +3 and by -3 m/s after 1 s (tests/speed_step.py defines the flight
and the fit: pole = 1 / t63, t63 the time to 63.2 % of the step from the speed before it).

Measured (jsbsim 1.3.3, skywalker_x8): up 18 -> 21 m/s 0.39 1/s (t63 2.56 s), down 18 -> 15 m/s
0.32 1/s (t63 3.10 s). See them with ``pytest tests/test_speed_pole.py -s`` or
``python tests/speed_step.py``.

Bounds:

- up-step: the paper gives the pole to one significant digit, 0.4; any value that rounds to it,
  0.35 <= pole < 0.45, is the paper's model. (A throttle PI 20 % weaker gives 0.31 and fails.)
- down-step: the law's model is symmetric, the aircraft is not. Two physical checks:
  * the drag bound: in level or descending flight (the step descends, gamma down to -2.8 deg)
    the loop cannot slow the X8 faster than its drag does with the throttle closed. The X8
    model's level-flight deceleration at idle is 3.45 m/s^2 at 18 m/s (the largest over
    15..18 m/s: 2.65 m/s^2 at 15), so 63 % of 3 m/s takes at least 0.55 s: pole <= 1.8 1/s.
    The throttle stays near 0.44 (never idle) and the peak deceleration is about a third of the
    idle one: the down-step is not drag-limited, the loop sets its rate.
  * the asymmetry: the speed loop is softer at 15..18 than at 18..21 m/s, because both the thrust
    per unit throttle (the propeller runs slower) and the level-flight drag slope (closer to the
    minimum-drag speed) are smaller there. Its stiffness a + b kp (tests/speed_step.py
    :func:`speed_loop_stiffness`, from the model's trims alone) is 0.77 against 0.94 1/s, a ratio
    of 0.82; the measured poles' ratio must agree within 10 % (it is 0.83; with the pitch loop's
    exchange of speed for height, which the stiffness leaves out, acting alike in both
    directions).
"""

from __future__ import annotations

import time

import pytest
from speed_step import (
    ALTITUDE_M,
    T63,
    fly_speed_step,
    idle_deceleration,
    speed_loop_stiffness,
    trimmed_aircraft,
)

STEP_MPS = 3.0
PAPER_POLE = 0.4  # 1/s, Sec. VI-VII
PAPER_ROUNDING = (0.35, 0.45)  # the values that round to the paper's one-digit 0.4


@pytest.fixture(scope="module")
def flights():
    """Both steps from one trimmed aircraft, and the model figures for the bounds."""
    t0 = time.perf_counter()
    a, trim = trimmed_aircraft("skywalker_x8", 18.0)
    up = fly_speed_step(a, trim, +STEP_MPS)
    down = fly_speed_step(a, trim, -STEP_MPS)
    idle = idle_deceleration(a, trim)
    lo, hi = a.trim(18.0 - STEP_MPS, ALTITUDE_M), a.trim(18.0 + STEP_MPS, ALTITUDE_M)
    soft, stiff = speed_loop_stiffness(a, lo, trim), speed_loop_stiffness(a, trim, hi)
    wall = time.perf_counter() - t0
    for name, r in (("up", up), ("down", down)):
        print(
            f"\nspeed pole {name} {r.start_mps:.2f} -> {r.target_mps:g} m/s: {r.pole_per_s:.3f}"
            f" 1/s (t63 {r.t63_s:.2f} s; log fit {r.pole_fit_per_s:.3f}); throttle"
            f" {r.throttle_range[0]:.3f}..{r.throttle_range[1]:.3f}, peak |ds/dt|"
            f" {r.peak_accel_mps2:.2f} m/s^2, overshoot {100 * r.overshoot:.1f} %"
        )
    print(
        f"idle deceleration at 18 m/s {idle:.2f} m/s^2; stiffness 15..18"
        f" {soft.stiffness_per_s:.3f}, 18..21 {stiff.stiffness_per_s:.3f} 1/s; wall {wall:.1f} s"
    )
    return up, down, idle, soft, stiff


def test_up_step_pole_is_the_papers_0_4(flights):
    up = flights[0]
    lo, hi = PAPER_ROUNDING
    pole = up.pole_per_s
    assert lo <= pole < hi, f"up-step pole {pole:.3f} 1/s, paper {PAPER_POLE}"
    assert up.start_mps == pytest.approx(18.0, abs=0.02)  # the bumpless start held the trim
    assert up.overshoot < 0.1  # a first-order response does not overshoot


def test_down_step_pole_is_within_the_drag_bound_and_not_drag_limited(flights):
    down, idle = flights[1], flights[2]
    t_min = T63 * STEP_MPS / idle  # idle deceleration is largest at the start speed
    assert 0.0 < down.pole_per_s <= 1.0 / t_min, (down.pole_per_s, 1.0 / t_min)
    assert down.peak_accel_mps2 < idle
    assert down.throttle_range[0] > 0.0  # never at idle: the loop, not drag, sets the rate
    assert down.overshoot < 0.1


def test_down_step_is_slower_by_the_speed_loops_stiffness(flights):
    up, down, _, soft, stiff = flights
    assert soft.b_mps2 < stiff.b_mps2 and soft.drag_per_s < stiff.drag_per_s
    model = soft.stiffness_per_s / stiff.stiffness_per_s
    measured = down.pole_per_s / up.pole_per_s
    assert measured == pytest.approx(model, rel=0.1), (measured, model)
