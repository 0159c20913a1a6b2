"""The lockstep, multi-rate loop: the one place where simulated time advances.

Time is an integer tick count at the physics rate; t = tick / physics_hz is computed afresh each
tick (never accumulated). A block fires on ticks that are multiples of its period (a whole number
of ticks, checked when built), so a block at rate r fires exactly duration * r times, at
t = 0, 1/r, ..., duration - 1/r; its outputs are held on the bus until it fires again. Blocks with
``at_end`` fire once more at t = duration (recorders sample the final state).

Numerical faults: a block may name the bus keys it writes in ``outputs``; after every step the
loop checks them (arrays, numbers, tuples, lists and dataclasses of them, recursively) and ends
the run with status ``diverged`` on that very tick when any value is NaN or infinite, naming the
block in :attr:`RunResult.stopped_by`. Blocks that fire after it in that tick do not run; blocks
with ``at_end`` (the recorder) still take their final sample, so the data up to that moment are
kept.

Order within a tick where any block fires: plant.publish (the state at t), then the due blocks in
the order given. Then the plant is advanced, with whatever the blocks left on the bus, over the
whole stretch of ticks until the next tick where a block fires: physics still steps at the
physics rate inside ``advance``, but nothing is published between block updates that no block
would read.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

Bus = dict[str, Any]


class Block(Protocol):
    """A sampled block: state of its own, inputs and outputs through the bus."""

    name: str
    period_ticks: int
    at_end: bool

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        """Fire at tick (time t, s). Return None, or a run status that ends the run."""


class Plant(Protocol):
    """The continuous part, advanced every physics tick."""

    def publish(self, t: float, bus: Bus) -> str | None:
        """Put the state at time t on the bus; return a status (e.g. 'diverged') to stop."""

    def advance(self, dt: float, steps: int, bus: Bus) -> tuple[int, str | None]:
        """Take up to ``steps`` physics steps of dt (s) with the held commands on the bus.

        Returns (steps taken, None), or (steps taken, status) when a step ends the run
        ('diverged', 'crashed', ...), so the loop knows the exact tick it ended on."""


@dataclass
class RunResult:
    """How the loop ended. ``status`` is 'completed' or the first status a block raised."""

    status: str
    ticks: int
    sim_time_s: float
    fire_counts: dict[str, int] = field(default_factory=dict)
    stopped_by: str | None = None  # the block (or "plant") whose status ended the run


def all_finite(value: Any) -> bool:
    """True when every number in ``value`` is finite: float arrays and numbers, and tuples,
    lists, dicts and dataclasses of them, recursively (anything else, e.g. bytes, passes)."""
    if isinstance(value, np.ndarray):
        return value.dtype.kind not in "fc" or bool(np.isfinite(value).all())
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, tuple | list):
        return all(all_finite(v) for v in value)
    if isinstance(value, dict):
        return all(all_finite(v) for v in value.values())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return all(all_finite(getattr(value, f.name)) for f in dataclasses.fields(value))
    return True


def nan_like(value: Any) -> Any:
    """``value`` with every float replaced by NaN (same types and shapes): a numerical fault."""
    if isinstance(value, np.ndarray):
        return np.full(value.shape, np.nan) if value.dtype.kind in "fc" else value
    if isinstance(value, float):
        return math.nan
    if isinstance(value, tuple | list):
        return type(value)(nan_like(v) for v in value)
    if isinstance(value, dict):
        return {k: nan_like(v) for k, v in value.items()}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.replace(
            value, **{f.name: nan_like(getattr(value, f.name)) for f in dataclasses.fields(value)}
        )
    return value


def period_in_ticks(physics_hz: float, rate_hz: float) -> int:
    """The period of a block at rate_hz in physics ticks; ValueError if it does not divide."""
    ratio = physics_hz / rate_hz
    if not math.isfinite(ratio):
        raise ValueError(f"{rate_hz:g} Hz does not divide the physics rate {physics_hz:g} Hz")
    k = round(ratio)
    if k < 1 or abs(ratio - k) > 1e-9:
        raise ValueError(f"{rate_hz:g} Hz does not divide the physics rate {physics_hz:g} Hz")
    return k


class Simulation:
    """Run a plant and blocks in lockstep for n_ticks physics ticks."""

    def __init__(
        self, physics_hz: float, n_ticks: int, plant: Plant, blocks: Sequence[Block]
    ) -> None:
        self.physics_hz = float(physics_hz)
        self.dt = 1.0 / self.physics_hz
        self.n_ticks = int(n_ticks)
        self.plant = plant
        self.blocks = list(blocks)
        self.bus: Bus = {}

    def run(self, progress: Callable[[int], None] | None = None) -> RunResult:
        """Run to the end or to the first non-None status. ``progress(ticks)`` is called after
        each plant advance with the number of ticks just simulated."""
        counts = {b.name: 0 for b in self.blocks}
        bus, plant, blocks = self.bus, self.plant, self.blocks
        periods = [b.period_ticks for b in blocks]
        outputs = [tuple(getattr(b, "outputs", ())) for b in blocks]
        status = "completed"
        stopped_by: str | None = None
        tick = 0
        while tick < self.n_ticks:
            t = tick / self.physics_hz
            stop = plant.publish(t, bus)
            if stop is not None:
                stopped_by = "plant"
            else:
                for b, keys in zip(blocks, outputs, strict=True):
                    if tick % b.period_ticks == 0:
                        counts[b.name] += 1
                        stop = b.step(tick, t, bus)
                        if stop is None and keys and not all(all_finite(bus.get(k)) for k in keys):
                            stop = "diverged"
                        if stop is not None:
                            stopped_by = b.name
                            break
            if stop is not None:
                status = stop
                break
            nxt = min([(tick // p + 1) * p for p in periods] + [self.n_ticks])
            done, stop = plant.advance(self.dt, nxt - tick, bus)
            if progress is not None:
                progress(done)
            tick += done
            if stop is not None:
                status, stopped_by = stop, "plant"
                break
        # Final sample at the end time (or at the tick where the run stopped).
        t = tick / self.physics_hz
        if status == "completed":
            stop = plant.publish(t, bus)
            if stop is not None:
                status, stopped_by = stop, "plant"
        for b in blocks:
            if b.at_end:
                counts[b.name] += 1
                b.step(tick, t, bus)
        return RunResult(status, tick, t, counts, stopped_by)
