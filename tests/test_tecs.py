"""The TECS middle loop (``middle_loop: tecs``, docs/tecs.md): the energy controller's signs,
weights, protections and limits on synthetic inputs, its responses flying one X8
(tests/tecs_flight.py), the ground-contact outcome, and the flight figures on the paper scenario.

Bounds come from the issue (overshoot 20 %, airspeed above ARSPD_FBW_MIN), from the FBWA and TECS
limits, or from energy: a loop that paid for a step in one quantity with the other would move the
other by the step's whole specific energy (g dh = V dV), so "the other quantity held" is checked
as staying well inside that.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
from tecs_flight import fly_tecs, step_response

from testbed.autopilot.fbwa import GRAVITY_MSS, FBWAParams
from testbed.autopilot.tecs import PROBE_S, TECS, TECSMiddleLoop, TECSParams
from testbed.build import load_and_build
from testbed.geodesy import Origin
from testbed.plants.jsbsim_aircraft import LANDED_SINK_MPS, JSBSimAircraft
from testbed.runner import run_built
from testbed.scenario import ScenarioError, shipped_scenarios

G = GRAVITY_MSS
FBWA = FBWAParams()
V0, H0 = 18.0, 100.0


def _update(tecs: TECS, n: int = 1, *, h=H0, climb=0.0, v=V0, accel=0.0, phi=0.0, theta=0.13,
            v_dem=V0, h_dem=None, climb_dem=None):  # fmt: skip
    """One TECS update with every input the same for the n aircraft (scalars broadcast)."""

    def a(x):
        return np.full(n, float(x)) if np.ndim(x) == 0 else np.asarray(x, dtype=float)

    if h_dem is None and climb_dem is None:
        h_dem = h
    return tecs.update(
        a(h), a(climb), a(v), a(accel), a(phi), a(theta), a(v_dem),
        height_dem=None if h_dem is None else a(h_dem),
        climb_rate_dem=None if climb_dem is None else a(climb_dem),
    )  # fmt: skip


# -- the controller on synthetic inputs -------------------------------------------------------


def test_engaging_on_trim_is_bumpless():
    """Demands equal to the state: the first outputs are the current pitch and TRIM_THROTTLE
    (catches a pitch integrator started at zero, which dips the nose at engagement, or a
    throttle feed-forward that is not TRIM_THROTTLE at zero energy rate)."""
    p = TECSParams()
    out = _update(TECS(1, 0.1, p), theta=0.13)
    assert out.pitch_dem[0] == pytest.approx(0.13, abs=1e-9)
    assert out.throttle_dem[0] == pytest.approx(p.TRIM_THROTTLE / 100.0, abs=1e-9)
    assert not out.underspeed[0] and not out.gliding[0]


@pytest.mark.parametrize("weight", [0.0, 1.0, 2.0])
def test_throttle_answers_the_total_energy_and_pitch_the_balance(weight):
    """A height deficit is a total-energy deficit: more throttle at every speed weight, and nose
    up unless pitch controls speed only (weight 2). A speed deficit: more throttle, and nose
    down in proportion to the weight (none at 0). Catches a sign error in the total or the
    balance loop and a speed weight applied to the wrong energy."""

    def after(**dem):
        tecs = TECS(1, 0.1, TECSParams(TECS_SPDWEIGHT=weight))
        _update(tecs)
        for _ in range(20):
            out = _update(tecs, **dem)
        return out

    base = after()
    high = after(h_dem=H0 + 10.0)
    fast = after(v_dem=V0 + 3.0)
    assert high.throttle_dem[0] > base.throttle_dem[0] + 0.01
    assert fast.throttle_dem[0] > base.throttle_dem[0] + 0.01
    if weight < 2.0:
        assert high.pitch_dem[0] > base.pitch_dem[0] + math.radians(0.5)
    else:
        assert high.pitch_dem[0] == pytest.approx(base.pitch_dem[0], abs=1e-12)
    if weight > 0.0:
        assert fast.pitch_dem[0] < base.pitch_dem[0] - math.radians(0.2)
    else:
        assert fast.pitch_dem[0] == pytest.approx(base.pitch_dem[0], abs=1e-12)


def test_underspeed_protection_gives_up_height_for_speed():
    """Below 0.9 ARSPD_FBW_MIN at full throttle, below the height demand: underspeed. Throttle
    THR_MAX, speed demand ARSPD_FBW_MIN, and pitch down to gain speed although the aircraft is
    10 m low (without the protection, weight 0 pulls the nose up for the height). Catches a
    missing underspeed protection or one that does not override the speed weight."""
    slow = 0.85 * FBWA.AIRSPEED_MIN
    tecs, plain = TECS(1, 0.1), TECS(1, 0.1)
    for t in (tecs, plain):
        _update(t, v=slow, v_dem=V0)
        t.throttle_dem[:] = 1.0  # as after the energy deficit drove it to the limit
    for _ in range(30):  # the speed demand ramps down to ARSPD_FBW_MIN at 0.5 STEdot_min / V
        out = _update(tecs, v=slow, h_dem=H0 + 10.0)
        assert out.underspeed[0]
        assert out.throttle_dem[0] == FBWA.THR_MAX / 100.0
    assert out.airspeed_dem[0] == pytest.approx(FBWA.AIRSPEED_MIN)
    assert out.spd_weight[0] == 1.0  # w_K = 2 capped at 1: speed only
    for _ in range(30):  # the same state without the trigger: throttle short of 95 %
        plain.throttle_dem[:] = 0.5
        ref = _update(plain, v=slow, h_dem=H0 + 10.0)
        assert not ref.underspeed[0]
    assert out.pitch_dem[0] < ref.pitch_dem[0] - math.radians(2.0)
    # it clears only when fast again (1.15 ARSPD_FBW_MIN) and at or above the height demand
    tecs.t += 3.5
    again = _update(tecs, v=1.2 * FBWA.AIRSPEED_MIN, h=H0 + 20.0, h_dem=H0)
    assert not again.underspeed[0]


def test_pitch_and_throttle_stay_within_their_limits():
    """Huge demands: pitch within TECS_PITCH_MAX (15 deg, inside the FBWA's 20) and the FBWA's
    PTCH_LIM_MIN_DEG, its rate within TECS_VERT_ACC dt / V, throttle within THR_MIN..THR_MAX;
    TECS_PITCH_MAX = 0 falls back to PTCH_LIM_MAX_DEG. Catches a missing clamp or rate limit."""
    p = TECSParams()
    for h_dem in (H0 + 500.0, H0 - 500.0):
        tecs = TECS(1, 0.1, p)
        pitches, last = [], 0.13
        for _ in range(100):
            out = _update(tecs, h_dem=h_dem, theta=last)
            step = out.pitch_dem[0] - last
            assert abs(step) <= 0.1 * p.TECS_VERT_ACC / V0 * (1 + 1e-9)
            last = out.pitch_dem[0]
            pitches.append(last)
            assert FBWA.THR_MIN / 100 <= out.throttle_dem[0] <= FBWA.THR_MAX / 100
        lim = math.radians(p.TECS_PITCH_MAX if h_dem > H0 else FBWA.PTCH_LIM_MIN_DEG)
        assert max(pitches, key=abs) == pytest.approx(lim, abs=1e-9)
    assert TECS(1, 0.1, TECSParams(TECS_PITCH_MAX=0.0)).pitch_limits()[1] == pytest.approx(
        math.radians(FBWA.PTCH_LIM_MAX_DEG)
    )


def test_the_laws_climb_rate_is_integrated_and_held_when_saturated():
    """The law's climb-rate demand: its integral from the engagement height is the height
    demand, limited to TECS_CLMB_MAX; once the pitch is pinned at its limit, a climbing demand
    no longer raises it (the demand must not run away from an aircraft that cannot follow).
    Catches a height demand that ignores the law's rate or winds up."""
    p = TECSParams()
    tecs = TECS(1, 0.1, p)
    _update(tecs, climb_dem=0.0)
    for k in range(10):  # the aircraft follows the demand
        out = _update(tecs, h=H0 + 0.2 * k, climb=2.0, climb_dem=2.0)
    assert out.height_dem[0] == pytest.approx(H0 + 10 * 0.1 * 2.0)
    assert out.climb_rate_dem[0] == 2.0
    out = _update(tecs, h=H0 + 2.0, climb=2.0, climb_dem=50.0)
    assert out.climb_rate_dem[0] == p.TECS_CLMB_MAX
    tecs.pitch_dem_unc[:] = math.radians(30.0)  # saturated high
    held = _update(tecs, climb_dem=2.0)
    assert held.height_dem[0] == out.height_dem[0] and held.climb_rate_dem[0] == 0.0


def test_propulsion_failure_is_only_declared_at_high_throttle_while_losing_energy():
    """Losing 40 m^2/s^3 (a dead X8 motor) at full throttle for PROP_FAIL_TIME_S: gliding, at
    THR_MIN, speed weight 2, at PROP_FAIL_ARSPD. The same loss at cruise throttle (a descent
    with the motor at trim is not a failure) or a gain at full throttle: not. Catches a
    detector that fires on a dive or never fires."""
    p = TECSParams()
    sink = 40.0 / G  # m/s of climb rate equivalent

    def run(throttle, climb):
        tecs = TECS(1, 0.1, p)
        _update(tecs)
        for _ in range(20):
            tecs.throttle_dem[:] = throttle
            out = _update(tecs, climb=climb)
        return out

    dead = run(1.0, -sink)
    assert dead.gliding[0] and dead.throttle_dem[0] == FBWA.THR_MIN / 100.0
    assert dead.airspeed_dem[0] < V0  # ramping down towards PROP_FAIL_ARSPD
    assert dead.spd_weight[0] == 1.0
    assert not run(p.TRIM_THROTTLE / 100.0, -sink).gliding[0]
    assert not run(1.0, +2.0).gliding[0]
    assert not TECS(1, 0.1, TECSParams(PROP_FAIL_DETECT=0)).propulsion_failed.any()


def test_stall_prevention_limits_the_bank_at_low_airspeed():
    """acos((ARSPD_FBW_MIN / V)^2), at least 25 deg (ArduPlane's stall prevention): at
    ARSPD_FBW_MIN only 25 deg, at 1.5x it 63.6 deg capped by ROLL_LIMIT_DEG (50). Catches a
    glide turned at the Sec. VI loop's full 50 deg near the stall."""
    loop = TECSMiddleLoop(3, 0.1)
    v = np.array([FBWA.AIRSPEED_MIN, 14.0, 1.5 * FBWA.AIRSPEED_MIN])
    lim = np.degrees(loop.bank_limit(v))
    assert lim[0] == pytest.approx(25.0)
    assert lim[1] == pytest.approx(math.degrees(math.acos((12.0 / 14.0) ** 2)))
    assert lim[2] == pytest.approx(FBWA.ROLL_LIMIT_DEG)


# -- ground contact ---------------------------------------------------------------------------


@pytest.mark.parametrize("sink, roll_deg, status", [
    (1.5, 0.0, "landed"), (2.5, 0.0, "landed"), (6.0, 0.0, "crashed"), (1.5, 40.0, "crashed"),
])  # fmt: skip
def test_ground_contact_is_landed_or_crashed_by_sink_rate_and_attitude(sink, roll_deg, status):
    """An X8 at 14 m/s a few decimetres up, descending at ``sink``: a gentle wings-level
    contact is ``landed``, a hard one or one in a 40 deg bank ``crashed``; the contact's sink rate
    is what the report gives (catches a status that ignores the sink rate or the attitude)."""
    origin = Origin(38.05, -84.60, 300.0)
    a = JSBSimAircraft("skywalker_x8", 1 / 120, 0, origin)
    trim = a.trim(14.0, origin.alt_m + 50.0)
    a.command(trim.aileron, trim.elevator, trim.throttle)
    a.set_state(np.array([0.0, 0.0, -0.3]), 14.0, 0.0, alpha=trim.alpha,
                theta=trim.alpha - math.asin(sink / 14.0), phi=math.radians(roll_deg))  # fmt: skip
    for _ in range(240):
        a.run()
        if a.status() is not None:
            break
    assert a.status() == status
    if roll_deg == 0.0:  # wings level: the belly meets the ground at the sink rate it had
        contact = a.contact()[0]
        assert abs(contact - sink) < 0.5
        assert (contact <= LANDED_SINK_MPS) == (sink < 3.0)


# -- one X8 under the TECS ----------------------------------------------------------------------


def test_height_step_settles_without_overshoot_holding_airspeed():
    """10 m up at 10 s (after the FBWA's engagement transient): at most 20 % overshoot, settled
    into 5 % before the end; airspeed far inside the 6.7 m/s whose kinetic energy the climb takes
    (V0 - sqrt(V0^2 - 2 g 10 m)) and back at 18 m/s. Catches a throttle that does not pay for
    the climb (the speed would bleed off) and an oscillating height loop."""
    f = fly_tecs(lambda t: H0 + 10.0 * (t >= 10.0), lambda t: V0, 55.0)
    assert f.status == "completed"
    r = step_response(f.t, f.height, 10.0, H0, 10.0)
    assert r.overshoot <= 0.20
    assert r.settling_s < 45.0 - 1.0
    after = f.t >= 10.0
    traded = V0 - math.sqrt(V0**2 - 2 * G * 10.0)
    assert np.abs(f.airspeed[after] - V0).max() < 0.25 * traded
    assert abs(f.airspeed[-1] - V0) < 0.05 * 3.0


def test_speed_step_settles_without_overshoot_holding_height():
    """3 m/s faster at 10 s: at most 20 % overshoot, settled into 5 % before the end; height
    within half the 5.96 m whose potential energy the acceleration takes ((21^2 - 18^2) / 2g)
    and back within 5 % of that at the end. Catches a pitch loop that pays for the speed with
    height (a balance sign error) and a throttle that does not answer the speed demand."""
    f = fly_tecs(lambda t: H0, lambda t: V0 + 3.0 * (t >= 10.0), 55.0)
    assert f.status == "completed"
    r = step_response(f.t, f.airspeed, 10.0, V0, 3.0)
    assert r.overshoot <= 0.20
    assert r.settling_s < 45.0 - 1.0
    traded = ((V0 + 3.0) ** 2 - V0**2) / (2 * G)
    after = f.t >= 10.0
    assert np.abs(f.height[after] - H0).max() < 0.5 * traded
    assert abs(f.height[-1] - H0) < 0.05 * traded


def test_motor_failure_glides_at_thr_min_above_arspd_fbw_min():
    """The motor fails at 10 s in cruise: the TECS finds out, holds THR_MIN and keeps the
    airspeed above ARSPD_FBW_MIN while the height goes (the X8 sinks about 3 m/s in this glide).
    Catches a loop that holds height until the stall (the Sec. VI loop's failure mode) or keeps
    full throttle on a dead motor."""
    f = fly_tecs(lambda t: 300.0, lambda t: V0, 40.0, height_m=300.0, motor_fails_at_s=10.0)
    assert f.status == "completed"
    after = f.t >= 10.0
    assert f.airspeed[after].min() > FBWA.AIRSPEED_MIN
    assert f.gliding[-1] and f.throttle[-1] == FBWA.THR_MIN / 100.0
    glide = f.t >= 20.0
    # THR_MIN except while it probes the motor (docs/tecs.md 3.7): at most PROBE_S in every
    # PROP_FAIL_RETRY_S + PROBE_S, and the dead motor keeps it gliding
    probing = glide & (f.throttle > FBWA.THR_MIN / 100.0)
    p = TECSParams()
    assert 0 < probing.sum() * 0.1 <= PROBE_S * (1 + 20.0 / (p.PROP_FAIL_RETRY_S + PROBE_S))
    assert f.gliding[glide].all()
    sink = -np.polyfit(f.t[glide], f.height[glide], 1)[0]
    assert 1.0 < sink < TECSParams().TECS_SINK_MIN  # traded height, slower than the idle sink


def test_a_motor_that_comes_back_is_found_by_the_next_probe():
    """The motor fails at 10 s and works again from 15 s: the probe PROP_FAIL_RETRY_S after the
    failure was declared (about 13.5 s) finds the energy growing and ends the glide, the
    throttle answers the height demand again and the height comes back to within 2 m of it.
    Catches a detector that latches for the flight (the 5 s motor failure of the paper
    scenario then glides into the ground) and a probe that never clears the flag."""
    p = TECSParams()
    f = fly_tecs(lambda t: 300.0, lambda t: V0, 60.0, height_m=300.0, motor_fails_at_s=10.0,
                 motor_back_at_s=15.0)  # fmt: skip
    assert f.status == "completed"
    declared = f.t[np.argmax(f.gliding)]
    assert 10.0 < declared < 15.0  # found before the motor is back
    cleared = f.t[(f.t > declared) & ~f.gliding][0]
    assert declared + p.PROP_FAIL_RETRY_S < cleared <= declared + p.PROP_FAIL_RETRY_S + PROBE_S
    after = f.t > cleared
    assert not f.gliding[after].any()
    assert f.throttle[after].max() > 0.9  # climbing back at full throttle
    assert abs(f.height[-1] - 300.0) < 2.0
    assert f.airspeed[f.t >= 10.0].min() > FBWA.AIRSPEED_MIN


# -- flight figures on the paper scenario -------------------------------------------------------


def test_paper_scenario_motor_off_for_good_glides_to_the_ground(tmp_path):
    """The paper scenario with tecs, uav1's motor off at 60 s for good: it glides, never below
    ARSPD_FBW_MIN (the X8 model stalls when held at 12 m/s power off, docs/tecs.md 3.7), until
    it meets the ground, which ends the run with its sink rate reported. Catches a missing glide
    (the Sec. VI loop stalls about 10 s after the failure) or a missing impact report."""
    built = load_and_build(
        "paper_2019_rectangle", duration_s=150.0,
        overrides=["middle_loop=tecs",
                   "faults=[{kind: motor_failure, agents: [uav1], start_s: 60}]"],
    )  # fmt: skip
    out = run_built(built)
    s = out.summary
    assert s["status"] in ("landed", "crashed")
    failed = s["failed"]
    assert failed["aircraft"] == "uav1" and 60.0 < failed["at_s"] < 150.0
    assert (failed["sink_rate_mps"] <= LANDED_SINK_MPS) == (s["status"] == "landed")
    assert 0.0 < failed["sink_rate_mps"] < TECSParams().TECS_SINK_MIN
    rec = out.recorder
    k = rec.count
    t = rec.t[:k]
    cols = rec.extra
    glide = (t >= 60.0) & (t <= failed["at_s"] - 0.5)
    airspeed = cols["airspeed_mps"][:k, 0][glide]
    assert airspeed.min() > FBWA.AIRSPEED_MIN
    assert np.degrees(cols["alpha_rad"][:k, 0][glide]).max() < 24.0  # the model's stall blend
    assert cols["tecs_gliding"][:k, 0][t >= 70.0].all()


def test_tight_speed_limits_at_19_mps_complete_under_tecs():
    """uav2 limited to [13.5, 19] m/s: under the Sec. VI loop it stalls about 30 s in except
    for one FBWA timing (scenarios/regression/tight_speed_limits.yaml); under the TECS the
    first 90 s complete with every airspeed above ARSPD_FBW_MIN (the whole 300 s are the
    regression case tight_speed_limits_tecs)."""
    path = shipped_scenarios() / "regression" / "tight_speed_limits_tecs.yaml"
    built = load_and_build(str(path), duration_s=90.0)
    out = run_built(built)
    assert out.summary["status"] == "completed", out.summary.get("failed")
    k = out.recorder.count
    assert out.recorder.extra["airspeed_mps"][:k].min() > FBWA.AIRSPEED_MIN


def test_paper_scenario_rms_under_tecs_within_25_percent_of_sec_vi():
    """The stored 600 s baselines (``testbed regress`` reproduces them): with tecs every
    agent's RMS of |zeta| over the run is within 25 % of the Sec. VI loop's. Catches a TECS
    change that degrades the formation."""
    base = shipped_scenarios() / "regression" / "baselines"
    paper = json.loads((base / "paper_full_environment.json").read_text())["agents"]
    tecs = json.loads((base / "paper_tecs.json").read_text())["agents"]
    for agent, row in paper.items():
        ratio = tecs[agent]["rms_position_error_m"] / row["rms_position_error_m"]
        assert 0.75 <= ratio <= 1.25, (agent, ratio)


def test_tecs_is_refused_on_the_unicycle(tmp_path):
    """middle_loop: tecs needs aircraft; on the unicycle the scenario is bad input naming the
    field (catches a loop silently ignored)."""
    data = yaml.safe_load((shipped_scenarios() / "unicycle_m3.yaml").read_text())
    data["middle_loop"] = "tecs"
    path = tmp_path / "u.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ScenarioError, match=r"middle_loop.*plant: jsbsim"):
        load_and_build(str(path))


def test_paper_runs_keep_their_scenario_dump():
    """middle_loop and tecs at their defaults stay out of the resolved scenario (run ids of
    batches, the run directory's scenario.yaml); tecs runs carry both."""
    plain = load_and_build("paper_2019_rectangle").scenario.model_dump()
    assert "middle_loop" not in plain and "tecs" not in plain
    tecs = load_and_build("paper_2019_rectangle", overrides=["middle_loop=tecs"])
    dump = tecs.scenario.model_dump()
    assert dump["middle_loop"] == "tecs" and dump["tecs"]["TECS_SPDWEIGHT"] == 0.0
