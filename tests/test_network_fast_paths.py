"""The per-period fast paths of the network/sensing chain against their reference paths.

- :meth:`StateCodec.encode_fields_prepared` makes, at send time, the sample that decoding the
  bytes would give: checked bit for bit against a second codec that parses the same bytes, over
  random states (wide positions, saturating velocities, angles beyond +-pi, exact zeros and
  negative zeros), with the decode counters equal, and a tampered payload still parsed.
- The leader guidance block's scalar PWM mapping against :mod:`testbed.autopilot.fbwa`'s array
  functions, bit for bit over random targets.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from testbed.environment.network import StateCodec
from testbed.environment.network.codec import PREPARED_LIMIT
from testbed.geodesy import Origin


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


def _random_fields(rng: np.random.Generator) -> tuple[list[float], list[float], list[float]]:
    scale = rng.choice([1.0, 1e3, 1e5])
    pos = (rng.standard_normal(3) * scale).tolist()
    vel = (rng.standard_normal(3) * rng.choice([1.0, 30.0, 400.0])).tolist()  # some saturate
    euler = (rng.uniform(-7.0, 7.0, 3)).tolist()  # yaw beyond +-pi: wrapped on the wire
    if rng.random() < 0.1:
        euler[rng.integers(3)] = rng.choice([0.0, -0.0, math.pi, -math.pi])
    if rng.random() < 0.1:
        vel[rng.integers(3)] = -0.0
    return pos, vel, euler


def test_prepared_sample_is_the_decoded_sample_bit_for_bit() -> None:
    """Catches: a prepared sample built from the unquantised values (float64 angles, unwrapped
    yaw, unrounded velocity), a wrong field order, or a missed decode count."""
    origin = Origin(38.05, -84.6, 300.0)
    fast, slow = StateCodec(origin), StateCodec(origin)
    rng = np.random.default_rng(7)
    for k in range(2000):
        sender = int(rng.integers(1, 6))
        t = float(rng.uniform(0.0, 5000.0))
        pos, vel, euler = _random_fields(rng)
        payload = fast.encode_fields_prepared(sender, t, pos, vel, euler)
        assert payload == slow.encode_fields(sender, t, pos, vel, euler), k
        got = fast.decode(payload)
        want = slow.decode(payload)
        assert len(got) == len(want) == 1
        g, w = got[0], want[0]
        assert (g.sender, g.t_send_s) == (w.sender, w.t_send_s)
        for name in ("position_ned_m", "velocity_ned_mps", "euler_rad"):
            assert _bits(getattr(g, name)) == _bits(getattr(w, name)), (k, name)
            assert not getattr(g, name).flags.writeable
    assert fast.counters == slow.counters
    assert fast.saturated == slow.saturated > 0


def test_prepared_sample_is_taken_once_and_tampered_bytes_are_parsed() -> None:
    """Catches: a prepared entry served for bytes that changed on the way (a corrupted frame
    must count as bad), or served twice without counting the second decode."""
    origin = Origin(38.05, -84.6, 300.0)
    codec = StateCodec(origin)
    payload = codec.encode_fields_prepared(2, 1.5, [10.0, -20.0, -100.0], [18.0, 1.0, 0.5],
                                           [0.1, -0.05, 2.0])  # fmt: skip
    bad = bytearray(payload)
    bad[20] ^= 0xFF  # inside the first frame's payload: the CRC no longer matches
    assert codec.decode(bytes(bad)) == []
    assert codec.counters.bad >= 1
    first = codec.decode(payload)
    second = codec.decode(payload)  # the prepared sample was taken: parsed this time
    assert len(first) == len(second) == 1
    assert _bits(first[0].position_ned_m) == _bits(second[0].position_ned_m)
    assert codec.counters.decoded == 2


def test_prepared_samples_are_bounded_and_nonfinite_angles_left_to_decode() -> None:
    """Catches: an unbounded store (lost packets are never decoded) and a prepared sample for
    a non-finite angle (decode counts that pair as bad and returns nothing)."""
    codec = StateCodec(Origin(0.0, 0.0, 0.0))
    for k in range(PREPARED_LIMIT + 50):
        codec.encode_fields_prepared(1, k * 0.1, [1.0, 2.0, -3.0], [1.0, 0.0, 0.0],
                                     [0.0, 0.0, 0.0])  # fmt: skip
    assert len(codec._prepared) == PREPARED_LIMIT
    payload = codec.encode_fields_prepared(1, 0.5, [1.0, 2.0, -3.0], [1.0, 0.0, 0.0],
                                           [math.nan, 0.0, 0.0])  # fmt: skip
    assert payload not in codec._prepared
    assert codec.decode(payload) == []
    assert codec.counters.bad == 1


@pytest.mark.parametrize("which", ["roll", "pitch", "throttle"])
def test_scalar_pwm_matches_fbwa_bit_for_bit(which: str) -> None:
    """Catches: a scalar twin whose arithmetic order or branch differs from fbwa's pwm_for
    (e.g. dividing before multiplying, or v > 0 instead of v >= 0 at zero)."""
    from testbed.autopilot import fbwa, leader_guidance_block
    from testbed.autopilot.fbwa import FBWAParams

    params = FBWAParams()
    rng = np.random.default_rng(3)
    values = [*rng.uniform(-1.5, 1.5, 5000).tolist(), 0.0, -0.0, 1e-300, -1e-300]
    reference = getattr(fbwa, f"{which}_pwm")
    scalar = getattr(leader_guidance_block, f"scalar_{which}_pwm")
    for x in values:
        want = float(reference(x, params))
        got = scalar(x, params)
        assert type(got) is float
        assert got == want, (which, x)
        assert math.copysign(1.0, got) == math.copysign(1.0, want)


def _accel_recomputed(wp: np.ndarray, segment: int, pos: np.ndarray, vel: np.ndarray, p):
    """WaypointL1.accel as it computed every leg afresh on each call (the reference)."""
    from testbed.autopilot.leader_guidance import _l1_accel

    vg = max(float(np.hypot(*vel)), 0.1)
    l1 = p.NAVL1_DAMPING * p.NAVL1_PERIOD * vg / math.pi
    for _ in range(len(wp)):
        a = wp[segment % len(wp)]
        b = wp[(segment + 1) % len(wp)]
        length = float(np.linalg.norm(b - a))
        track = (b - a) / length
        if length - float(np.dot(pos - a, track)) >= l1:
            break
        segment += 1
    return _l1_accel(p, pos, vel, a, track), segment


def test_waypoint_legs_cached_give_the_same_bits() -> None:
    """Catches: a cached leg with the wrong end point, index or direction (e.g. the track of
    the next leg, or from b to a), or a leg cached before the segment moves on."""
    from testbed.autopilot.leader_guidance import LeaderGuidanceParams, WaypointL1

    p = LeaderGuidanceParams()
    rng = np.random.default_rng(11)
    wp = rng.uniform(-500.0, 500.0, (5, 2))
    nav = WaypointL1(wp, p)
    segment = 0
    pos = np.array(wp[0], dtype=float)
    for k in range(3000):  # a noisy flight towards the next corner: it keeps passing legs
        to_next = wp[(segment + 1) % len(wp)] - pos
        step = 30.0 * to_next / max(float(np.linalg.norm(to_next)), 1.0)
        pos = pos + step + rng.uniform(-10.0, 10.0, 2)
        vel = step * 0.6 + rng.uniform(-3.0, 3.0, 2)
        want, segment = _accel_recomputed(wp, segment, pos, vel, p)
        got = nav.accel(pos, vel)
        assert got == want and nav.segment == segment, k
    assert nav.segment > 20  # legs were passed, each several times


def test_prepared_samples_change_no_bit_of_a_lossy_run(tmp_path, monkeypatch) -> None:
    """A short paper run over a lossy, jittery, duplicating link with and without the
    prepared samples: time series, summary and tlogs identical. Catches a prepared sample that
    differs from the decoded one in any field the law, the estimator or the counts use."""
    import json

    from testbed.cli import main
    from testbed.runner import WALL_CLOCK_FIELDS

    args = ["--duration", "8", "--quiet", "--no-rrd",
            "--set", "environment.network.loss=0.2", "--set", "environment.network.burst=null",
            "--set", "environment.network.jitter_ms=40",
            "--set", "environment.network.duplicate=0.3"]  # fmt: skip
    assert main(["run", "paper_2019_rectangle", "--out", str(tmp_path / "fast"), *args]) == 0
    monkeypatch.setattr(StateCodec, "encode_fields_prepared", None)
    assert main(["run", "paper_2019_rectangle", "--out", str(tmp_path / "slow"), *args]) == 0
    fast, slow = tmp_path / "fast", tmp_path / "slow"
    assert (fast / "timeseries.parquet").read_bytes() == (slow / "timeseries.parquet").read_bytes()
    summaries = []
    for d in (fast, slow):
        s = json.loads((d / "summary.json").read_text())
        for key in WALL_CLOCK_FIELDS:
            s.pop(key)
        summaries.append(s)
    assert summaries[0] == summaries[1]
    assert summaries[0]["network"]["link_packets_lost"] > 0
    for tlog in sorted((fast / "tlog").iterdir()):
        assert tlog.read_bytes() == (slow / "tlog" / tlog.name).read_bytes()
