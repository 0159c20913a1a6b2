"""The middle loop of Sec. VI: from the formation law's (p_d, s_d, u) to RC PWM for FBWA.

Run at the control rate (T_s = 0.1 s in the paper), vectorised over n aircraft. Course angles
come from the velocity vector in E (NED), never from the attitude:

- pitch: the course (flight-path) angle theta_i = arcsin(-v_down / |v|) tracks
  theta_d = arcsin(-e3^T p_d / s_d) through a PID with feedforward theta_d; the output is the
  FBWA pitch target within [theta_min, theta_max];
- roll: the course psi_i = atan2(v_east, v_north) tracks psi_d = atan2(e2^T p_d, e1^T p_d), the
  error wrapped to (-pi, pi]; feedforward is the coordinated-turn bank
  arctan(psi_d_dot s_i / g) cos(theta_hat), with psi_d_dot computed exactly from p_d and its rate
  p_d_dot (8); the output is the FBWA roll target within [phi_min, phi_max];
- speed: u' = u + s_a - s (s_a airspeed, s ground speed), saturated to [ARSPD_FBW_MIN,
  ARSPD_FBW_MAX] (the autopilot's parameters, ``FBWAParams.AIRSPEED_MIN`` / ``AIRSPEED_MAX``) as
  u''; a throttle PID makes s_a track u'' with feedforward
  T0 + T1 (u'' - s0) + T_phi (1/cos^2(phi_hat) - 1) (TRIM_THROTTLE, TRIM_ARSPD_CM, TECS_RLL2THR);
  the derivative of u'' - s_a is the PID's filtered backward-Euler difference;
- output: the three targets as PWM through the FBWA's own linear mapping, in one
  RC_CHANNELS_OVERRIDE frame per aircraft (:mod:`.rc_override`), as the paper's Raspberry Pi sent.

Angles in rad, speeds in m/s, throttle as a fraction 0..1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from testbed.arrays import clamp, row_norms, use_kernels
from testbed.autopilot.fbwa import FBWAParams, pitch_pwm, roll_pwm, throttle_pwm
from testbed.autopilot.pid import PID, PIDGains
from testbed.autopilot.rc_override import RcOverrideEncoder

Array = NDArray[np.float64]
G = 9.81  # m/s^2, Sec. VI


@dataclass(frozen=True)
class MiddleLoopParams:
    """Gains and limits of the three loops (all PI: kd = 0). The attitude limits and the airspeed
    range (ARSPD_FBW_MIN / MAX, Sec. VI) are the FBWA's (:class:`FBWAParams`). Each value's unit,
    and where it comes from (the paper gives no gains), is in docs/gains.md."""

    pitch: PIDGains = field(
        default_factory=lambda: PIDGains(kp=1.0, ki=0.1, kd=0.0, lo=-0.349, hi=0.349)
    )
    roll: PIDGains = field(  # rad of bank per rad of course error
        default_factory=lambda: PIDGains(kp=3.0, ki=0.02, kd=0.0, lo=-0.873, hi=0.873)
    )
    # project choice (the paper gives no gains, docs/gains.md): tuned so that the X8's speed
    # step response is close to the law's first-order model with pole -0.4 1/s (Sec. VI-VII).
    # tests/test_speed_pole.py measures 1/t63 from a bumpless 18 m/s trim: +3 m/s 0.39 1/s,
    # -3 m/s 0.32 1/s (slower: less thrust per throttle and a shallower drag slope at 15-18 m/s)
    throttle: PIDGains = field(
        default_factory=lambda: PIDGains(kp=0.02, ki=0.008, kd=0.0, lo=0.0, hi=1.0, tau_d=0.2)
    )
    TRIM_THROTTLE: float = 0.54  # T0, fraction (the X8's trim throttle at 18 m/s)
    TRIM_ARSPD_CM: float = 1800.0  # s0 in cm/s, as the ArduPlane parameter
    T1: float = 0.01  # throttle per m/s of demanded airspeed above s0
    TECS_RLL2THR: float = 0.1  # T_phi, throttle fraction per unit of 1/cos^2(phi) - 1


@dataclass
class MiddleLoopOutput:
    """Targets for the FBWA (rad, fraction), the PWM sent, and the frames (one per aircraft)."""

    roll_target: Array
    pitch_target: Array
    throttle: Array
    pwm: Array  # (n, 3): roll, pitch, throttle (us)
    frames: list[bytes | None]  # None: the command was not finite, nothing was sent
    airspeed_demand: Array


def wrap_pi(angle: Array) -> Array:
    """Wrap angles to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2 * np.pi)


def course_angles(velocity: Array) -> tuple[Array, Array]:
    """(theta, psi): flight-path and course angles of velocities (n, 3) in NED (rad)."""
    speed = row_norms(velocity)
    theta = np.arcsin(clamp(-velocity[:, 2] / speed, -1.0, 1.0))
    psi = np.arctan2(velocity[:, 1], velocity[:, 0])
    return theta, psi


def desired_course_rate(p_d: Array, p_d_dot: Array) -> Array:
    """d/dt atan2(p_y, p_x) = (p_x p_y' - p_y p_x') / (p_x^2 + p_y^2), rad/s."""
    px, py = p_d[:, 0], p_d[:, 1]
    return (px * p_d_dot[:, 1] - py * p_d_dot[:, 0]) / (px * px + py * py)


class CourseLoop:
    """The Sec. VI roll loop, shared by every middle loop: a PID with anti-windup makes the
    course psi_i (from the velocity, rad) track psi_d = atan2(e2^T p_d, e1^T p_d), the error
    wrapped to (-pi, pi], with the coordinated-turn feedforward arctan(psi_d_dot s_i / g)
    cos(theta_hat) (psi_d_dot exact from p_d and p_d_dot). Output: the FBWA roll target (rad)
    within the gains' limits."""

    def __init__(self, n: int, gains: PIDGains, dt: float) -> None:
        self.pid = PID(n, gains, dt)

    def step(self, p_d: Array, p_d_dot: Array, psi_i: Array, s: Array, theta_hat: Array) -> Array:
        """Roll target (n,) rad from p_d, p_d_dot (n, 3) NED (m/s, m/s^2), the course psi_i (rad),
        the ground speed s (m/s) and the pitch attitude theta_hat (rad)."""
        psi_d = np.arctan2(p_d[:, 1], p_d[:, 0])
        ff_roll = np.arctan(desired_course_rate(p_d, p_d_dot) * s / G) * np.cos(theta_hat)
        return self.pid.step(wrap_pi(psi_d - psi_i), feedforward=ff_roll)


def rc_frames(
    encoders: list[RcOverrideEncoder], roll: Array, pitch: Array, throttle: Array,
    fbwa: FBWAParams,
) -> tuple[Array, list[bytes | None]]:  # fmt: skip
    """The FBWA's PWM (n, 3) us (roll, pitch, throttle, rounded) for roll and pitch targets (rad)
    and throttle fractions, and one RC_CHANNELS_OVERRIDE frame per aircraft; a row that is not
    finite gets no frame (None: the FBWA keeps the last one; the loop's finite check ends the
    run)."""
    pwm = np.stack(
        [roll_pwm(roll, fbwa), pitch_pwm(pitch, fbwa), throttle_pwm(throttle, fbwa)], axis=1
    )
    pwm = np.rint(pwm)
    ok = np.isfinite(pwm).all(axis=1).tolist()
    rows = pwm.tolist()
    frames = [e.encode(*rows[k]) if ok[k] else None for k, e in enumerate(encoders)]
    return pwm, frames


class MiddleLoop:
    """Sec. VI middle loop for n aircraft at period ``dt`` (s)."""

    def __init__(
        self,
        n: int,
        dt: float,
        params: MiddleLoopParams | None = None,
        fbwa: FBWAParams | None = None,
        target_systems: list[int] | None = None,
        kernels: str | None = None,
        source: tuple[int, int] | None = None,
    ) -> None:
        """``kernels``: ``"kernel"`` (the compiled :func:`~testbed.loop_kernels.
        middle_loop_kernel`) or ``"numpy"`` (:meth:`step_reference`) for :meth:`step`; None
        takes :data:`testbed.arrays.KERNELS`. Both give the same bits. ``source``: the
        overrides' (system, component) ids (default 255, 190)."""
        self.p = params or MiddleLoopParams()
        self.fbwa = fbwa or FBWAParams()
        self.n = n
        self.pitch = PID(n, self.p.pitch, dt)
        self.roll = CourseLoop(n, self.p.roll, dt)
        self.throttle = PID(n, self.p.throttle, dt)
        systems = target_systems or list(range(1, n + 1))
        self.encoders = [RcOverrideEncoder(s, *(source or ())) for s in systems]
        self.kernel = use_kernels(kernels)
        self._compiled: tuple | None = None  # the kernel and its fixed arguments
        if self.kernel:  # loaded (or compiled, once) now: not inside the first control period
            self._kernel_constants()

    def _kernel_constants(self) -> tuple:
        """The kernel, the PID states it advances (with views that the PIDs hold), the gains
        and the constants (``loop_kernels.MIDDLE_LOOP_CONSTANTS``)."""
        from testbed.loop_kernels import middle_loop_kernel  # numba: imported here

        p, f = self.p, self.fbwa
        pids = (self.pitch, self.roll.pid, self.throttle)
        gains = np.array([[pid.g.kp, pid.g.ki, pid.g.kd, pid.g.lo, pid.g.hi, pid.dt, pid.alpha_d]
                          for pid in pids], dtype=float)  # fmt: skip
        constants = np.array([
            G, p.TRIM_THROTTLE, p.TRIM_ARSPD_CM / 100.0, p.T1, p.TECS_RLL2THR, f.AIRSPEED_MIN,
            f.AIRSPEED_MAX, f.RC_MIN_US, f.RC_TRIM_US, f.RC_MAX_US, f.ROLL_LIMIT_DEG,
            f.PTCH_LIM_MIN_DEG, f.PTCH_LIM_MAX_DEG,
        ], dtype=float)  # fmt: skip
        state = np.zeros((3, 4, self.n))
        views = [(state[k, 0], state[k, 1], state[k, 2]) for k in range(3)]
        self._compiled = (middle_loop_kernel, pids, state, views, gains, constants)
        return self._compiled

    def step(
        self,
        p_d: Array,
        p_d_dot: Array,
        s_d: Array,
        u: Array,
        velocity: Array,
        airspeed: Array,
        phi_hat: Array,
        theta_hat: Array,
    ) -> MiddleLoopOutput:
        """One control period (arguments: :meth:`step_reference`)."""
        if not self.kernel:
            return self.step_reference(p_d, p_d_dot, s_d, u, velocity, airspeed, phi_hat,
                                       theta_hat)  # fmt: skip
        kernel, pids, state, views, gains, constants = self._compiled or self._kernel_constants()
        for k, pid in enumerate(pids):  # take over what the PIDs hold (reset, or numpy steps)
            integral, deriv, prev = views[k]
            if pid.integral is not integral:
                integral[:] = pid.integral
            if pid.deriv is not deriv:
                deriv[:] = pid.deriv
            if pid.prev_error is None:
                state[k, 3, 0:1] = 0.0
            elif pid.prev_error is not prev:
                prev[:] = pid.prev_error
                state[k, 3, 0:1] = 1.0
            # (else the PID holds the views the kernel left, which set the flag to 1)
        n = self.n
        targets = np.empty((4, n))
        pwm = np.empty((n, 3))
        inputs = (p_d, p_d_dot, s_d, u, velocity, airspeed, phi_hat, theta_hat)
        try:
            status = kernel(*inputs, state, gains, constants, targets, pwm)
        except TypeError:  # not float64 arrays: convert as the reference does
            inputs = tuple(np.asarray(a, dtype=float) for a in inputs)
            status = kernel(*inputs, state, gains, constants, targets, pwm)
        if status < 0:
            raise ValueError(
                f"middle loop: inputs of shapes {[np.shape(a) for a in inputs]} for n = {n}"
            )
        for k, pid in enumerate(pids):
            pid.integral, pid.deriv, pid.prev_error = views[k]
        roll_cmd, pitch_cmd, thr_cmd, u2 = targets
        rows = pwm.tolist()
        if status == 0:  # every PWM finite
            frames = [e.encode(*row) for e, row in zip(self.encoders, rows, strict=True)]
        else:  # as rc_frames: no frame for a row that is not finite
            frames = [e.encode(*row) if all(map(math.isfinite, row)) else None
                      for e, row in zip(self.encoders, rows, strict=True)]  # fmt: skip
        return MiddleLoopOutput(roll_cmd, pitch_cmd, thr_cmd, pwm, frames, u2)

    def step_reference(
        self,
        p_d: Array,
        p_d_dot: Array,
        s_d: Array,
        u: Array,
        velocity: Array,
        airspeed: Array,
        phi_hat: Array,
        theta_hat: Array,
    ) -> MiddleLoopOutput:
        """One control period.

        Args:
            p_d, p_d_dot: (n, 3) desired velocity (6) and its rate (8), NED (m/s, m/s^2).
            s_d: (n,) desired speed (7); u: (n,) speed-dynamics input (13) (m/s).
            velocity: (n, 3) estimated velocity in NED (m/s); airspeed: (n,) (m/s).
            phi_hat, theta_hat: (n,) estimated roll and pitch attitude (rad).
        """
        p = self.p
        theta_i, psi_i = course_angles(velocity)
        theta_d = np.arcsin(clamp(-p_d[:, 2] / s_d, -1.0, 1.0))
        s = row_norms(velocity)
        pitch_cmd = self.pitch.step(theta_d - theta_i, feedforward=theta_d)
        roll_cmd = self.roll.step(p_d, p_d_dot, psi_i, s, theta_hat)
        u1 = u + airspeed - s
        u2 = clamp(u1, self.fbwa.AIRSPEED_MIN, self.fbwa.AIRSPEED_MAX)  # ARSPD_FBW_MIN / MAX
        s0 = p.TRIM_ARSPD_CM / 100.0
        ff_thr = (
            p.TRIM_THROTTLE + p.T1 * (u2 - s0) + p.TECS_RLL2THR * (1.0 / np.cos(phi_hat) ** 2 - 1)
        )
        thr_cmd = self.throttle.step(u2 - airspeed, feedforward=ff_thr)
        pwm, frames = rc_frames(self.encoders, roll_cmd, pitch_cmd, thr_cmd, self.fbwa)
        return MiddleLoopOutput(roll_cmd, pitch_cmd, thr_cmd, pwm, frames, u2)
