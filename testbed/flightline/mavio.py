"""The companion's MAVLink links: vehicles through pymavlink connection strings, peers as UDP
datagrams of the state broadcast.

A :class:`VehicleLink` is one autopilot (``testbed vehicles``, ArduPlane SITL or an aircraft on
a serial radio): ``udpout:HOST:PORT`` (the vehicle listens; ours talks first, as a ground
station does to SITL), ``udp:`` / ``udpin:HOST:PORT`` (the vehicle sends to us), ``tcp:HOST:PORT``
or a serial device ``/dev/ttyUSB0[,BAUD]``. It sends a HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER)
once a second, asks for GLOBAL_POSITION_INT, ATTITUDE and VFR_HUD at set rates
(MAV_CMD_SET_MESSAGE_INTERVAL, and REQUEST_DATA_STREAM for older firmware), keeps the newest of
each, and counts every message and every malformed frame (pymavlink's robust parser returns
those as BAD_DATA). States are converted to the scenario frame E (NED about the scenario origin,
:class:`testbed.geodesy.GeodeticE7`): north and east from lat/lon, down from the MSL ``alt``
(not ``relative_alt``, which is about the autopilot's home), velocity from vx, vy, vz (cm/s).

A :class:`PeerLink` carries the state broadcast between companions (one process per aircraft):
``udpout:HOST:PORT`` to send to a peer, and one ``udpin:HOST:PORT`` (``--listen``) to receive;
each datagram is one broadcast, the bytes :class:`~testbed.environment.network.StateCodec`
makes, as the in-process network carries them.

Errors opening a link or waiting for its vehicle raise :class:`LinkError`, whose text is one
line for the command line.
"""

from __future__ import annotations

import errno
import math
import os
import socket
import time
from collections import Counter
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink picks its wire version
from pymavlink import mavutil

from testbed.geodesy import GeodeticE7, Origin

Array = NDArray[np.float64]

MAV_TYPE_FIXED_WING = 1
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MSG_IDS = {"GLOBAL_POSITION_INT": 33, "ATTITUDE": 30, "VFR_HUD": 74}
# REQUEST_DATA_STREAM groups of ArduPilot: POSITION carries GLOBAL_POSITION_INT, EXTRA1 ATTITUDE,
# EXTRA2 VFR_HUD (ArduPilot's GCS_MAVLink stream tables)
DATA_STREAMS = {"GLOBAL_POSITION_INT": 6, "ATTITUDE": 10, "VFR_HUD": 11}
MAV_TYPE_NAMES = {
    0: "generic",
    1: "fixed wing",
    2: "quadrotor",
    6: "ground control station",
    10: "ground rover",
    12: "submarine",
    13: "hexarotor",
    18: "onboard controller",
    19: "VTOL",
}
MAV_AUTOPILOT_NAMES = {0: "generic", 3: "ArduPilotMega", 8: "invalid", 12: "PX4"}
UDP_MAX = 65535


class LinkError(Exception):
    """A link that cannot be opened or whose vehicle does not answer as expected (one line)."""


def _host_port(url: str, rest: str, listen: bool = False) -> tuple[str, int]:
    """(host, port) of ``rest``; a listening socket may take port 0 (any free port)."""
    host, sep, port = rest.rpartition(":")
    low = 0 if listen else 1
    if not sep or not host or not port.isdigit() or not low <= int(port) < 65536:
        raise LinkError(f"{url}: expected HOST:PORT with a port {low}..65535")
    try:
        socket.getaddrinfo(host, int(port), type=socket.SOCK_DGRAM)
    except OSError as exc:
        raise LinkError(f"{url}: cannot resolve {host!r}: {exc.strerror or exc}") from None
    return host, int(port)


NETWORK_PREFIXES = ("udpout:", "udpin:", "udp:", "tcp:")


def check_url(url: str) -> None:
    """Raise :class:`LinkError` for a connection string that cannot work: an unknown scheme, a
    host that does not resolve, a bad port, a serial device that does not exist."""
    for prefix in NETWORK_PREFIXES:
        if url.startswith(prefix):
            _host_port(url, url[len(prefix) :])
            return
    if ":" in url.split(",")[0]:
        raise LinkError(
            f"{url}: unknown connection; use udpout:HOST:PORT, udpin:HOST:PORT, "
            "udp:HOST:PORT, tcp:HOST:PORT or a serial device DEVICE[,BAUD]"
        )
    device, _, baud = url.partition(",")
    if baud and not baud.isdigit():
        raise LinkError(f"{url}: the baud rate {baud!r} is not a number")
    if not os.path.exists(device):
        raise LinkError(f"{url}: no such serial device {device!r}")


def open_connection(url: str, sysid: int, compid: int):
    """A pymavlink connection for ``url`` sending as (``sysid``, ``compid``); LinkError if it
    cannot be opened."""
    check_url(url)
    device, baud = url, 57600
    if not url.startswith(NETWORK_PREFIXES):
        device, _, b = url.partition(",")
        baud = int(b) if b else baud
    try:
        return mavutil.mavlink_connection(
            device,
            baud=baud,
            source_system=sysid,
            source_component=compid,
            retries=1,
            autoreconnect=False,
        )
    except Exception as exc:  # pymavlink raises socket, serial and plain errors
        raise LinkError(f"{url}: cannot open: {exc}") from None


@dataclass
class Heartbeat:
    """The vehicle's identity from its HEARTBEAT."""

    system_id: int
    component_id: int
    type: int
    autopilot: int
    base_mode: int
    custom_mode: int


@dataclass
class OwnState:
    """The newest state of a vehicle in E: position (m, NED), velocity (m/s, NED) stamped
    ``t_pos_s``; attitude (roll, pitch, yaw rad) stamped ``t_att_s``; airspeed (m/s), stamped
    ``t_air_s`` (vehicle times, s; -inf: none yet)."""

    t_pos_s: float = -math.inf
    position_m: Array | None = None
    velocity_mps: Array | None = None
    t_att_s: float = -math.inf
    euler_rad: Array | None = None
    t_air_s: float = -math.inf
    airspeed_mps: float = math.nan

    @property
    def complete(self) -> bool:
        return (
            self.position_m is not None
            and self.euler_rad is not None
            and math.isfinite(self.airspeed_mps)
        )


class VehicleLink:
    """One vehicle over one pymavlink connection (module docstring)."""

    def __init__(
        self,
        name: str,
        url: str,
        origin: Origin,
        sysid: int,
        compid: int,
        on_time=None,
        on_state=None,
    ) -> None:
        """``name``: for messages (the agent id, or ``leader``); ``on_time(t_s, wall_s)``: called
        with the vehicle time stamp of every state message; ``on_state(link)``: after each new
        GLOBAL_POSITION_INT."""
        self.name = name
        self.url = url
        self.conn = open_connection(url, sysid, compid)
        self.geo = GeodeticE7(origin)
        self.on_time = on_time
        self.on_state = on_state
        self.heartbeat: Heartbeat | None = None
        self.state = OwnState()
        self.received: Counter[str] = Counter()  # messages by type (BAD_DATA: malformed frames)
        self.sent = 0
        self._last_heartbeat_sent = -math.inf

    @property
    def bad_frames(self) -> int:
        return self.received["BAD_DATA"]

    def fileno(self) -> int | None:
        return getattr(self.conn, "fd", None)

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:
            pass

    def write(self, data: bytes) -> None:
        """Send raw frame bytes."""
        self.conn.write(data)
        self.sent += 1

    def heartbeat_due(self, wall_s: float) -> None:
        """Our HEARTBEAT (a companion computer's), once a wall second, and every 0.1 s until
        the vehicle's first HEARTBEAT: a vehicle that answers whoever talks to it learns our
        address at once (a server started after us streams to us within 0.1 s)."""
        interval = 1.0 if self.heartbeat is not None else 0.1
        if wall_s - self._last_heartbeat_sent >= interval:
            self.conn.mav.heartbeat_send(
                MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, 4
            )
            self.sent += 1
            self._last_heartbeat_sent = wall_s

    def request_streams(self, rates_hz: dict[str, float]) -> None:
        """Ask for each message at its rate (Hz, vehicle time): SET_MESSAGE_INTERVAL, and the
        REQUEST_DATA_STREAM group that carries it."""
        hb = self.heartbeat
        target = (hb.system_id, hb.component_id) if hb else (1, 1)
        for name, hz in rates_hz.items():
            self.conn.mav.command_long_send(
                *target, MAV_CMD_SET_MESSAGE_INTERVAL, 0, MSG_IDS[name], 1e6 / hz, 0, 0, 0, 0, 0
            )
            self.conn.mav.request_data_stream_send(
                *target, DATA_STREAMS[name], max(1, round(hz)), 1
            )
            self.sent += 2

    def poll(self, wall_s: float | None = None) -> int:
        """Read everything waiting; return the number of messages (malformed ones included)."""
        count = 0
        wall = time.monotonic() if wall_s is None else wall_s
        while True:
            try:
                msg = self.conn.recv_msg()
            except OSError as exc:
                if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                    break
                raise LinkError(f"{self.name} ({self.url}): {exc.strerror or exc}") from None
            except Exception:  # pymavlink's parser on a frame it cannot take: count, go on
                self.received["BAD_DATA"] += 1
                count += 1
                continue
            if msg is None:
                break
            count += 1
            self._take(msg, wall)
        return count

    def _take(self, msg, wall: float) -> None:
        kind = msg.get_type()
        self.received[kind] += 1
        if kind == "BAD_DATA":
            return
        st = self.state
        if kind == "HEARTBEAT":
            if self.heartbeat is None or msg.get_srcSystem() == self.heartbeat.system_id:
                if msg.type in (MAV_TYPE_ONBOARD_CONTROLLER, 6):  # another companion or a GCS
                    return
                self.heartbeat = Heartbeat(
                    msg.get_srcSystem(),
                    msg.get_srcComponent(),
                    msg.type,
                    msg.autopilot,
                    msg.base_mode,
                    msg.custom_mode,
                )
            return
        if self.heartbeat is not None and msg.get_srcSystem() != self.heartbeat.system_id:
            return  # another system on the same link
        if kind == "GLOBAL_POSITION_INT":
            t = msg.time_boot_ms / 1000.0
            if t < st.t_pos_s:
                return
            north, east = self.geo.north_east(msg.lat, msg.lon)
            down = -(msg.alt - self.geo.alt0_mm) / 1000.0
            st.t_pos_s = t
            st.position_m = np.array([north, east, down])
            st.velocity_mps = np.array([msg.vx, msg.vy, msg.vz], dtype=float) / 100.0
            if self.on_time is not None:
                self.on_time(t, wall)
            if self.on_state is not None:
                self.on_state(self)
        elif kind == "ATTITUDE":
            t = msg.time_boot_ms / 1000.0
            if t >= st.t_att_s and all(map(math.isfinite, (msg.roll, msg.pitch, msg.yaw))):
                st.t_att_s = t
                st.euler_rad = np.array([msg.roll, msg.pitch, msg.yaw])
                if self.on_time is not None:
                    self.on_time(t, wall)
        elif kind == "VFR_HUD":
            if math.isfinite(msg.airspeed):
                st.airspeed_mps = float(msg.airspeed)
                st.t_air_s = st.t_pos_s  # VFR_HUD carries no time stamp

    def check_vehicle(self) -> None:
        """LinkError unless the heartbeat is a fixed-wing ArduPilot vehicle."""
        hb = self.heartbeat
        assert hb is not None
        if hb.type != MAV_TYPE_FIXED_WING or hb.autopilot != MAV_AUTOPILOT_ARDUPILOTMEGA:
            kind = MAV_TYPE_NAMES.get(hb.type, f"type {hb.type}")
            pilot = MAV_AUTOPILOT_NAMES.get(hb.autopilot, f"autopilot {hb.autopilot}")
            raise LinkError(
                f"{self.name} ({self.url}): system {hb.system_id} is a {kind} on {pilot}; "
                "the companion drives fixed-wing ArduPilot (ArduPlane) vehicles only"
            )


class PeerLink:
    """Datagrams of the state broadcast to one peer companion (``udpout:HOST:PORT``)."""

    def __init__(self, name: str, url: str) -> None:
        if not url.startswith(("udpout:", "udp:")):
            raise LinkError(f"--peer {name}={url}: peers are reached by udpout:HOST:PORT")
        self.name = name
        self.url = url
        self.address = _host_port(url, url.split(":", 1)[1])
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.sent = 0
        self.send_errors = 0

    def send(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.address)
            self.sent += 1
        except OSError:  # a peer not (yet) listening: ICMP refused; count, never stop
            self.send_errors += 1

    def close(self) -> None:
        self.sock.close()


class ListenLink:
    """Where the peers' broadcasts arrive (``udpin:HOST:PORT``): one datagram per broadcast."""

    def __init__(self, url: str) -> None:
        if not url.startswith(("udpin:", "udp:")):
            raise LinkError(f"--listen {url}: expected udpin:HOST:PORT")
        self.url = url
        host, port = _host_port(url, url.split(":", 1)[1], listen=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except OSError as exc:
            self.sock.close()
            raise LinkError(f"--listen {url}: cannot bind: {exc.strerror or exc}") from None
        self.sock.setblocking(False)
        self.received = 0

    def fileno(self) -> int:
        return self.sock.fileno()

    def poll(self) -> list[bytes]:
        out = []
        while True:
            try:
                data, _ = self.sock.recvfrom(UDP_MAX)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. ECONNREFUSED reported for an earlier send: ignore
                continue
            out.append(data)
            self.received += 1
        return out

    def close(self) -> None:
        self.sock.close()
