"""The JSBSim X8 models against published trims and modes, the FBWA stub closing the loop on
them, lockstep independence, and bad aircraft input.

Published numbers (skywalker_x8_facts.md): Løw-Hansen 2025 at 18 m/s, alpha 7.5-7.9 deg, throttle
about 0.55 and thrust 7.4 N (facts 2.3, 3); Gryte 2018 at 18 m/s, alpha 1.77 deg and elevator
0.037 rad (facts 1.5); roll subsidence -17.5 1/s (facts 3).
"""

from __future__ import annotations

import math
import subprocess
import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from aircraft_harness import ALTITUDE_M, ORIGIN, fly

from testbed.plants.jsbsim_aircraft import AircraftError, JSBSimAircraft, Trim
from testbed.plants.x8_modes import jsbsim_modes
from testbed.plants.x8_reference import LOWHANSEN_AIRFRAME, lowhansen_trim, reference_modes

MODELS = ("skywalker_x8", "skywalker_x8_gryte2018")


@cache
def trimmed(name: str, speed: float) -> Trim:
    return JSBSimAircraft(name, origin=ORIGIN).trim(speed, ALTITUDE_M)


@cache
def sea_level_trim(name: str, speed: float) -> Trim:
    return JSBSimAircraft(name, origin=ORIGIN).trim(speed, 0.0)


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("speed", [14.0, 18.0, 22.0])
def test_level_trim_exists(name, speed):
    tr = trimmed(name, speed)
    assert tr.residual < 1e-3, tr
    assert 0.0 < tr.throttle < 1.0 and abs(tr.elevator) < 1.0


def test_lowhansen_trim_at_18_mps_matches_published_operating_point():
    tr = sea_level_trim("skywalker_x8", 18.0)
    assert 6.5 <= math.degrees(tr.alpha) <= 8.9, math.degrees(tr.alpha)  # 7.5-7.9 deg +- 1
    assert abs(tr.throttle - 0.55) <= 0.25 * 0.55, tr.throttle
    assert abs(tr.thrust_n - 7.4) <= 0.25 * 7.4, tr.thrust_n


def test_lowhansen_trim_matches_the_independent_numpy_model():
    for speed in (14.0, 18.0, 22.0):
        tr = sea_level_trim("skywalker_x8", speed)
        ref, _, _ = lowhansen_trim(speed)
        assert abs(math.degrees(tr.alpha - ref.alpha)) < 0.3, (speed, tr, ref)
        assert abs(tr.thrust_n - ref.thrust) < 0.05 * ref.thrust


def test_gryte_trim_at_18_mps_matches_published():
    a = JSBSimAircraft("skywalker_x8_gryte2018", origin=ORIGIN)
    tr = a.trim(18.0, 0.0)  # the published trim is at sea level (rho 1.225)
    assert abs(math.degrees(tr.alpha) - 1.77) <= 0.2, math.degrees(tr.alpha)
    assert abs(a.value("elevator_pos") - 0.037) <= 0.005, a.value("elevator_pos")


def test_lowhansen_modes_match_independent_linearisation():
    tr = sea_level_trim("skywalker_x8", 18.0)
    got = jsbsim_modes(JSBSimAircraft("skywalker_x8", origin=ORIGIN), tr, 0.0)
    ref_tr, aero, _ = lowhansen_trim(18.0)
    ref = reference_modes(ref_tr, LOWHANSEN_AIRFRAME, aero)
    for mode in ("short_period", "phugoid", "dutch_roll"):
        wn, wn_ref = getattr(got, mode)[0], getattr(ref, mode)[0]
        assert abs(wn - wn_ref) <= 0.05 * wn_ref, (mode, got, ref)
    for mode in ("roll", "spiral"):
        tau, tau_ref = 1 / getattr(got, mode), 1 / getattr(ref, mode)
        assert abs(tau - tau_ref) <= 0.05 * abs(tau_ref), (mode, got, ref)
    assert abs(got.roll - (-17.5)) <= 0.10 * 17.5, got.roll


def _trim_schedule(trims, roll_deg=0.0, pitch_deg=None, at=2.0):
    roll0 = np.array([t.phi for t in trims])
    pitch0 = np.array([t.theta for t in trims])
    thr = np.array([t.throttle for t in trims])

    def schedule(t):
        if t < at:
            return roll0, pitch0, thr
        roll = np.full(len(trims), math.radians(roll_deg)) if roll_deg else roll0
        pitch = pitch0 if pitch_deg is None else pitch0 + math.radians(pitch_deg)
        return roll, pitch, thr

    return schedule


def _settles(times, values, target, step_at, within, tol):
    """|value - target| <= tol for all samples from step_at + within on."""
    late = times >= step_at + within
    return bool(np.all(np.abs(values[late] - target) <= tol)), float(
        np.max(np.abs(values[late] - target))
    )


@pytest.mark.parametrize("name", MODELS)
def test_fbwa_bank_and_pitch_steps_settle(name):
    tr = trimmed(name, 18.0)
    result, stick = fly([name], _trim_schedule([tr], roll_deg=30.0), 10.0, [tr])
    assert result.status == "completed"
    t = np.array([e[0] for e in stick.log])
    roll = np.degrees(np.array([e[1][0, 0] for e in stick.log]))
    ok, worst = _settles(t, roll, 30.0, 2.0, 3.0, 3.0)
    assert ok, f"bank step: worst error {worst:.2f} deg after 3 s"
    result, stick = fly([name], _trim_schedule([tr], pitch_deg=10.0), 10.0, [tr])
    pitch = np.degrees(np.array([e[1][0, 1] for e in stick.log]))
    target = math.degrees(tr.theta) + 10.0
    ok, worst = _settles(t, pitch, target, 2.0, 3.0, 3.0)
    assert ok, f"pitch step: worst error {worst:.2f} deg after 3 s"


@pytest.mark.parametrize("name", MODELS)
def test_fbwa_trim_flight_holds_speed_for_120_s(name):
    tr = trimmed(name, 18.0)
    result, stick = fly([name], _trim_schedule([tr]), 120.0, [tr])
    assert result.status == "completed"
    speeds = np.array([e[2][0] for e in stick.log])
    assert np.all(np.abs(speeds - 18.0) <= 2.0), (speeds.min(), speeds.max())


@pytest.mark.parametrize("name", MODELS)
def test_light_turbulence_does_not_crash(name):
    tr = trimmed(name, 18.0)

    def turbulence(a):  # MIL-F-8785C light: 25 ft/s at 20 ft, severity 3 (facts 8)
        a.fdm["atmosphere/turb-type"] = 3
        a.fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = 25.0
        a.fdm["atmosphere/turbulence/milspec/severity"] = 3

    result, _ = fly([name], _trim_schedule([tr]), 60.0, [tr], setup=turbulence)
    assert result.status == "completed", result.status


def test_ten_aircraft_in_lockstep_match_each_flown_alone():
    names = [MODELS[k % 2] for k in range(10)]
    trims = [trimmed(n, 18.0) for n in names]

    def schedule(t):  # different manoeuvres per aircraft
        k = np.arange(10)
        roll = np.radians(np.where(t > 1.0, 5.0 * (k - 4.5), 0.0))
        pitch = np.array([tr.theta for tr in trims]) + np.radians(np.where(t > 2.0, k % 3, 0.0))
        return roll, pitch, np.array([tr.throttle for tr in trims])

    _, together = fly(names, schedule, 6.0, trims, seeds=list(range(10)))
    for k in (0, 3, 9):

        def alone(t, k=k):
            r, p, th = schedule(t)
            return r[k : k + 1], p[k : k + 1], th[k : k + 1]

        _, solo = fly([names[k]], alone, 6.0, [trims[k]], seeds=[k], slots=[k])
        a = np.array([e[1][k] for e in together.log])
        b = np.array([e[1][0] for e in solo.log])
        assert np.array_equal(a, b)


def test_unknown_aircraft_and_broken_xml_are_clean_errors(tmp_path):
    with pytest.raises(AircraftError, match="unknown aircraft 'nope'"):
        JSBSimAircraft("nope")
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "broken.xml").write_text(
        '<?xml version="1.0"?>\n<fdm_config name="broken">\n <metrics>\n</fdm_config>\n'
    )
    with pytest.raises(AircraftError) as err:
        JSBSimAircraft("broken", search_dirs=(tmp_path,))
    assert "\n" not in str(err.value) and "broken" in str(err.value)
    assert JSBSimAircraft("skywalker_x8").mass_kg == pytest.approx(3.364, rel=1e-6)


def test_cli_reports_a_broken_aircraft_folder_in_one_line(tmp_path):
    (tmp_path / "ac" / "broken").mkdir(parents=True)
    (tmp_path / "ac" / "broken" / "broken.xml").write_text("<fdm_config name='broken'><oops>")
    scenario = Path(__file__).parents[1] / "scenarios" / "unicycle_m3.yaml"
    text = scenario.read_text() + "\naircraft_dirs: [ac]\n"
    path = tmp_path / "s.yaml"
    path.write_text(text)
    cmd = [sys.executable, "-m", "testbed", "validate", str(path)]
    cmd += ["--set", "agents.uav1.aircraft=broken"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert proc.returncode == 2
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1 and "agents[0].aircraft" in errors[0] and "broken" in errors[0]
    assert "Traceback" not in proc.stderr + proc.stdout
    assert not [ln for ln in proc.stdout.splitlines() if "XML" in ln]


def test_starts_where_the_scenario_says_and_reads_back_in_E():
    tr = trimmed("skywalker_x8", 18.0)
    a = JSBSimAircraft("skywalker_x8", origin=ORIGIN)
    start = np.array([-250.0, 130.0, ORIGIN.alt_m - ALTITUDE_M])
    heading = math.radians(60.0)
    from testbed.plants.jsbsim_aircraft import start_trimmed

    start_trimmed(a, tr, start, heading)
    st = a.state()
    assert np.allclose(st.position_m, start, atol=0.01)
    assert math.isclose(st.euler_rad[2], heading, abs_tol=1e-6)
    assert math.isclose(st.airspeed_mps, 18.0, rel_tol=1e-6)
    assert math.isclose(st.alpha_rad, tr.alpha, abs_tol=1e-6)
    # level flight along the heading (beta turns the velocity a little off the nose)
    v = st.velocity_mps
    assert abs(v[2]) < 1e-6 and math.isclose(np.linalg.norm(v), 18.0, rel_tol=1e-6)
    assert abs(math.atan2(v[1], v[0]) - heading) < abs(tr.beta) + 0.02
    for _ in range(120):  # one second of trimmed flight stays where trim says
        a.run()
    st = a.state()
    assert np.allclose(st.position_m[:2], start[:2] + v[:2], atol=0.3)
    assert abs(st.position_m[2] - start[2]) < 0.3


def test_run_status_reports_crash_divergence_and_loss_of_control():
    tr = trimmed("skywalker_x8", 18.0)
    from testbed.plants.jsbsim_aircraft import start_trimmed

    def status_after(setup, seconds=30.0, height=ALTITUDE_M):
        a = JSBSimAircraft("skywalker_x8", origin=ORIGIN)
        start_trimmed(a, tr, np.array([0.0, 0.0, ORIGIN.alt_m - height]), 0.0)
        setup(a)
        for _ in range(round(seconds * 120)):
            a.run()
            s = a.status()
            if s is not None:
                return s
        return None

    assert status_after(lambda a: None, 5.0) is None
    # gently nose down from 20 m above the ground: impact
    assert status_after(lambda a: a.command(0.0, 0.1, 0.5), height=ORIGIN.alt_m + 20.0) == "crashed"
    # a NaN command poisons the state
    assert status_after(lambda a: a.command(0.0, float("nan"), 0.5)) == "diverged"
    # full aft stick at zero throttle: stall and departure
    assert status_after(lambda a: a.command(1.0, -1.0, 0.0)) in ("lost_control", "crashed")


def test_each_aircraft_has_its_own_turbulence_seed():
    tr = trimmed("skywalker_x8", 18.0)

    def turbulence(a):
        a.fdm["atmosphere/turb-type"] = 3
        a.fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = 25.0
        a.fdm["atmosphere/turbulence/milspec/severity"] = 3

    def roll_trace(seed):
        _, stick = fly(["skywalker_x8"], _trim_schedule([tr]), 5.0, [tr], seeds=[seed],
                       setup=turbulence)  # fmt: skip
        return np.array([e[1][0, 0] for e in stick.log])

    a, b, c = roll_trace(1), roll_trace(1), roll_trace(2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_a_model_missing_an_interface_property_is_rejected(tmp_path):
    src = Path(__file__).parents[1] / "aircraft" / "skywalker_x8" / "skywalker_x8.xml"
    (tmp_path / "x8_renamed").mkdir()
    text = src.read_text().replace("fcs/aileron-pos-rad", "fcs/aileron-pos-renamed")
    (tmp_path / "x8_renamed" / "x8_renamed.xml").write_text(text)
    with pytest.raises(AircraftError, match="lacks properties: fcs/aileron-pos-rad"):
        JSBSimAircraft("x8_renamed", search_dirs=(tmp_path,))


def test_aircraft_in_a_folder_given_relative_to_the_working_directory(tmp_path, monkeypatch):
    """JSBSim resolves a relative aircraft path against its own package folder, not the working
    directory; the adapter hands it an absolute one (this once failed to load)."""
    import shutil

    from testbed.plants.jsbsim_aircraft import aircraft_root

    shutil.copytree(aircraft_root() / "skywalker_x8", tmp_path / "mine" / "skywalker_x8")
    monkeypatch.chdir(tmp_path)
    a = JSBSimAircraft("skywalker_x8", search_dirs=(Path("mine"),))
    assert a.mass_kg == pytest.approx(3.364, rel=1e-6)
