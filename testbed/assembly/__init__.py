"""Scenario -> simulation: the one place a run is wired together.

:func:`assemble` picks the plant kind's assembler from :data:`registry.PLANTS`, which builds the
plant and the blocks of its subsystems (leader, environment and sensing, control, middle loop,
autopilot, recorder) with one factory each; the scenario's faults are added last
(:mod:`testbed.assembly.faults`, kinds in :data:`testbed.faults.FAULT_KINDS`). The result is a
:class:`testbed.sim.Simulation` whose wiring has been checked, the recorder, and the handles: the
model objects blocks act on outside the bus (the fleet, the GNSS receivers, the network), named
as the blocks' ``handles`` name them. See docs/architecture.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from testbed import bus as keys
from testbed.assembly.registry import PLANTS, PlantKind, plant_kind

__all__ = ["PLANTS", "Assembly", "Parts", "PlantKind", "assemble", "plant_kind", "recorder_columns"]


@dataclass
class Parts:
    """What a plant assembler returns: the loop's parts before faults are added (in firing
    order), the recorder among the blocks, and the handles (name -> model object)."""

    physics_hz: float
    n_ticks: int
    plant: Any
    blocks: list[Any]
    recorder: Any
    handles: dict[str, Any] = field(default_factory=dict)


@dataclass
class Assembly:
    """A wired run: the simulation, its recorder and the handles (name -> model object)."""

    simulation: Any  # testbed.sim.Simulation
    recorder: Any  # testbed.recorder.Recorder
    handles: dict[str, Any] = field(default_factory=dict)


def recorder_columns(blocks: list) -> tuple[str, ...]:
    """The ``columns.<block>`` entries the blocks write, in firing order (for the recorder)."""
    return tuple(
        k for b in blocks for k in getattr(b, "outputs", ()) if k.startswith(keys.COLUMNS_PREFIX)
    )


def assemble(built: Any, keep_series: bool = True) -> Assembly:
    """Wire the run of a built scenario (:class:`testbed.build.Built`): plant, blocks, faults."""
    from testbed.assembly.faults import add_faults

    parts = plant_kind(built.scenario.plant).assemble()(built, keep_series)
    return add_faults(built, parts)
