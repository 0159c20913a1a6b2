"""The packet network: MAVLink 2 state codec, lossy delayed links, and the receiver table.

Statistical checks use fixed seeds and tolerances of 4 standard errors of the estimate (binomial
SE for fractions, sd / sqrt(M) for means, the Markov-chain-inflated SE for Gilbert-Elliott loss)
or the Dvoretzky-Kiefer-Wolfowitz bound at alpha = 1e-4 for whole CDFs, so a correct model fails
a given check with probability of order 1e-4, and a wrong one by more than that margin is caught.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from testbed.environment.network import (
    LinkParams,
    NeighbourTable,
    Network,
    StateCodec,
    StateSample,
    ned_from_geodetic,
)
from testbed.environment.network.channel import DRAWS_PER_PACKET
from testbed.geodesy import Origin
from testbed.seeds import generators

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink2

DKW_ALPHA = 1e-4
ORIGINS = [Origin(47.397742, 8.545594, 488.0), Origin(-33.9, 151.2, 10.0), Origin(0.0, 0.0, 0.0)]


def dkw_eps(n: int, alpha: float = DKW_ALPHA) -> float:
    """sup |F_n - F| exceeds this with probability <= alpha (Dvoretzky-Kiefer-Wolfowitz)."""
    return math.sqrt(math.log(2.0 / alpha) / (2.0 * n))


def random_sample(rng: np.random.Generator, sender: int) -> StateSample:
    return StateSample(
        sender=sender,
        t_send_s=float(rng.uniform(0.0, 1e4)),
        position_ned_m=rng.uniform(-5000.0, 5000.0, 3) * [1.0, 1.0, 0.05],
        velocity_ned_mps=rng.uniform(-50.0, 50.0, 3),
        euler_rad=rng.uniform(
            [-math.pi / 2, -math.pi / 2, -math.pi], [math.pi / 2, math.pi / 2, math.pi]
        ),
    )


def payload_index(payload: bytes) -> int:
    return int.from_bytes(payload, "little")


def run_link(
    params: LinkParams,
    n_packets: int,
    *,
    physics_hz: float = 120.0,
    every: int = 1,
    seed: int = 1,
    positions: np.ndarray | None = None,
) -> tuple[Network, list[tuple[int, int]]]:
    """Send packets 0..n-1 on the single link 0 -> 1 every ``every`` ticks; deliver each tick.

    Returns the network and the arrival log [(tick, packet index)], in arrival order.
    """
    net = Network(2, [(0, 1)], params, physics_hz, generators(seed, "network", 1))
    log: list[tuple[int, int]] = []
    tick = 0
    while tick < n_packets * every or net.pending:
        if tick % every == 0 and tick // every < n_packets:
            net.send(tick, 0, (tick // every).to_bytes(4, "little"), positions)
        for receiver, sender, payload in net.deliver(tick):
            assert (receiver, sender) == (1, 0)
            log.append((tick, payload_index(payload)))
        tick += 1
    return net, log


def exp_tick_cdf(k: np.ndarray, latency_ms: float, jitter_ms: float, hz: float) -> np.ndarray:
    """P(round(hz (L + Exp(J))) <= k): the delay is below (k + 1/2) ticks."""
    x = (np.asarray(k, dtype=float) + 0.5) * 1000.0 / hz - latency_ms
    return np.where(x > 0, 1.0 - np.exp(-np.maximum(x, 0.0) / jitter_ms), 0.0)


# ------------------------------------------------------------------------------------------ codec


@pytest.mark.parametrize("origin", ORIGINS)
def test_codec_round_trip_within_quantisation(origin: Origin) -> None:
    codec = StateCodec(origin)
    rng = np.random.default_rng(11)
    m, n = origin.radii()
    half_lsb_north = 0.5e-7 * math.radians(1.0) * m  # 1e-7 deg latitude, half of it (m)
    half_lsb_east = 0.5e-7 * math.radians(1.0) * n * math.cos(math.radians(origin.lat_deg))
    assert 0.0055 < half_lsb_north < 0.0057  # the documented ~1.1 cm LSB
    eps = 1e-6  # float64 arithmetic on ~1e9 degE7 values (m)
    worst = np.zeros(3)
    for k in range(300):
        sample = random_sample(rng, sender=1 + k % 5)
        (back,) = codec.decode(codec.encode(sample))
        assert back.sender == sample.sender
        assert abs(back.t_send_s - sample.t_send_s) <= 0.0005 + 1e-9
        err = np.abs(back.position_ned_m - sample.position_ned_m)
        assert err[0] <= half_lsb_north + eps
        assert err[1] <= half_lsb_east + eps
        assert err[2] <= 0.0005 + 1e-9
        worst = np.maximum(worst, err)
        assert np.all(np.abs(back.velocity_ned_mps - sample.velocity_ned_mps) <= 0.005 + 1e-9)
        # float32 angles: relative error <= 2**-24, absolute for yaw after wrapping to [-pi, pi)
        d = back.euler_rad - sample.euler_rad
        d[2] = (d[2] + math.pi) % (2 * math.pi) - math.pi
        assert np.all(np.abs(d) <= np.abs(sample.euler_rad) * 2.0**-24 + 1e-12)
    # the bounds are tight: some error comes close to the half LSB (uniform rounding errors)
    assert worst[0] > 0.9 * half_lsb_north and worst[2] > 0.9 * 0.0005
    assert codec.counters.decoded == 300 and codec.counters.bad == 0


@pytest.mark.parametrize("origin", ORIGINS)
def test_ned_from_geodetic_inverts_origin(origin: Origin) -> None:
    for ned in ([0.0, 0.0, 0.0], [1234.5, -678.9, -150.0], [-3000.0, 4000.0, 20.0]):
        back = ned_from_geodetic(origin, *origin.to_geodetic(np.array(ned)))
        np.testing.assert_allclose(back, ned, atol=1e-6)


def test_codec_frames_sender_sequence_and_fields() -> None:
    origin = ORIGINS[0]
    codec = StateCodec(origin)
    parser = mavlink2.MAVLink(None)
    sample = StateSample(7, 3.25, [10.0, -20.0, -100.0], [20.0, -1.0, 0.5], [0.1, 0.05, 4.0])
    seqs = []
    for _ in range(130):  # 260 frames: the uint8 sequence wraps
        msgs = parser.parse_buffer(codec.encode(sample))
        assert [msg.get_type() for msg in msgs] == ["GLOBAL_POSITION_INT", "ATTITUDE"]
        for msg in msgs:
            assert msg.get_srcSystem() == 7 and msg.time_boot_ms == 3250
            seqs.append(msg.get_seq())
    assert seqs == [k % 256 for k in range(260)]
    gpi, att = msgs
    lat, lon, alt = origin.to_geodetic(np.array([10.0, -20.0, -100.0]))
    assert (gpi.lat, gpi.lon) == (round(lat * 1e7), round(lon * 1e7))
    assert (gpi.alt, gpi.relative_alt) == (round(alt * 1000), 100000)
    assert (gpi.vx, gpi.vy, gpi.vz, gpi.hdg) == (2000, -100, 50, round(math.degrees(4.0) * 100))
    assert att.yaw == pytest.approx(4.0 - 2 * math.pi, abs=1e-6)  # wrapped to [-pi, pi)
    assert (att.rollspeed, att.pitchspeed, att.yawspeed) == (0.0, 0.0, 0.0)
    # another sender has its own sequence
    other = StateSample(8, 3.25, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert [m.get_seq() for m in parser.parse_buffer(codec.encode(other))] == [0, 1]
    assert codec.sequence(7) == 260 % 256


def test_codec_velocity_saturates_and_counts() -> None:
    codec = StateCodec(ORIGINS[0])
    sample = StateSample(1, 0.0, [0.0, 0.0, 0.0], [400.0, -400.0, 1.0], [0.0, 0.0, 0.0])
    (back,) = codec.decode(codec.encode(sample))
    np.testing.assert_allclose(back.velocity_ned_mps, [327.67, -327.67, 1.0])
    assert codec.saturated == 2
    with pytest.raises(ValueError, match="geodetic range"):
        codec.encode(StateSample(1, 0.0, [2e7, 0.0, 0.0], [0.0] * 3, [0.0] * 3))
    with pytest.raises(ValueError, match="time_boot_ms"):
        codec.encode(StateSample(1, 5e6, [0.0] * 3, [0.0] * 3, [0.0] * 3))


def test_codec_skips_garbage_and_bad_crc_without_raising() -> None:
    codec = StateCodec(ORIGINS[0])
    rng = np.random.default_rng(5)
    a = StateSample(2, 1.0, [1.0, 2.0, -50.0], [15.0, 1.0, 0.0], [0.0, 0.0, 1.0])
    b = StateSample(3, 1.0, [5.0, 2.0, -50.0], [15.0, 1.0, 0.0], [0.0, 0.0, 1.0])
    frame_a, frame_b = codec.encode(a), codec.encode(b)
    gpi_len = frame_a[1] + 12  # MAVLink 2: 10 header + payload + 2 CRC

    for _ in range(300):  # random garbage of random length: never raises, never yields samples
        junk = rng.integers(0, 256, int(rng.integers(0, 200))).astype(np.uint8).tobytes()
        assert codec.decode(junk) == []
    assert codec.counters.bad > 0 and codec.counters.decoded == 0

    # garbage with no start-of-frame byte around two good samples: both still decoded
    junk = bytes(int(x) for x in rng.integers(0, 0xFD, 37))
    before = codec.counters.bad
    got = codec.decode(junk + frame_a + junk + frame_b + junk)
    assert [s.sender for s in got] == [2, 3]
    assert codec.counters.bad - before == 3

    for where in (gpi_len - 1, len(frame_a) - 1):  # flip a CRC byte of either frame
        corrupted = bytearray(frame_a)
        corrupted[where] ^= 0xFF
        bad, unpaired = codec.counters.bad, codec.counters.unpaired
        assert codec.decode(bytes(corrupted)) == []
        assert (codec.counters.bad - bad, codec.counters.unpaired - unpaired) == (1, 1)

    flipped = bytearray(frame_a)
    flipped[20] ^= 0x01  # a payload bit: the CRC catches it
    assert codec.decode(bytes(flipped)) == []
    assert codec.decode(frame_a[:-5]) == []  # truncated datagram
    (ok,) = codec.decode(frame_b)  # the parser is clean again afterwards
    assert ok.sender == 3

    heartbeat = mavlink2.MAVLink(None, srcSystem=2).heartbeat_encode(1, 3, 0, 0, 4)
    ignored = codec.counters.ignored
    hb = heartbeat.pack(mavlink2.MAVLink(None, srcSystem=2))
    assert [s.sender for s in codec.decode(hb + frame_a)] == [2]
    assert codec.counters.ignored - ignored == 1


def test_state_sample_validation() -> None:
    v = [0.0, 0.0, 0.0]
    for bad in (0, 256, True, 1.5):
        with pytest.raises(ValueError, match="sender"):
            StateSample(bad, 0.0, v, v, v)
    with pytest.raises(ValueError, match="t_send_s"):
        StateSample(1, -1.0, v, v, v)
    with pytest.raises(ValueError, match="position_ned_m"):
        StateSample(1, 0.0, [0.0, 0.0], v, v)
    with pytest.raises(ValueError, match="velocity_ned_mps"):
        StateSample(1, 0.0, v, [0.0, math.nan, 0.0], v)
    s = StateSample(1, 0.0, v, v, v)
    with pytest.raises(ValueError):
        s.position_ned_m[0] = 1.0  # read-only


# ---------------------------------------------------------------------------------------- channel


def test_bernoulli_loss_fraction() -> None:
    n, loss = 20000, 0.1
    net, log = run_link(LinkParams(loss=loss, burst=None, jitter_ms=0.0), n)
    (st,) = net.stats()
    assert st.sent == n and st.delivered + st.lost == n and st.delivered == len(log)
    se = math.sqrt(loss * (1 - loss) / n)
    assert abs(st.lost / n - loss) < 4 * se


@pytest.mark.parametrize(
    ("latency_ms", "jitter_ms", "hz"),
    [(20.0, 10.0, 1000.0), (6.5, 3.9, 120.0)],  # fine ticks; the default profile at 120 Hz
)
def test_exponential_delay_distribution_after_rounding(
    latency_ms: float, jitter_ms: float, hz: float
) -> None:
    n = 20000
    params = LinkParams(latency_ms=latency_ms, jitter_ms=jitter_ms, reorder=True, burst=None)
    net, _ = run_link(params, n, physics_hz=hz)
    delays = net.stats()[0].delays_ticks
    assert len(delays) == n
    k = np.arange(0, int(delays.max()) + 2)
    cdf = exp_tick_cdf(k, latency_ms, jitter_ms, hz)
    pmf = np.diff(np.concatenate([[0.0], cdf]))
    emp_cdf = np.searchsorted(np.sort(delays), k, side="right") / n
    assert np.max(np.abs(emp_cdf - cdf)) < dkw_eps(n)
    mean = float(np.sum(k * pmf))
    sd = math.sqrt(float(np.sum((k - mean) ** 2 * pmf)))
    assert abs(delays.mean() - mean) < 4 * sd / math.sqrt(n)
    # the rounded mean is close to the continuous one (rounding is to nearest)
    assert abs(mean / hz * 1000 - (latency_ms + jitter_ms)) < 0.05 * 1000 / hz + 1e-3
    for q in (0.1, 0.5, 0.9, 0.99):  # quantiles: the exact CDF brackets q at the same ticks
        kq = int(np.searchsorted(cdf, q))  # exact discrete quantile
        se = math.sqrt(q * (1 - q) / n)
        lo, hi = np.searchsorted(cdf, [q - 4 * se, q + 4 * se])
        assert lo <= np.quantile(delays, q, method="inverted_cdf") <= max(hi, kq)


def test_uniform_jitter_sik_profile() -> None:
    n, hz = 20000, 120.0
    net, _ = run_link(LinkParams.sik_915(reorder=True, burst=None), n, physics_hz=hz)
    delays = net.stats()[0].delays_ticks
    lo, hi = math.floor(38.0 * hz / 1000 + 0.5), math.floor(166.0 * hz / 1000 + 0.5)
    assert delays.min() == lo and delays.max() == hi  # U(38, 166) ms, rounded
    k = np.arange(lo, hi + 1)
    cdf = np.clip(((k + 0.5) * 1000 / hz - 38.0) / 128.0, 0.0, 1.0)
    emp = np.searchsorted(np.sort(delays), k, side="right") / n
    assert np.max(np.abs(emp - cdf)) < dkw_eps(n)


def test_gilbert_elliott_loss_and_burst_length() -> None:
    n, loss, burst = 60000, 0.1, 3.0
    params = LinkParams(loss=loss, burst=burst, jitter_ms=0.0)
    p, r = params.ge_p, params.ge_r
    assert r == pytest.approx(1 / 3) and p == pytest.approx(0.1 / (3 * 0.9))
    assert p / (p + r) == pytest.approx(loss)
    _, log = run_link(params, n)
    lost = np.ones(n, dtype=bool)
    lost[[i for _, i in log]] = False
    # stationary loss; the indicator's lag-k autocorrelation is lambda**k, lambda = 1 - p - r
    lam = 1 - p - r
    se = math.sqrt(loss * (1 - loss) / n * (1 + lam) / (1 - lam))
    assert abs(lost.mean() - loss) < 4 * se
    # runs of lost packets (drop runs touching either end: they may be cut short)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], lost.astype(int), [0]])))
    starts, ends = edges[::2], edges[1::2]
    keep = (starts > 0) & (ends < n)
    runs = (ends - starts)[keep]
    # run lengths are geometric(r): mean 1/r, variance (1 - r) / r**2
    assert abs(runs.mean() - burst) < 4 * math.sqrt((1 - r) / r**2 / len(runs))
    gaps = (starts[1:] - ends[:-1]).astype(float)  # good runs: geometric(p), mean 1/p
    assert abs(gaps.mean() - 1 / p) < 4 * math.sqrt((1 - p) / p**2 / len(gaps))
    # a Bernoulli link with the same loss has much shorter runs: 1 / (1 - loss)
    assert runs.mean() > 2 * (1 / (1 - loss))


def test_gilbert_elliott_feasibility() -> None:
    LinkParams(loss=0.5, burst=1.0)  # boundary: p = 1
    LinkParams(loss=0.0, burst=2.0)  # never enters Bad
    with pytest.raises(ValueError, match=r"infeasible.*burst"):
        LinkParams(loss=0.51, burst=1.0)
    with pytest.raises(ValueError, match="infeasible"):
        LinkParams(loss=0.8, burst=2.0)
    with pytest.raises(ValueError, match="infeasible"):
        LinkParams(loss=1.0, burst=5.0)
    LinkParams(loss=1.0, burst=None)  # Bernoulli: a dead link is allowed


def test_fifo_when_reorder_false() -> None:
    # jitter (mean 200 ms) far above the 100 ms send interval: reordering would be frequent
    params = LinkParams(latency_ms=10.0, jitter_ms=200.0, burst=None, duplicate=0.2)
    net, log = run_link(params, 3000, every=12)
    order = [i for _, i in log]
    assert order == sorted(order)  # copies included: no packet overtakes an earlier one
    assert sorted(set(order)) == list(range(3000))
    ticks = [t for t, _ in log]
    assert ticks == sorted(ticks)
    assert net.stats()[0].duplicated > 0


def test_reordering_when_reorder_true() -> None:
    latency, jitter, hz, every, n = 10.0, 200.0, 120.0, 12, 4000
    params = LinkParams(latency_ms=latency, jitter_ms=jitter, reorder=True, burst=None)
    _, log = run_link(params, n, physics_hz=hz, every=every)
    arrival = {i: t for t, i in log}
    assert len(arrival) == n
    # independent pairs (2m, 2m + 1): the later one is due strictly earlier (ties keep order)
    inverted = np.array([arrival[2 * m + 1] < arrival[2 * m] for m in range(n // 2)])
    k = np.arange(0, 2000)
    pmf = np.diff(np.concatenate([[0.0], exp_tick_cdf(k, latency, jitter, hz)]))
    cdf_below = np.concatenate([[0.0], np.cumsum(pmf)])  # P(K < j) = cdf_below[j]
    # P(every + K_b < K_a) = sum_a pmf(a) P(K_b < a - every)
    p_exact = float(np.sum(pmf[every:] * cdf_below[: len(k) - every]))
    assert 0.25 < p_exact < 0.32  # continuous Laplace value 0.5 exp(-100/200) = 0.303
    m = len(inverted)
    assert abs(inverted.mean() - p_exact) < 4 * math.sqrt(p_exact * (1 - p_exact) / m)


def test_duplicates_fraction_and_lag() -> None:
    n, dup = 20000, 0.2
    params = LinkParams(latency_ms=0.0, jitter_ms=0.0, burst=None, duplicate=dup, reorder=True)
    net, log = run_link(params, n, every=5)
    st = net.stats()[0]
    assert st.delivered == n and st.lost == 0
    assert abs(st.duplicated / n - dup) < 4 * math.sqrt(dup * (1 - dup) / n)
    first: dict[int, int] = {}
    lags = []
    for t, i in log:
        if i in first:
            lags.append(t - first[i])
        else:
            first[i] = t
            assert t == i * 5  # the original: same tick
    assert len(lags) == st.duplicated
    counts = np.bincount(lags, minlength=4)[1:]
    assert counts.sum() == len(lags) and set(lags) <= {1, 2, 3}
    se = math.sqrt((1 / 3) * (2 / 3) / len(lags))
    assert np.all(np.abs(counts / len(lags) - 1 / 3) < 4 * se)


def test_range_cut_off_and_smooth_pdr() -> None:
    positions = np.array([[0.0, 0.0, -100.0], [60.0, 0.0, -100.0], [0.0, 120.0, -100.0]])
    params = LinkParams(latency_ms=0.0, jitter_ms=0.0, burst=None, range_m=100.0)
    net = Network(3, [(0, 1), (0, 2)], params, 120.0, generators(0, "network", 2))
    got = []
    for t in range(500):
        net.send(t, 0, b"x", positions)
        got += net.deliver(t)
    near, far = net.stats()
    assert near.delivered == 500 and near.lost == 0
    assert far.delivered == 0 and far.lost == far.lost_range == 500
    assert {r for r, _, _ in got} == {1}
    with pytest.raises(ValueError, match="positions_ned_m"):
        net.send(500, 0, b"x", None)

    # smooth PDR: log-normal shadowing, d50 = 80 m, n = 2.2, sigma = 4 dB
    n = 20000
    smooth = LinkParams(latency_ms=0.0, jitter_ms=0.0, burst=None, pdr_range_m=80.0)
    assert smooth.pdr(80.0) == pytest.approx(0.5)
    for d in (80.0, 160.0, 40.0):
        pos = np.array([[0.0, 0.0, 0.0], [d, 0.0, 0.0]])
        expected = 0.5 * math.erfc(10 * 2.2 * math.log10(d / 80.0) / (4.0 * math.sqrt(2)))
        assert smooth.pdr(d) == pytest.approx(expected)
        net1, _ = run_link(smooth, n, positions=pos, seed=int(d))
        st = net1.stats()[0]
        assert st.lost == st.lost_range
        assert abs(st.delivered / n - expected) < 4 * math.sqrt(expected * (1 - expected) / n)


@pytest.mark.parametrize(
    "params",
    [
        LinkParams.ideal(),
        LinkParams(latency_ms=0.0, jitter_ms=0.0, loss=0.0),  # default GE chain with loss 0
    ],
)
def test_ideal_link_same_tick_nothing_lost(params: LinkParams) -> None:
    assert params.ideal_link
    logs = []
    for seed in (1, 2):
        net, log = run_link(params, 2000, every=3, seed=seed)
        st = net.stats()[0]
        assert st.delivered == 2000 and st.lost == 0 and st.duplicated == 0
        assert all(t == 3 * i for t, i in log)
        assert np.all(st.delays_ticks == 0)
        logs.append(log)
    assert logs[0] == logs[1]  # the draws change nothing


def _mesh_log(
    seeds: list[np.random.Generator], params: list[LinkParams], extra_traffic: bool = False
) -> dict[int, list[tuple[int, int, int]]]:
    """A 3-node mesh run: per link index, the arrivals (tick, sender, packet index)."""
    links = [(0, 1), (1, 0), (0, 2), (2, 1)]
    net = Network(3, links, params, 120.0, seeds)
    per_link: dict[int, list[tuple[int, int, int]]] = {k: [] for k in range(len(links))}
    for t in range(3000):
        for sender in (0, 1, 2):
            every = 4 if (extra_traffic and sender == 1) else 12
            if t % every == 0:
                net.send(t, sender, t.to_bytes(4, "little"))
        for receiver, sender, payload in net.deliver(t):
            per_link[links.index((sender, receiver))].append((t, sender, payload_index(payload)))
    return per_link


def test_determinism_and_link_independence() -> None:
    base = LinkParams(
        latency_ms=5.0, jitter_ms=30.0, loss=0.2, burst=2.0, reorder=True, duplicate=0.1
    )
    params = [base] * 4
    a = _mesh_log(generators(42, "network", 4), params)
    b = _mesh_log(generators(42, "network", 4), params)
    assert a == b and len(a[0]) > 100
    # link 1 reseeded, re-parametrised, and carrying 3x the traffic: link 0 is unchanged
    rngs = generators(42, "network", 4)
    rngs[1] = generators(7, "network", 4)[1]
    other = [base, LinkParams(loss=0.5, burst=None, jitter_ms=80.0), base, base]
    c = _mesh_log(rngs, other, extra_traffic=True)
    assert c[0] == a[0] and c[2] == a[2] and c[3] == a[3]
    assert c[1] != a[1]
    d = _mesh_log(generators(43, "network", 4), params)
    assert d[0] != a[0]


def test_each_packet_uses_a_fixed_number_of_draws() -> None:
    # common random numbers: a lossier link delays its surviving packets exactly as before
    low = LinkParams(latency_ms=0.0, jitter_ms=50.0, loss=0.1, burst=None, reorder=True)
    high = LinkParams(latency_ms=0.0, jitter_ms=50.0, loss=0.3, burst=None, reorder=True)
    _, log_low = run_link(low, 3000, every=12)
    _, log_high = run_link(high, 3000, every=12)
    arrival_low = {i: t for t, i in log_low}
    assert all(arrival_low[i] == t for t, i in log_high)
    assert DRAWS_PER_PACKET == 5


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("latency_ms", -1.0),
        ("latency_ms", math.nan),
        ("jitter_ms", -0.1),
        ("jitter_dist", "gaussian"),
        ("loss", 1.5),
        ("loss", -0.1),
        ("burst", 0.5),
        ("range_m", 0.0),
        ("pdr_range_m", -5.0),
        ("path_loss_exponent", 0.0),
        ("shadowing_db", -1.0),
        ("reorder", "yes"),
        ("duplicate", 2.0),
        ("duplicate_lag_ticks", 0),
        ("duplicate_lag_ticks", 1.5),
    ],
)
def test_link_params_validation_names_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        LinkParams(**{field: value})


def test_network_validation() -> None:
    g = generators(0, "network", 2)
    p = LinkParams()
    with pytest.raises(ValueError, match="self-link"):
        Network(2, [(0, 0)], p, 120.0, g[:1])
    with pytest.raises(ValueError, match="outside"):
        Network(2, [(0, 2)], p, 120.0, g[:1])
    with pytest.raises(ValueError, match="twice"):
        Network(2, [(0, 1), (0, 1)], p, 120.0, g)
    with pytest.raises(ValueError, match="rngs"):
        Network(2, [(0, 1)], p, 120.0, g)
    with pytest.raises(ValueError, match="rngs"):
        Network(2, [(0, 1), (1, 0)], p, 120.0, [g[0], g[0]])
    with pytest.raises(ValueError, match="physics_hz"):
        Network(2, [(0, 1)], p, 0.0, g[:1])
    with pytest.raises(ValueError, match="params"):
        Network(2, [(0, 1)], [p, p], 120.0, g[:1])
    net = Network(2, [(0, 1)], p, 120.0, g[:1])
    net.deliver(10)
    with pytest.raises(ValueError, match="before"):
        net.send(9, 0, b"x")
    with pytest.raises(ValueError, match="positions_ned_m"):
        net.send(10, 0, b"x", np.zeros((3, 3)))


# --------------------------------------------------------------------------------------- receiver


def _sample(sender: int, t: float, x: float = 0.0) -> StateSample:
    return StateSample(sender, t, [x, 2.0, -100.0], [10.0, -5.0, 1.0], [0.0, 0.0, 0.5])


def test_table_keeps_newest_and_counts_drops() -> None:
    table = NeighbourTable(n_receivers=2, n_senders=3)  # sender slot j = system id j + 1
    assert table.latest(0, 1, 5.0) == (None, math.inf)
    assert table.update(0, _sample(2, 1.0, x=1.0), t_receive_s=1.02)
    assert table.update(0, _sample(2, 1.1, x=2.0), t_receive_s=1.15)
    assert not table.update(0, _sample(2, 1.05, x=9.0), t_receive_s=1.2)  # reordered, older
    assert not table.update(0, _sample(2, 1.1, x=9.0), t_receive_s=1.25)  # duplicate
    assert not table.update(0, _sample(9, 2.0), t_receive_s=2.0)  # no slot for system id 9
    c = table.counters
    assert (c.accepted, c.stale, c.duplicate, c.unknown_sender) == (2, 1, 1, 1)
    sample, age = table.latest(0, 1, 1.3)
    assert sample is not None and sample.position_ned_m[0] == 2.0
    assert age == pytest.approx(0.2)
    assert table.latest(1, 1, 1.3) == (None, math.inf)  # receiver 1 got nothing
    assert table.latest(0, 1, 1.0995)[1] == 0.0  # clamped: send time quantised to 1 ms
    assert table.sender_slot(3) == 2
    with pytest.raises(ValueError):
        table.sender_slot(4)


def test_table_snapshot_ages_validity_and_extrapolation() -> None:
    table = NeighbourTable(n_receivers=2, n_senders=2)
    table.update(0, _sample(2, 1.0, x=100.0), 1.01)
    table.update(1, _sample(1, 0.5, x=50.0), 0.6)
    receivers, senders = np.array([0, 1, 0]), np.array([1, 0, 0])
    snap = table.snapshot(receivers, senders, t_now_s=1.5)
    np.testing.assert_array_equal(snap.valid, [True, True, False])
    np.testing.assert_allclose(snap.age_s[:2], [0.5, 1.0])
    assert snap.age_s[2] == math.inf and np.isnan(snap.position_ned_m[2]).all()
    np.testing.assert_allclose(snap.position_ned_m[0], [100.0, 2.0, -100.0])
    np.testing.assert_allclose(snap.t_send_s[:2], [1.0, 0.5])
    np.testing.assert_allclose(snap.t_receive_s[:2], [1.01, 0.6])
    ext = table.snapshot(receivers, senders, t_now_s=1.5, extrapolate=True)
    v = np.array([10.0, -5.0, 1.0])
    np.testing.assert_allclose(ext.position_ned_m[0], np.array([100.0, 2.0, -100.0]) + v * 0.5)
    np.testing.assert_allclose(ext.position_ned_m[1], np.array([50.0, 2.0, -100.0]) + v * 1.0)
    np.testing.assert_allclose(ext.velocity_ned_mps[:2], [v, v])  # velocities held
    assert np.isnan(ext.position_ned_m[2]).all()
    old = table.snapshot(receivers, senders, t_now_s=1.5, max_age_s=0.8)
    np.testing.assert_array_equal(old.valid, [True, False, False])
    assert np.isfinite(old.position_ned_m[1]).all()  # too old: flagged, data kept
    with pytest.raises(ValueError):
        table.snapshot([0], [2], 1.0)


def test_end_to_end_codec_network_table() -> None:
    """Three agents broadcast at 10 Hz over a lossy, jittery mesh; tables stay consistent."""
    hz, every, n = 120.0, 12, 3
    links = [(i, j) for i in range(n) for j in range(n) if i != j]
    params = LinkParams(latency_ms=6.5, jitter_ms=40.0, loss=0.2, reorder=True, duplicate=0.05)
    net = Network(n, links, params, hz, generators(3, "network", len(links)))
    codec = StateCodec(ORIGINS[0])
    table = NeighbourTable(n, n)
    for tick in range(1200):
        t = tick / hz
        if tick % every == 0:
            for i in range(n):
                s = StateSample(i + 1, t, [20.0 * t, 10.0 * i, -100.0], [20.0, 0, 0], [0, 0, 0])
                net.send(tick, i, codec.encode(s))
        for receiver, sender, payload in net.deliver(tick):
            for sample in codec.decode(payload):
                assert sample.sender == sender + 1
                table.update(receiver, sample, t)
    snap = table.snapshot(
        net_r := np.array([r for _, r in links]), np.array([s for s, _ in links]), t
    )
    assert snap.valid.all() and np.all(snap.age_s < 1.0) and net_r.size == 6
    ext = table.snapshot(net_r, np.array([s for s, _ in links]), t, extrapolate=True)
    # constant-velocity truth: dead reckoning recovers the current north position to ~cm
    np.testing.assert_allclose(ext.position_ned_m[:, 0], 20.0 * t, atol=0.02)
    stats = net.stats()
    assert sum(s.duplicated for s in stats) > 0 and table.counters.duplicate > 0
    assert table.counters.stale > 0  # reordering happened and was dropped
    assert codec.counters.bad == 0


def test_blackout_loses_every_packet_and_leaves_the_draws_alone():
    """A link in a blackout loses what is sent on it, counted apart; the other link and the
    packets after the blackout are exactly those of the run without it."""
    params = LinkParams(latency_ms=30.0, jitter_ms=10.0, loss=0.2, burst=2.0)

    def run(blackout: bool) -> tuple[list, Network]:
        net = Network(3, [(0, 1), (0, 2)], params, 120.0, generators(5, "network", 2))
        got = []
        for tick in range(0, 1200, 12):
            if blackout:
                net.set_down(np.array([300 <= tick < 600, False]) if tick < 600 else None)
            net.send(tick, 0, tick.to_bytes(4, "little"))
            got += [(tick, *d) for d in net.deliver(tick)]
        return got, net

    plain, net0 = run(False)
    faulty, net1 = run(True)
    stats0, stats1 = net0.stats(), net1.stats()
    sent_in_window = len(range(300, 600, 12))
    assert stats1[0].lost_blackout == sent_in_window and stats0[0].lost_blackout == 0
    assert stats1[0].sent == stats0[0].sent
    # nothing sent in the window reaches node 1; everything else arrives as without the fault
    in_window = {t.to_bytes(4, "little") for t in range(300, 600, 12)}
    assert not [d for d in faulty if d[1] == 1 and d[3] in in_window]
    assert [d for d in faulty if d[1] == 2] == [d for d in plain if d[1] == 2]
    late = [d for d in plain if d[1] == 1 and int.from_bytes(d[3], "little") >= 600]
    assert late and late == [
        d for d in faulty if d[1] == 1 and int.from_bytes(d[3], "little") >= 600
    ]
    with pytest.raises(ValueError, match="link_mask"):
        net1.set_down(np.array([True]))
