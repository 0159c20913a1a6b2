"""The law (6)-(14) in the lockstep loop (:mod:`testbed.sim`): the one module of
:mod:`testbed.formation` that knows the block contract (bus entries in :mod:`testbed.bus`)."""

from __future__ import annotations

from testbed import bus as keys
from testbed.formation.law import FormationLaw
from testbed.sim import Bus


class FormationControlBlock:
    """Evaluates the law (6)-(14) at the control rate and holds (u, Omega) for the plant."""

    name = "control"
    at_end = False
    inputs = (keys.SENSED_AGENTS, keys.SENSED_NEIGHBOURS, keys.SENSED_LEADER)
    outputs = (keys.LAW, keys.COMMAND, keys.LAW_SETPOINTS)
    # what the plant and the middle loop use (zeta has NaN rows by design where alpha_i = 0)
    checked = (keys.COMMAND, keys.LAW_SETPOINTS)

    def __init__(self, law: FormationLaw, period_ticks: int) -> None:
        self.law = law
        self.period_ticks = period_ticks

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        out = self.law.evaluate(
            bus[keys.SENSED_AGENTS], bus[keys.SENSED_NEIGHBOURS], bus[keys.SENSED_LEADER]
        )
        bus[keys.LAW] = out
        bus[keys.COMMAND] = (out.u, out.Omega)
        bus[keys.LAW_SETPOINTS] = (out.p_d, out.p_d_dot, out.s_d)
        return None  # non-finite outputs: the loop's check of ``outputs`` ends the run
