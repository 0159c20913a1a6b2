"""The FBWA autopilot's blocks in the lockstep loop: RC override frames in.

Both read ``rc.frames`` (one MAVLink RC_CHANNELS_OVERRIDE frame per aircraft, or None; several
bus keys may cover the fleet in order). A frame that fails to decode leaves that aircraft's last
valid PWM in force (as a flight controller ignores a bad packet); the rejects are counted per
aircraft.

- :class:`FBWABlock` runs the Python FBWA (``autopilot.fbwa: python``) at the autopilot rate: it
  reads ``aircraft`` (:class:`~testbed.plants.aircraft_fleet.FleetState`) and writes
  ``surface.commands`` (aileron, elevator, throttle) and ``fbwa.targets`` (roll, pitch, rad).
- :class:`RcInputBlock` (``autopilot.fbwa: jsbsim``) only decodes, at the rate the frames come
  (the control rate), and writes ``rc.pwm`` (n, 3: roll, pitch, throttle in us), which the fleet
  hands to the FBWA system inside each FDM (:mod:`.fbwa_jsbsim`).
"""

from __future__ import annotations

import numpy as np

from testbed import bus as keys
from testbed.autopilot.fbwa import FBWA, FBWAParams
from testbed.autopilot.rc_override import GCS_SYSTEM_ID, MalformedFrameError, RcOverrideDecoder
from testbed.sim import Bus


def neutral_pwm(params: FBWAParams | None = None) -> tuple[float, float, float]:
    """The PWM in force before the first frame (us): roll and pitch at trim, throttle at its
    minimum (RC_TRIM_US, RC_TRIM_US, RC_MIN_US of ``params``, default :class:`FBWAParams`)."""
    p = params or FBWAParams()
    return (p.RC_TRIM_US, p.RC_TRIM_US, p.RC_MIN_US)


class RcFrames:
    """The PWM in force per aircraft, from the newest RC override frames on the bus."""

    def __init__(self, n: int, initial_pwm: tuple[float, float, float],
                 frame_keys: tuple[str, ...],
                 accept_from: int = GCS_SYSTEM_ID) -> None:  # fmt: skip
        """``frame_keys``: bus keys whose frame lists, concatenated in order, cover aircraft
        0..n-1 (e.g. the followers' middle loop, then a leader's guidance); ``accept_from``:
        the one system id overrides are taken from (ArduPilot's SYSID_MYGCS)."""
        self.frame_keys = frame_keys
        self.decoders = [RcOverrideDecoder(k + 1, accept_from) for k in range(n)]
        self.pwm = np.tile(np.asarray(initial_pwm, dtype=float), (n, 1))  # roll, pitch, thr
        self._last_frames: tuple | None = None

    def update(self, bus: Bus) -> bool:
        """Decode frames that are new since the last call (each frame once); True if any."""
        get = bus.get
        lists = tuple([get(key) for key in self.frame_keys])
        if any([x is None for x in lists]) or (
            self._last_frames is not None
            and all([a is b for a, b in zip(lists, self._last_frames, strict=True)])
        ):
            return False
        self._last_frames = lists
        frames = [f for x in lists for f in x]
        pwm, decoders = self.pwm, self.decoders
        for k, frame in enumerate(frames):
            if frame is None:
                continue
            try:
                msg = decoders[k].decode(frame)
            except MalformedFrameError:
                continue
            roll, pitch, throttle = msg.roll_pwm, msg.pitch_pwm, msg.throttle_pwm
            if roll is not None and pitch is not None and throttle is not None:
                pwm[k] = (roll, pitch, throttle)  # one row (ints: exact as float64)
                continue
            for c, value in enumerate((roll, pitch, throttle)):
                if value is not None:
                    pwm[k, c] = value
        return True

    @property
    def rejected(self) -> list[int]:
        """Malformed frames rejected, per aircraft."""
        return [d.rejected for d in self.decoders]


class FBWABlock:
    """The Python FBWA for n aircraft at its own rate (default 60 Hz)."""

    name = "fbwa"
    at_end = False
    outputs = (keys.SURFACE_COMMANDS, keys.FBWA_TARGETS)
    checked = (keys.SURFACE_COMMANDS,)

    def __init__(
        self,
        n: int,
        period_ticks: int,
        rate_hz: float,
        params: FBWAParams | None = None,
        initial_pwm: tuple[float, float, float] | None = None,
        frame_keys: tuple[str, ...] = (keys.RC_FRAMES,),
        accept_from: int = GCS_SYSTEM_ID,
    ) -> None:
        """``frame_keys`` and ``accept_from`` as :class:`RcFrames`; ``initial_pwm`` (us)
        defaults to :func:`neutral_pwm` of ``params``."""
        self.period_ticks = period_ticks
        self.inputs = (*frame_keys, keys.AIRCRAFT)
        self.fbwa = FBWA(n, rate_hz, params)
        self.rc = RcFrames(n, initial_pwm or neutral_pwm(params), frame_keys, accept_from)

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        self.rc.update(bus)
        pwm = self.rc.pwm
        st = bus[keys.AIRCRAFT]
        out = self.fbwa.step(
            pwm[:, 0], pwm[:, 1], pwm[:, 2],
            st.euler_rad[:, 0], st.euler_rad[:, 1], st.rates_rps[:, 0], st.rates_rps[:, 1],
            st.airspeed_mps,
        )  # fmt: skip
        bus[keys.SURFACE_COMMANDS] = (out.aileron, out.elevator, out.throttle)
        bus[keys.FBWA_TARGETS] = (out.roll_target_rad, out.pitch_target_rad)
        return None

    @property
    def rejected(self) -> list[int]:
        """Malformed frames rejected, per aircraft."""
        return self.rc.rejected


class RcInputBlock:
    """RC override frames -> ``rc.pwm`` for the FBWA inside the FDMs, at the frames' rate.

    Writes a new array only when new frames arrived (the fleet writes the JSBSim properties when
    the array changes); the first step puts the initial PWM on the bus."""

    name = "fbwa"  # the autopilot's block, whichever way it runs (faults and counts name it so)
    at_end = False
    outputs = (keys.RC_PWM,)
    checked = (keys.RC_PWM,)

    def __init__(
        self,
        n: int,
        period_ticks: int,
        initial_pwm: tuple[float, float, float] | None = None,
        frame_keys: tuple[str, ...] = (keys.RC_FRAMES,),
        accept_from: int = GCS_SYSTEM_ID,
    ) -> None:
        """``frame_keys`` and ``accept_from`` as :class:`RcFrames`; ``initial_pwm`` (us)
        defaults to :func:`neutral_pwm` of the default parameters."""
        self.period_ticks = period_ticks
        self.inputs = tuple(frame_keys)
        self.rc = RcFrames(n, initial_pwm or neutral_pwm(), frame_keys, accept_from)
        self._written = False

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        if self.rc.update(bus) or not self._written:
            bus[keys.RC_PWM] = self.rc.pwm.copy()
            self._written = True
        return None

    @property
    def rejected(self) -> list[int]:
        """Malformed frames rejected, per aircraft."""
        return self.rc.rejected
