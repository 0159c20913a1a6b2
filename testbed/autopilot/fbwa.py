"""An FBWA (fly-by-wire A) attitude autopilot stub, structured like ArduPlane's, for n aircraft.

It takes RC PWM for roll, pitch and throttle (normally from an RC_CHANNELS_OVERRIDE frame, see
:mod:`.rc_override`), maps roll and pitch linearly to attitude targets within the configured limits
(the paper's Sec. V: +-50 deg roll, +-20 deg pitch), passes throttle to the motor, and stabilises
attitude with ArduPlane 4.x-style controllers (arduplane_facts.md 1-2), vectorised over aircraft:

- angle loop: rate demand w_d = (angle error) / TCONST; the pitch demand adds the turn-coordination
  rate PTCH2SRV_RLL |g cos(theta) tan(phi) sin(phi) / V| (2.2);
- rate loop: speed scaler s = SCALING_SPEED / V (2.3), target s^2 w_d low-passed at FLTT,
  P, I (clamped to IMAX, frozen at full surface or below AIRSPEED_MIN) and D (filtered at FLTD)
  on s^2 (target - gyro), plus feed-forward FF w_d / s; output in degrees of the notional +-45 deg
  surface travel (2.1), i.e. a normalised surface command out/45.

Simplifications against ArduPlane, chosen to match the paper's description of FBWA: the roll and
pitch limits are not scaled by cos(pitch)/cos(roll), there is no stall prevention, no
STAB_PITCH_DOWN, no stick mixing, no slew limiter and no RC failsafe; throttle is passed straight
through (THR_PASS_STAB behaviour) within THR_MIN..THR_MAX.

Signs: roll positive right wing down, pitch positive nose up, pitch PWM above trim = nose up
(arduplane_facts 0). Outputs use the aircraft interface of aircraft/README.md: aileron +1 rolls
right, elevator +1 is trailing edge down (nose down), so elevator = -pitch_out/45.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from testbed.arrays import clamp
from testbed.units import STANDARD_GRAVITY_MPS2

Array = NDArray[np.float64]
GRAVITY_MSS = STANDARD_GRAVITY_MPS2  # AP_Math GRAVITY_MSS


@dataclass(frozen=True)
class FBWAParams:
    """Parameters, named after their ArduPlane counterparts (4.5+ names; units in the names)."""

    ROLL_LIMIT_DEG: float = 50.0  # paper Sec. V (phi_max); ArduPlane default 45
    PTCH_LIM_MAX_DEG: float = 20.0  # paper Sec. V (theta_max)
    PTCH_LIM_MIN_DEG: float = -20.0  # paper Sec. V (theta_min); ArduPlane default -25
    RC_MIN_US: float = 1000.0  # RCx_MIN / TRIM / MAX of ArduPilot's SITL parameter file
    RC_TRIM_US: float = 1500.0
    RC_MAX_US: float = 2000.0
    THR_MIN: float = 0.0  # %
    THR_MAX: float = 100.0  # %
    SCALING_SPEED: float = 15.0  # m/s
    AIRSPEED_MIN: float = 12.0  # m/s (ARSPD_FBW_MIN)
    AIRSPEED_MAX: float = 25.0  # m/s (ARSPD_FBW_MAX)
    RLL2SRV_TCONST: float = 0.5  # s
    RLL2SRV_RMAX: float = 0.0  # deg/s, 0 = no limit
    RLL_RATE_P: float = 0.08
    RLL_RATE_I: float = 0.15
    RLL_RATE_D: float = 0.0
    RLL_RATE_FF: float = 0.345
    RLL_RATE_IMAX: float = 0.666
    RLL_RATE_FLTT: float = 3.0  # Hz
    RLL_RATE_FLTD: float = 12.0  # Hz
    PTCH2SRV_TCONST: float = 0.5  # s
    PTCH2SRV_RLL: float = 1.0
    PTCH_RATE_P: float = 0.04
    PTCH_RATE_I: float = 0.15
    PTCH_RATE_D: float = 0.0
    PTCH_RATE_FF: float = 0.345
    PTCH_RATE_IMAX: float = 0.666
    PTCH_RATE_FLTT: float = 3.0  # Hz
    PTCH_RATE_FLTD: float = 12.0  # Hz

    @classmethod
    def names(cls) -> list[str]:
        """The parameter names (for scenario overrides)."""
        return [f.name for f in fields(cls)]


@dataclass
class FBWAOutput:
    """Normalised surface and throttle commands (n,) and the attitude targets (rad)."""

    aileron: Array
    elevator: Array
    throttle: Array
    roll_target_rad: Array
    pitch_target_rad: Array


def norm_input(pwm: Array, lo: float, trim: float, hi: float) -> Array:
    """RC_Channel::norm_input: each half scaled about trim, result clamped to [-1, 1]."""
    pwm = np.asarray(pwm, dtype=float)
    n = np.where(pwm < trim, (pwm - trim) / (trim - lo), (pwm - trim) / (hi - trim))
    return clamp(n, -1.0, 1.0)


def throttle_fraction(pwm: Array, lo: float, hi: float) -> Array:
    """pwm_to_range without dead zone: PWM clamped to [lo, hi], mapped to 0..1."""
    pwm = clamp(np.asarray(pwm, dtype=float), lo, hi)
    return (pwm - lo) / (hi - lo)


class _RateLoop:
    """One axis of AP_RollController / AP_PitchController's rate PID, vectorised (2.1)."""

    def __init__(self, n: int, dt: float, params: FBWAParams, prefix: str) -> None:
        """Gains from ``params`` by ArduPlane name, e.g. prefix 'RLL_RATE' -> RLL_RATE_P."""
        gain = {k: getattr(params, f"{prefix}_{k}") for k in ("P", "I", "D", "FF", "IMAX")}
        fltt, fltd = getattr(params, f"{prefix}_FLTT"), getattr(params, f"{prefix}_FLTD")
        self.dt = dt
        self.P, self.I, self.D, self.FF, self.IMAX = (
            gain[k] for k in ("P", "I", "D", "FF", "IMAX")
        )
        self.a_t = dt / (dt + 1.0 / (2 * np.pi * fltt))  # first-order low-pass coefficients
        self.a_d = dt / (dt + 1.0 / (2 * np.pi * fltd))
        self.target = np.zeros(n)
        self.integ = np.zeros(n)
        self.err = np.zeros(n)
        self.deriv = np.zeros(n)
        self.last_deg = np.zeros(n)
        self.started = False

    def step(self, rate_dem_dps: Array, gyro_rps: Array, scaler: Array, freeze: Array) -> Array:
        """Surface command in degrees of the notional +-45 deg travel."""
        s2 = scaler * scaler
        T = s2 * np.radians(rate_dem_dps)
        if not self.started:
            self.target = T.copy()
        self.target = self.target + self.a_t * (T - self.target)
        err = self.target - s2 * gyro_rps
        if self.started:
            raw = (err - self.err) / self.dt
            self.deriv = self.deriv + self.a_d * (raw - self.deriv)
        self.err = err
        self.started = True
        new_i = clamp(self.integ + self.I * err * self.dt, -self.IMAX, self.IMAX)
        # AC_PID limit: at full surface the integrator may only shrink; underspeed freezes it
        limited = np.abs(self.last_deg) >= 45.0
        shrink = np.abs(new_i) < np.abs(self.integ)
        self.integ = np.where(freeze | (limited & ~shrink), self.integ, new_i)
        ff = self.FF * self.target / scaler
        out = np.degrees(ff + self.P * err + self.integ + self.D * self.deriv)
        self.last_deg = clamp(out, -45.0, 45.0)
        return self.last_deg


class FBWA:
    """FBWA for n aircraft at ``rate_hz``. Call :meth:`step` once per autopilot period."""

    def __init__(self, n: int, rate_hz: float = 60.0, params: FBWAParams | None = None) -> None:
        self.n = n
        self.dt = 1.0 / rate_hz
        self.params = p = params or FBWAParams()
        self.roll = _RateLoop(n, self.dt, p, "RLL_RATE")
        self.pitch = _RateLoop(n, self.dt, p, "PTCH_RATE")

    def targets(self, roll_pwm: Array, pitch_pwm: Array) -> tuple[Array, Array]:
        """Attitude targets (rad) from roll and pitch PWM: linear within the limits (1.3)."""
        p = self.params
        u_r = norm_input(roll_pwm, p.RC_MIN_US, p.RC_TRIM_US, p.RC_MAX_US)
        u_p = norm_input(pitch_pwm, p.RC_MIN_US, p.RC_TRIM_US, p.RC_MAX_US)
        roll = u_r * p.ROLL_LIMIT_DEG
        pitch = np.where(u_p > 0, u_p * p.PTCH_LIM_MAX_DEG, -u_p * p.PTCH_LIM_MIN_DEG)
        return np.radians(roll), np.radians(pitch)

    def speed_scaler(self, airspeed_mps: Array) -> Array:
        """calc_speed_scaler (2.3)."""
        p = self.params
        v_min = max(p.AIRSPEED_MIN, 5.0)
        s_min = min(0.5, p.SCALING_SPEED / (2 * p.AIRSPEED_MAX))
        s_max = max(2.0, p.SCALING_SPEED / (0.7 * v_min))
        v = np.asarray(airspeed_mps, dtype=float)
        s = np.divide(p.SCALING_SPEED, v, out=np.full(v.shape, s_max), where=v > 1e-3)
        return clamp(s, s_min, s_max)

    def step(
        self,
        roll_pwm: Array,
        pitch_pwm: Array,
        throttle_pwm: Array,
        phi: Array,
        theta: Array,
        p_rps: Array,
        q_rps: Array,
        airspeed_mps: Array,
    ) -> FBWAOutput:
        """One autopilot period: PWM (us) and measured attitude (rad), body rates (rad/s) and
        airspeed (m/s) in; normalised aileron, elevator, throttle commands out."""
        par = self.params
        roll_t, pitch_t = self.targets(roll_pwm, pitch_pwm)
        s = self.speed_scaler(airspeed_mps)
        v = np.maximum(np.asarray(airspeed_mps, dtype=float), max(par.AIRSPEED_MIN, 1.0))
        roll_rate = np.degrees(roll_t - phi) / max(par.RLL2SRV_TCONST, 0.05)
        if par.RLL2SRV_RMAX > 0:
            roll_rate = clamp(roll_rate, -par.RLL2SRV_RMAX, par.RLL2SRV_RMAX)
        phi_c = clamp(phi, np.radians(-80), np.radians(80))
        turn = par.PTCH2SRV_RLL * np.abs(
            np.degrees(GRAVITY_MSS * np.cos(theta) * np.tan(phi_c) * np.sin(phi_c) / v)
        )
        turn = np.where(np.abs(theta) > np.radians(70), 0.0, turn)
        pitch_rate = np.degrees(pitch_t - theta) / max(par.PTCH2SRV_TCONST, 0.05) + turn
        airspeed = np.asarray(airspeed_mps, dtype=float)
        roll_out = self.roll.step(roll_rate, p_rps, s, airspeed <= par.AIRSPEED_MIN)
        pitch_out = self.pitch.step(pitch_rate, q_rps, s, airspeed <= 0.5 * par.AIRSPEED_MIN)
        thr = throttle_fraction(throttle_pwm, par.RC_MIN_US, par.RC_MAX_US)
        thr = clamp(thr, par.THR_MIN / 100.0, par.THR_MAX / 100.0)
        return FBWAOutput(
            aileron=roll_out / 45.0,
            elevator=-pitch_out / 45.0,
            throttle=thr,
            roll_target_rad=roll_t,
            pitch_target_rad=pitch_t,
        )


def pwm_for(value: Array, limit_lo: float, limit_hi: float, params: FBWAParams) -> Array:
    """Inverse of the FBWA mapping: the PWM (us) whose target is ``value`` (same unit as the
    limits, e.g. deg); ``limit_lo`` < 0 < ``limit_hi`` are the targets at full stick."""
    v = np.asarray(value, dtype=float)
    up = params.RC_TRIM_US + (params.RC_MAX_US - params.RC_TRIM_US) * v / limit_hi
    down = params.RC_TRIM_US - (params.RC_TRIM_US - params.RC_MIN_US) * v / limit_lo
    return np.where(v >= 0, up, down)


def roll_pwm(roll_rad: Array, params: FBWAParams) -> Array:
    """PWM for a roll target (rad)."""
    lim = params.ROLL_LIMIT_DEG
    return pwm_for(np.degrees(roll_rad), -lim, lim, params)


def pitch_pwm(pitch_rad: Array, params: FBWAParams) -> Array:
    """PWM for a pitch target (rad)."""
    return pwm_for(np.degrees(pitch_rad), params.PTCH_LIM_MIN_DEG, params.PTCH_LIM_MAX_DEG, params)


def throttle_pwm(throttle: Array, params: FBWAParams) -> Array:
    """PWM for a throttle fraction 0..1."""
    t = np.asarray(throttle, dtype=float)
    return params.RC_MIN_US + (params.RC_MAX_US - params.RC_MIN_US) * t
