"""The compiled kernels of the loop's blocks (testbed/loop_kernels.py) and the other fast paths of
the per-period code (Python-float PID and airspeed, the one-pass NaN check, the MAVLink pair
parser) against the numpy references they replace: bit for bit, not to a tolerance.

Why bit for bit is possible: the kernels perform the references' IEEE operations in the same
order without fastmath, and the references' transcendental functions are the C library's, as
the kernels' are (checked first below: if a numpy build replaced them with its own SIMD versions,
as it does for ``tanh``, the kernels would have to be revisited). Nothing compared here goes
through einsum or matmul, whose fused multiply-adds a kernel could not reproduce.

Whole runs: a flight of the paper scenario with every environment model, once with the kernels
and once with ``TESTBED_KERNELS=numpy``, records the same bytes.
"""

from __future__ import annotations

import dataclasses
import math
import random
import warnings

import numpy as np
import pytest

from testbed import arrays, so_m
from testbed.autopilot.middle_loop import MiddleLoop
from testbed.autopilot.pid import PID, PIDGains
from testbed.environment.network.codec import StateSample
from testbed.environment.network.receiver import NeighbourTable
from testbed.environment.sensors.airspeed import AirspeedParams, AirspeedSensor
from testbed.environment.sensors.gps import GpsParams, GpsReceiver
from testbed.environment.turbulence import CoherentTurbulenceField, milspec_low_altitude
from testbed.leaders.estimator import LeaderEstimator, LeaderEstimatorBank
from testbed.sim import all_finite, checked_finite


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def test_numpy_transcendentals_are_the_c_library_s():
    """The assumption the kernels rest on (numba calls libm, as ``math`` does)."""
    rng = np.random.default_rng(0)
    wide, unit = rng.normal(0, 10, 20000), rng.uniform(-1, 1, 20000)
    for np_f, m_f, x in ((np.sin, math.sin, wide), (np.cos, math.cos, wide),
                         (np.arctan, math.atan, wide), (np.arcsin, math.asin, unit),
                         (np.sqrt, math.sqrt, np.abs(wide))):  # fmt: skip
        assert _same(np_f(x), [m_f(v) for v in x.tolist()]), np_f.__name__
    y = rng.normal(0, 10, 20000)
    assert _same(np.arctan2(y, wide), [math.atan2(a, b) for a, b in zip(y, wide, strict=True)])


def test_middle_loop_kernel_equals_the_reference():
    rng = np.random.default_rng(1)
    for n in (1, 2, 3, 7):
        ref, fast = MiddleLoop(n, 0.1, kernels="numpy"), MiddleLoop(n, 0.1, kernels="kernel")
        for step in range(300):
            if step == 0:  # before the first loop step: the kernel takes over the PIDs' state
                for loop in (ref, fast):
                    loop.roll.pid.step_reference(np.full(n, -0.5), 0.0)
            p_d = rng.normal(size=(n, 3)) * rng.uniform(0.1, 30)
            s_d = np.abs(rng.normal(18, 5, n)) if step % 50 else np.zeros(n)
            vel = rng.normal(size=(n, 3)) * 20
            if step % 37 == 0:
                vel[0] = 0.0  # a zero speed: NaN course angles
            if step % 41 == 0:
                p_d[0, 2] = np.nan
            euler = rng.normal(size=(n + 1, 3)) * 0.5  # strided attitude columns, as the bus
            args = (p_d, rng.normal(size=(n, 3)), s_d, rng.normal(18, 3, n), vel,
                    rng.normal(18, 4, n), euler[:n, 0], euler[:n, 1])  # fmt: skip
            with np.errstate(all="ignore"):
                a = ref.step(*args)
            b = fast.step(*args)
            for name in ("roll_target", "pitch_target", "throttle", "pwm", "airspeed_demand"):
                assert _same(getattr(a, name), getattr(b, name)), (n, step, name)
            assert a.frames == b.frames
            if step == 150:
                ref.pitch.reset()
                fast.pitch.reset()
            if step in (0, 100):  # a PID stepped on its own, between loop steps
                for loop in (ref, fast):
                    loop.throttle.step_reference(np.full(n, 0.25), 0.1)
        for pa, pb in ((ref.pitch, fast.pitch), (ref.roll.pid, fast.roll.pid),
                       (ref.throttle, fast.throttle)):  # fmt: skip
            assert _same(pa.integral, pb.integral) and _same(pa.deriv, pb.deriv)


def test_pid_in_python_floats_equals_the_reference():
    rng = np.random.default_rng(2)
    for trial in range(200):
        n = int(rng.integers(1, 5))
        gains = PIDGains(kp=float(rng.normal()), ki=float(rng.choice([0.0, 0.5])),
                         kd=float(rng.choice([0.0, 0.3])), lo=float(rng.choice([0.0, -1.0])),
                         hi=1.0, tau_d=0.2)  # fmt: skip
        ref, fast = PID(n, gains, 0.1), PID(n, gains, 0.1)
        for _ in range(40):
            kind = rng.integers(0, 4)
            if kind == 0:
                e, ff = float(rng.normal() * 3), float(rng.normal())
            elif kind == 1:
                e, ff = rng.normal(size=n) * 3, rng.normal(size=n)
            elif kind == 2:
                e, ff = rng.choice([-0.0, 0.0, np.nan], size=n), float(rng.choice([-0.0, 1.0]))
            else:
                e, ff = rng.normal(size=1), 0.0
            with np.errstate(all="ignore"):
                a = ref.step_reference(e, ff)
            b = fast.step(e, ff)
            assert _same(a, b), trial
            for name in ("integral", "deriv", "prev_error"):
                assert _same(getattr(ref, name), getattr(fast, name)), (trial, name)


def test_velocity_frames_kernel_equals_the_reference():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(500, 3)) * 20
    v[:5] = [[0.0, 0.0, 0.0], [-0.0, 0.0, -0.0], [0.0, 0.0, 5.0], [np.nan, 1.0, 0.0], [1, 0, 0]]
    R, speed = so_m.velocity_frames_and_speeds(v)
    with np.errstate(all="ignore"):
        assert _same(R, so_m.velocity_frames_reference(v))
    assert _same(speed, arrays.row_norms(v))
    assert _same(so_m.velocity_frames(v[:, :3][::2]), so_m.velocity_frames_reference(v[::2]))


def test_leader_estimators_kernel_equal_the_reference():
    rng = np.random.default_rng(4)
    for n in (1, 3, 5):
        ref = LeaderEstimatorBank(n, 0.1, 0.3, kernels="numpy")
        fast = LeaderEstimatorBank(n, 0.1, 0.3, kernels="kernel")
        for step in range(100):
            rows = np.flatnonzero(rng.random(n) < 0.7)
            k = len(rows)
            q, v = rng.normal(size=(k, 3)) * 100, rng.normal(size=(k, 3)) * 18
            if step % 17 == 0 and k:
                v[0] = 0.0
            dt = np.where(rng.random(k) < 0.7, 0.1, np.round(rng.uniform(0.05, 0.5, k) * 120) / 120)
            ref.update(rows, q, v, dt)
            fast.update(rows, q, v, dt)
            for a, b in zip(ref.state(), fast.state(), strict=True):
                assert _same(a, b), (n, step)
    single_ref, single = LeaderEstimator(0.1, 0.3, kernels="numpy"), LeaderEstimator(0.1, 0.3)
    for _ in range(100):
        q, v = rng.normal(size=3) * 100, rng.normal(size=3) * 18
        dt = [None, 0.1, 0.2, 13 / 120][int(rng.integers(0, 4))]
        for a, b in zip(single_ref.update(q, v, dt), single.update(q, v, dt), strict=True):
            assert _same(a, b)


def test_neighbour_snapshot_kernel_equals_the_reference():
    rng = np.random.default_rng(5)
    for n in (1, 2, 4):
        table = NeighbourTable(n, n + 1, kernels="kernel")
        for step in range(60):
            t = step * 0.1
            for _ in range(int(rng.integers(0, 4))):
                sample = StateSample(int(rng.integers(1, n + 2)), max(0.0, t - rng.uniform(0, 0.3)),
                                     rng.normal(size=3) * 50, rng.normal(size=3) * 10,
                                     rng.normal(size=3))  # fmt: skip
                table.update(int(rng.integers(n)), sample, t)
            k = int(rng.integers(0, 6))
            r, s = rng.integers(0, n, k), rng.integers(0, n + 1, k)
            for extrapolate, max_age in ((False, None), (True, None), (True, 0.2)):
                a = table.snapshot_reference(r, s, t, extrapolate, max_age)
                b = table.snapshot(r, s, t, extrapolate, max_age)
                for f in dataclasses.fields(a):
                    assert _same(getattr(a, f.name), getattr(b, f.name)), (n, step, f.name)
    with pytest.raises(ValueError, match="receivers must be in"):
        table.snapshot([n], [0], 1.0)


def test_turbulence_kernel_equals_the_reference():
    params = milspec_low_altitude(100.0, 7.7)
    ref = CoherentTurbulenceField(params, np.random.default_rng(1), [1.4, 1.4, 0], kernels="numpy")
    fast = CoherentTurbulenceField(params, np.random.default_rng(1), [1.4, 1.4, 0])
    rng = np.random.default_rng(6)
    for _ in range(300):
        k = int(rng.integers(1, 30))  # both of the reference's paths (<= 16 points and more)
        pos = rng.normal(size=(k, 3)) * float(rng.choice([10, 1000, 1e5]))
        t = float(rng.uniform(0, 600))
        assert _same(ref.components(pos, t), fast.components(pos, t))
    with pytest.raises(ValueError, match="NaN"):  # as the reference: no silent garbage
        fast.components(np.array([[np.nan, 0.0, 0.0]]), 1.0)


def test_gnss_epoch_kernel_equals_the_reference():
    for trial in range(30):
        rng = np.random.default_rng(trial)
        n = int(rng.integers(1, 5))
        params = GpsParams(common_mode_fraction=float(rng.choice([0.0, 0.3])),
                           correlation_time_s=float(rng.choice([300.0, np.inf])))  # fmt: skip
        if trial % 10 == 0:
            params = GpsParams.ideal()

        def receiver(kernels, n=n, params=params, trial=trial):
            rngs = [np.random.default_rng([trial, k]) for k in range(n)]
            return GpsReceiver(params, n, rngs, np.random.default_rng([trial, 99]), 5.0, 120.0,
                               kernels=kernels)  # fmt: skip

        ref, fast = receiver("numpy"), receiver("kernel")
        tick = 0
        for step in range(60):
            tick += 24 * int(rng.choice([1, 1, 2]))  # skipped epochs too
            pos, vel = rng.normal(size=(n, 3)) * 100, rng.normal(size=(n, 3)) * 18
            if step == 20:
                mask = rng.random(n) < 0.5
                ref.set_outage(mask)
                fast.set_outage(mask)
            ref.measure(tick, pos, vel)
            fast.measure(tick, pos, vel)
            a, b = ref.latest(tick + 20), fast.latest(tick + 20)
            assert _same(a.position, b.position) and _same(a.velocity, b.velocity)


def test_airspeed_in_python_floats_equals_the_reference(monkeypatch):
    from testbed.environment.sensors import airspeed

    for trial in range(50):
        rng = np.random.default_rng(trial)
        n = int(rng.integers(1, 6))
        params = AirspeedParams(float(rng.choice([0.0, 1.5])), float(rng.choice([0.0, 1.0])))
        sensors = [AirspeedSensor(params, n, [np.random.default_rng([trial, k]) for k in range(n)])
                   for _ in range(2)]  # fmt: skip
        for step in range(20):
            v = np.abs(rng.normal(18, 5, n))
            v[0] = [0.0, -0.0, 0.01, v[0]][step % 4]
            rho = rng.uniform(0.9, 1.3, n)
            monkeypatch.setattr(airspeed, "SCALAR_SENSORS", 0)
            a = sensors[0].measure(v, rho)
            monkeypatch.setattr(airspeed, "SCALAR_SENSORS", 8)
            assert _same(a, sensors[1].measure(v, rho))


def test_isa_density_in_python_floats_equals_numpy():
    from testbed.environment.sensing import isa_density

    rng = np.random.default_rng(8)
    for _ in range(2000):
        h = rng.uniform(-500.0, 12000.0, int(rng.integers(1, 9)))
        assert _same(isa_density(h), 1.225 * np.power(1.0 - 2.25577e-5 * h, 4.25588))


def _all_finite_reference(value) -> bool:
    """The recursive check the loop used before :func:`checked_finite`."""
    if isinstance(value, np.ndarray):
        return value.dtype.kind not in "fc" or bool(np.isfinite(value).all())
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, tuple | list):
        return all(_all_finite_reference(v) for v in value)
    if isinstance(value, dict):
        return all(_all_finite_reference(v) for v in value.values())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return all(_all_finite_reference(getattr(value, f.name)) for f in dataclasses.fields(value))
    return True


@dataclasses.dataclass
class _Pair:
    a: object
    b: object


def test_the_nan_check_is_as_strict_as_the_recursive_one():
    rng = np.random.default_rng(7)

    def value(depth=0):
        r = int(rng.integers(0, 10 if depth < 3 else 5))
        if r == 0:
            shape = tuple(int(s) for s in rng.integers(0, 4, int(rng.integers(0, 3))))
            x = rng.normal(size=shape) * 10.0 ** int(rng.integers(0, 300))  # sums overflow
            if x.size and rng.random() < 0.3:
                x.flat[int(rng.integers(x.size))] = rng.choice([np.nan, np.inf, -np.inf])
            return x
        if r == 1:
            return float(rng.choice([1.0, np.nan, np.inf, 1e308]))
        if r == 2:
            dtype = [np.float32, np.float16, np.complex128, np.int64][int(rng.integers(0, 4))]
            x = rng.normal(size=3).astype(dtype)
            if dtype is not np.int64 and rng.random() < 0.3:
                x[0] = np.inf
            return x
        if r == 3:
            return [b"frame", 3, None, np.float64(np.nan)][int(rng.integers(0, 4))]
        if r in (4, 5):
            return tuple(value(depth + 1) for _ in range(int(rng.integers(0, 4))))
        if r == 6:
            return [value(depth + 1) for _ in range(int(rng.integers(0, 4)))]
        if r == 7:
            return {"k": value(depth + 1)}
        return _Pair(value(depth + 1), value(depth + 1))

    bad = 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no floating-point warning from the check itself
        for _ in range(5000):
            v = value()
            expected = _all_finite_reference(v)
            bad += not expected
            assert all_finite(v) == expected
            assert checked_finite({"x": v, "y": 1.0}, ("x", "y", "missing")) == expected
    assert bad > 1000  # both outcomes are exercised
    masked = np.ma.masked_invalid(np.array([1.0, np.nan]))  # a subclass: tested as numpy does
    assert all_finite(masked) == _all_finite_reference(masked)


def test_the_mavlink_pair_parser_accepts_what_split_and_parse_accept():
    from testbed.environment.network import codec
    from testbed.geodesy import Origin
    from testbed.mavlink_frames import ATTITUDE, GLOBAL_POSITION_INT, FrameError, parse, parse_pair

    def reference(data):
        frames = codec._split_frames(data)
        if frames is None or len(frames) != 2:
            return None
        try:
            _, _, s1, _, v1 = parse(frames[0], {GLOBAL_POSITION_INT.msg_id: GLOBAL_POSITION_INT})
            _, _, s2, _, v2 = parse(frames[1], {ATTITUDE.msg_id: ATTITUDE})
        except FrameError:
            return None
        return s1, v1, s2, v2

    c = codec.StateCodec(Origin(38.05, -84.6, 300.0))
    rnd = random.Random(0)
    accepted = 0
    for _ in range(3000):
        data = bytearray(c.encode_fields(
            rnd.randint(1, 5), rnd.uniform(0, 600), [rnd.uniform(-500, 500) for _ in range(3)],
            [rnd.uniform(-20, 20) for _ in range(3)], [rnd.uniform(-3, 3) for _ in range(3)],
        ))  # fmt: skip
        r = rnd.random()
        if r < 0.3:  # corrupt bytes, truncate, pad, or keep one frame
            for _ in range(rnd.randint(1, 3)):
                data[rnd.randrange(len(data))] = rnd.randrange(256)
        elif r < 0.4:
            data = data[: rnd.randrange(len(data))]
        elif r < 0.5:
            data += bytes(rnd.randrange(1, 20))
        elif r < 0.55:
            data = data[: data[1] + 12]
        expected = reference(bytes(data))
        assert parse_pair(bytes(data), GLOBAL_POSITION_INT, ATTITUDE) == expected
        accepted += expected is not None
    assert 1000 < accepted < 3000


def test_a_flight_records_the_same_bytes_with_and_without_kernels(monkeypatch):
    from testbed.build import load_and_build
    from testbed.runner import make_simulation

    def fly(kernels: str):
        monkeypatch.setattr(arrays, "KERNELS", kernels)
        monkeypatch.setattr(so_m, "_KERNEL", [None] if kernels == "kernel" else None)
        built = load_and_build("paper_2019_rectangle", duration_s=4.0)
        sim, recorder = make_simulation(built, keep_series=True)
        result = sim.run()
        assert result.status == "completed"
        return recorder

    ref, fast = fly("numpy"), fly("kernel")
    assert ref.count == fast.count > 0
    assert set(ref.extra) == set(fast.extra) and len(ref.extra) > 10
    for name in ref.extra:
        assert _same(ref.extra[name], fast.extra[name]), name
    series = [k for k, v in vars(ref).items() if isinstance(v, np.ndarray)]
    assert {"zeta_norm", "q", "u", "R_g"} <= set(series)
    for name in series:
        assert _same(getattr(ref, name), getattr(fast, name)), name
