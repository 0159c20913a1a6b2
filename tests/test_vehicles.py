"""``testbed vehicles`` as a MAVLink vehicle, seen by a pymavlink client over loopback (issue 19).

One server (a high x8_virtual_circle: two X8 followers, 10 x real time, free ports) for the
module; each test talks to it as a ground station would and reads everything in simulated time
(time_boot_ms). The SIGTERM test and the bad inputs run their own short processes, so each test
passes alone as in the file.
"""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys

import pytest
from vehicles_harness import Client, Server

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
MAV_CMD_SET_MESSAGE_INTERVAL, MAV_CMD_DO_SET_MODE = 511, 176
MSG_GLOBAL_POSITION_INT = 33
STREAM_EXTRA1 = 10


HIGH_CIRCLE = """\
name: high_circle
description: x8_virtual_circle 400 m higher (at trim sticks this FBWA sinks about 2 m/s)
seed: 1
duration_s: 400
plant: jsbsim
dimension: 3
rates_hz: {physics: 120, autopilot: 60, control: 10}
origin: {lat_deg: 38.05, lon_deg: -84.60, alt_m: 300}
leader:
  kind: virtual
  path: {type: circle, radius_m: 300, speed_mps: 18, altitude_m: 500, clockwise: true}
agents:
  - {id: uav1, offset_m: [-10, 10, 20], alpha: [105, 105, 31.5],
     initial: {position_m: [-60, -330, -490], speed_mps: 18, heading_deg: 30}}
  - {id: uav2, offset_m: [-10, -10, -20], alpha: [105, 105, 31.5],
     initial: {position_m: [-30, -250, -510], speed_mps: 18, heading_deg: -20}}
formation: {edges: [[uav1, uav2]], beta: [50, 50, 15], gamma: 1.0, eta: 0.0003, nu1: 250000,
            nu2: 1, speed_model: {f_per_s: -0.4, g_per_s: 0.4}}
"""


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    folder = tmp_path_factory.mktemp("vehicles")
    (folder / "high_circle.yaml").write_text(HIGH_CIRCLE)
    s = Server(folder / "run", str(folder / "high_circle.yaml"), 10.0)
    yield s
    if s.proc.poll() is None:
        s.proc.kill()
        s.proc.wait()


def _client(server, name: str, sysid: int = 255) -> Client:
    host, port, target = server.endpoints[name]
    c = Client(host, port, sysid, target)
    assert c.recv("HEARTBEAT") is not None
    return c


def test_sigterm_writes_the_run_directory(tmp_path):
    """A server of its own (the shipped x8_virtual_circle: its trims are in the table, so it
    starts quickly; first in the file, before the module's server is up to share the CPU), fed
    a known count of each input, then stopped by SIGTERM mid-flight: exit 0 and a run
    directory whose summary holds the live vehicles' counters, exactly as fed (not zeros of
    fresh ones, nor another vehicle's), the time flown (at least what the vehicle told us,
    short of --duration: stopped, not completed) and a tlog with what the vehicle sent and
    every valid frame it received (the overrides, ignored ones too) up to the stop."""
    from pymavlink import mavutil

    from testbed.telemetry.tlog import EPOCH_UNIX_S

    s = Server(tmp_path / "run", "x8_virtual_circle", 10.0, 60.0)
    try:
        c = _client(s, "uav1")
        host, port, _ = s.endpoints["uav1"]
        c.m.mav.srcSystem = 254  # not SYSID_MYGCS: ignored
        for _ in range(4):
            c.override(1600)
        c.m.mav.srcSystem = 255
        for _ in range(3):
            c.override(1600)  # taken; then none: it lapses RC_OVERRIDE_TIME (3 s) later
        bad = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        frame = c.m.mav.heartbeat_encode(6, 8, 0, 0, 0).pack(c.m.mav)
        for data in (b"\x00" * 40, b"hello", frame[:-3], frame[:-1] + bytes([frame[-1] ^ 0xFF]),
                     frame + frame[:6]):  # fmt: skip
            bad.sendto(data, (host, port))
        bad.close()
        c.m.mav.heartbeat_send(6, 8, 0, 0, 0)  # the last frame above was valid: answer us again
        c.collect([], 4.0)  # past the lapse
        seen_s = c.t_s  # the newest vehicle time it sent us
        c.close()
        code, _, err = s.stop()
    finally:
        if s.proc.poll() is None:
            s.proc.kill()
            s.proc.wait()
    assert code == 0, err
    assert "Traceback" not in err
    summary = json.loads((s.out_dir / "summary.json").read_text())
    assert summary["status"] == "stopped"
    assert seen_s >= 4.0 and seen_s <= summary["sim_time_s"] < 60.0
    rows = {r["name"]: r for r in summary["vehicles"]["vehicles"]}
    counters = rows["uav1"]["counters"]
    assert counters["overrides_ignored_sysid"] == 4
    assert counters["overrides_accepted"] == 3
    assert counters["override_timeouts"] == 1
    assert counters["malformed"] == 5
    assert rows["uav2"]["counters"]["malformed"] == rows["uav2"]["counters"]["messages_in"] == 0
    log = mavutil.mavlink_connection(str(s.out_dir / "tlog" / "uav1.tlog"))
    kinds, overrides, last_s = set(), 0, 0.0
    while (msg := log.recv_match()) is not None:
        kinds.add(msg.get_type())
        overrides += msg.get_type() == "RC_CHANNELS_OVERRIDE"
        last_s = max(last_s, msg._timestamp - EPOCH_UNIX_S)
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "GPS_RAW_INT"} <= kinds
    assert overrides == 7  # every valid frame received is logged, the ignored ones too
    assert seen_s <= last_s <= summary["sim_time_s"] + 1e-6


def test_heartbeat_is_an_armed_arduplane_in_fbwa(server):
    assert set(server.endpoints) == {"uav1", "uav2"}
    assert [server.endpoints[n][2] for n in ("uav1", "uav2")] == [1, 2]
    c = _client(server, "uav1")
    hb = c.recv("HEARTBEAT")
    assert (hb.type, hb.autopilot, hb.custom_mode) == (1, 3, 5)  # fixed wing, APM, FBWA
    assert hb.base_mode & 128 and hb.base_mode & 1  # armed, custom mode
    c.close()


def test_streams_at_requested_rates(server):
    c = _client(server, "uav2")
    ack = c.command(MAV_CMD_SET_MESSAGE_INTERVAL, MSG_GLOBAL_POSITION_INT, 50_000)  # 20 Hz
    assert ack.result == 0
    c.m.mav.request_data_stream_send(c.target, 1, STREAM_EXTRA1, 4, 1)  # ATTITUDE at 4 Hz
    c.collect([], 0.5)  # let the requests act
    msgs = c.collect(["GLOBAL_POSITION_INT", "ATTITUDE"], 3.0)
    t0, t1 = msgs[0].time_boot_ms, msgs[-1].time_boot_ms

    def per_s(kind: str) -> float:
        times = [m.time_boot_ms for m in msgs if m.get_type() == kind]
        return (len(times) - 1) / ((times[-1] - times[0]) / 1000.0)

    assert t1 - t0 >= 2900
    assert per_s("GLOBAL_POSITION_INT") == pytest.approx(20.0, rel=0.06)
    assert per_s("ATTITUDE") == pytest.approx(4.0, rel=0.1)
    c.close()


def _roll_deg(msgs) -> list[float]:
    return [math.degrees(m.roll) for m in msgs if m.get_type() == "ATTITUDE"]


def test_override_taken_from_the_gcs_id_only_and_lapses_to_trim(server):
    c = _client(server, "uav1")
    c.command(MAV_CMD_SET_MESSAGE_INTERVAL, 65, 50_000)  # RC_CHANNELS (the RC input) at 20 Hz

    def from_254() -> None:  # the same link (the vehicle answers its last sender), system 254
        c.m.mav.srcSystem = 254
        c.override(2000)
        c.m.mav.srcSystem = 255

    # right stick from system 254: ignored, the input stays at trim and the wings level
    msgs = c.collect(["RC_CHANNELS", "ATTITUDE"], 2.0, send=from_254)
    assert {m.chan1_raw for m in msgs if m.get_type() == "RC_CHANNELS"} == {1500}
    assert max(abs(r) for r in _roll_deg(msgs)[-10:]) < 10.0
    # the same from 255 (SYSID_MYGCS): taken, full right stick banks to ROLL_LIMIT_DEG (50)
    msgs = c.collect(["RC_CHANNELS", "ATTITUDE"], 4.0, send=lambda: c.override(2000))
    assert [m.chan1_raw for m in msgs if m.get_type() == "RC_CHANNELS"][-1] == 2000
    assert max(_roll_deg(msgs)) > 35.0
    last_sent = c.t_s  # the override stream stops here (simulated s; sent after this time)
    msgs = c.collect(["RC_CHANNELS", "ATTITUDE", "HEARTBEAT"], 8.0)
    rc = [(m.time_boot_ms / 1000.0, m.chan1_raw) for m in msgs if m.get_type() == "RC_CHANNELS"]
    back = next(t for t, ch1 in rc if ch1 == 1500)
    # RC_OVERRIDE_TIME = 3 s after the last override, within the client's latency (<= 0.5 s)
    assert 3.0 - 0.05 <= back - last_sent <= 3.0 + 0.5
    assert all(ch1 == 1500 for t, ch1 in rc if t > back)
    # the vehicle keeps flying, wings back to level, still sending its heartbeat
    assert max(abs(r) for r in _roll_deg(msgs)[-10:]) < 10.0
    assert any(m.get_type() == "HEARTBEAT" for m in msgs)
    c.close()


def test_param_set_takes_effect_on_the_fbwa(server):
    c = _client(server, "uav2")
    assert c.param("ROLL_LIMIT_DEG").param_value == 50.0
    assert c.param("ROLL_LIMIT_DEG", 20.0).param_value == 20.0
    assert c.param("ROLL_LIMIT_DEG", -5.0).param_value == 20.0  # refused: the value in force
    assert c.param("ROLL_LIMIT_DEG").param_value == 20.0
    msgs = c.collect(["ATTITUDE"], 6.0, send=lambda: c.override(2000))
    bank = _roll_deg(msgs)[-20:]  # settled on full right stick: the new limit, not 50
    assert 16.0 < sum(bank) / len(bank) < 24.0
    c.collect([], 4.0)  # the override lapses before other tests
    c.close()


def test_mode_changes_between_fbwa_and_stabilize(server):
    c = _client(server, "uav2")
    assert c.command(MAV_CMD_DO_SET_MODE, 1, 2).result == 0  # STABILIZE
    hb = c.recv("HEARTBEAT")
    assert hb.custom_mode == 2
    msgs = c.collect(["ATTITUDE"], 4.0, send=lambda: c.override(2000))
    assert max(abs(r) for r in _roll_deg(msgs)[-10:]) < 10.0  # sticks ignored: wings level
    assert c.command(MAV_CMD_DO_SET_MODE, 1, 0).result == 4  # MANUAL: not modelled, FAILED
    assert c.command(MAV_CMD_DO_SET_MODE, 1, 5).result == 0
    assert c.recv("HEARTBEAT").custom_mode == 5
    c.collect([], 4.0)
    c.close()


def test_malformed_datagrams_are_counted_and_ignored(server):
    c = _client(server, "uav1")
    host, port, _ = server.endpoints["uav1"]
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    frame = c.m.mav.heartbeat_encode(6, 8, 0, 0, 0).pack(c.m.mav)
    bad = [
        b"\x00" * 40,
        b"hello",
        frame[:-3],
        frame[:-2] + bytes([frame[-2] ^ 0xFF, frame[-1]]),
        frame + frame[:6],
    ]  # a whole frame, then the start of one that never ends
    for data in bad:
        s.sendto(data, (host, port))
    s.close()
    c.command(MAV_CMD_SET_MESSAGE_INTERVAL, 1, 100_000)  # SYS_STATUS at 10 Hz
    c.collect([], 1.0)
    status = c.recv("SYS_STATUS")
    assert status.errors_comm == len(bad)
    assert c.recv("HEARTBEAT") is not None  # still serving
    c.close()


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "testbed", "vehicles", *args],
                          capture_output=True, text=True, timeout=120)  # fmt: skip


@pytest.mark.parametrize("args, words", [
    (["no_such_scenario"], "no_such_scenario"),
    (["unicycle_m2"], "no vehicle to serve"),
    (["x8_virtual_circle", "--speed", "0"], "--speed"),
    (["x8_virtual_circle", "--speed", "-2"], "--speed"),
])  # fmt: skip
def test_bad_input_exits_2_with_one_line(tmp_path, args, words):
    r = _run(*args, "--out", str(tmp_path / "run"))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0]
    assert not (tmp_path / "run").exists()


def test_port_in_use_exits_2(tmp_path):
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    port = busy.getsockname()[1]
    try:
        r = _run("x8_virtual_circle", "--base-port", str(port - 10), "--out", str(tmp_path / "r"))
    finally:
        busy.close()
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f"port {port}" in lines[0] and "in use" in lines[0]


def _served(state, rates: dict[str, float]) -> list:
    """The messages one Vehicle (no server) sends for ``state`` at the given rates, read from
    a loopback socket as a ground station reads them."""
    from pymavlink.dialects.v20 import common as mavlink2

    from testbed.autopilot.fbwa import FBWAParams
    from testbed.flightline.vehicle import Vehicle
    from testbed.flightline.vehicle_params import VehicleParams
    from testbed.geodesy import Origin

    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(5.0)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    try:
        v = Vehicle("uav1", sock, VehicleParams(FBWAParams(), 1), Origin(38.05, -84.6, 300.0),
                    io_hz=10.0, default_rates_hz=rates, out=gcs.getsockname())  # fmt: skip
        v.service(state)
        parser = mavlink2.MAVLink(None)
        return parser.parse_buffer(gcs.recv(65535)) or []
    finally:
        sock.close()
        gcs.close()


def _state(surfaces, gps_valid: bool = True):
    import numpy as np

    from testbed.flightline.vehicle import TelemetryState

    z = np.zeros(3)
    return TelemetryState(2.0, np.array([10.0, 20.0, -100.0]), np.array([15.0, 5.0, 0.0]), z, z,
                          18.0, surfaces, (1.9, np.array([11.0, 19.0, -101.0]),
                                           np.array([15.0, 5.0, 0.0]), gps_valid))  # fmt: skip


@pytest.mark.parametrize("ail, elev, thr", [
    (0.0, 0.0, 0.0), (0.5, 0.0, 0.3), (-0.4, 0.0, 1.0), (0.0, 0.6, 0.5), (0.0, -0.7, 0.5),
    (0.3, -0.2, 0.8), (-0.9, 0.8, 0.1),
])  # fmt: skip
def test_servo_output_is_arduplanes_elevon_mix_of_the_fbwa_commands(ail, elev, thr):
    """SERVO_OUTPUT_RAW as ArduPlane on a flying wing: servo1 left elevon, servo2 right elevon,
    servo3 throttle. Decoded back independently of the encoder: ArduPlane's mixer (MIXING_GAIN
    0.5, SERVOx 1100/1500/1900 us) with its elevator = minus ours (ours +1 trailing edge down)
    gives left = 1500 - 200 (elev + ail), right = 1500 - 200 (elev - ail), so ail = (right -
    left) / 400 and elev = (3000 - left - right) / 400; the throttle 1000..2000 us. Physically:
    a right-roll command (ail > 0) puts the left elevon's trailing edge down (PWM below trim)
    and the right one's up."""
    (servo,) = [m for m in _served(_state((ail, elev, thr)), {"SERVO_OUTPUT_RAW": 10.0})
                if m.get_type() == "SERVO_OUTPUT_RAW"]  # fmt: skip
    left, right, throttle = servo.servo1_raw, servo.servo2_raw, servo.servo3_raw
    assert servo.time_usec == 2_000_000 and servo.servo4_raw == 0
    assert (right - left) / 400.0 == pytest.approx(ail, abs=0.003)  # PWM rounding: 1 us
    assert (3000.0 - left - right) / 400.0 == pytest.approx(elev, abs=0.003)
    assert (throttle - 1000.0) / 1000.0 == pytest.approx(thr, abs=0.001)
    if ail > 0.1 and abs(elev) < 0.05:
        assert left < 1500 < right


def test_gps_raw_int_says_what_the_tlogs_say():
    """Satellites and HDOP/VDOP: the fixed values the tlogs log (10, 0.9, 1.4; docs/flightline.md),
    not "unknown"; with no fix, fix_type 1 (NO_FIX; 0 is no GPS) and DOP/satellites unknown."""
    (fix,) = [m for m in _served(_state((0.0, 0.0, 0.5)), {"GPS_RAW_INT": 10.0})
              if m.get_type() == "GPS_RAW_INT"]  # fmt: skip
    assert (fix.fix_type, fix.satellites_visible, fix.eph, fix.epv) == (3, 10, 90, 140)
    assert fix.time_usec == 1_900_000
    assert fix.vel == round(100 * math.hypot(15.0, 5.0))
    (none,) = [m for m in _served(_state((0.0, 0.0, 0.5), False), {"GPS_RAW_INT": 10.0})
               if m.get_type() == "GPS_RAW_INT"]  # fmt: skip
    assert (none.fix_type, none.satellites_visible, none.eph, none.lat) == (1, 255, 65535, 0)
