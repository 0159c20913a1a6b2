"""The paper's flight experiment as the default run, and the speed-model check of Sec. VI-VII."""

from __future__ import annotations

import numpy as np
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


# The paper's flight (Sec. VII): "By t = 40 s, the UAVs have achieved the formation and stay in
# formation for the remainder of the experiment", with RMS |zeta_i| of 8.80 m and 8.87 m (Fig. 3).
PAPER_FORMED_BY_S = 40.0
PAPER_RMS_M = (8.80, 8.87)


def test_paper_experiment_runs_on_the_unicycle_plant_too():
    """The paper scenario on the plant the law was designed for, with the flight's sensing
    (GNSS, radio): the formation forms by the paper's 40 s, and from then on holds at least as
    tightly as the paper's aircraft did (its Fig. 3 RMS, per agent), and is inside the threshold
    at the end. 200 s: 40 s to form and a full lap of the rectangle (2314 m, 129 s) after it."""
    built = load_and_build(None, overrides=["plant=unicycle"], duration_s=200.0)
    assert any("virtual leader" in w for w in built.warnings)
    out = run_built(built, keep_series=False)
    s = out.summary
    assert s["status"] == "completed" and s["sim_time_s"] == 200.0
    rec = out.recorder
    t, zeta = rec.t[: rec.count], rec.zeta_norm[: rec.count]
    threshold = built.scenario.metrics.convergence_threshold_m
    formed = np.flatnonzero(np.all(zeta < threshold, axis=1))  # every agent in its slot
    assert len(formed) and t[formed[0]] <= PAPER_FORMED_BY_S, t[formed[:1]]  # measured 27.8 s
    after = t >= PAPER_FORMED_BY_S
    for i, (agent, paper_m) in enumerate(zip(s["agents"], PAPER_RMS_M, strict=True)):
        rms = float(np.sqrt(np.mean(zeta[after, i] ** 2)))
        assert rms <= paper_m, (agent["id"], rms)  # measured 6.3 m and 7.0 m
        assert agent["final_position_error_m"] < threshold, agent
        assert agent["rms_position_error_steady_m"] <= paper_m, agent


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
