"""The assembler of ``plant: unicycle``: the extended unicycle (1)-(3) under the law.

Firing order per control tick: leader, sensing (ideal, or GNSS + network + sensing from
:mod:`testbed.assembly.environment`), control (eqs. (6)-(14)), recorder. The law's speed model is
also the plant's (2).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from testbed.assembly import Parts, recorder_columns
from testbed.assembly.environment import environment_sensing
from testbed.environment.sensing import IdealSensingBlock
from testbed.formation import FormationLaw
from testbed.formation.block import FormationControlBlock
from testbed.leaders import VirtualLeader
from testbed.leaders.blocks import VirtualLeaderBlock
from testbed.plants.unicycle import UnicyclePlant, UnicycleState
from testbed.plants.unicycle_block import UnicyclePlantBlock
from testbed.recorder import Recorder
from testbed.sim import Simulation


def assemble(built: Any, keep_series: bool = True) -> Parts:
    """The parts of a unicycle run of a built scenario."""
    sc = built.scenario
    control = sc.period_ticks(sc.rates_hz.control)
    sensing = None
    handles: dict[str, Any] = {}
    if not sc.environment.ideal_sensing:
        sensing, handles = environment_sensing(built, control, virtual_leader=built.leader)
    return _parts(
        built.law(),
        built.leader,
        UnicycleState(built.q0, built.s0, built.R0),
        built.v,
        sc.rates_hz.physics,
        control,
        sc.n_ticks,
        keep_series,
        sensing,
        handles,
    )


def _parts(
    law: FormationLaw,
    leader: VirtualLeader,
    initial: UnicycleState,
    v: np.ndarray,
    physics_hz: float,
    control_ticks: int,
    n_ticks: int,
    keep_series: bool,
    sensing: list | None,
    handles: dict[str, Any],
) -> Parts:
    gains = law.gains
    plant = UnicyclePlant(initial, v, gains.f_per_s, gains.g_per_s)
    head = [
        VirtualLeaderBlock(leader, control_ticks),
        *(sensing or [IdealSensingBlock(law.graph, control_ticks)]),
        FormationControlBlock(law, control_ticks),
    ]
    recorder = Recorder(law.d, control_ticks, n_ticks // control_ticks + 1, physics_hz,
                        keep_series, columns=recorder_columns(head))  # fmt: skip
    return Parts(physics_hz, n_ticks, UnicyclePlantBlock(plant), [*head, recorder], recorder,
                 handles)  # fmt: skip


def unicycle_simulation(
    law: FormationLaw,
    leader: VirtualLeader,
    initial: UnicycleState,
    v: np.ndarray,
    physics_hz: float,
    control_ticks: int,
    n_ticks: int,
    keep_series: bool = True,
    sensing: list | None = None,
) -> tuple[Simulation, Recorder]:
    """The unicycle loop from its parts, without a scenario (tests and benchmarks of the law).
    ``sensing`` replaces the ideal sensing block (see :func:`environment_sensing`)."""
    p = _parts(law, leader, initial, v, physics_hz, control_ticks, n_ticks, keep_series,
               sensing, {})  # fmt: skip
    return Simulation(p.physics_hz, p.n_ticks, p.plant, p.blocks), p.recorder
