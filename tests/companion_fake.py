"""A small fake MAVLink vehicle on UDP loopback for the companion's tests (pymavlink only).

It binds 127.0.0.1 on a free port, answers whoever talks to it (as SITL and ``testbed vehicles``
do), sends HEARTBEAT at 1 Hz (type and autopilot settable) and GLOBAL_POSITION_INT, ATTITUDE and
VFR_HUD at ``rate_hz`` wall, flying straight and level at constant velocity; ``time_boot_ms`` is
``speed`` x the wall time since it started (vehicle time). It records every
RC_CHANNELS_OVERRIDE it receives (with its vehicle time of arrival) and can interleave corrupted
frames (a valid frame with its checksum broken) and stop sending states at a set vehicle time.
"""

from __future__ import annotations

import os
import select
import socket
import threading
import time
from dataclasses import dataclass, field

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from testbed.geodesy import GeodeticE7, Origin

ORIGIN = Origin(38.05, -84.60, 300.0)  # paper_2019_rectangle's origin


@dataclass
class Override:
    t_s: float  # vehicle time of arrival
    source_system: int
    source_component: int
    target_system: int
    channels: tuple[int, ...]


@dataclass
class FakeVehicle:
    sysid: int = 2
    mav_type: int = mavlink2.MAV_TYPE_FIXED_WING
    autopilot: int = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
    heartbeat: bool = True
    speed: float = 1.0
    rate_hz: float = 40.0
    position_m: tuple[float, float, float] = (0.0, 0.0, -100.0)
    velocity_mps: tuple[float, float, float] = (18.0, 0.0, 0.0)
    corrupt_every: int = 0  # after every k-th state message, one corrupted frame
    mute_after_s: float | None = None  # stop sending states (not heartbeats) at this time
    overrides: list[Override] = field(default_factory=list)
    corrupted_sent: int = 0
    datagrams_in: int = 0

    def __post_init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.url = f"udpout:127.0.0.1:{self.port}"
        self.mav = mavlink2.MAVLink(None, srcSystem=self.sysid, srcComponent=1)
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True
        self.geo = GeodeticE7(ORIGIN)
        self.peer: tuple[str, int] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._t0 = 0.0
        self._lock = threading.Lock()

    def now(self) -> float:
        """Vehicle time (s)."""
        return self.speed * (time.monotonic() - self._t0)

    def __enter__(self) -> FakeVehicle:
        self._t0 = time.monotonic()
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5)
        self.sock.close()

    def received(self) -> list[Override]:
        with self._lock:
            return list(self.overrides)

    def _send(self, msg) -> None:
        if self.peer is not None:
            self.sock.sendto(msg.pack(self.mav), self.peer)

    def _states(self, t: float, count: int) -> None:
        p = np.asarray(self.position_m) + np.asarray(self.velocity_mps) * t
        v = np.asarray(self.velocity_mps)
        lat, lon, alt, rel = self.geo.encode(*p.tolist())
        t_ms = int(t * 1000)
        yaw = float(np.arctan2(v[1], v[0]))
        vx, vy, vz = (round(c * 100) for c in v)
        hdg = int(np.degrees(yaw) * 100) % 36000
        self._send(
            mavlink2.MAVLink_global_position_int_message(t_ms, lat, lon, alt, rel, vx, vy, vz, hdg)
        )
        self._send(mavlink2.MAVLink_attitude_message(t_ms, 0.0, 0.0, yaw, 0.0, 0.0, 0.0))
        speed = float(np.linalg.norm(v))
        self._send(
            mavlink2.MAVLink_vfr_hud_message(
                speed, speed, int(np.degrees(yaw)) % 360, 54, float(-p[2]), 0.0
            )
        )
        if self.corrupt_every and count % self.corrupt_every == 0 and self.peer is not None:
            frame = bytearray(
                mavlink2.MAVLink_attitude_message(t_ms, 0.1, 0.2, 0.3, 0, 0, 0).pack(self.mav)
            )
            frame[-1] ^= 0xFF  # a broken checksum
            self.sock.sendto(bytes(frame), self.peer)
            self.corrupted_sent += 1

    def _take(self, data: bytes) -> None:
        self.datagrams_in += 1
        for msg in self.parser.parse_buffer(data) or []:
            if msg.get_type() == "RC_CHANNELS_OVERRIDE":
                o = Override(
                    self.now(),
                    msg.get_srcSystem(),
                    msg.get_srcComponent(),
                    msg.target_system,
                    (msg.chan1_raw, msg.chan2_raw, msg.chan3_raw),
                )
                with self._lock:
                    self.overrides.append(o)

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        next_state, next_hb, count = 0.0, 0.0, 0
        while not self._stop.is_set():
            ready, _, _ = select.select([self.sock], [], [], 0.002)
            if ready:
                while True:
                    try:
                        data, addr = self.sock.recvfrom(65535)
                    except (BlockingIOError, ConnectionRefusedError):
                        break
                    self.peer = addr
                    self._take(data)
            wall = time.monotonic() - self._t0
            t = self.now()
            if self.heartbeat and wall >= next_hb:
                next_hb = wall + 1.0
                self._send(
                    mavlink2.MAVLink_heartbeat_message(
                        self.mav_type, self.autopilot, 0x80 | 0x10, 5, 4, 3
                    )
                )
            if wall >= next_state:
                next_state = wall + period
                if self.mute_after_s is None or t < self.mute_after_s:
                    count += 1
                    self._states(t, count)
