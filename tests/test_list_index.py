"""One reading of list entries in override paths (``--set`` and sweep paths): an index (negative
ones from the end, as in Python) or an agent id, returned as an index >= 0."""

from __future__ import annotations

import copy

import pytest

from testbed.batch.sweep import BaseScenario, expand, load_sweep
from testbed.errors import ScenarioError
from testbed.scenario import apply_override, list_index, read_scenario, shipped_scenarios

AGENTS = [{"id": "uav1"}, {"id": "uav2"}, {"id": "uav3"}]


@pytest.mark.parametrize(
    ("part", "index"),
    [("0", 0), ("2", 2), ("-1", 2), ("-3", 0), ("uav2", 1), ("3", None), ("-4", None),
     ("uav9", None), ("--1", None), ("-", None), ("１", None), ("+1", None)],
)  # fmt: skip
def test_list_index(part, index):
    assert list_index(AGENTS, part) == index


def test_negative_index_in_set_addresses_the_last_agent():
    path = shipped_scenarios() / "unicycle_m3.yaml"
    by_index = read_scenario(path, ["agents.-1.alpha=0"])[0]
    by_id = read_scenario(path, [f"agents.{by_index.agents[-1].id}.alpha=0"])[0]
    assert by_index == by_id and by_index.agents[-1].alpha == (0.0,)
    data = {"agents": copy.deepcopy(AGENTS)}
    apply_override(data, "agents.-1.alpha=3")
    assert data["agents"][2] == {"id": "uav3", "alpha": 3}
    for bad in ("agents.-4.alpha=0", "agents.--1.alpha=0"):
        with pytest.raises(ScenarioError, match="no list entry"):
            read_scenario(path, [bad])


def test_sweep_paths_read_negative_indices_alike(tmp_path):
    base = BaseScenario.read("unicycle_m3", [])
    assert base.loc_of("agents.-1.alpha") == "agents[1].alpha"  # the form errors use
    sweep = tmp_path / "neg.yaml"
    sweep.write_text("grid:\n  agents.-1.alpha: [-5]\n")
    with pytest.raises(ScenarioError) as info:
        expand(["unicycle_m3"], load_sweep(sweep), None)
    assert info.value.source == str(sweep)  # attributed to the swept value, not the scenario
    assert "is not valid for unicycle_m3" in str(info.value)
