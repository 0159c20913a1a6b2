"""The factory of the scenario's faults: the fault block (first in the loop) and ``nan`` wrappers.

What each kind acts on is its row of :data:`testbed.faults.FAULT_KINDS`: kinds that switch a
model get it through the handles the plant and environment factories returned (``gps.receiver``,
``network``, ``fleet``); ``wind`` kinds are already part of the wind model
(:func:`testbed.assembly.environment.wind_block`); ``block`` kinds wrap the named block in a
:class:`~testbed.faults.NanInjector`.
"""

from __future__ import annotations

from typing import Any

from testbed.assembly import Assembly, Parts
from testbed.faults import FAULT_KINDS, FaultBlock, NanInjector, windows
from testbed.sim import Simulation, WiringError


def add_faults(built: Any, parts: Parts) -> Assembly:
    """Build the simulation of ``parts`` with the scenario's faults (none: the parts as they
    are)."""
    sc = built.scenario
    blocks = list(parts.blocks)
    if sc.faults:
        control = sc.period_ticks(sc.rates_hz.control)
        for w in windows(sc.faults, sc.rates_hz.physics, control):
            if "block" in FAULT_KINDS[w.spec.kind].acts_on:
                k = next(k for k, b in enumerate(blocks) if b.name == w.spec.block)
                blocks[k] = NanInjector(blocks[k], w.start_tick)
        h = parts.handles
        block = FaultBlock(
            sc.faults, built.graph.ids, control, sc.rates_hz.physics,
            receiver=h.get("gps.receiver"), network=h.get("network"), fleet=h.get("fleet"),
            scenario=sc,
        )  # fmt: skip
        blocks.insert(0, block)
    sim = Simulation(parts.physics_hz, parts.n_ticks, parts.plant, blocks)
    handles = {**parts.handles, "recorder": parts.recorder}
    for b in blocks:  # every handle a block declares is one the assembly handed out
        missing = [h for h in getattr(b, "handles", ()) if h not in handles]
        if missing:
            raise WiringError(f"block {b.name!r} acts on {missing}, which the assembly does not "
                              f"hand out (it has: {', '.join(sorted(handles))})")  # fmt: skip
    return Assembly(sim, parts.recorder, handles)
