"""The leader X8's L1 guidance with altitude and speed hold in the lockstep loop, as RC override
frames (bus entries: :mod:`testbed.bus`)."""

from __future__ import annotations

import math

from testbed import bus as keys
from testbed.sim import Bus


class LeaderGuidanceBlock:
    """L1 path following with altitude and speed hold for the leader, as RC override frames."""

    name = "leader_guidance"
    at_end = False
    inputs = (keys.AIRCRAFT,)
    outputs = (keys.LEADER_GUIDANCE, keys.RC_FRAMES_LEADER)
    checked = (keys.LEADER_GUIDANCE,)  # (roll, pitch targets (rad), throttle)

    def __init__(self, guidance, index: int, period_ticks: int, params,
                 source: tuple[int, int] | None = None) -> None:  # fmt: skip
        """``source``: the overrides' (system, component) ids (default 255, 190)."""
        from testbed.autopilot.rc_override import RcOverrideEncoder

        self.guidance = guidance
        self.index = index
        self.period_ticks = period_ticks
        self.params = params
        self.encoder = RcOverrideEncoder(index + 1, *(source or ()))

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        st = bus[keys.AIRCRAFT]
        k = self.index
        roll, pitch, thr = self.guidance.step(
            st.position_m[k], st.velocity_mps[k], float(st.airspeed_mps[k]),
            float(st.euler_rad[k, 1]),
        )  # fmt: skip
        p = self.params
        bus[keys.LEADER_GUIDANCE] = targets = (float(roll), float(pitch), float(thr))
        isfinite = math.isfinite
        if not (isfinite(targets[0]) and isfinite(targets[1]) and isfinite(targets[2])):
            bus[keys.RC_FRAMES_LEADER] = [None]  # nothing to encode; the loop ends the run
            return None
        pwm = [round(x) for x in (scalar_roll_pwm(roll, p), scalar_pitch_pwm(pitch, p),
                                   scalar_throttle_pwm(thr, p))]  # fmt: skip
        bus[keys.RC_FRAMES_LEADER] = [self.encoder.encode(*pwm)]
        return None


# Scalar twins of testbed.autopilot.fbwa's roll_pwm, pitch_pwm and throttle_pwm for one target
# in Python floats (each numpy call on a 0-d value costs about 2 us): the same operations in
# the same order (math.degrees and np.degrees both multiply by 180 / pi), so the same bits
# (tests/test_network_fast_paths.py checks them against fbwa's over random targets).


def _scalar_pwm_for(v: float, limit_lo: float, limit_hi: float, params) -> float:
    """fbwa.pwm_for of one value ``v`` (same unit as the limits): the PWM (us) of target v."""
    if v >= 0:
        return params.RC_TRIM_US + (params.RC_MAX_US - params.RC_TRIM_US) * v / limit_hi
    return params.RC_TRIM_US - (params.RC_TRIM_US - params.RC_MIN_US) * v / limit_lo


def scalar_roll_pwm(roll_rad: float, params) -> float:
    """PWM (us) for a roll target (rad): fbwa.roll_pwm of one value."""
    lim = params.ROLL_LIMIT_DEG
    return _scalar_pwm_for(math.degrees(roll_rad), -lim, lim, params)


def scalar_pitch_pwm(pitch_rad: float, params) -> float:
    """PWM (us) for a pitch target (rad): fbwa.pitch_pwm of one value."""
    return _scalar_pwm_for(
        math.degrees(pitch_rad), params.PTCH_LIM_MIN_DEG, params.PTCH_LIM_MAX_DEG, params
    )


def scalar_throttle_pwm(throttle: float, params) -> float:
    """PWM (us) for a throttle fraction 0..1: fbwa.throttle_pwm of one value."""
    return params.RC_MIN_US + (params.RC_MAX_US - params.RC_MIN_US) * float(throttle)
