"""MAVLink telemetry logs: a 20 s paper-scenario run written to one .tlog per aircraft, read back
with pymavlink (as mavlogdump does), against the simulated states and the frames sent; two runs
give identical bytes; the live UDP output against a local socket."""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
from collections import Counter
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from testbed.assembly import assemble, params
from testbed.assembly.telemetry import run_info
from testbed.build import load_and_build
from testbed.geodesy import Origin, ned_from_geodetic
from testbed.plants.aircraft_fleet import FleetState
from testbed.telemetry.tlog import (
    EPOCH_US,
    TlogBlock,
    TlogWriter,
    UdpMavlinkOutput,
    rc_throttle_pwm,
    tlog_block,
)

DURATION_S = 20.0
STATE_TYPES = ("GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "SERVO_OUTPUT_RAW")
OUTAGE = "faults=[{kind: gps_outage, agents: [uav2], start_s: 10, end_s: 12}]"
"""uav2's receiver makes no fix from 10 s to 12 s: no GPS_RAW_INT then, SYS_STATUS GPS unhealthy."""
FDM_READ = ("fcs/aileron-cmd-norm", "fcs/elevator-cmd-norm", "fcs/throttle-cmd-norm",
            "fcs/throttle-pos-norm", "propulsion/engine/current-amperes",
            "fcs/x8/elevon-left-cmd-rad", "fcs/x8/elevon-right-cmd-rad")  # fmt: skip


@dataclass
class Capture:
    """What the bus held each time the tlog block logged (same guards as the block)."""

    name: str = "capture"
    period_ticks: int = 1
    at_end: bool = True
    t: list[float] = field(default_factory=list)
    position: list[np.ndarray] = field(default_factory=list)
    euler: list[np.ndarray] = field(default_factory=list)
    frames: list[list[bytes]] = field(default_factory=list)  # per aircraft, each frame once
    pwm: list[np.ndarray] = field(default_factory=list)  # followers' (n, 3) PWM per control step
    receiver: object = None  # the run's GNSS receivers (read after the tlog block, same tick)
    fleet: list = field(default_factory=list)  # the JSBSim aircraft
    fixes: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = field(
        default_factory=list
    )  # (t_fix, position, velocity, valid) per firing
    fdm: list[np.ndarray] = field(default_factory=list)  # (aircraft, len(FDM_READ)) per firing
    outage: list[np.ndarray] = field(default_factory=list)
    _last_tick: int = -1
    _last_sent: object = None

    def step(self, tick: int, t: float, bus: dict) -> None:
        if tick == self._last_tick:
            return None
        self._last_tick = tick
        st = bus["aircraft"]
        self.t.append(t)
        fix = self.receiver.latest(tick)
        self.fixes.append((fix.t_fix_s, fix.position, fix.velocity, fix.valid))
        self.outage.append(self.receiver.outage)
        self.fdm.append(np.array([[a.fdm[p] for p in FDM_READ] for a in self.fleet]))
        self.position.append(st.position_m.copy())
        self.euler.append(st.euler_rad.copy())
        sent = list(bus["rc.frames"]) + list(bus.get("rc.frames.leader") or [])
        if not self.frames:
            self.frames = [[] for _ in sent]
        if bus["rc.frames"] is not self._last_sent:  # a new control step's frames
            self._last_sent = bus["rc.frames"]
            self.pwm.append(bus["middle_loop"].pwm.copy())
        for k, f in enumerate(sent):
            if not self.frames[k] or self.frames[k][-1] is not f:
                self.frames[k].append(f)
        return None


@dataclass
class Run:
    paths: list[Path]
    origin: Origin
    capture: Capture
    block: TlogBlock
    fire_counts: dict[str, int]
    physics_hz: float


def _run(directory: Path) -> Run:
    built = load_and_build("paper_2019_rectangle", [OUTAGE], duration_s=DURATION_S)
    sc = built.scenario
    assembly = assemble(built)
    sim, handles = assembly.simulation, assembly.handles
    block = tlog_block(run_info(built), directory, handles=handles)
    control = sc.period_ticks(sc.rates_hz.control)
    assert block.period_ticks == control
    capture = Capture(period_ticks=control, receiver=handles["gps.receiver"],
                      fleet=handles["fleet.properties"])  # fmt: skip
    sim.blocks += [block, capture]
    with block:
        result = sim.run()
    assert result.status == "completed"
    origin = params.origin(sc.origin)
    paths = [w.path for w in block.writers]
    return Run(paths, origin, capture, block, result.fire_counts, sc.rates_hz.physics)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Run, Run]:
    return _run(tmp_path_factory.mktemp("a")), _run(tmp_path_factory.mktemp("b"))


def _read(path: Path, **kwargs) -> list:
    """Every message in a tlog, through pymavlink's tlog reader."""
    log = mavutil.mavlink_connection(str(path), **kwargs)
    msgs = []
    while (m := log.recv_match()) is not None:
        msgs.append(m)
    log.close()
    return msgs


def test_one_log_per_aircraft(runs: tuple[Run, Run]) -> None:
    run = runs[0]
    assert [p.name for p in run.paths] == ["uav1.tlog", "uav2.tlog", "leader.tlog"]
    assert [w.system_id for w in run.block.writers] == [1, 2, 3]
    assert run.block.skipped == 0


def test_message_counts(runs: tuple[Run, Run]) -> None:
    run = runs[0]
    control_steps = run.fire_counts["middle_loop"]
    assert control_steps == round(DURATION_S * 10)
    assert run.fire_counts["tlog"] == control_steps + 1  # + the final sample at t = duration
    for k, path in enumerate(run.paths):
        msgs = _read(path)
        counts = Counter(m.get_type() for m in msgs)
        for kind in STATE_TYPES:
            assert counts[kind] == control_steps + 1, (path.name, kind)
        assert counts["HEARTBEAT"] == round(DURATION_S) + 1  # t = 0, 1, ..., 20 s
        assert counts["SYS_STATUS"] == counts["HEARTBEAT"]
        assert counts["RC_CHANNELS_OVERRIDE"] == control_steps  # not again at the final sample
        # a fix every 0.2 s measured at 0, 0.2, ..., 19.8 s (each is available 0.117 s later);
        # uav2's receiver makes none at 10.0-11.8 s (the outage)
        assert counts["GPS_RAW_INT"] == round(DURATION_S * 5) - (10 if k == 1 else 0)
        assert set(counts) == {*STATE_TYPES, "HEARTBEAT", "RC_CHANNELS_OVERRIDE",
                               "GPS_RAW_INT", "SYS_STATUS"}  # fmt: skip
        own = [m for m in msgs if m.get_type() != "RC_CHANNELS_OVERRIDE"]
        assert {(m.get_srcSystem(), m.get_srcComponent()) for m in own} == {(k + 1, 1)}
        seqs = [m.get_seq() for m in own]
        assert seqs == [i % 256 for i in range(len(own))]  # no gap, no duplicate
        hb = next(m for m in msgs if m.get_type() == "HEARTBEAT")
        assert hb.type == mavlink2.MAV_TYPE_FIXED_WING
        assert hb.autopilot == mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert hb.custom_mode == 5 and hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED


def test_timestamps_are_epoch_plus_sim_time(runs: tuple[Run, Run]) -> None:
    run = runs[0]
    times = run.capture.t
    assert times[0] == 0.0 and times[-1] == DURATION_S
    expected = [(EPOCH_US + round(t * 1e6)) * 1.0e-6 for t in times]
    for path in run.paths:
        # mavlogdump reads the same way: mavlogfile with timestamps, msg._timestamp (s)
        msgs = _read(path, notimestamps=False)
        stamps = [m._timestamp for m in msgs]
        assert all(b >= a for a, b in pairwise(stamps))
        for kind in STATE_TYPES:
            assert [m._timestamp for m in msgs if m.get_type() == kind] == expected
        for kind in ("GLOBAL_POSITION_INT", "ATTITUDE"):
            boot = [m.time_boot_ms for m in msgs if m.get_type() == kind]
            assert boot == [round(t * 1000) for t in times]
        beats = [m._timestamp - EPOCH_US * 1e-6 for m in msgs if m.get_type() == "HEARTBEAT"]
        np.testing.assert_allclose(beats, np.arange(round(DURATION_S) + 1), atol=1e-6)
    assert stamps[0] == 1546300800.0  # 2019-01-01T00:00:00Z


def test_positions_and_attitudes_decode_to_the_simulation(runs: tuple[Run, Run]) -> None:
    run = runs[0]
    o = run.origin
    m, n = o.radii()
    tol_north = math.radians(1e-7) * m / 2 + 1e-9  # half a degE7 step, in metres
    tol_east = math.radians(1e-7) * n * math.cos(math.radians(o.lat_deg)) / 2 + 1e-9
    truth = np.array(run.capture.position)  # (samples, aircraft, 3)
    euler = np.array(run.capture.euler)
    for k, path in enumerate(run.paths):
        msgs = _read(path)
        gpi = [x for x in msgs if x.get_type() == "GLOBAL_POSITION_INT"]
        decoded = np.array([ned_from_geodetic(o, x.lat * 1e-7, x.lon * 1e-7, x.alt / 1000.0)
                            for x in gpi])  # fmt: skip
        err = np.abs(decoded - truth[:, k])
        assert err[:, 0].max() <= tol_north and err[:, 1].max() <= tol_east
        assert err[:, 2].max() <= 0.5e-3 + 1e-9
        rel = np.array([-x.relative_alt / 1000.0 for x in gpi])
        assert np.abs(rel - truth[:, k, 2]).max() <= 0.5e-3 + 1e-9
        att = np.array([[x.roll, x.pitch, x.yaw] for x in msgs if x.get_type() == "ATTITUDE"])
        want = euler[:, k].copy()
        want[:, 2] = (want[:, 2] + np.pi) % (2 * np.pi) - np.pi
        np.testing.assert_allclose(att, want, rtol=1e-6, atol=1e-7)
        hud = [x for x in msgs if x.get_type() == "VFR_HUD"]
        np.testing.assert_allclose([x.alt for x in hud], o.alt_m - truth[:, k, 2], atol=1e-3)
        assert all(0 <= x.throttle <= 100 for x in hud)


def test_rc_overrides_are_the_frames_sent(runs: tuple[Run, Run]) -> None:
    run = runs[0]
    pwm = np.array(run.capture.pwm)  # (control steps, followers, 3)
    for k, path in enumerate(run.paths):
        rc = [m for m in _read(path) if m.get_type() == "RC_CHANNELS_OVERRIDE"]
        assert [bytes(m.get_msgbuf()) for m in rc] == run.capture.frames[k]
        assert all(m.get_srcSystem() == 255 and m.target_system == k + 1 for m in rc)
        chans = np.array([[m.chan1_raw, m.chan2_raw, m.chan3_raw] for m in rc])
        if k < pwm.shape[1]:  # followers: the middle loop's PWM
            np.testing.assert_array_equal(chans, pwm[:, k])
        throttle = [rc_throttle_pwm(f) for f in run.capture.frames[k]]
        assert throttle == chans[:, 2].tolist()


def test_gps_raw_int_is_each_new_fix_of_the_receiver(runs: tuple[Run, Run]) -> None:
    """One GPS_RAW_INT per fix the aircraft's receiver produced, logged at the first control
    step that has it, with the fix's epoch, measured position and velocity (not the truth)."""
    run = runs[0]
    o = run.origin
    m, n = o.radii()
    tol_north = math.radians(1e-7) * m / 2 + 1e-9
    tol_east = math.radians(1e-7) * n * math.cos(math.radians(o.lat_deg)) / 2 + 1e-9
    for k, path in enumerate(run.paths):
        want = []  # (logged at, epoch, position, velocity): the capture's own reading
        last = math.nan
        for t, (t_fix, pos, vel, valid) in zip(run.capture.t, run.capture.fixes, strict=True):
            if valid[k] and t_fix[k] != last:
                last = t_fix[k]
                want.append((t, t_fix[k], pos[k], vel[k]))
        msgs = _read(path, notimestamps=False)
        gps = [x for x in msgs if x.get_type() == "GPS_RAW_INT"]
        assert len(gps) == len(want) > 0
        for x, (t, t_fix, pos, vel) in zip(gps, want, strict=True):
            assert x._timestamp == pytest.approx((EPOCH_US + round(t * 1e6)) * 1e-6, abs=1e-6)
            assert x.time_usec == EPOCH_US + round(t_fix * 1e6)
            assert x.fix_type == 3 and x.satellites_visible > 0
            got = ned_from_geodetic(o, x.lat * 1e-7, x.lon * 1e-7, x.alt / 1000.0)
            assert abs(got[0] - pos[0]) <= tol_north and abs(got[1] - pos[1]) <= tol_east
            assert abs(got[2] - pos[2]) <= 0.5e-3 + 1e-9
            assert abs(x.vel / 100.0 - math.hypot(vel[0], vel[1])) <= 0.005 + 1e-9
            cog = math.degrees(math.atan2(vel[1], vel[0])) % 360.0
            assert abs((x.cog / 100.0 - cog + 180.0) % 360.0 - 180.0) <= 0.005 + 1e-9
            # the default GNSS model: 1.5 m GM + 0.3 m white per horizontal axis
            assert x.h_acc == round(1000 * math.sqrt(2 * (1.5**2 + 0.3**2)))
        fix_times = [w[1] for w in want]
        step = np.diff(fix_times)
        np.testing.assert_allclose(step[step < 0.3], 0.2, atol=1e-9)  # 5 Hz, but the outage
        if k == 1:  # uav2: the fixes measured in [10, 12) s are missing, none other
            assert [round(a, 1) for a in fix_times if 9.9 < a < 12.1] == [12.0]


def test_servo_output_raw_is_the_fbwa_through_arduplanes_elevon_mixer(
    runs: tuple[Run, Run],
) -> None:
    """SERVO_OUTPUT_RAW servo1/2/3 = elevon left, right, throttle: decoded with ArduPlane's
    mixer (MIXING_GAIN 0.5, +-400 us about 1500, PWM above trim = trailing edge up) they are the
    elevon commands of the airframe's own mixer (fcs/x8/elevon-*-cmd-rad, +-30 deg, trailing
    edge down) and the FBWA's throttle command."""
    run = runs[0]
    fdm = np.array(run.capture.fdm)  # (firings, aircraft, FDM_READ)
    for k, path in enumerate(run.paths):
        servo = [x for x in _read(path) if x.get_type() == "SERVO_OUTPUT_RAW"]
        pwm = np.array([[x.servo1_raw, x.servo2_raw, x.servo3_raw, x.servo4_raw] for x in servo])
        assert len(pwm) == len(fdm)
        assert (pwm[:, 3] == 0).all()  # no output assigned
        # 1 us = 0.15 deg; the airframe clips each elevon to +-30 deg, the PWM does not
        lim = math.radians(30)
        left_rad = np.clip(-(pwm[:, 0] - 1500) / 200.0 * lim, -lim, lim)
        right_rad = np.clip(-(pwm[:, 1] - 1500) / 200.0 * lim, -lim, lim)
        tol = 0.5 / 200.0 * math.radians(30) + 1e-9
        np.testing.assert_allclose(left_rad, fdm[:, k, 5], atol=tol)
        np.testing.assert_allclose(right_rad, fdm[:, k, 6], atol=tol)
        np.testing.assert_allclose(pwm[:, 2], 1000 + 1000 * fdm[:, k, 2], atol=0.5 + 1e-9)
        assert np.ptp(pwm[:, 0]) > 20 and np.ptp(pwm[:, 1]) > 20  # the elevons do move
        assert [x.time_usec for x in servo] == [round(t * 1e6) for t in run.capture.t]


def test_sys_status_battery_and_gps_health(runs: tuple[Run, Run]) -> None:
    """SYS_STATUS once a second: the GPS healthy but while uav2's receiver is out; the battery
    at the motor model's 15.8 V, its current the ESC's throttle x motor current."""
    run = runs[0]
    gps_bit = mavlink2.MAV_SYS_STATUS_SENSOR_GPS
    fdm = np.array(run.capture.fdm)
    times = np.array(run.capture.t)
    for k, path in enumerate(run.paths):
        status = [x for x in _read(path, notimestamps=False) if x.get_type() == "SYS_STATUS"]
        assert len(status) == round(DURATION_S) + 1
        for x in status:
            t = x._timestamp - EPOCH_US * 1e-6
            i = int(np.argmin(np.abs(times - t)))
            assert x.onboard_control_sensors_present & gps_bit
            out = bool(run.capture.outage[i][k])
            assert out == (k == 1 and 10.0 <= t < 12.0)
            assert bool(x.onboard_control_sensors_health & gps_bit) == (not out)
            assert x.voltage_battery == 15800 and x.battery_remaining == -1
            current = max(0.0, fdm[i, k, 3] * fdm[i, k, 4])  # a windmilling prop: no charge
            assert x.current_battery == pytest.approx(100 * current, abs=0.5 + 1e-9)
            # never more than the 79.7 A of full throttle held static (X8 facts, JSBSim check)
            assert 0 <= x.current_battery <= 7970
        # every aircraft starts trimmed in level flight at 18 m/s: 12.3 A from the battery
        # (X8 facts: S10's operating point, throttle 0.547, motor 22.5 A at 8.64 V)
        assert status[0].current_battery == pytest.approx(1230, rel=0.05)


def test_two_runs_are_byte_identical(runs: tuple[Run, Run]) -> None:
    a, b = runs
    for pa, pb in zip(a.paths, b.paths, strict=True):
        assert pa.read_bytes() == pb.read_bytes()
        assert pa.stat().st_size > 30_000


def test_mavlogdump_reads_the_log(runs: tuple[Run, Run]) -> None:
    script = Path(sys.executable).parent / "mavlogdump.py"
    if not script.exists():
        pytest.skip("mavlogdump.py is not installed beside the interpreter")
    out = subprocess.run(
        [sys.executable, str(script), "--types", "HEARTBEAT,GLOBAL_POSITION_INT",
         str(runs[0].paths[0])],
        capture_output=True, text=True, timeout=60, check=True,
    ).stdout.splitlines()  # fmt: skip
    assert out[0].startswith("2019-01-01 00:00:00.00: HEARTBEAT")
    assert out[-1].startswith("2019-01-01 00:00:20.00: GLOBAL_POSITION_INT")
    assert len(out) == round(DURATION_S) + 1 + round(DURATION_S * 10) + 1


# --- the block and writer alone --------------------------------------------------------------

ORIGIN = Origin(38.05, -84.60, 300.0)


def _state(n: int, scale: float = 1.0) -> FleetState:
    pos = scale * np.arange(3 * n, dtype=float).reshape(n, 3) - [0.0, 0.0, 100.0]
    vel = np.tile([18.0, 1.0, -0.5], (n, 1))
    z = np.zeros((n, 3))
    return FleetState(pos, vel, z + 0.1, z, np.full(n, 18.0), np.zeros(n), np.zeros(n))


def _frame(target: int) -> bytes:
    from testbed.autopilot.rc_override import RcOverrideEncoder

    return RcOverrideEncoder(target).encode(1500, 1400, 1600)


def test_final_call_on_a_logged_tick_or_state_adds_nothing(tmp_path: Path) -> None:
    w = TlogWriter(tmp_path / "a.tlog", 1, ORIGIN)
    block = TlogBlock([w], 12, 120)
    bus = {"aircraft": _state(1), "rc.frames": [_frame(1)]}
    block.step(0, 0.0, bus)
    assert w.records == 5  # heartbeat, position, attitude, hud, rc
    block.step(0, 0.0, bus)  # the same tick again (a run stopped where the block had fired)
    assert w.records == 5
    block.step(5, 5 / 120, bus)  # a new tick, but the state and frame were logged already
    assert w.records == 5
    bus["aircraft"] = _state(1, 2.0)
    block.step(12, 0.1, bus)
    assert w.records == 8
    block.close()
    assert w.closed and len(_read(tmp_path / "a.tlog")) == 8


def test_leader_throttle_from_its_frame_and_diverged_states_are_skipped(tmp_path: Path) -> None:
    ws = [TlogWriter(None, k + 1, ORIGIN) for k in range(2)]
    block = TlogBlock(ws, 12, 120)
    bus = {"aircraft": _state(2), "rc.frames": [_frame(1)], "rc.frames.leader": [_frame(2)]}
    block.step(0, 0.0, bus)
    assert block._throttle(1, None, _frame(2)) == pytest.approx(0.6)
    bad = _state(2)
    bad.position_m[1, 0] = np.nan
    bus["aircraft"] = bad
    block.step(12, 0.1, bus)  # never raises into the loop
    assert block.skipped == 1
    assert ws[0].records == 5 + 3 and ws[1].records == 5


def test_writer_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="system id"):
        TlogWriter(None, 0, ORIGIN)
    w = TlogWriter(None, 1, ORIGIN)
    with pytest.raises(ValueError, match="simulated time"):
        w.heartbeat(-1.0)
    with pytest.raises(ValueError, match="finite"):
        w.attitude(0.0, [0.0, math.inf, 0.0], [0.0, 0.0, 0.0])
    assert w.records == 0


def _receive(sock: socket.socket) -> list[bytes]:
    data = []
    while True:
        try:
            data.append(sock.recv(65536))
        except BlockingIOError:
            return data


def test_udp_output_to_a_local_socket() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(2.0)
        port = rx.getsockname()[1]
        udp = UdpMavlinkOutput("127.0.0.1", port, max_rate_hz=None)
        ws = [TlogWriter(None, k + 1, ORIGIN) for k in range(2)]
        block = TlogBlock(ws, 12, 120, udp=udp)
        for i in range(5):
            frames = [_frame(1)]
            bus = {"aircraft": _state(2, 1.0 + i), "rc.frames": frames,
                   "rc.frames.leader": [_frame(2)]}  # fmt: skip
            block.step(12 * i, 0.1 * i, bus)
        first = rx.recv(65536)
        rx.setblocking(False)
        datagrams = [first, *_receive(rx)]
        block.close()
    assert udp.sent == 10 and udp.dropped == 0 and len(datagrams) == 10
    parser = mavlink2.MAVLink(None)
    kinds: Counter = Counter()
    for d in datagrams:
        msgs = parser.parse_buffer(d)
        kinds.update((m.get_srcSystem(), m.get_type()) for m in msgs)
    for s in (1, 2):
        assert kinds[(s, "HEARTBEAT")] == 1
        assert kinds[(s, "GLOBAL_POSITION_INT")] == kinds[(s, "ATTITUDE")] == 5
    assert kinds[(255, "RC_CHANNELS_OVERRIDE")] == 10


def test_udp_output_is_rate_limited_and_never_raises() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", 0))
        udp = UdpMavlinkOutput("127.0.0.1", rx.getsockname()[1], max_rate_hz=2.0)
        for i in range(11):  # 10 Hz for 1 s; heartbeats (forced) at 0 and 1 s
            udp.send(1, 0.1 * i, b"x", force=i % 10 == 0)
        assert (udp.sent, udp.limited) == (3, 8)  # t = 0, 0.5, 1.0
        assert not udp.send(2, 0.0, b"x" * 70_000)  # too big for a datagram: dropped
        assert udp.dropped == 1
        udp.close()
        assert not udp.send(2, 5.0, b"x")  # closed socket: dropped, no exception
        assert udp.dropped == 2
    with pytest.raises(ValueError):
        UdpMavlinkOutput(max_rate_hz=0.0)


# --- the companion's MAVLink identity ---------------------------------------------------------


def _rc_sources(path: Path) -> set[tuple[int, int]]:
    return {(m.get_srcSystem(), m.get_srcComponent()) for m in _read(path)
            if m.get_type() == "RC_CHANNELS_OVERRIDE"}  # fmt: skip


def test_overrides_follow_the_companion_identity(tmp_path: Path) -> None:
    """``telemetry.mavlink`` sets the overrides' source ids; the FBWAs take them from that
    system, so the flight is the default one's, bit for bit, and only the frames' ids differ."""
    from testbed.cli import main

    args = ["paper_2019_rectangle", "--duration", "3", "--quiet", "--no-rrd"]
    ids = ["--set", "telemetry.mavlink.companion_system_id=200",
           "--set", "telemetry.mavlink.companion_component_id=191"]  # fmt: skip
    assert main(["run", *args, "--out", str(tmp_path / "default")]) == 0
    assert main(["run", *args, *ids, "--out", str(tmp_path / "ids")]) == 0
    for name in ("uav1", "uav2", "leader"):
        assert _rc_sources(tmp_path / "default" / "tlog" / f"{name}.tlog") == {(255, 190)}
        assert _rc_sources(tmp_path / "ids" / "tlog" / f"{name}.tlog") == {(200, 191)}
    a = (tmp_path / "default" / "timeseries.parquet").read_bytes()
    assert a == (tmp_path / "ids" / "timeseries.parquet").read_bytes()
    # the default identity is left out of the recorded scenario (run ids stay as they were)
    assert "telemetry" not in (tmp_path / "default" / "scenario.yaml").read_text()
    assert "companion_system_id: 200" in (tmp_path / "ids" / "scenario.yaml").read_text()


@pytest.mark.parametrize(
    ("value", "expected"),
    [("0", "greater than or equal to 1"), ("256", "less than or equal to 255"),
     ("1.5", "integer")],
)  # fmt: skip
def test_companion_ids_out_of_range_exit_2(tmp_path: Path, capsys, value: str,
                                           expected: str) -> None:  # fmt: skip
    from testbed.cli import main

    for field_name in ("companion_system_id", "companion_component_id"):
        code = main(["run", "paper_2019_rectangle", "--out", str(tmp_path / "x"), "--quiet",
                     "--set", f"telemetry.mavlink.{field_name}={value}"])  # fmt: skip
        err = [x for x in capsys.readouterr().err.splitlines() if x.startswith("error")]
        assert code == 2 and len(err) == 1, err
        assert f": telemetry.mavlink.{field_name}: " in err[0] and expected in err[0]
        assert "Traceback" not in err[0]
