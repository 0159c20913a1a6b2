"""Metrics against brute force, and the lockstep scheduler's timing contract."""

from __future__ import annotations

import numpy as np
import pytest

from testbed.metrics import agent_metrics, converged_at, interagent_rms
from testbed.sim import Simulation, period_in_ticks


def test_interagent_rms_identity_matches_brute_force(rng):
    k, n, m = 50, 7, 3
    zeta = rng.normal(size=(k, n, m))
    brute = [
        np.sum((zeta[:, i] - zeta[:, j]) ** 2, axis=1) for i in range(n) for j in range(i + 1, n)
    ]
    expected = np.sqrt(np.mean(brute))
    got = interagent_rms(np.einsum("kna,kna->k", zeta, zeta), zeta.sum(axis=1), n)
    assert np.isclose(got, expected, rtol=1e-12)
    assert interagent_rms(np.ones(3), np.ones((3, 3)), 1) is None


def test_converged_at():
    t = np.arange(10.0)
    assert converged_at(t, np.array([20, 15, 11, 9, 12, 8, 5, 3, 2, 1.0]), 10) == 5.0
    assert converged_at(t, np.full(10, 1.0), 10) == 0.0
    assert converged_at(t, np.array([1, 1, 1, 1, 1, 1, 1, 1, 1, 11.0]), 10) is None


def test_first_within_threshold_is_the_first_time_below():
    from testbed.metrics import first_within

    t = np.arange(10.0)
    assert first_within(t, np.array([20, 15, 9, 11, 12, 8, 5, 3, 2, 1.0]), 10) == 2.0
    assert first_within(t, np.full(10, 11.0), 10) is None


def test_agent_metrics_counts_limit_violations():
    t = np.arange(5.0)
    out = agent_metrics(t, np.ones(5), np.array([15, 19, 21, 22, 18.0]), 12.0, 20.0, 10.0, 2.0)
    assert out["speed_limit_violations"] == 2
    assert out["min_speed_mps"] == 15 and out["max_speed_mps"] == 22
    assert out["rms_position_error_steady_m"] is None  # 3 samples: too few (metrics.steady_window)


class _Counter:
    inputs = ()

    def __init__(self, name, period, at_end=False):
        self.name, self.period_ticks, self.at_end = name, period, at_end
        self.outputs = (name,)
        self.times: list[float] = []

    def step(self, tick, t, bus):
        self.times.append(t)
        bus[self.name] = t


class _NullPlant:
    inputs = outputs = ()

    def __init__(self, fail_at=None):
        self.t = 0.0
        self.fail_at = fail_at

    def publish(self, t, bus):
        self.t = t
        return "diverged" if self.fail_at is not None and t >= self.fail_at else None

    def advance(self, dt, steps, bus):
        return steps, None


@pytest.mark.parametrize(
    ("physics", "rates", "duration"), [(120, (60, 10, 1), 7.0), (100, (50, 20, 4), 3.0)]
)
def test_each_block_fires_duration_times_rate(physics, rates, duration):
    blocks = [_Counter(f"b{r}", period_in_ticks(physics, r)) for r in rates]
    recorder = _Counter("rec", period_in_ticks(physics, rates[-1]), at_end=True)
    sim = Simulation(physics, round(duration * physics), _NullPlant(), [*blocks, recorder])
    result = sim.run()
    assert result.status == "completed"
    for b, r in zip(blocks, rates, strict=True):
        assert len(b.times) == round(duration * r) == result.fire_counts[b.name]
        assert b.times[0] == 0.0 and np.isclose(b.times[-1], duration - 1 / r)
        assert np.allclose(np.diff(b.times), 1 / r)
    assert recorder.times[-1] == duration  # the last sample is at the end time, exactly
    assert len(recorder.times) == round(duration * rates[-1]) + 1


def test_rate_that_does_not_divide_is_rejected():
    with pytest.raises(ValueError, match="does not divide"):
        period_in_ticks(120, 7)
    with pytest.raises(ValueError):
        period_in_ticks(120, 240)


def test_failure_status_stops_the_run_and_still_samples_the_end():
    rec = _Counter("rec", 12, at_end=True)
    sim = Simulation(120, 1200, _NullPlant(fail_at=2.5), [rec])
    result = sim.run()
    assert result.status == "diverged"
    assert result.sim_time_s == 2.5
    assert rec.times[-1] == 2.5
