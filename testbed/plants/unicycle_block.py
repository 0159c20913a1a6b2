"""The unicycle plant in the lockstep loop (:mod:`testbed.sim`): publish states, advance under
the held commands (bus entries in :mod:`testbed.bus`)."""

from __future__ import annotations

import numpy as np

from testbed import bus as keys
from testbed.formation import AgentStates
from testbed.plants.unicycle import UnicyclePlant
from testbed.sim import Bus


class UnicyclePlantBlock:
    """Adapts :class:`UnicyclePlant` to the loop: publish states, advance under held commands."""

    inputs = (keys.COMMAND,)
    outputs = (keys.AGENTS,)

    def __init__(self, plant: UnicyclePlant) -> None:
        self.plant = plant

    def publish(self, t: float, bus: Bus) -> str | None:
        st = self.plant.state
        bus[keys.AGENTS] = AgentStates(
            q=st.q, q_dot=self.plant.q_dot, s=st.s, R=st.R, v=self.plant.v
        )
        if not (np.isfinite(st.q).all() and np.isfinite(st.s).all()):
            return "diverged"
        return None

    def advance(self, dt: float, steps: int, bus: Bus) -> tuple[int, str | None]:
        u, Omega = bus[keys.COMMAND]
        self.plant.advance(dt, steps, u, Omega)
        return steps, None  # a non-finite state is caught when it is next published
