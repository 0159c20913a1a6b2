"""The companion's vehicle clock and scheduler (testbed/flightline/clock.py) on a fake monotonic
clock: the offset from the least delayed stamp, the lead cap, the pace, overruns."""

from __future__ import annotations

import pytest

from testbed.flightline.clock import Scheduler, VehicleClock, quantiles_ms


class Wall:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_offset_is_the_least_delayed_stamp() -> None:
    """Stamps sent at wall 100.0, 100.1, ... (vehicle t = 4 x), delivered 30, 5 and 80 ms late:
    the clock is K x wall + the offset of the 5 ms one, i.e. 4 x 5 ms = 20 ms behind."""
    wall = Wall()
    clock = VehicleClock(speed=4.0, lead_s=10.0, monotonic=wall)
    for k, delay in enumerate((0.030, 0.005, 0.080)):
        sent = 100.0 + 0.1 * k
        wall.t = sent + delay
        clock.observe(4.0 * (sent - 90.0), wall.t)
    wall.t = 100.5
    assert clock.now() == pytest.approx(4.0 * (100.5 - 90.0) - 4.0 * 0.005)


def test_old_observations_leave_the_window() -> None:
    """A server that slowed down: after the window the offset follows the new, smaller one."""
    wall = Wall()
    clock = VehicleClock(speed=2.0, window_s=1.0, lead_s=10.0, monotonic=wall)
    clock.observe(50.0, 100.0)  # offset 50 - 200 = -150
    wall.t = 101.5
    clock.observe(52.0, 101.5)  # offset -151 (1 s of vehicle time lost)
    assert clock.offset() == pytest.approx(-151.0)


def test_the_time_never_leads_the_newest_stamp_by_more_than_lead() -> None:
    wall = Wall()
    clock = VehicleClock(speed=4.0, lead_s=0.05, monotonic=wall)
    clock.observe(10.0, 100.0)
    wall.t = 100.01  # 40 ms of vehicle time later: within the lead
    assert clock.now() == pytest.approx(10.04)
    wall.t = 101.0  # the vehicle went quiet: the clock holds
    assert clock.now() == pytest.approx(10.05)
    assert clock.silence_s() == pytest.approx(4.0)  # no pace known yet: K x 1 s


def test_the_clock_never_runs_backwards() -> None:
    wall = Wall()
    clock = VehicleClock(speed=1.0, window_s=0.5, lead_s=10.0, monotonic=wall)
    clock.observe(10.0, 100.0)
    wall.t = 100.2
    before = clock.now()
    wall.t = 101.0
    clock.observe(9.0, 101.0)  # the window forgets the first; a smaller offset
    wall.t = 101.01
    assert clock.now() == before  # held, not sent back


def test_pace_and_silence() -> None:
    """Asked for 4x, the server keeps 2x: the silence is reckoned at 2x."""
    wall = Wall()
    clock = VehicleClock(speed=4.0, monotonic=wall)
    for k in range(30):
        wall.t = 100.0 + 0.1 * k
        clock.observe(0.2 * k, wall.t)
    assert clock.pace() == pytest.approx(2.0)
    wall.t += 0.5
    assert clock.silence_s() == pytest.approx(1.0)


def test_scheduler_skips_missed_periods_as_overruns() -> None:
    wall = Wall()
    clock = VehicleClock(speed=1.0, lead_s=100.0, monotonic=wall)
    clock.observe(5.0, 100.0)
    sched = Scheduler(clock, 0.1, 5.0)
    waits: list[float] = []

    def idle(timeout: float) -> None:
        waits.append(timeout)
        wall.t += timeout

    assert sched.wait(idle) == (0, 5.0)
    assert sched.wait(idle)[1] == pytest.approx(5.1)
    assert waits[-1] == pytest.approx(0.1)
    wall.t += 0.35  # a long step: periods 5.2 and 5.3 (and most of 5.4's wait) are gone
    k, t = sched.wait(idle)
    assert (k, t) == (4, pytest.approx(5.4))
    assert sched.stats.overruns == 2 and sched.stats.periods == 3
    assert sched.stats.lateness_s[-1] == pytest.approx(0.05)


def test_quantiles() -> None:
    q = quantiles_ms([0.001 * k for k in range(1, 101)])
    assert q == {"p50_ms": pytest.approx(50), "p99_ms": pytest.approx(99), "max_ms": 100}
    assert quantiles_ms([])["p99_ms"] is None
