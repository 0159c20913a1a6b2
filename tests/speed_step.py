"""Measure the closed-loop speed dynamics that the law's model (2) assumes (Sec. VI-VII).

The paper models the X8 plus its middle-loop throttle controller as s_dot = -0.4 s + 0.4 u
(Sec. VI: "tuned such that the speed dynamics from u_i to s_i approximate a first-order low-pass
filter with pole at -0.4"). :func:`fly_speed_step` flies one trimmed X8 straight and level in calm
air under FBWA and the middle loop, steps the speed input u, and fits a first-order response.

The fit (:func:`first_order_fit`), for a step of u from V to V + du at t_step:

- s_start: the mean ground speed over the last second before the step;
- s_target = V + du, the commanded speed: the throttle loop integrates, so in calm air the
  steady state has airspeed = ground speed = u (within [ARSPD_FBW_MIN, ARSPD_FBW_MAX]);
- progress x(t) = (s(t) - s_start) / (s_target - s_start), sampled at the control rate (10 Hz);
- t63: the first time x reaches 1 - 1/e = 63.2 %, interpolated linearly between samples; the
  pole (the figure asserted) is 1 / t63, which for a first-order lag 1/(tau s + 1) is 1/tau;
- a cross-check, reported only: the least-squares slope of ln(1 - x) against t over the samples
  with 10 % <= x <= 80 % (with an intercept, so a dead time does not bias it).

The aircraft starts at a JSBSim trim (:meth:`JSBSimAircraft.trim`) and the controllers start
"bumpless": the middle loop's pitch integrator holds the trim pitch attitude, its throttle
integrator the trim throttle minus the feedforward, and the FBWA's rate integrators the trim
elevator and aileron, so the speed holds 18.000 +- 0.002 m/s until the step. Without this the
first seconds are a pitch transient (the FBWA starts at zero surface, the pitch loop at zero
pitch) that leaves the X8 0.34 m/s fast and descending at t = 5 s; measured from the nominal
18 m/s that biased the fit (0.435 1/s up, 0.263 1/s down, where the clean start gives 0.390 and
0.322).

:func:`speed_loop_stiffness` is the speed loop's stiffness from the aircraft model alone (trim
throttle curve, thrust per throttle) and the throttle kp; :func:`idle_deceleration` is the
drag-limited deceleration with the throttle closed. ``tests/test_speed_pole.py`` uses both.

    python tests/speed_step.py [--aircraft skywalker_x8] [--step 3] [--step -3]
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field

import numpy as np

from testbed.autopilot.fbwa_block import FBWABlock
from testbed.autopilot.middle_loop import MiddleLoop, MiddleLoopParams
from testbed.geodesy import Origin
from testbed.plants.aircraft_fleet import AircraftFleet
from testbed.plants.jsbsim_aircraft import JSBSimAircraft, Trim, start_trimmed
from testbed.sim import Bus, Simulation

ORIGIN = Origin(38.05, -84.60, 300.0)
ALTITUDE_M = 400.0  # above sea level: 100 m above the origin's ground
PHYSICS_HZ, CONTROL_TICKS, FBWA_TICKS = 120, 12, 2  # 120 Hz physics, 10 Hz loop, 60 Hz FBWA
T63 = 1.0 - math.exp(-1.0)


@dataclass(frozen=True)
class SpeedStep:
    """A speed step: pole 1/t63 (1/s), t63 (s), the log-fit pole (1/s), the speeds before the
    step, commanded and at the end (m/s), overshoot beyond the commanded step (fraction of the
    step), the smallest and largest throttle after the step (fraction), the largest |ds/dt|
    after the step (m/s^2, from successive samples), and the samples after the step (time from
    the step s, ground speed m/s)."""

    pole_per_s: float
    t63_s: float
    pole_fit_per_s: float
    start_mps: float
    target_mps: float
    final_mps: float
    overshoot: float
    throttle_range: tuple[float, float]
    peak_accel_mps2: float
    times_s: np.ndarray = field(repr=False)
    speeds_mps: np.ndarray = field(repr=False)


def trimmed_aircraft(
    aircraft: str = "skywalker_x8", speed_mps: float = 18.0
) -> tuple[JSBSimAircraft, Trim]:
    """One JSBSim aircraft and its straight-and-level trim at ``speed_mps`` (calm air)."""
    a = JSBSimAircraft(aircraft, 1 / PHYSICS_HZ, 0, ORIGIN)
    return a, a.trim(speed_mps, ALTITUDE_M)


def first_order_fit(
    t: np.ndarray, s: np.ndarray, start: float, target: float
) -> tuple[float, float, float]:
    """(1/t63, t63, log-fit pole) of samples s(t) (t from the step, s) moving from ``start`` to
    ``target`` (module doc). t63 is inf (pole 0) when 63 % is never reached."""
    x = (s - start) / (target - start)
    hit = np.flatnonzero(x >= T63)
    if hit.size == 0:
        return 0.0, math.inf, 0.0
    k = int(hit[0])
    if k == 0:
        t63 = float(t[0])
    else:  # linear interpolation between the samples either side of 63 %
        t63 = float(t[k - 1] + (T63 - x[k - 1]) / (x[k] - x[k - 1]) * (t[k] - t[k - 1]))
    reached = np.flatnonzero(x >= 0.8)
    last = int(reached[0]) if reached.size else x.size - 1  # up to the first time x reaches 80 %
    window = (x >= 0.1) & (x <= 0.8) & (np.arange(x.size) <= last)
    slope = np.polyfit(t[window], np.log(1.0 - x[window]), 1)[0] if window.sum() >= 3 else 0.0
    return 1.0 / t63, t63, float(-slope)


def fly_speed_step(
    a: JSBSimAircraft,
    trim: Trim,
    step_mps: float,
    params: MiddleLoopParams | None = None,
    pre_s: float = 1.0,
    post_s: float = 12.0,
) -> SpeedStep:
    """Start ``a`` at ``trim`` (re-using the aircraft: :func:`start_trimmed` resets its state),
    fly straight and level at the trim speed V for ``pre_s``, then step u to V + ``step_mps``
    and fly ``post_s`` more."""
    speed = trim.airspeed_mps
    start_trimmed(a, trim, np.array([0.0, 0.0, ORIGIN.alt_m - ALTITUDE_M]), 0.0)
    loop = MiddleLoop(1, CONTROL_TICKS / PHYSICS_HZ, params)
    loop.pitch.integral[:] = trim.theta  # bumpless start (module doc)
    loop.throttle.integral[:] = trim.throttle - loop.p.TRIM_THROTTLE
    p_d, zero, s_d = np.array([[speed, 0.0, 0.0]]), np.zeros((1, 3)), np.array([speed])
    log: list[tuple[float, float, float]] = []

    class Step:
        name, at_end, period_ticks = "speed_step", False, CONTROL_TICKS
        inputs, outputs = ("aircraft",), ("rc.frames",)

        def step(self, tick: int, t: float, bus: Bus) -> None:
            st = bus["aircraft"]
            u = np.array([speed if t < pre_s else speed + step_mps])
            out = loop.step(p_d, zero, s_d, u, st.velocity_mps, st.airspeed_mps,
                            st.euler_rad[:, 0], st.euler_rad[:, 1])  # fmt: skip
            bus["rc.frames"] = out.frames
            log.append((t, float(np.linalg.norm(st.velocity_mps[0])), float(out.throttle[0])))

    ticks = round((pre_s + post_s) * PHYSICS_HZ)
    fbwa = FBWABlock(1, FBWA_TICKS, PHYSICS_HZ / FBWA_TICKS)
    # the FBWA's rate integrators hold the trim surfaces (out in deg of +-45 deg travel, rad inside)
    fbwa.fbwa.pitch.integ[:] = math.radians(-45.0 * trim.elevator)
    fbwa.fbwa.roll.integ[:] = math.radians(45.0 * trim.aileron)
    blocks = [Step(), fbwa]
    result = Simulation(PHYSICS_HZ, ticks, AircraftFleet([a]), blocks).run()
    if result.status != "completed":
        raise RuntimeError(f"speed step flight ended {result.status}")
    t, s, thr = (np.array(c) for c in zip(*log, strict=True))
    before, after = (t >= pre_s - 1.0) & (t < pre_s), t >= pre_s
    start, target = float(s[before].mean()), speed + step_mps
    tt, ss = t[after] - pre_s, s[after]
    pole, t63, pole_fit = first_order_fit(tt, ss, start, target)
    x = (ss - start) / (target - start)
    final = float(ss[-10:].mean())
    peak = float(np.max(np.abs(np.diff(ss) / np.diff(tt))))
    return SpeedStep(pole, t63, pole_fit, start, target, final, float(x.max() - 1.0),
                     (float(thr[after].min()), float(thr[after].max())), peak, tt, ss)  # fmt: skip


def speed_step_pole(
    aircraft: str = "skywalker_x8",
    speed_mps: float = 18.0,
    step_mps: float = 3.0,
    params: MiddleLoopParams | None = None,
    duration_s: float = 40.0,
) -> SpeedStep:
    """Trim ``aircraft`` at ``speed_mps`` and step u by ``step_mps`` at t = 5 s, flying
    ``duration_s`` in all (:func:`fly_speed_step`)."""
    a, trim = trimmed_aircraft(aircraft, speed_mps)
    return fly_speed_step(a, trim, step_mps, params, pre_s=5.0, post_s=duration_s - 5.0)


def _along_path_accel(a: JSBSimAircraft, speed: float, alpha: float, elev: float, thr: float):
    """Acceleration along the velocity (m/s^2) of ``a`` held level at ``speed`` (m/s), angle of
    attack ``alpha`` (rad), elevator and throttle commands, the motor settled at that throttle."""
    a.command(0.0, elev, thr)
    alt = np.array([0.0, 0.0, ORIGIN.alt_m - ALTITUDE_M])
    a.set_state(alt, speed, 0.0, alpha, 0.0, 0.0, alpha, terrain_m=ORIGIN.alt_m)
    a.warm_up(round(1.25 * PHYSICS_HZ))
    a.fdm.run()
    v = a.state().velocity_mps
    return float(a.acceleration_ned() @ v / np.linalg.norm(v))


@dataclass(frozen=True)
class SpeedLoopStiffness:
    """The speed channel linearised about level flight between two trims (calm air, the pitch
    loop left out): s_dot = -drag_per_s (s - s_0) + b_mps2 (throttle - throttle_0), closed by
    the throttle loop's proportional gain kp into s_dot = -(drag_per_s + b_mps2 kp) (s - u) + ...:
    stiffness_per_s = drag_per_s + b_mps2 kp is the rate (1/s) at which the proportional part
    pulls the speed to the demand."""

    drag_per_s: float
    b_mps2: float
    stiffness_per_s: float


def speed_loop_stiffness(
    a: JSBSimAircraft, lo: Trim, hi: Trim, params: MiddleLoopParams | None = None
) -> SpeedLoopStiffness:
    """The stiffness of the speed loop between the trims ``lo`` and ``hi`` of ``a``, from the
    aircraft model alone and the throttle kp.

    b: the along-path acceleration per unit throttle (m/s^2), a central difference of +-0.02
    throttle about each trim, averaged over the two. drag_per_s = b (hi.throttle - lo.throttle) /
    (hi.airspeed - lo.airspeed): in level flight the drag equals the trim thrust, so at a fixed
    throttle the net force per m/s (drag slope of level flight minus thrust slope, per unit
    mass) is minus the acceleration that the trim throttle curve adds per m/s."""
    kp = (params or MiddleLoopParams()).throttle.kp
    bs = []
    for tr in (lo, hi):
        up = _along_path_accel(a, tr.airspeed_mps, tr.alpha, tr.elevator, tr.throttle + 0.02)
        down = _along_path_accel(a, tr.airspeed_mps, tr.alpha, tr.elevator, tr.throttle - 0.02)
        bs.append((up - down) / 0.04)
    b = float(np.mean(bs))
    drag = b * (hi.throttle - lo.throttle) / (hi.airspeed_mps - lo.airspeed_mps)
    return SpeedLoopStiffness(drag, b, drag + b * kp)


def idle_deceleration(a: JSBSimAircraft, trim: Trim) -> float:
    """Deceleration (m/s^2, positive) of ``a`` held level at the trim's speed and angle of attack
    with the throttle closed: the drag-limited deceleration of level flight, the motor settled at
    idle (the skywalker_x8 model's motor gives no thrust there, and its drag polar has a
    -0.217 CT term, so with CT = 0 its drag exceeds the trim drag: 3.45 m/s^2 at 18 m/s, where
    the trim thrust alone would give 2.1)."""
    return -_along_path_accel(a, trim.airspeed_mps, trim.alpha, trim.elevator, 0.0)


def main() -> None:
    ap = argparse.ArgumentParser(description="Fit the X8 + middle-loop speed pole (Sec. VI).")
    ap.add_argument("--aircraft", default="skywalker_x8")
    ap.add_argument("--speed", type=float, default=18.0, help="trim speed (m/s)")
    ap.add_argument("--step", type=float, action="append", help="speed step (m/s), repeatable")
    args = ap.parse_args()
    a, trim = trimmed_aircraft(args.aircraft, args.speed)
    for step in args.step or [3.0, -3.0]:
        r = fly_speed_step(a, trim, step)
        print(f"{args.aircraft} {args.speed:g} -> {r.target_mps:g} m/s: pole "
              f"-{r.pole_per_s:.3f} 1/s (t63 {r.t63_s:.2f} s; log fit -{r.pole_fit_per_s:.3f}), "
              f"start {r.start_mps:.2f}, end {r.final_mps:.2f} m/s, overshoot "
              f"{100 * r.overshoot:.1f} %, throttle {r.throttle_range[0]:.2f}.."
              f"{r.throttle_range[1]:.2f}; the law assumes -0.4 1/s")  # fmt: skip


if __name__ == "__main__":
    main()
