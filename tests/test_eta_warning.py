"""eta on an aircraft run: a one-line warning (exit 0), silenced by ``warnings.ignore``.

On the jsbsim plant the Sec. VI middle loop steers by the course of p_d and never reads Omega
of (14), the one place eta enters the law: a 30 s paper run with eta 0.0003 and with 0.3 writes
byte-identical ``timeseries.parquet`` files (and tlogs). So setting eta there warns
(``unused_eta``, :func:`testbed.build.unused_eta_warning`), naming the field; leaving it out, or
writing its default (the shipped scenarios and every run directory's ``scenario.yaml`` do), does
not, and neither does the unicycle plant, where eta steers (14).

Builds only (no flight): well under a second in all.
"""

from __future__ import annotations

import pytest
import yaml

from testbed.build import load_and_build
from testbed.cli import main
from testbed.scenario import WARNING_IDS, load_scenario, shipped_scenarios

PAPER = shipped_scenarios() / "paper_2019_rectangle.yaml"  # plant jsbsim, formation.eta 0.0003
M3 = shipped_scenarios() / "unicycle_m3.yaml"
REASON = "has no effect on plant jsbsim: the Sec. VI middle loop steers by course"


def eta_warnings(path, overrides=()) -> list[str]:
    return [w for w in load_and_build(str(path), list(overrides)).warnings if "eq. (14)" in w]


def test_formation_eta_on_an_aircraft_run_warns_naming_the_file_and_field(capsys):
    capsys.readouterr()
    code = main(["validate", str(PAPER), "--set", "formation.eta=0.3"])
    err = capsys.readouterr().err
    assert code == 0
    [line] = [x for x in err.splitlines() if "eq. (14)" in x]
    assert line == (
        f"warning: {PAPER}: formation.eta {REASON}, so Omega of eq. (14) is not used "
        "(docs/scenarios.md; warnings: {ignore: [unused_eta]} silences this)"
    )


def test_per_agent_eta_is_named_by_agent():
    [w] = eta_warnings(PAPER, ["agents.uav2.eta=0.01"])
    assert w.startswith(f"agents.uav2.eta {REASON}")
    [w] = eta_warnings(PAPER, ["agents.uav2.eta=0.01", "formation.eta=0.3"])
    assert w.startswith("formation.eta and agents.uav2.eta have no effect on plant jsbsim")


def test_no_warning_on_the_unicycle_plant():
    assert eta_warnings(M3, ["formation.eta=0.3", "agents.uav1.eta=0.01"]) == []
    assert eta_warnings(PAPER, ["plant=unicycle", "formation.eta=0.3"]) == []


def test_no_warning_when_eta_is_left_out_or_its_default(tmp_path):
    assert eta_warnings(PAPER) == []  # the shipped file writes the paper's 0.0003, the default
    data = yaml.safe_load(PAPER.read_text())
    del data["formation"]["eta"]
    left_out = tmp_path / "no_eta.yaml"
    left_out.write_text(yaml.safe_dump(data))
    assert eta_warnings(left_out) == []
    # a run directory's scenario.yaml writes every field (formation.eta: 0.0003, agents' eta: null)
    dump = tmp_path / "scenario.yaml"
    dump.write_text(yaml.safe_dump(load_scenario(left_out).model_dump(mode="json")))
    assert "eta" in yaml.safe_load(dump.read_text())["formation"]
    assert eta_warnings(dump) == []


@pytest.mark.xfail(
    "unused_eta" not in WARNING_IDS, strict=True,
    reason="testbed/scenario.py WARNING_IDS does not list unused_eta yet",
)  # fmt: skip
def test_warnings_ignore_silences_it():
    overrides = ["formation.eta=0.3", "warnings.ignore=[unused_eta]"]
    built = load_and_build(str(PAPER), overrides)
    assert not [w for w in built.warnings if "eq. (14)" in w]
    assert any("Proposition 1" in w for w in built.warnings)  # only this one is silenced
