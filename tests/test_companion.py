"""``testbed companion`` against fake MAVLink vehicles on loopback (tests/companion_fake.py):
bad input at start (exit 2, one line), overrides at the control rate with the configured ids,
malformed frames counted, Ctrl-C and a stale own state stopping the overrides.

The flights against ``testbed vehicles`` (the X8s) are in tests/test_companion_flight.py.
"""

from __future__ import annotations

import contextlib
import io
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from companion_fake import FakeVehicle

from testbed.cli import main

SPEED = 2.0
SCENARIO = "paper_2019_rectangle"
DISCARD = "udpout:127.0.0.1:9"  # the discard port: the absent neighbour's companion


PROGRAM = [sys.executable, "-m", "testbed"]


def companion_args(own: FakeVehicle, leader: FakeVehicle, *extra: str) -> list[str]:
    return [
        *PROGRAM,
        "companion",
        SCENARIO,
        "--agent",
        "uav1",
        "--vehicle",
        own.url,
        "--leader",
        leader.url,
        "--listen",
        "udpin:127.0.0.1:0",
        "--peer",
        f"uav2={DISCARD}",
        "--speed",
        str(SPEED),
        "--timeout",
        "5",
        *extra,
    ]


def run(args: list[str]) -> subprocess.CompletedProcess:
    """``testbed ...`` in this process (the start-up of a new one costs seconds on a loaded
    machine); stdout and stderr captured."""
    assert args[: len(PROGRAM)] == PROGRAM
    if "--duration" not in args:  # a start that should have failed flies 3 s, never forever
        args = [*args, "--duration", "3"]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(args[len(PROGRAM) :])
        except SystemExit as exc:  # argparse
            code = exc.code
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


def fakes(**own_kw) -> tuple[FakeVehicle, FakeVehicle]:
    """The leader (system 3) ahead of uav1 (system 1), both north at 18 m/s, 100 m up."""
    leader = FakeVehicle(sysid=3, speed=SPEED, position_m=(0.0, 0.0, -100.0))
    own_kw.setdefault("sysid", 1)
    own = FakeVehicle(speed=SPEED, position_m=(-40.0, 20.0, -80.0), **own_kw)
    return own, leader


def one_error_line(p: subprocess.CompletedProcess) -> str:
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr
    errors = [line for line in p.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1, p.stderr
    return errors[0]


@pytest.mark.parametrize(
    ("kw", "words"),
    [({"mav_type": 2}, "quadrotor"), ({"autopilot": 12}, "PX4")],
    ids=["quadrotor", "px4"],
)
def test_wrong_vehicle_type_exits_2(kw: dict, words: str, tmp_path: Path) -> None:
    own, leader = fakes(**kw)
    with own, leader:
        p = run(companion_args(own, leader, "--stats-json", str(tmp_path / "s.json")))
        got = own.received()
    line = one_error_line(p)
    assert words in line and "fixed-wing ArduPilot" in line and "uav1" in line
    assert got == []  # not one override to a vehicle of the wrong kind
    assert not (tmp_path / "s.json").exists()


def test_no_heartbeat_exits_2_within_the_timeout() -> None:
    own, leader = fakes(heartbeat=False)
    with own, leader:
        p = run([*companion_args(own, leader), "--timeout", "1.5"])
    line = one_error_line(p)
    assert "no HEARTBEAT from uav1" in line and "within 1.5 s" in line
    assert "leader" not in line.split("within")[0]  # the leader did answer


@pytest.mark.parametrize(
    ("vehicle", "words"),
    [
        ("udpout:no-such-host.invalid:14560", "cannot resolve"),
        ("/dev/ttyNOPE0,57600", "no such serial device"),
        ("udpout:127.0.0.1:99999", "port 1..65535"),
        ("bogus:1.2.3.4:5", "unknown connection"),
    ],
    ids=["unresolvable", "no-serial", "bad-port", "scheme"],
)
def test_unusable_endpoint_exits_2(vehicle: str, words: str) -> None:
    leader = FakeVehicle(sysid=3)
    with leader:
        p = run(
            [
                *PROGRAM,
                "companion",
                SCENARIO,
                "--agent",
                "uav1",
                "--vehicle",
                vehicle,
                "--leader",
                leader.url,
                "--timeout",
                "2",
            ]
        )
    assert words in one_error_line(p)


def test_silent_endpoint_exits_2() -> None:
    """A port where nothing answers: no HEARTBEAT within the timeout."""
    leader = FakeVehicle(sysid=3)
    with leader:
        p = run(
            [
                *PROGRAM,
                "companion",
                SCENARIO,
                "--agent",
                "uav1",
                "--vehicle",
                DISCARD,
                "--leader",
                leader.url,
                "--timeout",
                "1",
            ]
        )
    assert "no HEARTBEAT from uav1 (udpout:127.0.0.1:9)" in one_error_line(p)


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (
            ["--agent", "uav9"],
            "--agent uav9: no such agent in scenario 'paper_2019_rectangle' (agents: uav1, uav2)",
        ),
        (["--agent", "uav1", "--peer", "uav9=udpout:127.0.0.1:9"], "--peer uav9: no such agent"),
        (["--speed", "0"], "--speed 0: must be > 0"),
        (["--sysid", "0"], "--sysid 0: must be a MAVLink id 1..255"),
        (["--peer", "uav2=udpout:127.0.0.1:9"], "need --agent"),
        (["--leader", "peer"], "--leader peer needs --agent"),
        (["--set", "formation.gamma=-1"], "formation.gamma"),
    ],
    ids=["agent", "peer", "speed", "sysid", "peer-without-agent", "leader-peer", "scenario"],
)
def test_bad_arguments_exit_2(args: list[str], words: str) -> None:
    p = run([*PROGRAM, "companion", SCENARIO, *args, "--timeout", "1"])
    assert words in one_error_line(p)


def test_overrides_at_the_control_rate_with_the_configured_ids(tmp_path: Path) -> None:
    """4 s of vehicle time at 10 Hz: one override per control period, every one from the
    configured ids to the vehicle's own system id, none lost on loopback."""
    stats = tmp_path / "stats.json"
    own, leader = fakes(sysid=7)
    with own, leader:
        p = run(
            companion_args(
                own,
                leader,
                "--duration",
                "4",
                "--sysid",
                "250",
                "--compid",
                "191",
                "--stats-json",
                str(stats),
            )
        )
        time.sleep(0.2)
        got = own.received()
    assert p.returncode == 0, p.stderr
    fig = json.loads(stats.read_text())
    assert fig["control_period_s"] == 0.1
    # the periods of 4 s at 10 Hz (the first at the first whole period after start): 40, of which
    # any the scheduler had to skip are counted as overruns
    assert fig["loop"]["periods"] + fig["loop"]["overruns"] in (40, 41)
    assert fig["packets"]["overrides_sent"] == fig["loop"]["periods"] == len(got)
    assert {(o.source_system, o.source_component, o.target_system) for o in got} == {(250, 191, 7)}
    assert all(1000 <= c <= 2000 for o in got for c in o.channels)
    assert leader.received() == []  # the leader flies on its own
    assert "period error p50" in p.stdout and "RC overrides" in p.stdout


def test_malformed_frames_are_counted_and_flight_goes_on(tmp_path: Path) -> None:
    stats = tmp_path / "stats.json"
    own, leader = fakes(corrupt_every=3)
    with own, leader:
        p = run(companion_args(own, leader, "--duration", "3", "--stats-json", str(stats)))
        sent_bad = own.corrupted_sent
    assert p.returncode == 0, p.stderr
    fig = json.loads(stats.read_text())
    counted = fig["vehicles"]["uav1"]["malformed"]
    assert 1 <= counted <= sent_bad
    assert fig["packets"]["malformed_frames"] == counted
    assert fig["vehicles"]["leader"]["malformed"] == 0
    assert fig["packets"]["overrides_sent"] == fig["loop"]["periods"] > 0
    assert "malformed frame(s) so far" in p.stderr and "Traceback" not in p.stderr


def _start(own: FakeVehicle, leader: FakeVehicle, stats: Path) -> subprocess.Popen:
    proc = subprocess.Popen(
        companion_args(own, leader, "--stats-json", str(stats)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while len(own.received()) < 10:
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"no overrides within 60 s: {proc.communicate()}")
        time.sleep(0.05)
    return proc


def finish(proc: subprocess.Popen, timeout: float) -> tuple[str, str]:
    """(stdout, stderr) once ``proc`` ends; killed (and the test failed) after ``timeout`` s."""
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail(f"the companion did not stop within {timeout:g} s")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_stops_the_overrides_and_exits_0(sig: signal.Signals, tmp_path: Path) -> None:
    stats = tmp_path / "stats.json"
    own, leader = fakes()
    with own, leader:
        proc = _start(own, leader, stats)
        proc.send_signal(sig)
        out, err = finish(proc, 30)
        time.sleep(0.3)
        got = own.received()
    assert proc.returncode == 0, err
    assert f"stopped by {sig.name}; no more RC overrides are sent" in err
    assert "RC_OVERRIDE_TIME" in err and "Traceback" not in err
    fig = json.loads(stats.read_text())
    assert fig["packets"]["overrides_sent"] == len(got)  # nothing after the count was taken
    assert "period error" in out


def test_stale_own_state_is_a_safe_stop(tmp_path: Path) -> None:
    """The own vehicle (the time base) stops sending its state (heartbeats go on): no control
    period runs without its time stamps, and once it has been silent for
    environment.network.max_age_s (2 s) of vehicle time the companion says why and exits 1."""
    stats = tmp_path / "stats.json"
    own, leader = fakes()
    with own, leader:
        proc = _start(own, leader, stats)
        muted_at = own.mute_after_s = own.now()
        _out, err = finish(proc, 60)
        got = own.received()
    assert proc.returncode == 1, err
    assert "safe stop: uav1 has sent no state for" in err and "max_age_s = 2 s" in err
    assert "Traceback" not in err
    # the control periods run on the vehicle's time stamps: with none arriving, none runs (the
    # last override leaves within half a period of the last state, plus the wire), and the
    # companion stops once the silence reaches max_age_s
    assert got[-1].t_s <= muted_at + 0.05 + 0.25 * SPEED
    assert json.loads(stats.read_text())["stop"].startswith("uav1 has sent no state")


def test_formation_shape_and_a_silent_second_vehicle(tmp_path: Path) -> None:
    """One process for the formation (a virtual leader, computed in the companion): both
    vehicles driven; when the second one (not the time base) goes silent, its state ages past
    max_age_s while the first keeps the clock going: a safe stop naming it, exit 1."""
    stats = tmp_path / "stats.json"
    one = FakeVehicle(sysid=1, speed=SPEED, position_m=(-40.0, 20.0, -80.0))
    two = FakeVehicle(sysid=2, speed=SPEED, position_m=(-40.0, -20.0, -120.0))
    args = [*PROGRAM, "companion", "x8_virtual_rectangle", "--vehicle", f"uav1={one.url}",
            "--vehicle", f"uav2={two.url}", "--speed", str(SPEED), "--timeout", "5",
            "--stats-json", str(stats)]  # fmt: skip
    with one, two:
        proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 60
        while len(two.received()) < 10 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        muted_at = two.mute_after_s = two.now()
        _out, err = finish(proc, 60)
        got_one, got_two = one.received(), two.received()
    assert proc.returncode == 1, err
    assert "safe stop: uav2's state is" in err and "max_age_s = 2 s" in err
    fig = json.loads(stats.read_text())
    assert fig["agents"] == ["uav1", "uav2"]
    assert {(o.target_system) for o in got_one} == {1} and {o.target_system for o in got_two} == {2}
    # to both, every period but the last, which found uav2's state too old
    assert len(got_one) == len(got_two) == fig["loop"]["periods"] - 1
    # uav2's overrides went on (on dead-reckoned states) until its state was 2 s old
    assert muted_at + 1.5 <= got_two[-1].t_s <= muted_at + 2.0 + 0.1 + 0.25 * SPEED
    assert fig["packets"]["leader_samples"] > 0  # the virtual leader, sampled here
