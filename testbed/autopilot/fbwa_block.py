"""The FBWA stub as a block of the lockstep loop: RC override frames in, surface commands out.

Reads ``rc.frames`` (one MAVLink RC_CHANNELS_OVERRIDE frame per aircraft, or None) and
``aircraft`` (:class:`~testbed.plants.aircraft_fleet.FleetState`); writes ``surface.commands``
(aileron, elevator, throttle) and ``fbwa.targets`` (roll, pitch targets, rad). A frame that fails
to decode leaves that aircraft's last valid PWM in force (as a flight controller ignores a bad
packet); the rejects are counted per aircraft.
"""

from __future__ import annotations

import numpy as np

from testbed.autopilot.fbwa import FBWA, FBWAParams
from testbed.autopilot.rc_override import MalformedFrameError, RcOverrideDecoder
from testbed.sim import Bus


class FBWABlock:
    """FBWA for n aircraft at its own rate (default 60 Hz)."""

    name = "fbwa"
    at_end = False
    outputs = ("surface.commands",)

    def __init__(
        self,
        n: int,
        period_ticks: int,
        rate_hz: float,
        params: FBWAParams | None = None,
        initial_pwm: tuple[float, float, float] = (1500.0, 1500.0, 1000.0),
        frame_keys: tuple[str, ...] = ("rc.frames",),
    ) -> None:
        """``frame_keys``: bus keys whose frame lists, concatenated in order, cover aircraft
        0..n-1 (e.g. the followers' middle loop, then a leader's guidance)."""
        self.frame_keys = frame_keys
        self.period_ticks = period_ticks
        self.fbwa = FBWA(n, rate_hz, params)
        self.decoders = [RcOverrideDecoder(system_id=k + 1) for k in range(n)]
        self.pwm = np.tile(np.asarray(initial_pwm, dtype=float), (n, 1))  # roll, pitch, thr
        self._last_frames: tuple | None = None

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        lists = tuple(bus.get(key) for key in self.frame_keys)
        frames = None
        if all(x is not None for x in lists) and (
            self._last_frames is None
            or any(a is not b for a, b in zip(lists, self._last_frames, strict=True))
        ):  # each new frame decoded once
            self._last_frames = lists
            frames = [f for x in lists for f in x]
            for k, frame in enumerate(frames):
                if frame is None:
                    continue
                try:
                    msg = self.decoders[k].decode(frame)
                except MalformedFrameError:
                    continue
                for c, value in enumerate((msg.roll_pwm, msg.pitch_pwm, msg.throttle_pwm)):
                    if value is not None:
                        self.pwm[k, c] = value
        st = bus["aircraft"]
        out = self.fbwa.step(
            self.pwm[:, 0], self.pwm[:, 1], self.pwm[:, 2],
            st.euler_rad[:, 0], st.euler_rad[:, 1], st.rates_rps[:, 0], st.rates_rps[:, 1],
            st.airspeed_mps,
        )  # fmt: skip
        bus["surface.commands"] = (out.aileron, out.elevator, out.throttle)
        bus["fbwa.targets"] = (out.roll_target_rad, out.pitch_target_rad)
        return None

    @property
    def rejected(self) -> list[int]:
        """Malformed frames rejected, per aircraft."""
        return [d.rejected for d in self.decoders]
