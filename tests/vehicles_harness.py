"""A ``testbed vehicles`` server in a subprocess on free loopback ports, and a pymavlink client
for it (tests/test_vehicles*.py). Everything is read in simulated time (``time_boot_ms``), so a
slow or busy machine makes the tests slower, never wrong."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

ENDPOINT = re.compile(r"^vehicle (\S+): udp ([\d.]+):(\d+), system (\d+), (\S+)")


class Server:
    """``testbed vehicles SCENARIO --base-port 0`` running until :meth:`stop` (SIGTERM)."""

    def __init__(self, out_dir: Path, scenario: str = "x8_virtual_circle", speed: float = 8.0,
                 duration_s: float = 400.0, *extra: str) -> None:  # fmt: skip
        self.out_dir = out_dir
        cmd = [sys.executable, "-m", "testbed", "vehicles", scenario, "--base-port", "0",
               "--speed", str(speed), "--duration", str(duration_s), "--out", str(out_dir),
               *extra]  # fmt: skip
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, bufsize=1)  # fmt: skip
        self.endpoints: dict[str, tuple[str, int, int]] = {}  # name -> (host, port, sysid)
        self.lines: list[str] = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                raise RuntimeError(f"server ended: {self.proc.stderr.read()}")
            self.lines.append(line)
            m = ENDPOINT.match(line)
            if m:
                self.endpoints[m[1]] = (m[2], int(m[3]), int(m[4]))
            if " of flight at " in line:
                return
        raise RuntimeError("server did not start")

    def stop(self, timeout: float = 60.0) -> tuple[int, str, str]:
        """SIGTERM; (exit code, rest of stdout, stderr)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        out, err = self.proc.communicate(timeout=timeout)
        return self.proc.returncode, "".join(self.lines) + out, err


class Client:
    """A pymavlink link to one vehicle, as a ground station with system id ``sysid``."""

    def __init__(self, host: str, port: int, sysid: int = 255, target: int = 1) -> None:
        self.m = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=sysid,
                                            source_component=190)  # fmt: skip
        self.target = target
        self.m.mav.heartbeat_send(6, 8, 0, 0, 0)  # a GCS heartbeat: the vehicle answers us
        self.t_s = 0.0  # newest simulated time seen (s)

    def recv(self, types: list[str] | str, timeout: float = 20.0):
        """The next message of ``types`` (None after ``timeout`` wall seconds)."""
        msg = self.m.recv_match(type=types, blocking=True, timeout=timeout)
        if msg is not None and hasattr(msg, "time_boot_ms"):
            self.t_s = max(self.t_s, msg.time_boot_ms / 1000.0)
        return msg

    def collect(self, types: list[str], sim_s: float, send=None, timeout: float = 60.0) -> list:
        """Every message of ``types`` for ``sim_s`` simulated seconds (measured by the
        time_boot_ms of what arrives), calling ``send()`` after each message if given."""
        wanted = set(types) | {"ATTITUDE"}
        out, start, deadline = [], None, time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = self.m.recv_match(type=list(wanted), blocking=True, timeout=1.0)
            if msg is None:
                continue
            if hasattr(msg, "time_boot_ms"):
                self.t_s = max(self.t_s, msg.time_boot_ms / 1000.0)
                start = self.t_s if start is None else start
            if msg.get_type() in types:
                out.append(msg)
            if send is not None:
                send()
            if start is not None and self.t_s - start >= sim_s:
                return out
        raise TimeoutError(f"{sim_s} s of simulated time did not pass")

    def param(self, name: str, value: float | None = None):
        """PARAM_SET (with ``value``) or PARAM_REQUEST_READ; the PARAM_VALUE answer."""
        if value is None:
            self.m.mav.param_request_read_send(self.target, 1, name.encode(), -1)
        else:
            self.m.mav.param_set_send(self.target, 1, name.encode(), value, 9)
        while True:
            msg = self.recv("PARAM_VALUE", timeout=20)
            if msg is None or msg.param_id == name:
                return msg

    def override(self, roll: int, pitch: int = 1500, throttle: int = 1500,
                 target: int | None = None) -> None:  # fmt: skip
        """RC_CHANNELS_OVERRIDE on channels 1-3 (4-8 ignored)."""
        tgt = self.target if target is None else target
        self.m.mav.rc_channels_override_send(tgt, 1, roll, pitch, throttle, *([65535] * 5))

    def command(self, command: int, *params: float):
        """COMMAND_LONG; its COMMAND_ACK."""
        p = [*params, *([0.0] * (7 - len(params)))]
        self.m.mav.command_long_send(self.target, 1, command, 0, *p)
        while True:
            ack = self.recv("COMMAND_ACK", timeout=20)
            if ack is None or ack.command == command:
                return ack

    def close(self) -> None:
        self.m.close()
