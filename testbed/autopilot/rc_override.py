"""RC_CHANNELS_OVERRIDE (MAVLink message #70) frames, as pymavlink builds and parses them.

The middle loop sends roll, pitch and throttle PWM (us) on channels 1-3 as a MAVLink 2 frame, the
way the paper's Raspberry Pi drove the Pixhawk; the FBWA stub decodes the bytes. Channels 4-8 are
sent as 65535, MAVLink's "ignore this field" (0 would release the channel, arduplane_facts 5.1).
A frame with a bad checksum, a wrong length or another message id is rejected with
:class:`MalformedFrameError`; the receiver keeps its last valid command.

The bytes are packed and checked with :mod:`testbed.mavlink_frames` (the message layout and CRC
from pymavlink, about 1 us a frame instead of pymavlink's 8-15 us); they are byte-identical to
pymavlink's ``rc_channels_override_encode(...).pack()``, and pymavlink decodes them
(``tests/test_mavlink_frames.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

from testbed import mavlink_frames
from testbed.mavlink_frames import FrameError, parse

IGNORE = 65535
GCS_SYSTEM_ID = 255  # ArduPilot accepts overrides only from its GCS id (SYSID_MYGCS, default 255)
ROLL_CH, PITCH_CH, THROTTLE_CH = 1, 2, 3  # ArduPlane's default RC map


class MalformedFrameError(ValueError):
    """A frame that is not a valid RC_CHANNELS_OVERRIDE from the expected sender."""


@dataclass(frozen=True)
class RcOverride:
    """Decoded override: PWM (us) per channel, None where the sender said 'ignore'."""

    roll_pwm: int | None
    pitch_pwm: int | None
    throttle_pwm: int | None
    source_system: int


class RcOverrideEncoder:
    """Builds frames from one sender (a middle loop on a companion computer), as MAVLink system
    ``source_system``, component ``source_component`` (the scenario's
    ``telemetry.mavlink.companion_system_id`` / ``companion_component_id``; defaults 255/190)."""

    def __init__(
        self, target_system: int, source_system: int = GCS_SYSTEM_ID,
        source_component: int | None = None,
    ) -> None:  # fmt: skip
        self.source_system = source_system
        self.source_component = (
            COMPANION_COMPONENT_ID if source_component is None else source_component
        )
        self.target_system = target_system
        self.seq = 0  # the MAVLink sequence number of the next frame (0..255)

    def encode(self, roll_pwm: int, pitch_pwm: int, throttle_pwm: int) -> bytes:
        """A MAVLink 2 frame with channels 1-3 set and 4-8 ignored. PWM must fit uint16."""
        frame = mavlink_frames.RC_CHANNELS_OVERRIDE.pack(
            self.seq, self.source_system, self.source_component,
            (int(roll_pwm), int(pitch_pwm), int(throttle_pwm), IGNORE, IGNORE, IGNORE, IGNORE,
             IGNORE, self.target_system, 1),
        )  # fmt: skip
        self.seq = (self.seq + 1) % 256
        return frame


class RcOverrideDecoder:
    """Parses frames for one vehicle; counts what it rejects."""

    def __init__(self, system_id: int, accept_from: int = GCS_SYSTEM_ID) -> None:
        self.system_id = system_id
        self.accept_from = accept_from
        self.rejected = 0

    def decode(self, frame: bytes) -> RcOverride:
        """Decode one whole frame; raise MalformedFrameError (and count it) if it is not valid."""
        layouts = _LAYOUTS or _layouts()
        try:
            _, _, source, _, values = parse(frame, layouts)
        except FrameError as exc:
            self.rejected += 1
            raise MalformedFrameError(f"not a valid RC_CHANNELS_OVERRIDE frame: {exc}") from None
        target = values[_TARGET[0]]
        if source != self.accept_from or target != self.system_id:
            self.rejected += 1
            raise MalformedFrameError(f"override from system {source} to {target} ignored")

        def value(raw: int) -> int | None:
            return None if raw in (IGNORE, 0) else int(raw)

        return RcOverride(value(values[0]), value(values[1]), value(values[2]), source)


COMPANION_COMPONENT_ID = 190
"""The component id the overrides carry by default (MAV_COMP_ID_MISSIONPLANNER, what they have
always carried)."""
_LAYOUTS: dict = {}
"""{msg id: the RC_CHANNELS_OVERRIDE layout}, filled by the first decode (:func:`_layouts`):
the layout comes from pymavlink's dialect, which importing this module does not load."""
_TARGET = [0]  # the wire position of target_system, set with _LAYOUTS


def _layouts() -> dict:
    layout = mavlink_frames.RC_CHANNELS_OVERRIDE
    _TARGET[0] = layout.index("target_system")
    _LAYOUTS[layout.msg_id] = layout
    return _LAYOUTS
