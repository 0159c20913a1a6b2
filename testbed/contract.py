"""The block-contract checker: run a wired simulation with a bus that watches every access.

:func:`check_wiring` (in :mod:`testbed.sim`) checks what blocks *declare*; this checks what they
*do*, the way Gymnasium's ``check_env`` walks an environment through its contract. Over a short
run it records, per block and for the plant, every bus entry read and written, and reports:

- a read of an entry that is neither declared (``inputs``, ``optional_inputs``) nor the block's
  own output;
- a write of an entry not in ``outputs``;
- a declared output never written (an input declared but not read is allowed: blocks that
  share a per-tick estimate, such as the broadcast and sensing blocks, read it once between
  them);
- an entry that is not named in :mod:`testbed.bus` (names are defined once there);
- a block that did not fire on exactly the ticks its period gives (plus the final ``at_end``
  sample);
- a checked output that is not finite while the run still completed.

Used by the tests over every block of every shipped scenario (``tests/test_block_contract.py``).
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

from testbed import bus as keys
from testbed.sim import Simulation, all_finite


class TracingBus(dict):
    """A bus that records which part (block name or ``plant``) reads and writes which entry."""

    def __init__(self) -> None:
        super().__init__()
        self.current = "loop"
        self.reads: dict[str, set[str]] = defaultdict(set)
        self.writes: dict[str, set[str]] = defaultdict(set)

    def __getitem__(self, key: str) -> Any:
        self.reads[self.current].add(key)
        return super().__getitem__(key)

    def get(self, key: str, default: Any = None) -> Any:
        self.reads[self.current].add(key)
        return super().get(key, default)

    def __contains__(self, key: object) -> bool:
        self.reads[self.current].add(str(key))
        return super().__contains__(key)

    def __setitem__(self, key: str, value: Any) -> None:
        self.writes[self.current].add(key)
        super().__setitem__(key, value)

    def setdefault(self, key: str, default: Any = None) -> Any:
        self.writes[self.current].add(key)
        return super().setdefault(key, default)


class _Traced:
    """Wraps a block so the tracing bus knows who is stepping, and logs its firing ticks."""

    def __init__(self, block: Any, bus: TracingBus) -> None:
        self.block = block
        self.bus = bus
        self.name = block.name
        self.period_ticks = block.period_ticks
        self.at_end = block.at_end
        self.inputs = block.inputs
        self.optional_inputs = getattr(block, "optional_inputs", ())
        self.outputs = block.outputs
        self.checked = getattr(block, "checked", ())
        self.ticks: list[int] = []

    def step(self, tick: int, t: float, bus: Any) -> str | None:
        self.bus.current = self.name
        self.ticks.append(tick)
        try:
            return self.block.step(tick, t, bus)
        finally:
            self.bus.current = "loop"  # the loop's own finite checks are not a block's reads


class _TracedPlant:
    def __init__(self, plant: Any, bus: TracingBus) -> None:
        self.plant = plant
        self.bus = bus
        self.inputs = plant.inputs
        self.optional_inputs = getattr(plant, "optional_inputs", ())
        self.outputs = plant.outputs

    def publish(self, t: float, bus: Any) -> str | None:
        self.bus.current = "plant"
        try:
            return self.plant.publish(t, bus)
        finally:
            self.bus.current = "loop"

    def advance(self, dt: float, steps: int, bus: Any) -> tuple[int, str | None]:
        self.bus.current = "plant"
        try:
            return self.plant.advance(dt, steps, bus)
        finally:
            self.bus.current = "loop"


def check_contract(sim: Simulation, n_ticks: int | None = None) -> list[str]:
    """Run ``sim`` (for ``n_ticks`` physics ticks, default its own length) under a tracing bus
    and return every breach of the block contract found (empty: none). The simulation is used
    up: build a fresh one to run it for real."""
    bus = TracingBus()
    traced = [_Traced(b, bus) for b in sim.blocks]
    plant = _TracedPlant(sim.plant, bus)
    run = Simulation(sim.physics_hz, sim.n_ticks if n_ticks is None else n_ticks, plant, traced)
    run.bus = bus
    result = run.run()
    problems: list[str] = []
    parts: list[tuple[str, Any]] = [("plant", plant)] + [(b.name, b) for b in traced]
    for name, part in parts:
        declared_in = set(part.inputs) | set(part.optional_inputs)
        own = set(part.outputs)
        who = "the plant" if name == "plant" else f"block {name!r}"
        for key in sorted(bus.reads[name] - declared_in - own):
            problems.append(f"{who} reads {key!r} without declaring it")
        for key in sorted(bus.writes[name] - own):
            problems.append(f"{who} writes {key!r} without declaring it")
        for key in sorted(own | declared_in):
            if not keys.is_entry(key):
                problems.append(f"{who} names {key!r}, which is not an entry of testbed.bus")
        if result.status == "completed":
            for key in sorted(own - bus.writes[name]):
                problems.append(f"{who} declares output {key!r} but never wrote it")
    end = result.ticks
    for b in traced:
        expected = list(range(0, end, b.period_ticks)) if result.status == "completed" else None
        if expected is not None:
            if b.at_end:
                expected.append(end)
            if b.ticks != expected:
                problems.append(
                    f"block {b.name!r} fired {len(b.ticks)} times, expected {len(expected)} "
                    f"(every {b.period_ticks} ticks{' and at the end' if b.at_end else ''})"
                )
        if result.status == "completed":
            for key in b.checked:
                if key in bus and not all_finite(dict.get(bus, key)):
                    problems.append(f"block {b.name!r}: checked output {key!r} is not finite")
    if result.status not in ("completed",):
        problems.append(f"the run ended {result.status} (stopped by {result.stopped_by})")
    return problems
