"""Real-time pacing of a run (``testbed run --speed K``, ``--realtime`` = K 1): simulated time
tracks K x wall time, for live viewing (``--mavlink-udp`` into a ground station, ``--spawn``).

The pacer sits outside the simulation: it is the loop's progress callback
(:meth:`testbed.sim.Simulation.run` calls it with the ticks just simulated after every plant
advance, i.e. between the firings of the blocks), so the wall clock never reaches a model and a
paced run writes the same bytes as an unpaced one. After ``ticks`` physics ticks in all it
sleeps until ``start + ticks / physics_hz / K`` on a monotonic clock: the schedule is fixed
from the start, so sleeping never accumulates error. When the loop is slower than that (a big
formation at a high K) it does not sleep, says so once (``warn``) and counts how often and by how
much it was behind; it then runs as fast as it can until it is back on its schedule.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable


class Pacer:
    """Sleeps so that ``ticks / physics_hz`` simulated seconds take ``1 / speed`` of that in
    wall time (``speed``: simulated seconds per wall second, > 0).

    ``clock`` (s, monotonic) and ``sleep`` (s) are the wall clock's; a test passes fakes.
    ``tolerance_s``: how far behind its schedule (wall s) the loop may fall before that counts.

    Attributes:
        ticks: physics ticks paced so far.
        slept_s: wall time spent sleeping (s).
        behind: progress calls at which the loop was more than ``tolerance_s`` behind.
        max_lag_s: the largest lag seen (wall s behind the schedule; 0 while never behind).
    """

    def __init__(
        self,
        speed: float,
        physics_hz: float,
        *,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        warn: Callable[[str], None] | None = None,
        tolerance_s: float = 0.1,
    ) -> None:
        if not (isinstance(speed, int | float) and math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed must be a finite number > 0, got {speed!r}")
        if not (math.isfinite(physics_hz) and physics_hz > 0):
            raise ValueError(f"physics_hz must be a finite number > 0, got {physics_hz!r}")
        self.speed = float(speed)
        self.physics_hz = float(physics_hz)
        self.clock = clock
        self.sleep = sleep
        self.warn = warn
        self.tolerance_s = float(tolerance_s)
        self.ticks = 0
        self.slept_s = 0.0
        self.behind = 0
        self.max_lag_s = 0.0
        self._start: float | None = None

    def start(self) -> None:
        """Start the schedule now (the first call starts it if this was not called)."""
        self._start = self.clock()

    def deadline(self, ticks: int) -> float:
        """The wall-clock time (``clock``'s) at which ``ticks`` ticks are due."""
        if self._start is None:
            raise RuntimeError("the pacer has not started")
        return self._start + ticks / self.physics_hz / self.speed

    def __call__(self, ticks: int) -> None:
        """``ticks`` more physics ticks were simulated: wait until they are due."""
        if self._start is None:
            self.start()
        self.ticks += int(ticks)
        due = self.deadline(self.ticks)
        now = self.clock()
        if now < due:
            self.sleep(due - now)
            self.slept_s += due - now
            return
        lag = now - due
        if lag > self.tolerance_s:
            self.behind += 1
            self.max_lag_s = max(self.max_lag_s, lag)
            if self.behind == 1 and self.warn is not None:
                self.warn(
                    f"--speed {self.speed:g}: the simulation cannot keep up (it is {lag:.2f} s "
                    f"behind at {self.ticks / self.physics_hz:.1f} sim s); it runs as fast as it "
                    "can until it is back on time"
                )

    def report(self) -> str | None:
        """One line on how far behind the run fell, or None if it kept to its schedule."""
        if not self.behind:
            return None
        return (f"--speed {self.speed:g}: behind schedule at {self.behind} step(s), at most "
                f"{self.max_lag_s:.2f} s")  # fmt: skip
