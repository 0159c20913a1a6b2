"""A total-energy control system (TECS) after ArduPlane's AP_TECS, and the middle loop that
hands it the formation law's demands (``middle_loop: tecs``), vectorised over n aircraft.

The facts this module follows (parameter names, defaults, the order of the computation, what
the testbed leaves out or adds) are in docs/tecs.md, each with its source; the section numbers
below are that page's. In short, every control period (the law's T_s, 0.1 s):

1. limits (3.1): throttle THR_MIN..THR_MAX, pitch from TECS_PITCH_MAX / TECS_PITCH_MIN or the
   FBWA's PTCH_LIM_*, airspeed ARSPD_FBW_MIN..ARSPD_FBW_MAX (raised by the load factor under
   STALL_PREVENTION); gliding when the propulsion has failed or THR_MAX is 0;
2. airspeed estimate (3.2): a second-order complementary filter (TECS_SPD_OMEGA) of the airspeed
   sensor and the inertial acceleration along the flight path;
3. energy-rate limits (3.3): STEdot_max = TECS_CLMB_MAX g, STEdot_min = -TECS_SINK_MIN g;
4. speed demand (3.4): ARSPD_FBW_MIN when underspeed or in a bad descent, clamped to the
   envelope, rate limited to 0.5 STEdot_max / V up and 0.5 STEdot_min / V down;
5. height demand (3.5): an absolute demand is averaged over two steps, rate limited to
   TECS_CLMB_MAX / TECS_SINK_MAX and lagged by TECS_HDEM_TCONST; a demanded climb rate (what
   the law gives) is integrated from the current height instead, rate limited the same way; in
   both cases the demand is held where pitch or throttle saturate in its direction;
6. underspeed (3.6): below 0.9 ARSPD_FBW_MIN at >= 95 % of THR_MAX (or still below the demanded
   height once underspeed), cleared above 1.15 ARSPD_FBW_MIN after 3 s;
7. propulsion-failure detection (3.7, the testbed's, not ArduPlane's): losing total energy much
   faster than the throttle allows for PROP_FAIL_TIME_S makes the aircraft a glider;
8. specific energies (3.8): SPE = g h, SKE = V^2 / 2, their demands and rates;
9. pitch from the energy balance (3.9): SEB = w_P SPE - w_K SKE (weights from TECS_SPDWEIGHT,
   2 when underspeed or gliding), SEBdot demand, PTCH_DAMP, integrators, limits, the
   TECS_VERT_ACC rate limit;
10. throttle from the total energy rate (3.10): feed-forward TRIM_THROTTLE plus the STEdot
    demand and the TECS_RLL2THR turn term, PD on the total energy error (TECS_TIME_CONST,
    TECS_THR_DAMP), integrator (TECS_INTEG_GAIN), THR_SLEWRATE; full throttle when underspeed,
    THR_MIN when gliding;
11. bad descent (3.11): a speed demand the aircraft cannot reach at full throttle while losing
    energy is replaced by ARSPD_FBW_MIN.

:class:`TECSMiddleLoop` turns the law's (p_d, p_d_dot, s_d, u) into TECS demands: the airspeed
demand u' = u + s_a - s of Sec. VI and the climb rate -e3^T p_d (the height demand is its
integral), while the course is the Sec. VI roll loop (:class:`~.middle_loop.CourseLoop`, bank
limited under STALL_PREVENTION); its targets go to the FBWA in RC override frames like the
Sec. VI loop's.

Units: heights up (m), speeds m/s, energies per unit mass (m^2/s^2), energy rates m^2/s^3,
angles rad (the parameters in deg, as ArduPlane's), throttle as a fraction 0..1 (THR_* in %).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
from numpy.typing import NDArray

from testbed.arrays import clamp, row_norms
from testbed.autopilot.fbwa import GRAVITY_MSS, FBWAParams
from testbed.autopilot.middle_loop import (
    CourseLoop,
    MiddleLoopOutput,
    MiddleLoopParams,
    course_angles,
    rc_frames,
)
from testbed.autopilot.pid import PIDGains
from testbed.autopilot.rc_override import RcOverrideEncoder

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
g = GRAVITY_MSS


@dataclass(frozen=True)
class TECSParams:
    """TECS parameters by their ArduPlane names (units in docs/tecs.md section 2, where each
    default's source is given). ArduPlane's defaults, except TECS_SINK_MIN and TRIM_THROTTLE,
    which are the Skywalker X8 model's own figures (measured, docs/tecs.md 2), and the
    ``PROP_FAIL_*`` detector, which is the testbed's (3.7)."""

    TECS_CLMB_MAX: float = 5.0  # m/s
    TECS_SINK_MIN: float = 6.0  # m/s (ArduPlane 2.0; the X8 sinks 6.0 m/s at THR_MIN, 18 m/s)
    TECS_SINK_MAX: float = 5.0  # m/s
    TECS_TIME_CONST: float = 5.0  # s
    TECS_THR_DAMP: float = 0.5
    TECS_INTEG_GAIN: float = 0.3
    TECS_VERT_ACC: float = 7.0  # m/s^2
    TECS_SPD_OMEGA: float = 2.0  # rad/s
    TECS_RLL2THR: float = 10.0  # m^2/s^3 per unit of 1/cos^2(phi) - 1
    TECS_SPDWEIGHT: float = 0.0  # ArduPlane 1.0; 0: pitch holds the law's height (docs/tecs.md 2)
    TECS_PTCH_DAMP: float = 0.3
    TECS_PITCH_MAX: float = 15.0  # deg, 0 = PTCH_LIM_MAX_DEG
    TECS_PITCH_MIN: float = 0.0  # deg, 0 = PTCH_LIM_MIN_DEG
    TECS_HDEM_TCONST: float = 3.0  # s
    TECS_PTCH_FF_V0: float = 12.0  # m/s
    TECS_PTCH_FF_K: float = 0.0  # rad per m/s (0: no glide feed-forward)
    TRIM_THROTTLE: float = 54.0  # % (ArduPlane 45; the X8's trim throttle at 18 m/s)
    THR_SLEWRATE: float = 100.0  # %/s, 0 = no limit
    STALL_PREVENTION: int = 1  # 0 or 1
    PROP_FAIL_DETECT: int = 1  # 0 or 1 (the testbed's detector, 3.7)
    PROP_FAIL_TIME_S: float = 0.5  # s
    PROP_FAIL_ARSPD: float = 14.0  # m/s, flown once the propulsion has failed
    PROP_FAIL_RETRY_S: float = 10.0  # s between probes of a failed motor; 0: failed for good

    @classmethod
    def names(cls) -> list[str]:
        """The parameter names (for scenario overrides)."""
        return [f.name for f in fields(cls)]


@dataclass
class TECSOutput:
    """One TECS update for n aircraft: pitch demand (rad), throttle (fraction), the demands it
    worked to (airspeed m/s, height m up, climb rate m/s) and its state flags."""

    pitch_dem: Array
    throttle_dem: Array
    airspeed_dem: Array
    height_dem: Array
    climb_rate_dem: Array
    underspeed: BoolArray
    gliding: BoolArray
    bad_descent: BoolArray
    spd_weight: Array


_UNDERSPEED_HOLD_S = 3.0  # AP_TECS: underspeed clears only 3 s after the speed last was low
PROBE_S = 3.0
"""How long a probe of a failed motor lasts (s, docs/tecs.md 3.7): the throttle slews to THR_MAX
in 1 s at the default THR_SLEWRATE, and the energy-rate filter (0.5 s) then needs PROP_FAIL_TIME_S
of a gain."""


class TECS:
    """AP_TECS's height and speed control for n aircraft at period ``dt`` (s).

    Call :meth:`update` once per control period with the aircraft's estimates and either an
    absolute height demand or a demanded climb rate. ``propulsion_failed`` (n,) bool may be set
    from outside, as ArduPlane's flag; the detector of docs/tecs.md 3.7 sets it too."""

    def __init__(
        self, n: int, dt: float, params: TECSParams | None = None, fbwa: FBWAParams | None = None
    ) -> None:
        self.p = params or TECSParams()
        self.fbwa = fbwa or FBWAParams()
        self.n = n
        self.dt = float(dt)
        self.t = 0.0
        self.started = False
        z = np.zeros(n)
        self.propulsion_failed = np.zeros(n, dtype=bool)
        self.underspeed = np.zeros(n, dtype=bool)
        self.bad_descent = np.zeros(n, dtype=bool)
        self._underspeed_since = z.copy()
        self._fail_time = z.copy()
        # the retry of 3.7: time since the failure was declared or last probed, the probe under
        # way, its age, how long it has seen the energy grow, and its throttle
        self._since_probe = z.copy()
        self.probing = np.zeros(n, dtype=bool)
        self._probe_age = z.copy()
        self._probe_gain = z.copy()
        self._probe_thr = z.copy()
        self.tas = z.copy()
        self._integ_dtas = z.copy()
        self._vdot_lpf = z.copy()
        self.tas_dem_adj = z.copy()
        self._tas_rate_dem_lpf = z.copy()
        self._hgt_in_prev = z.copy()
        self._hgt_ltd = z.copy()
        self._hgt_lpf = z.copy()
        self.hgt_dem = z.copy()
        self.hgt_rate_dem = z.copy()
        self._stedot_err_last = z.copy()
        self._stedot_lpf = z.copy()
        self._integ_thr = z.copy()
        self._integ_seb = z.copy()
        self._integ_ke = z.copy()
        self._last_pitch = z.copy()
        self._last_thr = z.copy()
        self.pitch_dem_unc = z.copy()
        self.throttle_dem = z.copy()
        self._thr_clip = np.zeros(n, dtype=np.int8)  # -1 at THR_MIN, +1 at THR_MAX, 0 inside

    # -- limits -----------------------------------------------------------------------------

    def pitch_limits(self) -> tuple[float, float]:
        """(min, max) pitch demand (rad): TECS_PITCH_MIN/MAX where set (and within the FBWA's
        PTCH_LIM_MIN/MAX_DEG), else the FBWA's limits."""
        p, f = self.p, self.fbwa
        hi = f.PTCH_LIM_MAX_DEG if p.TECS_PITCH_MAX == 0 else min(p.TECS_PITCH_MAX,
                                                                  f.PTCH_LIM_MAX_DEG)  # fmt: skip
        lo = f.PTCH_LIM_MIN_DEG if p.TECS_PITCH_MIN >= 0 else max(p.TECS_PITCH_MIN,
                                                                  f.PTCH_LIM_MIN_DEG)  # fmt: skip
        return math.radians(lo), math.radians(max(hi, lo))

    def update(
        self,
        height: Array,
        climb_rate: Array,
        airspeed: Array,
        accel: Array,
        phi: Array,
        theta: Array,
        airspeed_dem: Array,
        height_dem: Array | None = None,
        climb_rate_dem: Array | None = None,
        load_factor: Array | None = None,
    ) -> TECSOutput:
        """One update.

        Args:
            height: (n,) height up (m, any fixed datum); climb_rate: (n,) m/s up.
            airspeed: (n,) measured airspeed (m/s, taken as true airspeed).
            accel: (n,) inertial acceleration along the flight path (m/s^2), the IMU's part of
                the airspeed filter.
            phi, theta: (n,) roll and pitch attitude (rad).
            airspeed_dem: (n,) demanded airspeed (m/s).
            height_dem: (n,) absolute height demand (m up), shaped as docs/tecs.md 3.5; or
            climb_rate_dem: (n,) demanded climb rate (m/s), whose integral is the demand.
            load_factor: (n,) the aerodynamic load factor (>= 1) that raises the minimum
                airspeed under STALL_PREVENTION (None: 1).
        """
        if (height_dem is None) == (climb_rate_dem is None):
            raise ValueError("give exactly one of height_dem and climb_rate_dem")
        p, f, dt = self.p, self.fbwa, self.dt
        T = max(p.TECS_TIME_CONST, 0.1)
        self.t += dt
        # 1. limits
        thr_min = f.THR_MIN / 100.0
        thr_max = max(f.THR_MAX / 100.0, thr_min + 0.01)
        pitch_min, pitch_max = self.pitch_limits()
        gliding = self.propulsion_failed | (f.THR_MAX == 0)
        tas_max = f.AIRSPEED_MAX
        tas_min = np.full(self.n, f.AIRSPEED_MIN)
        if p.STALL_PREVENTION and load_factor is not None:
            tas_min = tas_min * np.sqrt(np.maximum(load_factor, 1.0))
        tas_min = np.minimum(tas_min, tas_max)
        h = np.asarray(height, dtype=float)
        engaging = not self.started
        if engaging:
            self._start(h, airspeed, airspeed_dem, theta, tas_min, tas_max)
        # 2. airspeed estimate: complementary filter of the sensor and the acceleration
        w = p.TECS_SPD_OMEGA
        err = airspeed - self.tas
        inp = err * w * w
        inp = np.where(self.tas < 3.1, np.maximum(inp, 0.0), inp)
        self._integ_dtas = self._integ_dtas + inp * dt
        self.tas = np.maximum(self.tas + (self._integ_dtas + accel + err * w * math.sqrt(2)) * dt,
                              3.0)  # fmt: skip
        V = self.tas
        a_T = dt / (dt + T)
        self._vdot_lpf = self._vdot_lpf + a_T * (accel - self._vdot_lpf)
        # 3. total energy rate limits
        ste_dot_max = p.TECS_CLMB_MAX * g
        ste_dot_min = -p.TECS_SINK_MIN * g
        # 4. speed demand
        dem = np.where(self.bad_descent | self.underspeed, tas_min, airspeed_dem)
        dem = np.where(self.propulsion_failed, p.PROP_FAIL_ARSPD, dem)
        dem = clamp(dem, tas_min, tas_max)
        up, down = 0.5 * ste_dot_max / V, 0.5 * ste_dot_min / V
        step = clamp(dem - self.tas_dem_adj, down * dt, up * dt)
        tas_rate_dem = step / dt
        self.tas_dem_adj = clamp(self.tas_dem_adj + step, tas_min, tas_max)
        self._tas_rate_dem_lpf = self._tas_rate_dem_lpf + a_T * (
            tas_rate_dem - self._tas_rate_dem_lpf
        )
        # 5. height demand, held where the last update saturated in its direction
        climb_sat = (self.pitch_dem_unc > pitch_max) | (self._thr_clip > 0)
        sink_sat = (self.pitch_dem_unc < pitch_min) | (self._thr_clip < 0)
        if climb_rate_dem is not None:
            rate = clamp(np.asarray(climb_rate_dem, dtype=float), -p.TECS_SINK_MAX,
                         p.TECS_CLMB_MAX)  # fmt: skip
            rate = np.where((climb_sat & (rate > 0)) | (sink_sat & (rate < 0)), 0.0, rate)
            self.hgt_dem = self.hgt_dem + rate * dt
            self.hgt_rate_dem = rate
        else:
            raw = np.asarray(height_dem, dtype=float)
            hold = (climb_sat & (raw > self._hgt_in_prev)) | (sink_sat & (raw < self._hgt_in_prev))
            hin = np.where(hold, self._hgt_in_prev, raw)
            avg = 0.5 * (hin + self._hgt_in_prev)
            self._hgt_in_prev = hin
            self._hgt_ltd = self._hgt_ltd + clamp(avg - self._hgt_ltd, -p.TECS_SINK_MAX * dt,
                                                  p.TECS_CLMB_MAX * dt)  # fmt: skip
            tc = max(p.TECS_HDEM_TCONST, dt)
            self.hgt_rate_dem = (self._hgt_ltd - self._hgt_lpf) / tc
            coef = min(dt / (dt + tc), 1.0)
            self._hgt_lpf = self._hgt_ltd * coef + (1.0 - coef) * self._hgt_lpf
            self.hgt_dem = self._hgt_lpf.copy()
        # 6. underspeed
        low = V < 0.9 * tas_min
        cleared = (
            self.underspeed
            & (V >= 1.15 * tas_min)
            & (self.t - self._underspeed_since > _UNDERSPEED_HOLD_S)
        )
        under = self.underspeed & ~cleared
        under = (low & (self.throttle_dem >= 0.95 * thr_max)) | ((h < self.hgt_dem) & under)
        self._underspeed_since = np.where(under & low, self.t, self._underspeed_since)
        self.underspeed = under
        # 7. propulsion failure: still losing total energy (its rate low-passed over 0.5 s) while
        # the last throttle demand was at 90 % of THR_MAX or more, for PROP_FAIL_TIME_S
        ste_dot = np.asarray(climb_rate, dtype=float) * g + V * accel
        self._stedot_lpf = self._stedot_lpf + 2.0 * dt * (ste_dot - self._stedot_lpf)
        if p.PROP_FAIL_DETECT:
            short = (self.throttle_dem >= 0.9 * thr_max) & (self._stedot_lpf < 0.0) & ~gliding
            self._fail_time = np.where(short, self._fail_time + dt, 0.0)
            self.propulsion_failed = self.propulsion_failed | (
                self._fail_time >= p.PROP_FAIL_TIME_S - 1e-9
            )
            if p.PROP_FAIL_RETRY_S > 0:
                self._probe(dt, thr_min, thr_max)
            gliding = self.propulsion_failed | (f.THR_MAX == 0)
        # 8. specific energies
        spe_dem, ske_dem = self.hgt_dem * g, 0.5 * self.tas_dem_adj**2
        ske_dot_dem = V * (tas_rate_dem - self._tas_rate_dem_lpf)
        spe, ske = h * g, 0.5 * V * V
        spe_dot = np.asarray(climb_rate, dtype=float) * g
        ske_dot = V * (accel - self._vdot_lpf)
        # 9. pitch from the specific energy balance
        w_k = np.full(self.n, min(max(p.TECS_SPDWEIGHT, 0.0), 2.0))
        w_k = np.where(self.underspeed | gliding, 2.0, w_k)
        w_p = np.minimum(2.0 - w_k, 1.0)
        w_k = np.minimum(w_k, 1.0)
        seb_err = (spe_dem - spe) * w_p - (ske_dem - ske) * w_k
        seb_dot_dem = self.hgt_rate_dem * g * w_p + seb_err / T
        seb_dot_dem = clamp(seb_dot_dem, -p.TECS_SINK_MAX * g, p.TECS_CLMB_MAX * g)
        seb_dot_err = seb_dot_dem - (spe_dot * w_p - ske_dot * w_k)
        total = seb_dot_dem + seb_dot_err * p.TECS_PTCH_DAMP
        gain_inv = V * g
        if engaging:  # bumpless: the first pitch demand is the pitch the aircraft has (3.12)
            self._integ_seb = np.asarray(theta, dtype=float) * gain_inv - total
        margin = math.radians(5.0)
        i_min = gain_inv * (pitch_min - margin) - total
        i_max = gain_inv * (pitch_max + margin) - total
        span = i_max - i_min
        delta = clamp(seb_dot_err * p.TECS_INTEG_GAIN * dt, -0.1 * span, 0.1 * span)
        unc = (total + self._integ_seb + delta + self._integ_ke) / gain_inv
        inhibit = ((unc > pitch_max) & (delta > 0)) | ((unc < pitch_min) & (delta < 0))
        fade = 1.0 - dt / (dt + T)
        self._integ_seb = np.where(inhibit, self._integ_seb * fade, self._integ_seb + delta)
        self._integ_ke = np.where(
            inhibit, self._integ_ke * fade, self._integ_ke + (ske - ske_dem) * w_k * dt / T
        )
        self._integ_seb = clamp(self._integ_seb, i_min, i_max)
        ke_lim = 0.25 * (pitch_max - pitch_min) * gain_inv
        self._integ_ke = clamp(self._integ_ke, -ke_lim, ke_lim)
        unc = (total + self._integ_seb + self._integ_ke) / gain_inv
        unc = np.where(gliding, unc + (self.tas_dem_adj - p.TECS_PTCH_FF_V0) * p.TECS_PTCH_FF_K,
                       unc)  # fmt: skip
        self.pitch_dem_unc = unc
        pitch = clamp(unc, pitch_min, pitch_max)
        rate = dt * p.TECS_VERT_ACC / V
        pitch = clamp(pitch, self._last_pitch - rate, self._last_pitch + rate)
        self._last_pitch = pitch
        # 10. throttle from the total energy rate
        spe_err_max = np.maximum(ske - 0.5 * tas_min * tas_min, 0.0)
        spe_err_min = np.minimum(ske - 0.5 * tas_max * tas_max, 0.0)
        spe_dot_dem = (spe_dem - spe) / T
        ste_err = clamp(spe_dem - spe, spe_err_min, spe_err_max) + ske_dem - ske
        ste_dot_dem = clamp(spe_dot_dem + ske_dot_dem, ste_dot_min, ste_dot_max)
        ste_dot_err = ste_dot_dem - spe_dot - ske_dot
        ste_dot_err = 2.0 * dt * ste_dot_err + (1.0 - 2.0 * dt) * self._stedot_err_last
        self._stedot_err_last = ste_dot_err
        thr_range = thr_max - thr_min
        k_ste2thr = 1.0 / (T * (ste_dot_max - ste_dot_min) / thr_range)
        # the turn term uses the bank of the body y axis: cos^2 = 1 - (sin(phi) cos(theta))^2
        cos2 = clamp(1.0 - (np.sin(phi) * np.cos(theta)) ** 2, 0.1, 1.0)
        ff = (
            p.TRIM_THROTTLE / 100.0
            + (ste_dot_dem + p.TECS_RLL2THR * (1.0 / cos2 - 1.0))
            / (ste_dot_max - ste_dot_min)
            * thr_range
        )
        thr = (ste_err + ste_dot_err * p.TECS_THR_DAMP) * k_ste2thr + ff
        thr_min0 = min(max(thr_min, 0.0), thr_max)
        amp = 0.5 * (thr_max - thr_min0)
        i_max_t = clamp(thr_max - thr + 0.1, -amp, amp)
        i_min_t = clamp(thr_min - thr - 0.1, -amp, amp)
        integ = clamp(self._integ_thr + ste_err * p.TECS_INTEG_GAIN * dt * k_ste2thr,
                      i_min_t, i_max_t)  # fmt: skip
        if p.THR_SLEWRATE != 0:
            incr = dt * (thr_max - thr_min0) * p.THR_SLEWRATE / 100.0
            thr = clamp(thr, self._last_thr - incr, self._last_thr + incr)
        # underspeed: full throttle; gliding: none; the integrator and slew state wait meanwhile
        forced = self.underspeed | gliding
        self._integ_thr = np.where(forced, self._integ_thr, integ)
        self._last_thr = np.where(forced, self._last_thr, thr)
        thr = np.where(self.underspeed, 1.0, np.where(gliding, 0.0, thr + integ))
        thr = np.where(gliding & self.probing, self._probe_thr, thr)
        self._thr_clip = np.where(thr > thr_max, 1, np.where(thr < thr_min, -1, 0)).astype(np.int8)
        thr = clamp(thr, thr_min, thr_max)
        self.throttle_dem = thr
        # 11. bad descent
        self.bad_descent = (
            ~self.underspeed
            & ~gliding
            & (
                ((ste_err > 200.0) & (spe_dot + ske_dot < 0.0) & (thr >= 0.9 * thr_max))
                | (self.bad_descent & (ste_err > 0.0))
            )
        )
        return TECSOutput(pitch, thr, self.tas_dem_adj.copy(), self.hgt_dem.copy(),
                          self.hgt_rate_dem.copy(), self.underspeed.copy(),
                          self.propulsion_failed | (f.THR_MAX == 0), self.bad_descent.copy(),
                          w_k)  # fmt: skip

    def _probe(self, dt: float, thr_min: float, thr_max: float) -> None:
        """The retry of docs/tecs.md 3.7: PROP_FAIL_RETRY_S after a failure was declared (or last
        probed), the throttle slews to THR_MAX for up to :data:`PROBE_S` while the glide goes
        on; a total energy rate above zero for PROP_FAIL_TIME_S of it means the motor answers,
        and the flag clears. A dead motor loses energy throughout and the glide continues."""
        p, f = self.p, self.fbwa
        failed = self.propulsion_failed
        idle = failed & ~self.probing
        self._since_probe = np.where(idle, self._since_probe + dt, 0.0)
        self.probing = self.probing | (idle & (self._since_probe >= p.PROP_FAIL_RETRY_S - 1e-9))
        self.probing &= failed
        self._probe_age = np.where(self.probing, self._probe_age + dt, 0.0)
        self._probe_gain = np.where(self.probing & (self._stedot_lpf > 0.0),
                                    self._probe_gain + dt, 0.0)  # fmt: skip
        slew = dt * (thr_max - thr_min) * p.THR_SLEWRATE / 100.0 if p.THR_SLEWRATE else thr_max
        self._probe_thr = np.where(self.probing, np.minimum(self._probe_thr + slew, thr_max),
                                   max(f.THR_MIN / 100.0, 0.0))  # fmt: skip
        answers = self.probing & (self._probe_gain >= p.PROP_FAIL_TIME_S - 1e-9)
        self.propulsion_failed = failed & ~answers
        self.probing &= ~answers & (self._probe_age < PROBE_S - 1e-9)
        self._fail_time = np.where(answers, 0.0, self._fail_time)

    def _start(self, h: Array, airspeed: Array, airspeed_dem: Array, theta: Array,
               tas_min: Array, tas_max: float) -> None:  # fmt: skip
        """Engage: the filters at the current height and airspeed and the throttle at
        TRIM_THROTTLE (the pitch integrator is set in the first update, docs/tecs.md 3.12)."""
        self.started = True
        self.tas = np.maximum(np.asarray(airspeed, dtype=float), 3.0)
        self.tas_dem_adj = clamp(np.asarray(airspeed_dem, dtype=float), tas_min, tas_max)
        self._hgt_in_prev = h.copy()
        self._hgt_ltd = h.copy()
        self._hgt_lpf = h.copy()
        self.hgt_dem = h.copy()
        self._last_pitch = np.asarray(theta, dtype=float).copy()
        self._last_thr = np.full(self.n, self.p.TRIM_THROTTLE / 100.0)
        self.throttle_dem = self._last_thr.copy()


@dataclass
class TECSMiddleLoopOutput(MiddleLoopOutput):
    """:class:`~.middle_loop.MiddleLoopOutput` (targets, throttle, PWM, frames, airspeed demand)
    plus what the TECS worked to: height demand (m up), climb-rate demand (m/s) and its flags."""

    height_demand: Array = field(default_factory=lambda: np.zeros(0))
    climb_rate_demand: Array = field(default_factory=lambda: np.zeros(0))
    underspeed: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    gliding: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))


class TECSMiddleLoop:
    """The formation law's demands through a TECS (``middle_loop: tecs``) for n aircraft at
    period ``dt`` (s): course by the Sec. VI roll loop, height and speed by :class:`TECS`."""

    def __init__(
        self,
        n: int,
        dt: float,
        params: TECSParams | None = None,
        fbwa: FBWAParams | None = None,
        roll: PIDGains | None = None,
        target_systems: list[int] | None = None,
        source: tuple[int, int] | None = None,
    ) -> None:
        """``roll``: the course loop's gains (default: the Sec. VI loop's,
        :class:`~.middle_loop.MiddleLoopParams`); ``source``: the overrides' (system,
        component) ids (default 255, 190)."""
        self.fbwa = fbwa or FBWAParams()
        self.tecs = TECS(n, dt, params, self.fbwa)
        self.p = self.tecs.p
        self.dt = float(dt)
        self.roll = CourseLoop(n, roll or MiddleLoopParams().roll, dt)
        systems = target_systems or list(range(1, n + 1))
        self.encoders = [RcOverrideEncoder(s, *(source or ())) for s in systems]
        self._last_speed: Array | None = None

    def step(
        self,
        p_d: Array,
        p_d_dot: Array,
        u: Array,
        velocity: Array,
        height: Array,
        airspeed: Array,
        phi_hat: Array,
        theta_hat: Array,
        inertial_velocity: Array,
    ) -> TECSMiddleLoopOutput:
        """One control period.

        Args:
            p_d, p_d_dot: (n, 3) desired velocity (6) and its rate (8), NED (m/s, m/s^2).
            u: (n,) speed-dynamics input (13) (m/s).
            velocity: (n, 3) estimated velocity in NED (m/s); height: (n,) estimated height up
                (m); airspeed: (n,) (m/s).
            phi_hat, theta_hat: (n,) roll and pitch attitude (rad).
            inertial_velocity: (n, 3) the INS velocity in NED (m/s), whose change over the
                period is the acceleration the airspeed filter uses.
        """
        _, psi_i = course_angles(velocity)
        s = row_norms(velocity)
        roll_cmd = self.roll.step(p_d, p_d_dot, psi_i, s, theta_hat)
        if self.p.STALL_PREVENTION:
            roll_cmd = clamp(roll_cmd, -(lim := self.bank_limit(airspeed)), lim)
        speed = row_norms(inertial_velocity)
        accel = np.zeros_like(speed) if self._last_speed is None else (
            (speed - self._last_speed) / self.dt
        )  # fmt: skip
        self._last_speed = speed
        load = 1.0 / np.maximum(np.cos(roll_cmd), 0.1)
        out = self.tecs.update(
            height, -velocity[:, 2], airspeed, accel, phi_hat, theta_hat,
            self.airspeed_demand(u + airspeed - s),
            climb_rate_dem=-p_d[:, 2], load_factor=load,
        )  # fmt: skip
        pwm, frames = rc_frames(self.encoders, roll_cmd, out.pitch_dem, out.throttle_dem,
                                self.fbwa)  # fmt: skip
        return TECSMiddleLoopOutput(
            roll_cmd, out.pitch_dem, out.throttle_dem, pwm, frames, out.airspeed_dem,
            out.height_dem, out.climb_rate_dem, out.underspeed, out.gliding,
        )  # fmt: skip

    def airspeed_demand(self, u1: Array) -> Array:
        """The airspeed demand handed to the TECS from the law's u' = u + s_a - s (m/s)."""
        return u1

    def bank_limit(self, airspeed: Array) -> Array:
        """ArduPlane's stall-prevention bank limit (rad): acos((ARSPD_FBW_MIN / V)^2), at least
        25 deg, at most the FBWA's ROLL_LIMIT_DEG (docs/tecs.md 3.1)."""
        f = self.fbwa
        ratio = clamp((f.AIRSPEED_MIN / np.maximum(airspeed, 1.0)) ** 2, 0.0, 1.0)
        return clamp(np.arccos(ratio), math.radians(25.0), math.radians(f.ROLL_LIMIT_DEG))
