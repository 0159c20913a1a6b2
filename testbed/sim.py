"""The lockstep, multi-rate loop: the one place where simulated time advances.

Time is an integer tick count at the physics rate; t = tick / physics_hz is computed afresh each
tick (never accumulated). A block fires on ticks that are multiples of its period (a whole number
of ticks, checked when built), so a block at rate r fires exactly duration * r times, at
t = 0, 1/r, ..., duration - 1/r; its outputs are held on the bus until it fires again. Blocks with
``at_end`` fire once more at t = duration (recorders sample the final state).

The block contract (checked by :func:`check_wiring` when a simulation is built): a block names
the bus entries (:mod:`testbed.bus`) it reads in ``inputs`` (and ``optional_inputs``, read when
present) and every entry it writes in ``outputs``; the plant names what ``publish`` writes in
``outputs`` and what ``advance`` reads in ``inputs``/``optional_inputs``. Every input must be
written by the plant or by a block earlier in the block list (which fires earlier in the tick, or
held from an earlier tick); no entry has two writers. A block that acts on a model outside the
bus (a fault switching a receiver off, the wind writing FDM properties) names that object in
``handles`` (``optional_handles``: used when the run has it); the assembly hands it over and
checks that it did (:func:`testbed.assembly.faults.add_faults`), and nothing else reaches into
another block. A block
that contributes to the run's summary does so through its own ``report(record)`` (see
:class:`Report`); nothing looks blocks up by type after a run. A block with ``sink = True``
(telemetry) only reads and is left out of the summary's block counts.

Numerical faults: the entries a block lists in ``checked`` (a subset of its outputs) are checked
after every step (arrays, numbers, tuples, lists and dataclasses of them, recursively) and end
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
    """A sampled block: state of its own, inputs and outputs through the bus (module doc)."""

    name: str
    period_ticks: int
    at_end: bool
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        """Fire at tick (time t, s). Return None, or a run status that ends the run."""


class Plant(Protocol):
    """The continuous part, advanced every physics tick."""

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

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


def _gather(value: Any, arrays: list[np.ndarray]) -> bool:
    """Append the float and complex arrays in ``value`` (recursively, as :func:`all_finite`
    walks it) to ``arrays``; False as soon as a float number in it is not finite."""
    cls = type(value)
    if cls is np.ndarray:  # the common cases first, by exact type
        if value.dtype.kind in "fc":
            arrays.append(value)
        return True
    if cls is float:
        return math.isfinite(value)
    if cls in _LEAVES:
        return True
    fields = _FIELDS.get(cls)
    if fields is not None:  # a dataclass seen before
        for name in fields:
            if not _gather(getattr(value, name), arrays):
                return False
        return True
    if cls is tuple or cls is list:
        for v in value:
            if not _gather(v, arrays):
                return False
        return True
    if isinstance(value, np.ndarray):  # a subclass (masked, matrix): tested as it defines
        return value.dtype.kind not in "fc" or bool(np.isfinite(value).all())
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, tuple | list):
        return all(_gather(v, arrays) for v in value)
    if isinstance(value, dict):
        return all(_gather(v, arrays) for v in value.values())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        _FIELDS[cls] = tuple(f.name for f in dataclasses.fields(value))
        return _gather(value, arrays)
    return True


_FIELDS: dict[type, tuple[str, ...]] = {}
"""The field names of each dataclass :func:`_gather` has met."""
_LEAVES = frozenset((bytes, bytearray, str, int, bool, type(None)))
"""Types that hold no float (checked by exact type: a subclass takes the general path)."""


def _arrays_finite(arrays: list[np.ndarray]) -> bool:
    """True when every element of every array is finite: one ``isfinite`` over all of them
    (raises no floating-point warning, unlike a sum that would overflow or meet inf - inf)."""
    if not arrays:
        return True
    flat = arrays[0] if len(arrays) == 1 else np.concatenate([a.ravel() for a in arrays])
    return np.count_nonzero(np.isfinite(flat)) == flat.size


def all_finite(value: Any) -> bool:
    """True when every number in ``value`` is finite: float arrays and numbers, and tuples,
    lists, dicts and dataclasses of them, recursively (anything else, e.g. bytes, passes)."""
    arrays: list[np.ndarray] = []
    return _gather(value, arrays) and _arrays_finite(arrays)


def checked_finite(bus: Bus, keys: tuple[str, ...]) -> bool:
    """:func:`all_finite` of every entry ``keys`` of the bus (a missing entry passes): the loop's
    check of a block's ``checked`` outputs, all its arrays tested together."""
    arrays: list[np.ndarray] = []
    append = arrays.append
    for k in keys:
        value = bus.get(k)
        fields = _FIELDS.get(type(value))
        if fields is None:
            if not _gather(value, arrays):
                return False
            continue
        for name in fields:  # a dataclass seen before (most outputs): its arrays, inline
            field_value = getattr(value, name)
            if type(field_value) is np.ndarray:
                if field_value.dtype.kind in "fc":
                    append(field_value)
            elif not _gather(field_value, arrays):
                return False
    return _arrays_finite(arrays)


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


@dataclass
class Report:
    """What a block (or the plant) adds to the run's summary after the run.

    ``section``: the summary entry it fills (``network``, ``failed``, ``faults``...), whose place in
    the summary is fixed by the summariser; ``value``: that entry (None: leave it out);
    ``agents``: per agent index, fields merged into that agent's row, in order."""

    section: str
    value: Any = None
    agents: dict[int, dict[str, Any]] = field(default_factory=dict)


class WiringError(ValueError):
    """A block or plant whose declared inputs and outputs do not fit the others'."""


def _declared(part: Any, attr: str, who: str, required: bool = True) -> tuple[str, ...]:
    if not hasattr(part, attr):
        if required:
            raise WiringError(f"{who} declares no {attr} (the block contract, testbed.sim)")
        return ()
    value = getattr(part, attr)
    if isinstance(value, str) or not all(isinstance(k, str) for k in value):
        raise WiringError(f"{who}: {attr} must be a tuple of bus entry names, not {value!r}")
    return tuple(value)


def check_wiring(plant: Plant, blocks: Sequence[Block]) -> dict[str, str]:
    """Check the block contract over a plant and its blocks in firing order; return the writer
    of every entry (``"plant"`` or a block name).

    Raises :class:`WiringError` naming the block and the entry when an input is written by nobody
    (or only by a block that comes later), when two blocks write one entry, when a checked entry
    is not an output, or when the plant reads an entry no block writes."""
    writer: dict[str, str] = {}
    for key in _declared(plant, "outputs", "the plant"):
        writer[key] = "plant"
    later: dict[str, str] = {}
    names = [b.name for b in blocks]
    for b in blocks:
        for key in _declared(b, "outputs", f"block {b.name!r}"):
            later.setdefault(key, b.name)
    for k, b in enumerate(blocks):
        who = f"block {b.name!r}"
        if b.name in names[:k]:
            raise WiringError(f"two blocks are named {b.name!r}: block names must be unique")
        outputs = _declared(b, "outputs", who)
        for key in _declared(b, "optional_inputs", who, required=False):
            if key not in writer and key in later and later[key] != b.name:
                raise WiringError(
                    f"{who} reads {key!r} (optional), which block {later[key]!r} writes after it:"
                    " it would see the previous tick's value"
                )
        for key in _declared(b, "inputs", who):
            if key not in writer:
                where = (
                    f"block {later[key]!r} writes it, but runs after {b.name!r}"
                    if key in later
                    else "neither the plant nor any block writes it"
                )
                raise WiringError(f"{who} reads {key!r}: {where}")
        for key in outputs:
            if key in writer:
                first = writer[key]
                first = "the plant" if first == "plant" else f"block {first!r}"
                raise WiringError(f"{first} and {who} both write {key!r}")
            writer[key] = b.name
        for key in _declared(b, "checked", who, required=False):
            if key not in outputs:
                raise WiringError(f"{who} checks {key!r}, which is not one of its outputs")
    for key in _declared(plant, "inputs", "the plant"):
        if key not in writer:
            raise WiringError(f"the plant reads {key!r}, which no block writes")
    return writer


class Simulation:
    """Run a plant and blocks in lockstep for n_ticks physics ticks (wiring checked here)."""

    def __init__(
        self, physics_hz: float, n_ticks: int, plant: Plant, blocks: Sequence[Block]
    ) -> None:
        self.physics_hz = float(physics_hz)
        self.dt = 1.0 / self.physics_hz
        self.n_ticks = int(n_ticks)
        self.plant = plant
        self.blocks = list(blocks)
        self.writers = check_wiring(plant, self.blocks)
        self.bus: Bus = {}

    def add(self, block: Block) -> None:
        """Append a block after the others (a sink such as telemetry), checking its wiring."""
        self.writers = check_wiring(self.plant, [*self.blocks, block])
        self.blocks.append(block)

    def reports(self, record: Any) -> list[Report]:
        """The reports of the plant and every block that has ``report(record)`` (after a run),
        in the order plant, then blocks; ``record`` is the run's recorder."""
        parts = [self.plant, *self.blocks]
        out = [p.report(record) for p in parts if callable(getattr(p, "report", None))]
        return [r for r in out if r is not None]

    def run(self, progress: Callable[[int], None] | None = None) -> RunResult:
        """Run to the end or to the first non-None status. ``progress(ticks)`` is called after
        each plant advance with the number of ticks just simulated."""
        counts = {b.name: 0 for b in self.blocks}
        bus, plant, blocks = self.bus, self.plant, self.blocks
        schedule = [(b, b.name, b.period_ticks, tuple(getattr(b, "checked", ()))) for b in blocks]
        periods = sorted(set(b.period_ticks for b in blocks))  # the next tick any block fires
        status = "completed"
        stopped_by: str | None = None
        tick = 0
        while tick < self.n_ticks:
            t = tick / self.physics_hz
            stop = plant.publish(t, bus)
            if stop is not None:
                stopped_by = "plant"
            else:
                for b, name, period, keys in schedule:
                    if tick % period == 0:
                        counts[name] += 1
                        stop = b.step(tick, t, bus)
                        if stop is None and keys and not checked_finite(bus, keys):
                            stop = "diverged"
                        if stop is not None:
                            stopped_by = name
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
