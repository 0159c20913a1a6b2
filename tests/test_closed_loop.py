"""The paper's flight experiment as the default run, and the speed-model check of Sec. VI-VII."""

from __future__ import annotations

import pytest
from speed_step import speed_step_pole

from testbed.build import load_and_build
from testbed.runner import run_built
from testbed.scenario import DEFAULT_SCENARIO


def test_speed_loop_matches_the_laws_first_order_model():
    """The throttle loop is tuned so the X8's speed responds with a pole within 30 % of 0.4."""
    r = speed_step_pole("skywalker_x8")
    assert r.pole_per_s == pytest.approx(0.4, rel=0.3), r.pole_per_s
    assert abs(r.final_mps - 21.0) < 0.1 and r.overshoot < 0.1


# The paper scenario with ideal sensing and instant links in its steady 2 m/s south-westerly
# (the closed-loop targets of the formation stack itself; the environment's effect is measured
# separately, against the paper's flight figures).
IDEAL_SENSING = [
    "environment.gps=null",
    "environment.network=null",
    "environment.airspeed=null",
    "environment.wind.turbulence=none",
]


@pytest.mark.parametrize("name", ["skywalker_x8", "skywalker_x8_gryte2018"])
def test_paper_experiment_is_the_default_and_meets_the_targets(name):
    assert DEFAULT_SCENARIO == "paper_2019_rectangle"
    overrides = [f"agents.uav1.aircraft={name}", f"agents.uav2.aircraft={name}",
                 f"leader.aircraft={name}", *IDEAL_SENSING]  # fmt: skip
    s = run_built(load_and_build(None, overrides=overrides), keep_series=False).summary
    assert s["status"] == "completed" and s["sim_time_s"] == 600.0
    for agent in s["agents"]:
        assert agent["converged_at_s"] is not None and agent["converged_at_s"] <= 60.0, agent
        assert agent["rms_position_error_m"] <= 12.0, agent
        assert agent["rms_position_error_steady_m"] <= 5.0, agent


def test_paper_experiment_runs_on_the_unicycle_plant_too():
    built = load_and_build(None, overrides=["plant=unicycle"])
    assert any("virtual leader" in w for w in built.warnings)
    s = run_built(built, keep_series=False).summary
    assert s["status"] == "completed"
    assert all(a["converged_at_s"] is not None for a in s["agents"])


@pytest.mark.parametrize(
    ("name", "converge_s"),
    [("paper_2019_catchup", 120.0), ("x8_virtual_circle", 60.0), ("x8_four_follower_v", 90.0)],
)
def test_catch_up_and_circle_scenarios_converge(name, converge_s):
    s = run_built(load_and_build(name), keep_series=False).summary
    assert s["status"] == "completed"
    for agent in s["agents"]:
        assert agent["converged_at_s"] is not None and agent["converged_at_s"] <= converge_s, agent
        assert agent["rms_position_error_steady_m"] <= 5.0, agent
