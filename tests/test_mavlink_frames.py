"""testbed.mavlink_frames against pymavlink: the same bytes for the same message, each side
decoding the other's frames, and damaged frames rejected."""

from __future__ import annotations

import os

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink2

from testbed.autopilot.rc_override import RcOverrideDecoder, RcOverrideEncoder
from testbed.mavlink_frames import (
    ATTITUDE,
    GLOBAL_POSITION_INT,
    RC_CHANNELS_OVERRIDE,
    FrameError,
    parse,
)

LAYOUTS = {m.msg_id: m for m in (ATTITUDE, GLOBAL_POSITION_INT, RC_CHANNELS_OVERRIDE)}
u8, u16, u32 = (st.integers(0, 2**b - 1) for b in (8, 16, 32))
i16, i32 = st.integers(-(2**15), 2**15 - 1), st.integers(-(2**31), 2**31 - 1)
f32 = st.floats(-1e6, 1e6, width=32) | st.just(0.0)


def _pymavlink(seq: int, system: int, component: int):
    mav = mavlink2.MAVLink(None, srcSystem=system, srcComponent=component)
    mav.seq = seq
    return mav


@settings(max_examples=200, deadline=None)
@given(seq=u8, system=u8, target=u8, chans=st.lists(u16 | st.just(0), min_size=8, max_size=8))
def test_rc_override_frames_equal_pymavlink(seq, system, target, chans):
    mav = _pymavlink(seq, system, 190)
    want = bytes(mav.rc_channels_override_encode(target, 1, *chans).pack(mav))
    got = RC_CHANNELS_OVERRIDE.pack(seq, system, 190, (*chans, target, 1))
    assert got == want
    msg = mavlink2.MAVLink(None).decode(bytearray(got))
    assert [msg.chan1_raw, msg.chan8_raw, msg.target_system] == [chans[0], chans[7], target]


@settings(max_examples=200, deadline=None)
@given(seq=u8, system=u8, t=u32, ints=st.tuples(i32, i32, i32, i32, i16, i16, i16, u16),
       floats=st.lists(f32, min_size=6, max_size=6))  # fmt: skip
def test_state_frames_equal_pymavlink_both_ways(seq, system, t, ints, floats):
    mav = _pymavlink(seq, system, 1)
    gpi = bytes(mav.global_position_int_encode(t, *ints).pack(mav))
    att = bytes(mav.attitude_encode(t, *floats).pack(mav))
    assert GLOBAL_POSITION_INT.pack(seq, system, 1, (t, *ints)) == gpi
    assert ATTITUDE.pack(seq, system, 1, (t, *floats)) == att
    layout, s, sysid, comp, values = parse(att, LAYOUTS)
    ref = mavlink2.MAVLink(None).decode(bytearray(att))
    assert layout is ATTITUDE and (s, sysid, comp) == (seq, system, 1)
    assert list(values) == [ref.time_boot_ms, ref.roll, ref.pitch, ref.yaw, ref.rollspeed,
                            ref.pitchspeed, ref.yawspeed]  # fmt: skip
    assert parse(gpi, LAYOUTS)[4] == (t, *ints)


def test_all_zero_payload_keeps_one_byte():
    frame = ATTITUDE.pack(0, 1, 1, (0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert frame[1] == 1 and len(frame) == 13
    assert parse(frame, LAYOUTS)[4] == (0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("damage", ["flip", "truncate", "magic", "signed", "other", "empty"])
def test_damaged_frames_are_rejected(damage):
    frame = bytearray(RcOverrideEncoder(target_system=1).encode(1500, 1600, 1700))
    layouts = {RC_CHANNELS_OVERRIDE.msg_id: RC_CHANNELS_OVERRIDE}
    if damage == "flip":
        frame[12] ^= 0x01
    elif damage == "truncate":
        frame = frame[:-1]
    elif damage == "magic":
        frame[0] = 0xFE  # MAVLink 1
    elif damage == "signed":
        frame[2] |= 0x01
    elif damage == "other":
        frame = bytearray(ATTITUDE.pack(0, 255, 190, (1, 0.1, 0.2, 0.3)))
    else:
        frame = bytearray()
    with pytest.raises(FrameError):
        parse(bytes(frame), layouts)


def test_rc_encoder_counts_its_sequence_like_a_mavlink_sender():
    enc = RcOverrideEncoder(target_system=4)
    dec = RcOverrideDecoder(system_id=4)
    frames = [enc.encode(1500 + k, 1500, 1000) for k in range(300)]
    assert [f[4] for f in frames[:3]] == [0, 1, 2] and frames[256][4] == 0
    assert [dec.decode(f).roll_pwm for f in frames[:3]] == [1500, 1501, 1502]
