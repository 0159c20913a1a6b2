"""The registry of plant kinds: one row per ``plant:`` value of a scenario.

Each row says what the kind is (does it fly JSBSim aircraft, which dimensions it takes, which of
its blocks a ``nan`` fault may corrupt) and names its assembler, the function that wires a run of
that kind (imported only when a run is assembled, so reading and validating a scenario stays
light). Adding a plant kind is one row here and its assembler module beside this one; nothing else
in the package tests a plant's name (see docs/architecture.md).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class PlantKind:
    """One plant kind.

    Attributes:
        name: the scenario's ``plant`` value.
        assembler: ``module:function`` of its assembler, ``(built, keep_series) -> Parts``.
        aircraft: True when it flies JSBSim aircraft (air, airspeed sensors, actuator faults,
            MAVLink tlogs, attitude plots); False for the ideal unicycle.
        dimension: the only dimension m it takes, or None for any m >= 2.
        nan_blocks: the blocks with checked outputs that a ``nan`` fault may name.
        description: one line for listings and errors.
    """

    name: str
    assembler: str
    aircraft: bool
    dimension: int | None
    nan_blocks: tuple[str, ...]
    description: str

    def assemble(self) -> Callable[..., Any]:
        """The assembler function (imported now)."""
        module, _, function = self.assembler.partition(":")
        return getattr(importlib.import_module(module), function)


PLANTS: dict[str, PlantKind] = {
    "unicycle": PlantKind(
        "unicycle", "testbed.assembly.unicycle:assemble", aircraft=False, dimension=None,
        nan_blocks=("leader", "sensing", "control"),
        description="the extended unicycle (1)-(3) on SO(m): the law without aircraft dynamics",
    ),
    "jsbsim": PlantKind(
        "jsbsim", "testbed.assembly.aircraft:assemble", aircraft=True, dimension=3,
        nan_blocks=("leader", "agents", "sensing", "control", "middle_loop", "fbwa"),
        description="JSBSim aircraft under the FBWA autopilot and the Sec. VI middle loop",
    ),
}  # fmt: skip
"""Every plant kind, by the scenario's ``plant`` value."""


def plant_kind(name: str) -> PlantKind:
    """The registry row of ``name`` (KeyError naming the known kinds)."""
    try:
        return PLANTS[name]
    except KeyError:
        raise KeyError(f"unknown plant {name!r} (known: {', '.join(PLANTS)})") from None
