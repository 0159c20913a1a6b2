"""The per-period fast paths of the sensing and autopilot blocks (issue 17) give the bits of the
numpy code they stand in for.

- The INS estimate's search for new GNSS fixes, the ISA density and the airspeed sensor run in
  Python floats for a few nodes (``sensing._SCALAR_NODES``, ``airspeed.SCALAR_SENSORS``): a
  paper flight with a GNSS outage (one node's fix held, the others new: the partial-row case)
  is run both ways and the recorded series compared bit for bit.
- The blocks build their frozen dataclasses with :func:`testbed.arrays.frozen_from`: every
  such value on the bus holds exactly its class's fields.
- :meth:`GpsReceiver.latest_shared` is :meth:`GpsReceiver.latest` without the copies.
- The broadcast block counts, per node, only the broadcasts it made.
- The compiled middle loop takes over a numpy step's error history (its has-history flag is
  written only when it changes); the RC frames' whole-row update keeps an ignored channel; the
  PID's Python-float path follows replaced gains.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from testbed.build import load_and_build
from testbed.environment import sensing
from testbed.environment.network import Network, StateCodec
from testbed.environment.network.channel import LinkParams
from testbed.environment.sensors import airspeed as airspeed_module
from testbed.geodesy import Origin
from testbed.runner import make_simulation

OUTAGE = "faults=[{kind: gps_outage, agents: [uav2], start_s: 1.0, end_s: 2.3}]"


def _flight(duration_s: float = 4.0):
    """The paper scenario with a GNSS outage of uav2: (recorder, final bus)."""
    built = load_and_build("paper_2019_rectangle", [OUTAGE], duration_s=duration_s)
    sim, recorder = make_simulation(built, keep_series=True)
    result = sim.run()
    assert result.status == "completed"
    return recorder, sim.bus


def _bits(a) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


@pytest.fixture(scope="module")
def float_flight():
    return _flight()


def test_python_float_paths_are_the_numpy_paths_over_a_flight(float_flight, monkeypatch) -> None:
    """Catches: a new-fix search that misses or repeats a row (the outage keeps one node's fix
    while the other's is new), whole-array errors taken for a partial epoch, a density or
    airspeed computed in another order than numpy's (any of them moves the estimate, the
    measured airspeed and so the flight)."""
    fast, _ = float_flight
    monkeypatch.setattr(sensing, "_SCALAR_NODES", 0)  # every node count takes numpy
    monkeypatch.setattr(airspeed_module, "SCALAR_SENSORS", 0)
    monkeypatch.setattr(sensing, "SCALAR_SENSORS", 0)
    slow, _ = _flight()
    assert fast.count == slow.count > 30
    for name in ("zeta_norm", "s", "s_d", "q", "u", "zeta"):
        assert _bits(getattr(fast, name)) == _bits(getattr(slow, name)), name
    assert fast.extra.keys() == slow.extra.keys()
    for name in ("estimate_error_m", "airspeed_mps", "roll_cmd_rad", "throttle_cmd"):
        assert _bits(fast.extra[name]) == _bits(slow.extra[name]), name
    assert np.isfinite(fast.extra["estimate_error_m"]).all()  # every node had an estimate


def test_bus_dataclasses_hold_exactly_their_fields(float_flight) -> None:
    """Catches: a block's frozen_from call that misses a field or adds a misspelt one (read only
    by some other consumer, e.g. the summary or a telemetry sink)."""
    _, bus = float_flight
    seen = 0
    for key, value in bus.items():
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            names = {f.name for f in dataclasses.fields(value)}
            assert set(vars(value)) == names, key
            seen += 1
    assert seen >= 5  # agents, sensed.agents/neighbours/leader, law, middle loop, ...


def test_latest_shared_is_latest_without_copies() -> None:
    """Catches: a shared fix read before the newly available fixes are taken, or one that is
    not the receiver's newest after an outage (partial rows)."""
    from testbed.environment.sensors.gps import GpsParams, GpsReceiver
    from testbed.seeds import generators

    def receiver() -> GpsReceiver:
        rngs = generators(5, "gps", 3)
        return GpsReceiver(GpsParams(latency_s=0.1), 3, rngs, None, 10.0, 100.0)

    a, b = receiver(), receiver()
    rng = np.random.default_rng(1)
    for tick in range(0, 400):
        if tick % 10 == 0:
            pos, vel = rng.standard_normal((3, 3)), rng.standard_normal((3, 3))
            for r in (a, b):
                r.measure(tick, pos, vel)
        if tick == 120:
            for r in (a, b):
                r.set_outage(np.array([False, True, False]))
        if tick == 250:
            for r in (a, b):
                r.set_outage(None)
        want, got = a.latest(tick), b.latest_shared(tick)
        for name in ("t_fix_s", "position", "velocity"):
            assert _bits(getattr(got, name)) == _bits(getattr(want, name)), (tick, name)
        assert (got.valid == want.valid).all()
    copy = a.latest(400)
    copy.position[:] = 0.0  # the copies are the caller's
    assert not (a.latest(400).position == 0.0).all()


class _Source:
    """A StateSource stand-in: node 1 has no estimate (NaN)."""

    class truth:  # noqa: N801 - the attribute the block reads
        key = "aircraft"

    def at(self, tick, t, bus):
        pos = np.array([[0.0, 0.0, -100.0], [math.nan, 0.0, -100.0], [10.0, 5.0, -100.0]])
        vel = np.array([[18.0, 0.0, 0.0], [18.0, 0.0, 0.0], [18.0, 1.0, 0.0]])
        return pos, vel, np.zeros((3, 3)), pos, vel


def test_broadcast_counts_only_what_each_node_sent() -> None:
    """Catches: counting a node that had nothing to broadcast, or counting every node at once
    whatever was sent."""
    links = [(0, 1), (1, 0), (2, 0), (0, 2)]
    rngs = [np.random.default_rng(k) for k in range(len(links))]
    network = Network(3, links, LinkParams.ideal(), 100.0, rngs)
    radio = sensing.Radio(network, StateCodec(Origin(38.0, -84.0, 300.0)), False,
                          np.zeros(3, dtype=np.int64))  # fmt: skip
    block = sensing.BroadcastBlock(radio, _Source(), 10)
    block.step(0, 0.0, {})
    block.step(10, 0.1, {})
    assert radio.broadcasts.tolist() == [2, 0, 2]
    delivered = sorted((r, s) for r, s, _ in network.deliver(10))
    assert delivered == [(0, 2), (0, 2), (1, 0), (1, 0), (2, 0), (2, 0)]


def _middle_loop_inputs(rng: np.random.Generator, n: int) -> tuple:
    p_d = rng.normal([18.0, 2.0, -0.5], 1.0, (n, 3))
    return (p_d, rng.normal(0.0, 0.5, (n, 3)), np.linalg.norm(p_d, axis=1),
            rng.normal(0.0, 0.2, n), rng.normal([17.0, 1.0, 0.2], 1.0, (n, 3)),
            rng.normal(18.0, 1.0, n), rng.normal(0.0, 0.2, n), rng.normal(0.0, 0.1, n))  # fmt: skip


def test_middle_loop_kernel_takes_over_a_numpy_steps_error_history() -> None:
    """Catches: a compiled step after a numpy step (the PIDs then hold the numpy step's arrays,
    not the kernel's views) that copies the previous error but leaves the kernel's has-history
    flag unset, so the derivative restarts (visible with kd != 0)."""
    from testbed.autopilot.middle_loop import MiddleLoop, MiddleLoopParams
    from testbed.autopilot.pid import PIDGains

    params = MiddleLoopParams(
        pitch=PIDGains(kp=1.0, ki=0.1, kd=0.4, lo=-0.349, hi=0.349),
        roll=PIDGains(kp=3.0, ki=0.02, kd=0.5, lo=-0.873, hi=0.873),
        throttle=PIDGains(kp=0.02, ki=0.008, kd=0.05, lo=0.0, hi=1.0, tau_d=0.2),
    )
    rng = np.random.default_rng(3)
    steps = [_middle_loop_inputs(rng, 2) for _ in range(4)]
    mixed = MiddleLoop(2, 0.1, params, kernels="kernel")
    reference = MiddleLoop(2, 0.1, params, kernels="numpy")
    for k, inputs in enumerate(steps):
        got = mixed.step_reference(*inputs) if k == 0 else mixed.step(*inputs)
        want = reference.step_reference(*inputs)
        for name in ("roll_target", "pitch_target", "throttle"):
            assert _bits(getattr(got, name)) == _bits(getattr(want, name)), (k, name)


def test_rc_frames_keep_the_held_pwm_of_an_ignored_channel() -> None:
    """Catches: a decoded frame applied as a whole row although a channel said 'ignore' (65535,
    or 0: released), which would write NaN into the PWM in force."""
    from testbed.autopilot.fbwa_block import RcFrames
    from testbed.autopilot.rc_override import RcOverrideEncoder

    rc = RcFrames(2, (1500.0, 1500.0, 1000.0), ("rc.frames",))
    one, two = RcOverrideEncoder(1), RcOverrideEncoder(2)
    assert rc.update({"rc.frames": [one.encode(1600, 65535, 1200), two.encode(1400, 1450, 0)]})
    assert rc.pwm.tolist() == [[1600.0, 1500.0, 1200.0], [1400.0, 1450.0, 1000.0]]
    assert rc.update({"rc.frames": [one.encode(1700, 1550, 1300), None]})
    assert rc.pwm.tolist() == [[1700.0, 1550.0, 1300.0], [1400.0, 1450.0, 1000.0]]


def test_pid_float_path_follows_replaced_gains() -> None:
    """Catches: the Python-float path's cached gains kept after ``pid.g`` is replaced (gain
    scheduling), so it would go on with the old gains."""
    from testbed.autopilot.pid import PID, PIDGains

    old = PIDGains(0.5, 0.1, 0.0, -1.0, 1.0)
    fast, reference = PID(1, old, 0.1), PID(1, old, 0.1)
    assert _bits(fast.step(0.2)) == _bits(reference.step_reference(0.2))
    new = PIDGains(2.0, 0.3, 0.1, -0.5, 0.5)
    fast.g = reference.g = new
    for error in (0.1, -0.3, 0.25):
        assert _bits(fast.step(error)) == _bits(reference.step_reference(error))
