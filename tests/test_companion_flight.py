"""``testbed companion`` flying ``testbed vehicles``' X8s, each in its own process, over loopback.

- The paper's flight for 60 s: the formation the companion flies has an RMS error from 40 s
  within 30 % of the in-process lockstep run of the same scenario (with the vehicles' Python
  FBWA, ``autopilot.fbwa: python``, for like for like).
- SIGKILL the companion mid-flight: both followers' overrides lapse after RC_OVERRIDE_TIME, the
  vehicles fly on (no crash) for 20 s more; a new companion takes over and the formation forms
  again.

Each flight is paced by the vehicle server (``--speed 4``, the kill test 8; slower on a loaded
machine: the companion follows the vehicles' time stamps); each test takes 20-30 s of wall time.
"""

from __future__ import annotations

import json
import os
import random
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from testbed.cli import main
from testbed.scenario import resolve_scenario_path

SPEED = "4"  # 8 failed once in ~18 tries on a loaded machine (not understood): kept at 4
TESTBED = [sys.executable, "-m", "testbed"]
WALL_LIMIT_S = 600  # a hung flight fails the test instead of hanging CI


def free_base_port() -> int:
    """A base port B with B, B + 10, B + 20 (the vehicles) and B + 1000 + 10 k free on UDP."""
    for _ in range(200):
        base = random.randrange(20000, 60000, 10)
        socks = []
        try:
            for port in (base, base + 10, base + 20):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", port))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free ports")


def spawn_companion(
    scenario: str, base: int, stats: Path, *extra: str, speed: str = SPEED
) -> subprocess.Popen:
    """A companion process, started (see :func:`links_open`)."""
    return subprocess.Popen(
        [
            *TESTBED,
            "companion",
            scenario,
            "--speed",
            speed,
            "--base-port",
            str(base),
            "--timeout",
            "120",
            "--stats-json",
            str(stats),
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def links_open(proc: subprocess.Popen) -> subprocess.Popen:
    """``proc`` once its links are open (it then waits for the vehicles' heartbeats)."""
    line = proc.stderr.readline()  # the plan line, once every link is open
    assert line.startswith("companion: uav"), (line, proc.poll())
    return proc


def start_companion(
    scenario: str, base: int, stats: Path, *extra: str, speed: str = SPEED
) -> subprocess.Popen:
    """A companion, started and waited for until its links are open."""
    return links_open(spawn_companion(scenario, base, stats, *extra, speed=speed))


def start_vehicles(
    scenario: str, base: int, out: Path, duration: float, *extra: str, speed: str = SPEED
) -> subprocess.Popen:
    return subprocess.Popen(
        [
            *TESTBED,
            "vehicles",
            scenario,
            "--speed",
            speed,
            "--base-port",
            str(base),
            "--duration",
            str(duration),
            "--out",
            str(out),
            "--force",
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def stop(proc: subprocess.Popen) -> tuple[int, str, str]:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        out, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return proc.returncode, out or "", err or ""


def lockstep_rms_from_40s(scenario: str, out: Path, duration: float) -> float:
    code = main(
        [
            "run",
            scenario,
            "--duration",
            str(duration),
            "--set",
            "autopilot.fbwa=python",
            "--out",
            str(out),
            "--no-rrd",
            "--no-tlog",
            "--quiet",
        ]
    )
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    return summary["formation"]["rms_position_error_windows_m"]["from_40s"]


def zeta_norms(run_dir: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per follower: (time s, |zeta| m) from a run directory's timeseries."""
    table = pq.read_table(
        run_dir / "timeseries.parquet", columns=["time_s", "agent", "zeta_norm_m"]
    )
    t = table.column("time_s").to_numpy()
    agent = np.array(table.column("agent").to_pylist())
    z = table.column("zeta_norm_m").to_numpy()
    return {a: (t[agent == a], z[agent == a]) for a in sorted(set(agent.tolist()))}


@pytest.fixture(scope="module")
def lockstep(tmp_path_factory: pytest.TempPathFactory) -> float:
    """RMS |zeta| from 40 s of the in-process lockstep run, 60 s (the vehicles' Python FBWA)."""
    out = tmp_path_factory.mktemp("lockstep") / "run"
    return lockstep_rms_from_40s("paper_2019_rectangle", out, 60.0)


@pytest.mark.parametrize("shape", ["formation", "per_aircraft"])
def test_companion_flies_the_paper_formation_like_the_lockstep_run(
    shape: str, lockstep: float, tmp_path: Path
) -> None:
    """``formation``: one companion for both followers; ``per_aircraft``: one per follower
    (``--agent``), exchanging their states as UDP datagrams, uav1 relaying the leader's."""
    duration = 60.0
    base = free_base_port()
    # the companions stop themselves a second before the vehicles (whose end they would
    # otherwise see as their vehicles going silent: a safe stop); the last second flies the
    # last overrides
    until = ("--duration", str(duration - 1))
    if shape == "formation":
        runs = {"all": ("paper_2019_rectangle", ())}
    else:
        peers = ("--peer-base-port", str(free_base_port()))
        runs = {"uav1": ("paper_2019_rectangle", ("--agent", "uav1", *peers)),
                "uav2": ("paper_2019_rectangle", ("--agent", "uav2", "--leader", "peer",
                                                  *peers))}  # fmt: skip
    # the companions start side by side (each start-up takes seconds); the vehicles once every
    # link is open
    companions = {
        name: spawn_companion(sc, base, tmp_path / f"{name}.json", *until, *extra)
        for name, (sc, extra) in runs.items()
    }
    try:
        for proc in companions.values():
            links_open(proc)
    except BaseException:
        for proc in companions.values():
            proc.kill()
        raise
    vehicles = start_vehicles("paper_2019_rectangle", base, tmp_path / "vehicles", duration)
    try:
        v_out, _ = vehicles.communicate(timeout=WALL_LIMIT_S)
    finally:
        vehicles.kill()  # (a no-op once it has ended)
        ended = {name: stop(proc) for name, proc in companions.items()}
    assert vehicles.returncode == 0, v_out
    for code, _, err in ended.values():
        assert code == 0, err
    summary = json.loads((tmp_path / "vehicles" / "summary.json").read_text())
    assert summary["status"] == "completed"
    formation = summary["formation"]
    rms = formation["rms_position_error_windows_m"]["from_40s"]
    print(f"{shape}: RMS from 40 s: companion {rms:.3f} m, lockstep {lockstep:.3f} m")
    for _, out, _ in ended.values():
        print(out)
    assert formation["formed_at_s"] is not None  # the followers formed up
    assert abs(rms - lockstep) <= 0.30 * lockstep
    figs = [json.loads((tmp_path / f"{name}.json").read_text()) for name in runs]
    # one override per own follower per control period, every one taken by its vehicle
    taken = {
        v["name"]: v["counters"]["overrides_accepted"] for v in summary["vehicles"]["vehicles"]
    }
    sent = sum(f["packets"]["overrides_sent"] for f in figs)
    assert taken["uav1"] + taken["uav2"] == sent
    for f in figs:
        assert f["packets"]["overrides_sent"] == len(f["agents"]) * f["loop"]["periods"]
        assert f["loop"]["periods"] + f["loop"]["overruns"] >= 0.9 * duration * 10
        assert f["packets"]["malformed_frames"] == 0
        assert f["packets"]["stale_leader_steps"] <= 0.05 * f["loop"]["periods"]
    if shape == "per_aircraft":  # each heard the other, and uav2 the leader through uav1
        assert all(f["packets"]["peer_datagrams_received"] > 0.9 * f["loop"]["periods"]
                   for f in figs)  # fmt: skip
        assert figs[0]["packets"]["leader_samples_relayed"] > 0
    assert all("period error p50" in out and "RC overrides" in out for _, out, _ in ended.values())


def restart_scenario(tmp_path: Path, duration: float) -> Path:
    """paper_2019_rectangle 50 m higher (the followers glide for 20-30 s after the override times
    out: the vehicles' sticks go to trim, throttle off, and lose about 80 m in 30 s), the followers
    starting on their slots. Formed means within 15 m of the slot
    (metrics.convergence_threshold_m): the paper's gains hold the X8s within 5-10 m on the
    straight and the turns of this rectangle, so 10 m is not a clean line between in and out."""
    data = yaml.safe_load(resolve_scenario_path("paper_2019_rectangle").read_text())
    data["name"] = "companion_restart"
    data["duration_s"] = duration
    data["metrics"]["convergence_threshold_m"] = 15
    data["leader"]["path"]["altitude_m"] = 150
    # the leader starts at (-350, -200, -150) heading north: the slots q_g + R_g d_i
    data["agents"][0]["initial"] = {
        "position_m": [-360, -190, -130],
        "speed_mps": 18,
        "heading_deg": 0,
    }
    data["agents"][1]["initial"] = {
        "position_m": [-360, -210, -170],
        "speed_mps": 18,
        "heading_deg": 0,
    }
    path = tmp_path / "companion_restart.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


class Telemetry:
    """The vehicles' telemetry copy (``--out-udp``): the newest vehicle time seen."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.address = f"127.0.0.1:{self.sock.getsockname()[1]}"
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True
        self.t = 0.0

    def poll(self) -> float:
        try:
            data, _ = self.sock.recvfrom(65535)
        except TimeoutError:
            return self.t
        for msg in self.parser.parse_buffer(data) or []:
            if msg.get_type() == "GLOBAL_POSITION_INT":
                self.t = max(self.t, msg.time_boot_ms / 1000.0)
        return self.t


def test_killed_companion_vehicles_fly_on_and_a_new_one_forms_again(tmp_path: Path) -> None:
    """Kill at 10 s, the overrides lapse at 13 s, 20 s without a companion (60-80 m off their
    slots), a new one from 33 s: the climb back and the catching up take 40-60 s; formed again
    over the last 30 s of 140 (their RMS |zeta| within the threshold: at the rectangle's corners the
    followers run a few metres past it for a second or two, as in the lockstep run). At
    --speed 8 (on a loaded machine the server sets the pace)."""
    duration, kill_at = 140.0, 10.0
    scenario = str(restart_scenario(tmp_path, duration))
    threshold = 15.0  # metrics.convergence_threshold_m of the scenario
    timeout, coast = 3.0, 20.0  # RC_OVERRIDE_TIME, then 20 s without a companion
    restart_at = kill_at + timeout + coast
    base = free_base_port()
    telemetry = Telemetry()
    first = start_companion(scenario, base, tmp_path / "first.json", speed="8")
    vehicles = start_vehicles(
        scenario, base, tmp_path / "vehicles", duration, "--out-udp", telemetry.address, speed="8"
    )
    second = None
    deadline = time.monotonic() + WALL_LIMIT_S
    try:
        while vehicles.poll() is None and time.monotonic() < deadline:
            t = telemetry.poll()
            if second is None and t >= kill_at:
                first.kill()  # SIGKILL: no goodbye, the overrides just stop
                # the new one connects now (its start-up takes seconds) and takes over at
                # restart_at, 20 s after the old one's overrides lapsed
                second = start_companion(
                    scenario,
                    base,
                    tmp_path / "second.json",
                    "--start-at",
                    str(restart_at),
                    "--duration",
                    str(duration - 1 - restart_at),
                    speed="8",
                )
        v_out, _ = vehicles.communicate(timeout=60)
    finally:
        vehicles.kill()
        first.kill()
        if second is not None:
            code, _out, err = stop(second)
    assert second is not None, v_out
    assert first.wait() == -signal.SIGKILL
    assert vehicles.returncode == 0, v_out
    assert code == 0, err
    summary = json.loads((tmp_path / "vehicles" / "summary.json").read_text())
    assert summary["status"] == "completed"  # nobody crashed
    counters = {v["name"]: v["counters"] for v in summary["vehicles"]["vehicles"]}
    assert counters["uav1"]["override_timeouts"] >= 1 and counters["uav2"]["override_timeouts"] >= 1
    assert "uav1: RC override lapsed" in v_out and "uav2: RC override lapsed" in v_out
    for agent, (t, z) in zeta_norms(tmp_path / "vehicles").items():
        before = z[(t > kill_at - 5) & (t <= kill_at)]
        coasting = z[(t > kill_at + timeout) & (t <= restart_at)]
        end = z[t > duration - 30]
        end_rms = float(np.sqrt(np.mean(end**2)))
        print(
            f"{agent}: |zeta| before the kill max {before.max():.1f} m, coasting max "
            f"{coasting.max():.1f} m, last 30 s RMS {end_rms:.1f} m (max {end.max():.1f} m)"
        )
        assert before.max() < threshold  # in formation when killed
        assert coasting.max() > threshold  # out of it without a companion
        assert end_rms < threshold  # and back in formation under the new one
