"""The block contract: wiring checked at construction, and every block of every shipped scenario
walked through the contract checker (testbed.contract).

What each test catches: a block reading an entry nobody writes (a typo in a key, a block
reordered before its producer), two blocks writing one entry (a second sensing block), a block
whose declarations drift from what its code does (an undeclared read or write, an output that is
never written), an entry name that is not defined once in testbed.bus, a block firing off its
period.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from testbed import bus as keys
from testbed.assembly import assemble
from testbed.build import load_and_build
from testbed.contract import check_contract
from testbed.scenario import shipped_scenarios
from testbed.sim import Simulation, WiringError


class _Plant:
    inputs = ()
    optional_inputs = ()
    outputs = (keys.AGENTS,)

    def publish(self, t, bus):
        bus[keys.AGENTS] = t

    def advance(self, dt, steps, bus):
        return steps, None


class _Block:
    at_end = False
    period_ticks = 1

    def __init__(self, name, inputs=(), outputs=()):
        self.name, self.inputs, self.outputs = name, tuple(inputs), tuple(outputs)

    def step(self, tick, t, bus):
        for key in self.inputs:
            bus[key]
        for key in self.outputs:
            bus[key] = 1.0


def test_an_input_nobody_writes_fails_at_construction_naming_block_and_entry():
    with pytest.raises(WiringError, match=r"block 'control' reads 'sensed.agents': neither"):
        Simulation(10, 10, _Plant(), [_Block("control", [keys.SENSED_AGENTS], [keys.COMMAND])])


def test_an_input_written_only_by_a_later_block_names_that_block():
    blocks = [_Block("control", [keys.SENSED_AGENTS]), _Block("sensing", [], [keys.SENSED_AGENTS])]
    with pytest.raises(WiringError, match=r"block 'sensing' writes it, but runs after 'control'"):
        Simulation(10, 10, _Plant(), blocks)


def test_two_writers_of_one_entry_fail_naming_both():
    blocks = [_Block("gps", [], [keys.LEADER]), _Block("leader", [], [keys.LEADER])]
    with pytest.raises(WiringError, match=r"block 'gps' and block 'leader' both write 'leader'"):
        Simulation(10, 10, _Plant(), blocks)
    with pytest.raises(WiringError, match=r"the plant and block 'agents' both write 'agents'"):
        Simulation(10, 10, _Plant(), [_Block("agents", [], [keys.AGENTS])])


def test_a_plant_input_nobody_writes_and_a_missing_declaration_fail():
    class Needy(_Plant):
        inputs = (keys.COMMAND,)

    with pytest.raises(WiringError, match=r"the plant reads 'command', which no block writes"):
        Simulation(10, 10, Needy(), [])

    class Bare:
        name, at_end, period_ticks = "bare", False, 1

        def step(self, tick, t, bus):
            return None

    with pytest.raises(WiringError, match=r"block 'bare' declares no outputs"):
        Simulation(10, 10, _Plant(), [Bare()])


def test_the_wired_order_is_accepted_and_the_checker_sees_an_undeclared_read():
    good = [_Block("sensing", [keys.AGENTS], [keys.SENSED_AGENTS]),
            _Block("control", [keys.SENSED_AGENTS], [keys.COMMAND])]  # fmt: skip
    assert check_contract(Simulation(10, 20, _Plant(), good)) == []

    class Sneaky(_Block):
        def step(self, tick, t, bus):
            bus.get(keys.LEADER)  # reads an entry it does not declare
            bus[keys.COMMAND] = 0.0

    problems = check_contract(Simulation(10, 20, _Plant(), [Sneaky("sneaky", [], [keys.COMMAND])]))
    assert problems == ["block 'sneaky' reads 'leader' without declaring it"]


def _cases() -> list[Path]:
    shipped = shipped_scenarios()
    return sorted(shipped.glob("*.yaml")) + sorted((shipped / "regression").glob("*.yaml"))


@pytest.mark.parametrize("path", _cases(), ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_every_block_of_every_shipped_scenario_keeps_the_contract(path):
    built = load_and_build(str(path))
    sim = assemble(built).simulation
    n_ticks = sim.n_ticks
    # 3 s covers every rate; a scenario whose faults start later runs until just after the first
    start = min((f.start_s for f in built.scenario.faults), default=0.0)
    seconds = min(built.scenario.duration_s, max(3.0, start + 1.0))
    problems = check_contract(sim, min(n_ticks, round(seconds * sim.physics_hz)))
    assert problems == [], "\n".join(problems)


def test_an_optional_input_written_later_is_refused():
    reader = _Block("middle_loop")
    reader.optional_inputs = (keys.ESTIMATE_AIRSPEED,)
    blocks = [reader, _Block("sensing", [], [keys.ESTIMATE_AIRSPEED])]
    with pytest.raises(WiringError, match=r"previous tick's value"):
        Simulation(10, 10, _Plant(), blocks)
