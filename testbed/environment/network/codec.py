"""State broadcast frames: GLOBAL_POSITION_INT (#33) + ATTITUDE (#30), MAVLink 2.

One broadcast of one aircraft's estimated state is a :class:`StateSample`; :class:`StateCodec`
turns it into the bytes of two MAVLink 2 frames, back to back, and parses such bytes back. The
sender's MAVLink system id is the frame's source system (component 1, the autopilot), each frame
carries that sender's own sequence number (one counter per sender, as a real autopilot has one),
and both frames carry ``time_boot_ms`` = the send time (ms), which is how the decoder pairs them.

The frames are packed, and the usual datagram (one clean pair) parsed, by
:mod:`testbed.mavlink_frames` (byte-identical to pymavlink, several times faster); anything else
goes through pymavlink's decoder and its robust parser, which count what they skip.

Frames and units: positions are NED in the scenario frame E (m) about a
:class:`testbed.geodesy.Origin`, mapped to WGS-84 geodetic by :class:`testbed.geodesy.GeodeticE7`
(the flat-earth map of ``Origin.to_geodetic``, quantised); velocities are NED (m/s); Euler
angles are roll, pitch, yaw (rad).

Wire quantisation (what a round trip loses; all rounding is to nearest):

=====================  ==========================  ===============================================
quantity               field                       resolution / range
=====================  ==========================  ===============================================
north, east            lat, lon (int32, degE7)     1e-7 deg = 1.11 cm north, 1.11 cm * cos(lat)
                                                   east, so |error| <= 0.56 cm per axis
down                   relative_alt (int32, mm)    1 mm (|error| <= 0.5 mm); ``alt`` (MSL, mm) is
                                                   also sent but decoding uses relative_alt
velocity N, E, D       vx, vy, vz (int16, cm/s)    1 cm/s (|error| <= 0.5 cm/s); range +-327.67
                                                   m/s: larger values saturate (counted in
                                                   ``StateCodec.saturated``)
roll, pitch, yaw       ATTITUDE (float32, rad)     float32, ~1e-7 relative; yaw is sent wrapped
                                                   to [-pi, pi)
heading                hdg (uint16, cdeg)          yaw in [0, 360) deg, 0.01 deg; informational
send time              time_boot_ms (uint32, ms)   1 ms (|error| <= 0.5 ms); 0 <= t < 49.7 days
=====================  ==========================  ===============================================

Decoding never raises on bad input: garbage, a bad CRC, a truncated frame, another message id or
an unpaired half are skipped and counted in :class:`DecodeCounters`.

In the simulator the sender and the receivers share one codec, so
:meth:`StateCodec.encode_fields_prepared` also makes, from the wire values it packs, the sample
that decoding those bytes gives, and the first ``decode`` of the very same bytes returns it
without parsing them (the same bits: ``tests/test_network_fast_paths.py``).
"""

from __future__ import annotations

import math
import os
import struct
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink's first import (in _new_parser)

from testbed import mavlink_frames
from testbed.arrays import frozen_from
from testbed.geodesy import GeodeticE7, Origin
from testbed.mavlink_frames import parse_pair

if TYPE_CHECKING:
    from pymavlink.dialects.v20 import common as mavlink2

Array = NDArray[np.float64]

COMPONENT_ID = 1  # MAV_COMP_ID_AUTOPILOT1: the state comes from the aircraft's estimator
MAX_SYSTEM_ID = 255  # MAVLink system ids are uint8; 0 is the broadcast address, not a sender
MAX_TIME_S = (2**32 - 1) / 1000.0  # time_boot_ms is uint32 ms
INT16_MAX = 32767
# pymavlink's id of a chunk it could not parse, as a constant: importing this module
# (``testbed validate`` does, through the scenario's network fields) loads no dialect (~50 ms);
# the two message ids come from the layouts a codec takes when it is made
_MSG_BAD_DATA = -1


def _vec3(name: str, value: Iterable[float] | Array) -> Array:
    arr = np.array(value, dtype=np.float64)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {arr.shape}")
    if not all(map(math.isfinite, arr.tolist())):
        raise ValueError(f"{name} must be finite, got {arr}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class StateSample:
    """One broadcast state of one aircraft (SI units, frame E = local NED).

    Attributes:
        sender: MAVLink system id of the aircraft, 1..255.
        t_send_s: simulation time the state was sent (s), >= 0.
        position_ned_m: (3,) position in E, north/east/down (m).
        velocity_ned_mps: (3,) velocity in E, north/east/down (m/s).
        euler_rad: (3,) roll, pitch, yaw (rad) of the body frame relative to E.

    The arrays are copied and made read-only. Samples compare by identity (``eq=False``: array
    fields have no single truth value); compare fields with numpy instead.
    """

    sender: int
    t_send_s: float
    position_ned_m: Array
    velocity_ned_mps: Array
    euler_rad: Array

    def __post_init__(self) -> None:
        if isinstance(self.sender, bool) or not isinstance(self.sender, int | np.integer):
            raise ValueError(f"sender must be an int system id, got {self.sender!r}")
        if not 1 <= int(self.sender) <= MAX_SYSTEM_ID:
            raise ValueError(f"sender must be a system id in 1..{MAX_SYSTEM_ID}, got {self.sender}")
        t = float(self.t_send_s)
        if not (math.isfinite(t) and t >= 0.0):
            raise ValueError(f"t_send_s must be finite and >= 0, got {self.t_send_s}")
        object.__setattr__(self, "sender", int(self.sender))
        object.__setattr__(self, "t_send_s", t)
        object.__setattr__(self, "position_ned_m", _vec3("position_ned_m", self.position_ned_m))
        object.__setattr__(
            self, "velocity_ned_mps", _vec3("velocity_ned_mps", self.velocity_ned_mps)
        )
        object.__setattr__(self, "euler_rad", _vec3("euler_rad", self.euler_rad))


@dataclass
class DecodeCounters:
    """What :meth:`StateCodec.decode` skipped, cumulative over calls.

    bad: chunks pymavlink rejected (bad CRC, bad prefix/garbage run, bad length, truncated tail).
    ignored: well-formed frames of other message ids, or with source system 0.
    unpaired: a GLOBAL_POSITION_INT or ATTITUDE whose partner (same sender and time_boot_ms) was
        not in the same buffer.
    decoded: samples returned.
    """

    bad: int = 0
    ignored: int = 0
    unpaired: int = 0
    decoded: int = 0


PREPARED_LIMIT = 4096
"""The most samples :meth:`StateCodec.encode_fields_prepared` keeps for payloads not yet
decoded (lost packets' samples are never taken: the oldest go first)."""
_FLOAT32X3 = struct.Struct("<3f")


def _wrap_pi(angle: float) -> float:
    """Angle (rad) wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _new_parser() -> mavlink2.MAVLink:
    from pymavlink.dialects.v20 import common as mavlink2  # see _MSG_BAD_DATA

    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True  # bad data comes back as MAVLink_bad_data, not an exception
    return parser


def _split_frames(data: bytes) -> list[bytes] | None:
    """``data`` cut into MAVLink 2 frames (magic 0xFD, 10-byte header, payload, 2-byte CRC, a
    13-byte signature when the incompat flag's bit 0 is set), or None if it is not exactly that."""
    frames, i, size = [], 0, len(data)
    while i < size:
        if size - i < 12 or data[i] != 0xFD:
            return None
        end = i + data[i + 1] + 12 + (13 if data[i + 2] & 1 else 0)
        if end > size:
            return None
        frames.append(data[i:end])
        i = end
    return frames


class StateCodec:
    """Encodes and decodes state broadcasts about one geodetic origin.

    One instance can serve the whole fleet: it keeps one MAVLink object (and so one sequence
    counter) per sender for encoding and one parser for decoding. ``decode`` treats each call's
    bytes as one datagram: a frame cut off at the end is dropped, never joined with the next call.

    Attributes:
        origin: the geodetic origin of E (an :class:`Origin`).
        counters: what decode skipped (:class:`DecodeCounters`), cumulative.
        saturated: velocity components encode clipped to the int16 cm/s range, cumulative.
    """

    def __init__(self, origin: Origin) -> None:
        self.origin = origin
        self.counters = DecodeCounters()
        self.saturated = 0
        self._seq: dict[int, int] = {}  # per sender: the sequence number of its next frame
        self._parser = _new_parser()
        # the two layouts (pymavlink's dialect loads here, at a run's assembly, not at import)
        self._gpi, self._att = mavlink_frames.GLOBAL_POSITION_INT, mavlink_frames.ATTITUDE
        self._geo = GeodeticE7(origin)
        # payload -> the sample decode returns for it (encode_fields_prepared), oldest first
        self._prepared: dict[bytes, StateSample] = {}

    def sequence(self, sender: int) -> int:
        """The sequence number the next frame from ``sender`` will carry (0..255)."""
        return self._seq.get(sender, 0)

    def _velocity_cm(self, v_mps: float) -> int:
        cm = round(v_mps * 100.0)
        if abs(cm) > INT16_MAX:
            self.saturated += 1
            return INT16_MAX if cm > 0 else -INT16_MAX
        return cm

    def encode(self, sample: StateSample) -> bytes:
        """The two frames (GLOBAL_POSITION_INT then ATTITUDE) of ``sample``: 68 bytes (MAVLink 2
        trims the trailing zero bytes of the payloads, here the zero body rates).

        Raises ValueError if the send time does not fit time_boot_ms (t >= 49.7 days) or the
        position maps beyond +-90 deg latitude, +-180 deg longitude or the int32 mm altitude.
        """
        return _encode_sample(self, sample)

    def encode_fields(
        self,
        sender: int,
        t_send_s: float,
        position_ned_m: list[float],
        velocity_ned_mps: list[float],
        euler_rad: list[float],
    ) -> bytes:
        """:meth:`encode` from plain values (the simulator's hot path; the caller guarantees
        what :class:`StateSample` would check: a valid sender, finite values, t >= 0)."""
        return self._pack_fields(sender, t_send_s, position_ned_m, velocity_ned_mps, euler_rad)[0]

    def encode_fields_prepared(
        self,
        sender: int,
        t_send_s: float,
        position_ned_m: list[float],
        velocity_ned_mps: list[float],
        euler_rad: list[float],
    ) -> bytes:
        """:meth:`encode_fields`, and the sample that :meth:`decode` of these very bytes returns
        is made now from the wire fields (the same ints and float32 values the frames carry) and
        kept until the first ``decode`` of the bytes takes it (counted as decoded then), which
        so skips parsing and checking the frames. Bytes changed on the way are other bytes:
        they are parsed as usual. At most :data:`PREPARED_LIMIT` are kept (the oldest go
        first; a payload whose sample went is simply parsed)."""
        payload, t_ms, lat, lon, rel_mm, v_cm, euler = self._pack_fields(
            sender, t_send_s, position_ned_m, velocity_ned_mps, euler_rad
        )
        if math.isfinite(euler[0]) and math.isfinite(euler[1]) and math.isfinite(euler[2]):
            # (else decode counts the pair as bad: left to it)
            prepared = self._prepared
            prepared[payload] = self._sample_fields(sender, t_ms, lat, lon, rel_mm, v_cm, euler)
            if len(prepared) > PREPARED_LIMIT:
                del prepared[next(iter(prepared))]
        return payload

    def _pack_fields(
        self,
        sender: int,
        t_send_s: float,
        position_ned_m: list[float],
        velocity_ned_mps: list[float],
        euler_rad: list[float],
    ) -> tuple[bytes, int, int, int, int, tuple[int, int, int], list[float]]:
        """(bytes, time_boot_ms, lat, lon, relative_alt, (vx, vy, vz), [roll, pitch, yaw]) of
        one broadcast: the two frames and the wire values they carry (the angles as float32,
        yaw wrapped, as :meth:`decode` reads them back)."""
        if t_send_s > MAX_TIME_S:
            raise ValueError(f"t_send_s {t_send_s} s does not fit uint32 time_boot_ms")
        seq = self._seq.get(sender, 0)
        north, east, down = position_ned_m
        vn, ve, vd = velocity_ned_mps
        roll, pitch, yaw = euler_rad
        t_ms = round(t_send_s * 1000.0)
        hdg = round(math.degrees(yaw) * 100.0) % 36000
        lat_e7, lon_e7, alt_mm, rel_mm = self._geo.encode(north, east, down)
        v_cm = (round(vn * 100.0), round(ve * 100.0), round(vd * 100.0))
        if not (-INT16_MAX <= v_cm[0] <= INT16_MAX and -INT16_MAX <= v_cm[1] <= INT16_MAX
                and -INT16_MAX <= v_cm[2] <= INT16_MAX):  # fmt: skip
            v_cm = (self._velocity_cm(vn), self._velocity_cm(ve), self._velocity_cm(vd))
        yaw_wrapped = _wrap_pi(yaw)
        first = self._gpi.pack(seq, sender, COMPONENT_ID, (
            t_ms, lat_e7, lon_e7, alt_mm, rel_mm, *v_cm, hdg))  # fmt: skip
        second = self._att.pack((seq + 1) % 256, sender, COMPONENT_ID,
                               (t_ms, roll, pitch, yaw_wrapped, 0.0, 0.0, 0.0))  # fmt: skip
        self._seq[sender] = (seq + 2) % 256
        # the angles as the frame carries them: float32, rounded as struct packs them
        euler = list(_FLOAT32X3.unpack(_FLOAT32X3.pack(roll, pitch, yaw_wrapped)))
        return first + second, t_ms, lat_e7, lon_e7, rel_mm, v_cm, euler

    def _parse(self, data: bytes) -> list[mavlink2.MAVLink_message]:
        """pymavlink's messages in ``data`` (bad chunks as MAVLink_bad_data); never raises.

        Fast path: a datagram that is a clean run of MAVLink 2 frames (what our links deliver)
        is cut at the frame lengths and each frame goes to pymavlink's ``decode``, which checks
        the CRC; anything else (or a failed check) takes pymavlink's byte-wise robust parser.
        """
        frames = _split_frames(data)
        if frames is not None:
            try:
                return [self._parser.decode(bytearray(f)) for f in frames]
            except Exception:  # a bad CRC or length: let the robust parser count and skip it
                pass
        try:
            msgs = self._parser.parse_buffer(data) or []
            leftover = self._parser.buf_len() > 0
        except Exception:  # robust parsing should not raise; never let a packet crash a run
            msgs, leftover = [], True
        if leftover:  # a truncated frame (or garbage that looked like a header) at the end
            self.counters.bad += 1
            self._parser = _new_parser()
        return msgs

    def decode(self, data: bytes) -> list[StateSample]:
        """The samples in one received datagram, in the order their first frame appeared."""
        if self._prepared and type(data) is bytes:  # made by encode_fields_prepared
            sample = self._prepared.pop(data, None)
            if sample is not None:
                self.counters.decoded += 1
                return [sample]
        fast = self._decode_pair(data)
        if fast is not None:
            return fast
        pending: dict[tuple[int, int], list] = {}  # (sender, t_ms) -> [gpi, att]
        order: list[tuple[int, int]] = []
        for msg in self._parse(data):
            msg_id = msg.get_msgId()
            if msg_id == _MSG_BAD_DATA:
                self.counters.bad += 1
                continue
            if msg_id not in (self._gpi.msg_id, self._att.msg_id) or msg.get_srcSystem() == 0:
                self.counters.ignored += 1
                continue
            key = (msg.get_srcSystem(), msg.time_boot_ms)
            slot = pending.get(key)
            if slot is None:
                slot = pending[key] = [None, None]
                order.append(key)
            index = 0 if msg_id == self._gpi.msg_id else 1
            if slot[index] is not None:  # a second copy of the same half: keep the first
                self.counters.ignored += 1
                continue
            slot[index] = msg
        samples: list[StateSample] = []
        for key in order:
            gpi, att = pending[key]
            if gpi is None or att is None:
                self.counters.unpaired += 1
                continue
            sample = self._sample(key[0], gpi, att)
            if sample is not None:
                samples.append(sample)
        self.counters.decoded += len(samples)
        return samples

    def _decode_pair(self, data: bytes) -> list[StateSample] | None:
        """What our links deliver: one GLOBAL_POSITION_INT then one ATTITUDE of the same sender
        and time, both valid (:func:`testbed.mavlink_frames.parse_pair`, the checks of ``parse``
        of each frame, about 1 us a frame); None
        for anything else, which takes pymavlink's path (with its counting)."""
        parsed = parse_pair(data, self._gpi, self._att)
        if parsed is None:
            return None
        sender, gpi, att_sender, att = parsed
        if sender != att_sender or sender == 0 or gpi[0] != att[0]:
            return None
        t_ms, lat, lon, _alt, rel, vx, vy, vz, _hdg = gpi
        sample = self._sample_fields(sender, t_ms, lat, lon, rel, (vx, vy, vz), list(att[1:4]))
        if sample is None:
            return []
        self.counters.decoded += 1
        return [sample]

    def _sample(self, sender: int, gpi, att) -> StateSample | None:
        v_cm = (gpi.vx, gpi.vy, gpi.vz)
        euler = [att.roll, att.pitch, att.yaw]
        return self._sample_fields(
            sender, gpi.time_boot_ms, gpi.lat, gpi.lon, gpi.relative_alt, v_cm, euler
        )

    def _sample_fields(
        self, sender: int, t_ms: int, lat: int, lon: int, rel_mm: int, v_cm: tuple, euler: list
    ) -> StateSample | None:
        """A sample from the wire fields (None, counted as bad, if an angle is not finite)."""
        north, east = self._geo.north_east(lat, lon)
        if not all(map(math.isfinite, euler)):  # only a forged frame with a valid CRC gets here
            self.counters.bad += 1
            return None
        # The wire fields are range-checked ints and finite floats: skip StateSample's checks.
        # One read-only array holds the nine values; the sample's arrays are views of it.
        values = np.array((north, east, -rel_mm / 1000.0, v_cm[0] / 100.0, v_cm[1] / 100.0,
                           v_cm[2] / 100.0, *euler))  # fmt: skip
        values.setflags(write=False)
        return frozen_from(StateSample, sender=sender, t_send_s=t_ms / 1000.0,
                           position_ned_m=values[0:3], velocity_ned_mps=values[3:6],
                           euler_rad=values[6:9])  # fmt: skip


def _encode_sample(codec: StateCodec | ExactCodec, sample: StateSample) -> bytes:
    """``codec.encode_fields`` of a validated sample's fields."""
    return codec.encode_fields(
        sample.sender,
        sample.t_send_s,
        sample.position_ned_m.tolist(),
        sample.velocity_ned_mps.tolist(),
        sample.euler_rad.tolist(),
    )


class ExactCodec:
    """The ``message: exact`` alternative to :class:`StateCodec`: the sample's sender and eleven
    doubles packed little-endian (``struct`` format ``<B10d``, 81 bytes): no quantisation, so a
    run over ideal links with exact messages equals the ideal-sensing run bit for bit. Not
    MAVLink; it exists to isolate what the message format costs."""

    _FORMAT = struct.Struct("<B10d")

    def __init__(self) -> None:
        self.counters = DecodeCounters()

    def encode(self, sample: StateSample) -> bytes:
        """81 bytes: sender, t_send_s, position (3), velocity (3), euler (3)."""
        return _encode_sample(self, sample)

    def encode_fields(
        self,
        sender: int,
        t_send_s: float,
        position_ned_m: list[float],
        velocity_ned_mps: list[float],
        euler_rad: list[float],
    ) -> bytes:
        """:meth:`encode` from plain values."""
        return self._FORMAT.pack(sender, t_send_s, *position_ned_m, *velocity_ned_mps, *euler_rad)

    def decode(self, data: bytes) -> list[StateSample]:
        """The one sample in ``data`` (none if the length is wrong: counted as bad)."""
        if len(data) != self._FORMAT.size:
            self.counters.bad += 1
            return []
        sender, t, *rest = self._FORMAT.unpack(data)
        self.counters.decoded += 1
        return [StateSample(sender, t, rest[0:3], rest[3:6], rest[6:9])]
