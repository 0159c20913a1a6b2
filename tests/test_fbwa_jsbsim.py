"""The FBWA as a JSBSim system (testbed.autopilot.fbwa_jsbsim) against the Python reference
(testbed.autopilot.fbwa): the same controller given the same inputs, the placement ahead of the
airframe's own channels, and the closed loop flown both ways."""

from __future__ import annotations

import numpy as np
import pytest

from testbed.autopilot.fbwa import FBWA, FBWAParams
from testbed.autopilot.fbwa_jsbsim import ENGAGED, PWM, TARGETS, fbwa_system_xml
from testbed.geodesy import Origin
from testbed.plants.aircraft_fleet import AircraftFleet
from testbed.plants.jsbsim_aircraft import JSBSimAircraft, start_trimmed

NODES = (ENGAGED, *PWM)  # the FBWA system's engage and PWM properties

ORIGIN = Origin(38.05, -84.60, 300.0)


def _x8(systems=()):
    a = JSBSimAircraft("skywalker_x8", 1 / 120, 1, ORIGIN, systems=systems)
    start_trimmed(a, a.trim(18.0, 400.0), np.array([0.0, 0.0, -100.0]), 0.3)
    return a


def _stick(t: float) -> tuple[float, float, float]:
    """Roll, pitch, throttle PWM: full right bank, a climb at idle that bleeds the speed below
    AIRSPEED_MIN (integrators frozen), full left bank, a dive with full throttle."""
    roll = 2000.0 if 1 <= t < 5 else 1000.0 if 9 <= t < 13 else 1500.0
    pitch = 2000.0 if 4 <= t < 10 else 1150.0 if 13 <= t < 15 else 1500.0
    throttle = 1000.0 if 4 <= t < 11 else 2000.0 if t >= 13 else 1550.0
    return roll, pitch, throttle


def test_jsbsim_fbwa_is_the_python_fbwa_given_the_state_it_sees():
    """Every 60 Hz update of the JSBSim system equals FBWA.step fed the same inputs, to
    round-off. JSBSim's channel runs after the frame's integration of attitude and body rates
    but before the airspeed is recomputed, so the reference is fed the attitude and rates read
    after the frame and the airspeed read before it; the first update is one frame after
    engaging."""
    a = _x8((fbwa_system_xml(),))
    ref = FBWA(1, 60.0)
    a.fdm[ENGAGED] = 1.0
    worst = 0.0
    saturated = frozen = 0
    p = FBWAParams()
    for tick in range(120 * 16):
        pwm = _stick(tick / 120)
        for name, value in zip(PWM, pwm, strict=True):
            a.fdm[name] = value
        airspeed = a.state().airspeed_mps
        a.run()
        if tick % 2 == 0:  # updates on the frames after the one it was engaged in
            continue
        s = a.state()
        out = ref.step(*(np.array([x]) for x in pwm), s.euler_rad[:1], s.euler_rad[1:2],
                       s.rates_rps[:1], s.rates_rps[1:2], np.array([airspeed]))  # fmt: skip
        got = [a.fdm[f"fcs/{c}-cmd-norm"] for c in ("aileron", "elevator", "throttle")]
        want = [out.aileron[0], out.elevator[0], out.throttle[0]]
        targets = [a.fdm[name] for name in TARGETS]
        worst = max(worst, *np.abs(np.subtract(got, want)),
                    *np.abs(np.subtract(targets, [out.roll_target_rad[0],
                                                  out.pitch_target_rad[0]])))  # fmt: skip
        saturated += abs(want[0]) >= 1.0 or abs(want[1]) >= 1.0
        frozen += airspeed <= p.AIRSPEED_MIN
    assert worst < 1e-9
    assert saturated > 0 and frozen > 0  # the surface limit and the underspeed freeze were hit


def test_system_runs_ahead_of_the_airframe_channels_and_only_when_engaged():
    """The commands the FBWA writes reach the X8's elevon mixer in the same frame; disengaged it
    leaves the commands alone (the trim and start-up write them directly)."""
    a = _x8((fbwa_system_xml(),))
    trim_aileron = a.fdm["fcs/aileron-cmd-norm"]
    a.fdm[PWM[0]] = 1900.0
    for _ in range(4):
        a.run()
    assert a.fdm["fcs/aileron-cmd-norm"] == trim_aileron
    a.fdm[ENGAGED] = 1.0
    for _ in range(2):
        a.run()
    aileron = a.fdm["fcs/aileron-cmd-norm"]
    assert aileron > 0.1  # rolling right toward 40 deg
    assert a.fdm["fcs/x8/delta-a-cmd-rad"] == pytest.approx(aileron * 0.52359878, rel=1e-12)


def test_loading_with_systems_leaves_the_model_alone_and_needs_the_system_everywhere():
    from testbed.plants.jsbsim_aircraft import aircraft_root

    xml = aircraft_root() / "skywalker_x8" / "skywalker_x8.xml"
    before = xml.read_text()
    with_fbwa = _x8((fbwa_system_xml(),))
    plain = _x8()
    assert xml.read_text() == before
    assert with_fbwa.system_nodes(NODES) is not None and plain.system_nodes(NODES) is None
    with pytest.raises(ValueError, match="every aircraft"):
        AircraftFleet([with_fbwa, plain], pwm_properties=(ENGAGED, *PWM))


@pytest.fixture(scope="module")
def both_ways():
    """60 s of the paper scenario (full environment) with the FBWA in JSBSim and in Python."""
    from testbed.build import load_and_build
    from testbed.runner import run_built

    out = {}
    for where in ("jsbsim", "python"):
        built = load_and_build("paper_2019_rectangle", overrides=[f"autopilot.fbwa={where}",
                                                                  "duration_s=60"])  # fmt: skip
        out[where] = run_built(built, keep_series=False).summary
    return out


def test_closed_loop_flies_the_same_either_way(both_ways):
    """The formation errors of the two agree within 1 %, the README's claim ("The paper
    scenario's RMS errors agree within 1 %"; they differ by when the FBWA sees the state: 1/120 s
    fresher in JSBSim). Measured: 0.29 % and 0.45 % over these 60 s, 0.90 % and 0.82 % over the
    full 600 s. The autopilot block fires at the frame rate (10 Hz) in JSBSim mode and at 60 Hz
    in Python."""
    j, p = (both_ways[k] for k in ("jsbsim", "python"))
    for aj, ap in zip(j["agents"], p["agents"], strict=True):
        assert aj["rms_position_error_m"] == pytest.approx(ap["rms_position_error_m"], rel=0.01)
    assert j["status"] == p["status"] == "completed"
    assert j["blocks"]["fbwa"] == 60 * 10
    assert p["blocks"]["fbwa"] == 60 * 60


def test_a_model_in_another_encoding_gets_the_system_byte_for_byte(tmp_path):
    """The copy keeps the model's bytes: a Latin-1 file with a non-ASCII comment loads plain and
    with the FBWA."""
    import shutil

    from testbed.plants.jsbsim_aircraft import aircraft_root

    shutil.copytree(aircraft_root() / "skywalker_x8", tmp_path / "x8_latin1")
    src = tmp_path / "x8_latin1" / "skywalker_x8.xml"
    text = src.read_text(encoding="utf-8").replace(
        '<?xml version="1.0"?>', '<?xml version="1.0" encoding="ISO-8859-1"?>\n<!-- Løw -->', 1
    )
    src.unlink()
    (tmp_path / "x8_latin1" / "x8_latin1.xml").write_bytes(text.encode("latin-1"))
    plain = JSBSimAircraft("x8_latin1", search_dirs=(tmp_path,))
    with_fbwa = JSBSimAircraft("x8_latin1", search_dirs=(tmp_path,), systems=(fbwa_system_xml(),))
    assert plain.system_nodes(NODES) is None and with_fbwa.system_nodes(NODES) is not None
