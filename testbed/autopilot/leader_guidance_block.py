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
        from testbed.autopilot.fbwa import pitch_pwm, roll_pwm, throttle_pwm

        st = bus[keys.AIRCRAFT]
        k = self.index
        roll, pitch, thr = self.guidance.step(
            st.position_m[k], st.velocity_mps[k], float(st.airspeed_mps[k]),
            float(st.euler_rad[k, 1]),
        )  # fmt: skip
        p = self.params
        bus[keys.LEADER_GUIDANCE] = targets = (float(roll), float(pitch), float(thr))
        if not all(math.isfinite(x) for x in targets):
            bus[keys.RC_FRAMES_LEADER] = [None]  # nothing to encode; the loop ends the run
            return None
        pwm = [round(float(x)) for x in (roll_pwm(roll, p), pitch_pwm(pitch, p),
                                          throttle_pwm(thr, p))]  # fmt: skip
        bus[keys.RC_FRAMES_LEADER] = [self.encoder.encode(*pwm)]
        return None
