"""MAVLink 2 frames of a few fixed-layout messages, packed and parsed with ``struct``: the
per-tick twin of pymavlink's ``pack`` and ``decode`` for the messages the loop sends every control
period (RC_CHANNELS_OVERRIDE, GLOBAL_POSITION_INT, ATTITUDE).

Nothing of the MAVLink definitions is copied here: each :class:`MessageLayout` reads the message
id, CRC_EXTRA, wire field order and struct format from pymavlink's dialect class, and the CRC is
pymavlink's own CRC-16/MCRF4XX (``fastcrc``, which pymavlink depends on, or its pure-Python one).
The frames are byte-identical to pymavlink's (``tests/test_mavlink_frames.py`` checks random
messages both ways). Why: pymavlink's generic ``pack`` and ``decode`` build message objects and
cost 6-15 us a frame on this machine, this about 1 us, and a formation of n aircraft sends 3n
frames every control period (issue 8's throughput target).

Frame (MAVLink 2, unsigned): 0xFD, payload length, incompat and compat flags (0), sequence,
system id, component id, message id (3 bytes, little-endian), the payload with its trailing zero
bytes trimmed (at least one byte kept), CRC over everything after the magic plus CRC_EXTRA.
"""

from __future__ import annotations

import os
import struct

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.generator import mavcrc

MAGIC_V2 = 0xFD
_MAGIC = bytes((MAGIC_V2,))
HEADER_LEN = 10  # magic .. message id
CRC_LEN = 2
FLAG_SIGNED = 0x01  # incompat flag: a 13-byte signature follows the CRC

if mavcrc.mcrf4xx is not None:  # fastcrc, a dependency of pymavlink
    _crc16 = mavcrc.mcrf4xx
else:  # pragma: no cover - pymavlink's own fallback

    def _crc16(data: bytes, crc: int = 0xFFFF) -> int:
        acc = mavcrc.x25crc()
        acc.crc = crc
        acc.accumulate(data)
        return acc.crc


_HEAD = struct.Struct("<6B")  # payload length, incompat and compat flags, seq, system, component
_CRC = struct.Struct("<H")


class FrameError(ValueError):
    """Bytes that are not one valid, unsigned MAVLink 2 frame of the expected message."""


class MessageLayout:
    """The wire layout of one MAVLink message, from its pymavlink class (e.g.
    ``mavlink2.MAVLink_attitude_message``). Values are given and returned in wire order
    (:attr:`names`, pymavlink's ``ordered_fieldnames``: by field size, extensions last)."""

    def __init__(self, message_class: type) -> None:
        self.msg_id: int = message_class.id
        self.crc_extra: int = message_class.crc_extra
        self.names: list[str] = list(message_class.ordered_fieldnames)
        if sum(message_class.lengths) != len(message_class.lengths):
            raise ValueError(f"{message_class.msgname} has array fields: not supported")
        self._struct: struct.Struct = message_class.unpacker
        self._zeros = (0,) * len(self.names)
        self._id = self.msg_id.to_bytes(3, "little")
        self._extra = bytes([self.crc_extra])

    def index(self, name: str) -> int:
        """Position of field ``name`` in wire order."""
        return self.names.index(name)

    def pack(self, seq: int, system: int, component: int, values: tuple | list) -> bytes:
        """One frame. ``values`` in wire order; fields left off at the end (the extensions)
        are 0. Ints must fit their fields (struct.error otherwise), floats go as float32."""
        if len(values) < len(self._zeros):
            payload = self._struct.pack(*values, *self._zeros[len(values) :])
        else:
            payload = self._struct.pack(*values)
        payload = payload.rstrip(b"\0") or b"\0"
        # everything after the magic, which the CRC covers (then CRC_EXTRA)
        body = _HEAD.pack(len(payload), 0, 0, seq, system, component) + self._id + payload
        return _MAGIC + body + _CRC.pack(_crc16(self._extra, _crc16(body, 0xFFFF)))

    def unpack(self, payload: bytes) -> tuple:
        """Field values (wire order) of a frame's payload: zero-padded to the full length,
        bytes beyond it ignored (as pymavlink does)."""
        size = self._struct.size
        if len(payload) < size:
            payload = payload + bytes(size - len(payload))
        return self._struct.unpack_from(payload)


def parse(frame: bytes, layouts: dict[int, MessageLayout]) -> tuple[MessageLayout, int, int, int,
                                                                    tuple]:  # fmt: skip
    """(layout, seq, system, component, values) of one whole frame whose message id is in
    ``layouts``; FrameError if it is anything else (wrong magic or length, signed, another
    message, a bad CRC)."""
    size = len(frame)
    if size < HEADER_LEN + CRC_LEN + 1 or frame[0] != MAGIC_V2:
        raise FrameError("not a MAVLink 2 frame")
    plen = frame[1]
    if frame[2] & FLAG_SIGNED:
        raise FrameError("signed frames are not expected here")
    if size != HEADER_LEN + plen + CRC_LEN:
        raise FrameError(f"length {size} does not match the payload length {plen}")
    msg_id = frame[7] | frame[8] << 8 | frame[9] << 16
    layout = layouts.get(msg_id)
    if layout is None:
        raise FrameError(f"unexpected message id {msg_id}")
    end = HEADER_LEN + plen
    crc = frame[end] | frame[end + 1] << 8
    if _crc16(layout._extra, _crc16(memoryview(frame)[1:end], 0xFFFF)) != crc:
        raise FrameError(f"bad CRC in message id {msg_id}")
    return layout, frame[4], frame[5], frame[6], layout.unpack(bytes(frame[HEADER_LEN:end]))


_LAYOUTS = {
    "RC_CHANNELS_OVERRIDE": "MAVLink_rc_channels_override_message",
    "GLOBAL_POSITION_INT": "MAVLink_global_position_int_message",
    "ATTITUDE": "MAVLink_attitude_message",
}
"""The layouts this module offers as attributes (``RC_CHANNELS_OVERRIDE``...), by their
pymavlink class: built on first access (:func:`__getattr__`), since importing pymavlink's
dialect costs about 35-55 ms of start-up, which importing a scenario (``testbed validate``)
does not need."""


def __getattr__(name: str) -> MessageLayout:
    """``RC_CHANNELS_OVERRIDE``, ``GLOBAL_POSITION_INT`` or ``ATTITUDE``: the layout, built from
    pymavlink's dialect on the first access, then a module attribute (PEP 562)."""
    if name not in _LAYOUTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    from pymavlink.dialects.v20 import common as mavlink2

    layout = MessageLayout(getattr(mavlink2, _LAYOUTS[name]))
    globals()[name] = layout
    return layout


def parse_pair(
    data: bytes, first: MessageLayout, second: MessageLayout
) -> tuple[int, tuple, int, tuple] | None:
    """(system, values) of each of exactly two whole frames back to back in ``data``, a
    ``first`` then a ``second`` message; None for anything else. The same checks as
    :func:`parse` of each (unsigned MAVLink 2, a payload of at least one byte, the length, the
    message id, the CRC), in one pass without cutting ``data`` into frames."""
    size = len(data)
    if size < 2 * (HEADER_LEN + CRC_LEN + 1) or data[0] != MAGIC_V2 or data[2] & FLAG_SIGNED:
        return None
    end1 = HEADER_LEN + data[1]
    start2 = end1 + CRC_LEN
    if data[1] == 0 or start2 + HEADER_LEN + CRC_LEN + 1 > size or data[start2] != MAGIC_V2:
        return None
    end2 = start2 + HEADER_LEN + data[start2 + 1]
    if data[start2 + 1] == 0 or data[start2 + 2] & FLAG_SIGNED or end2 + CRC_LEN != size:
        return None
    if (data[7] | data[8] << 8 | data[9] << 16) != first.msg_id or (
        data[start2 + 7] | data[start2 + 8] << 8 | data[start2 + 9] << 16
    ) != second.msg_id:
        return None
    view = memoryview(data)
    if _crc16(first._extra, _crc16(view[1:end1], 0xFFFF)) != data[end1] | data[end1 + 1] << 8:
        return None
    if _crc16(second._extra, _crc16(view[start2 + 1 : end2], 0xFFFF)) != (
        data[end2] | data[end2 + 1] << 8
    ):
        return None
    return (
        data[5],
        first.unpack(bytes(data[HEADER_LEN:end1])),
        data[start2 + 5],
        second.unpack(bytes(data[start2 + HEADER_LEN : end2])),
    )
