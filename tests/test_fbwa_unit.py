"""FBWA stub and its RC override link, without an aircraft: mapping, clamping, frames."""

from __future__ import annotations

import numpy as np
import pytest

from testbed.autopilot.fbwa import FBWA, FBWAParams, norm_input, throttle_fraction
from testbed.autopilot.rc_override import (
    MalformedFrameError,
    RcOverrideDecoder,
    RcOverrideEncoder,
)


def test_full_stick_gives_exactly_the_configured_limits():
    ap = FBWA(3, params=FBWAParams(ROLL_LIMIT_DEG=50, PTCH_LIM_MAX_DEG=20, PTCH_LIM_MIN_DEG=-20))
    roll, pitch = ap.targets(np.array([1000.0, 1500.0, 2000.0]), np.array([2000.0, 1500, 1000]))
    assert np.allclose(np.degrees(roll), [-50, 0, 50], atol=1e-12)
    assert np.allclose(np.degrees(pitch), [20, 0, -20], atol=1e-12)
    # linear in between
    roll, pitch = ap.targets(np.array([1750.0]), np.array([1250.0]))
    assert np.allclose(np.degrees(roll), 25) and np.allclose(np.degrees(pitch), -10)


def test_pwm_outside_range_is_clamped():
    assert np.array_equal(norm_input(np.array([500.0, 2600.0]), 1000, 1500, 2000), [-1, 1])
    assert np.array_equal(throttle_fraction(np.array([0.0, 900, 1500, 2500]), 1000, 2000),
                          [0, 0, 0.5, 1])  # fmt: skip
    ap = FBWA(1)
    roll, pitch = ap.targets(np.array([3000.0]), np.array([-5.0]))
    assert np.isclose(np.degrees(roll[0]), 50) and np.isclose(np.degrees(pitch[0]), -20)


def test_asymmetric_trim_scales_each_half():
    p = FBWAParams(RC_MIN_US=1100, RC_TRIM_US=1400, RC_MAX_US=1900)
    assert np.allclose(norm_input(np.array([1100.0, 1250, 1400, 1650, 1900]), 1100, 1400, 1900),
                       [-1, -0.5, 0, 0.5, 1])  # fmt: skip
    assert FBWA(1, params=p).targets(np.array([1650.0]), np.array([1400.0]))[0] > 0


def test_rate_loop_signs_and_output_range():
    ap = FBWA(2, rate_hz=60)
    zeros = np.zeros(2)
    for _ in range(30):
        out = ap.step(np.array([2000.0, 1000]), np.array([2000.0, 1000]), np.array([1500.0] * 2),
                      zeros, zeros, zeros, zeros, np.full(2, 18.0))  # fmt: skip
    # right-roll demand -> positive aileron; nose-up demand -> negative (trailing edge up) elevator
    assert out.aileron[0] > 0 > out.aileron[1]
    assert out.elevator[0] < 0 < out.elevator[1]
    assert np.all(np.abs(out.aileron) <= 1) and np.all(np.abs(out.elevator) <= 1)
    assert np.allclose(out.throttle, 0.5)


def test_rc_override_round_trip_and_ignored_channels():
    enc = RcOverrideEncoder(target_system=3)
    dec = RcOverrideDecoder(system_id=3)
    msg = dec.decode(enc.encode(1600, 1400, 1250))
    assert (msg.roll_pwm, msg.pitch_pwm, msg.throttle_pwm) == (1600, 1400, 1250)
    assert msg.source_system == 255


@pytest.mark.parametrize("damage", ["flip", "truncate", "empty", "garbage"])
def test_malformed_frames_are_rejected_without_crashing(damage):
    frame = bytearray(RcOverrideEncoder(target_system=1).encode(1500, 1500, 1500))
    if damage == "flip":
        frame[14] ^= 0x5A  # payload byte: checksum fails
    elif damage == "truncate":
        frame = frame[:11]
    elif damage == "empty":
        frame = bytearray()
    else:
        frame = bytearray(b"\x00\x01\x02not mavlink at all")
    dec = RcOverrideDecoder(system_id=1)
    with pytest.raises(MalformedFrameError):
        dec.decode(bytes(frame))
    assert dec.rejected == 1
    # the decoder still works afterwards
    ok = dec.decode(RcOverrideEncoder(target_system=1).encode(1500, 1700, 1500))
    assert ok.pitch_pwm == 1700


def test_override_for_another_vehicle_or_from_a_non_gcs_is_rejected():
    dec = RcOverrideDecoder(system_id=1)
    with pytest.raises(MalformedFrameError):
        dec.decode(RcOverrideEncoder(target_system=2).encode(1500, 1500, 1500))
    with pytest.raises(MalformedFrameError):
        dec.decode(RcOverrideEncoder(target_system=1, source_system=7).encode(1500, 1500, 1500))
