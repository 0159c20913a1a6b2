"""The companion's clock and scheduler: vehicle time from the wall clock, and control periods
on it.

Time mapping. The controllers run on *vehicle time*: the ``time_boot_ms`` the vehicles stamp
on their telemetry (for ``testbed vehicles``, the simulated time of its lockstep loop, shared
by every vehicle it serves; for ArduPlane, its boot clock). Between messages the companion
extrapolates with the monotonic wall clock scaled by ``speed`` (K simulated seconds per wall
second, ``--speed K`` as the vehicle server's):

    t_vehicle(w) = K * w + c,    c = max over the last ``window_s`` of (t_msg - K * w_receipt)

where w is :func:`time.monotonic` (s). Every message arrives after it was stamped, so each
``t_msg - K * w_receipt`` is the offset minus that message's delay (scaled by K); the largest
in the window is the least delayed. The window lets ``c`` follow a server that falls behind its
pace (its time then runs slower than K x wall time); and the time is never more than
``lead_s`` ahead of the newest stamp, so a vehicle that slows down or stalls (a loaded machine,
a paused SITL) holds the companion's time too, instead of making every state look old. The
clock never runs backwards: a smaller estimate only holds the time until it catches up.

The scheduler puts control period k at vehicle time ``t_0 + k T`` and sleeps (while the caller
polls its links) until the clock reaches it; a period found already past by more than one
period is skipped and counted as an overrun, never run in a burst. Lateness (vehicle time at
wake-up minus the period's, as wall ms) and the period error (each actual wall period minus
the nominal T / K) are kept for the figures. While it waits, the vehicles' silence
(:meth:`VehicleClock.silence_s`: K x the wall time since the newest stamp) is the caller's to
watch: a vehicle that stops sending holds the clock, and only the silence tells.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field


class VehicleClock:
    """Vehicle time (s) from the monotonic wall clock and the vehicles' time stamps."""

    def __init__(
        self,
        speed: float = 1.0,
        window_s: float = 2.0,
        lead_s: float = 0.25,
        monotonic: Callable[[], float] = time.monotonic,
    ) -> None:
        """``speed``: vehicle seconds per wall second (> 0); ``window_s``: wall seconds of
        observations kept for the offset; ``lead_s``: how far (vehicle s) the time may run
        ahead of the newest stamp."""
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed must be > 0, got {speed}")
        self.speed = float(speed)
        self.window_s = float(window_s)
        self.lead_s = float(lead_s)
        self.monotonic = monotonic
        self._obs: deque[tuple[float, float]] = deque()  # (wall receipt s, offset s)
        self._offset: float | None = None
        self._last = -math.inf
        self._newest = -math.inf  # the newest stamp (vehicle s)
        self._newest_wall = -math.inf  # and when it arrived (wall s)
        self._pace: deque[tuple[float, float]] = deque()  # (wall s, newest stamp s), 5 s

    @property
    def synced(self) -> bool:
        """True once a time stamp has been observed."""
        return self._offset is not None

    def observe(self, t_vehicle_s: float, wall_s: float | None = None) -> None:
        """A message stamped ``t_vehicle_s`` (s) arrived at wall time ``wall_s`` (default now)."""
        w = self.monotonic() if wall_s is None else wall_s
        if t_vehicle_s > self._newest:
            self._newest, self._newest_wall = t_vehicle_s, w
            pace = self._pace
            if not pace or w - pace[-1][0] >= 0.1:
                pace.append((w, t_vehicle_s))
                while len(pace) > 2 and pace[1][0] < w - 5.0:
                    pace.popleft()
        offset = t_vehicle_s - self.speed * w
        obs = self._obs
        while obs and obs[-1][1] <= offset:  # a monotone deque: the window's max is obs[0]
            obs.pop()
        obs.append((w, offset))
        while obs[0][0] < w - self.window_s and len(obs) > 1:
            obs.popleft()
        self._offset = obs[0][1]

    def offset(self) -> float:
        """c (s): vehicle time minus K x wall time; RuntimeError before any observation."""
        if self._offset is None:
            raise RuntimeError("the clock has not seen a vehicle time stamp yet")
        return self._offset

    def now(self) -> float:
        """Vehicle time now (s), never less than a time returned before, at most ``lead_s``
        ahead of the newest stamp."""
        t = min(self.speed * self.monotonic() + self.offset(), self._newest + self.lead_s)
        if t < self._last:
            return self._last
        self._last = t
        return t

    def pace(self) -> float:
        """The vehicles' recent pace: vehicle seconds per wall second over the last 5 s of
        stamps, at most ``speed`` (``speed`` until there are two)."""
        pace = self._pace
        if len(pace) < 2 or pace[-1][0] <= pace[0][0]:
            return self.speed
        rate = (pace[-1][1] - pace[0][1]) / (pace[-1][0] - pace[0][0])
        return min(max(rate, 0.0), self.speed)

    def silence_s(self) -> float:
        """The vehicle time (s) that has gone by without a stamp, had the vehicles kept their
        recent :meth:`pace`: the wall time since the newest stamp x the pace."""
        return self.pace() * (self.monotonic() - self._newest_wall)


def quantiles_ms(values_s: list[float]) -> dict[str, float | None]:
    """p50, p99 and max (ms) of ``values_s`` (s); None for each when there are none."""
    if not values_s:
        return {"p50_ms": None, "p99_ms": None, "max_ms": None}
    ordered = sorted(values_s)

    def q(p: float) -> float:  # nearest rank
        return 1000.0 * ordered[min(len(ordered) - 1, max(0, math.ceil(p * len(ordered)) - 1))]

    return {"p50_ms": q(0.50), "p99_ms": q(0.99), "max_ms": 1000.0 * ordered[-1]}


@dataclass
class LoopStats:
    """What the scheduler saw: periods run, overruns (periods skipped because their deadline
    had passed), lateness of each wake-up and error of each wall period (s)."""

    periods: int = 0
    overruns: int = 0
    lateness_s: list[float] = field(default_factory=list)
    period_error_s: list[float] = field(default_factory=list)

    def figures(self) -> dict:
        """The figures printed at the end: counts and p50/p99/max (ms) of |period error| and
        of lateness."""
        return {
            "periods": self.periods,
            "overruns": self.overruns,
            "period_error": quantiles_ms([abs(e) for e in self.period_error_s]),
            "lateness": quantiles_ms(self.lateness_s),
        }


class Scheduler:
    """Control periods of ``period_s`` (vehicle time) on a :class:`VehicleClock`."""

    def __init__(self, clock: VehicleClock, period_s: float, t0_s: float) -> None:
        """The first period is at vehicle time ``t0_s`` (s)."""
        self.clock = clock
        self.period_s = float(period_s)
        self.t0_s = float(t0_s)
        self.k = 0  # index of the next period
        self.stats = LoopStats()
        self._last_wake: float | None = None

    @property
    def next_time(self) -> float:
        """Vehicle time (s) of the next period."""
        return self.t0_s + self.k * self.period_s

    def wait(self, idle: Callable[[float], None]) -> tuple[int, float]:
        """Sleep until the next period, calling ``idle(timeout_s)`` (which polls the links and
        returns within the timeout) meanwhile; return (period index, its vehicle time, s).

        Periods already past by more than one period are skipped (overruns)."""
        clock = self.clock
        speed = clock.speed
        while True:
            remaining = (self.next_time - clock.now()) / speed  # wall s
            if remaining <= 1e-6:  # (a microsecond: below the resolution of any sleep)
                break
            idle(remaining)
        wake = clock.monotonic()
        behind = clock.now() - self.next_time  # vehicle s
        if behind > self.period_s:  # one or more whole periods missed: skip them
            missed = int(behind // self.period_s)
            self.k += missed
            self.stats.overruns += missed
            behind -= missed * self.period_s
        wall_period = self.period_s / speed
        self.stats.lateness_s.append(max(behind, 0.0) / speed)
        if self._last_wake is not None:
            self.stats.period_error_s.append((wake - self._last_wake) - wall_period)
        self._last_wake = wake
        k, t = self.k, self.next_time
        self.k += 1
        self.stats.periods += 1
        return k, t
