"""``testbed companion``: each own vehicle's attitude (its ATTITUDE messages) reaches the middle
loop and the state broadcasts as that vehicle's, against fake vehicles (tests/companion_fake.py)
whose roll and pitch ramp in time, each with its own ramp.

Where the attitude goes (testbed/flightline): :class:`~.mavio.VehicleLink` keeps the newest
ATTITUDE of its vehicle (roll, pitch, yaw; ``OwnState.euler_rad``); ``Companion._own_states``
gives each own follower's row of the (n, 3) euler array; ``ControllerStack.step`` puts it on
the bus as the fleet's ``euler_rad`` (the lockstep run's AHRS attitude), whence the middle loop
takes phi_hat and theta_hat: the Sec. VI loop's coordinated-turn feedforward (cos theta_hat) and
throttle feedforward (TECS_RLL2THR (1/cos^2 phi_hat - 1)), the TECS loop's the same two; the
law (6)-(14) itself uses positions and velocities only. ``Companion._broadcast`` sends the same
euler row in the own state's frames to the graph neighbours' companions.

Bugs caught: the own attitude zeroed, sign-flipped, roll and pitch swapped, replaced by the
leader's (the leader's ramp has another sign) or by another own vehicle's (the formation shape,
two vehicles with different ramps, rows swapped or one row for both), or one that stopped
updating (the ramps tell the time each value was sent: it must be near the step's). The checks
are independent of the code under test: the expected values are the fakes' ramps at the time
the recovered value says it was sent, and that time must be near the step's.
"""

from __future__ import annotations

import contextlib
import inspect
import io
import socket
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from companion_fake import ORIGIN, FakeVehicle

from testbed.autopilot.middle_loop import MiddleLoop
from testbed.autopilot.tecs import TECSMiddleLoop
from testbed.cli import main
from testbed.environment.network import StateCodec
from testbed.flightline.companion_stack import ControllerStack

SPEED = 2.0
FLOAT32 = 1e-6  # rad: ATTITUDE carries float32 angles (|angle| < 1: spacing below 1.2e-7)
WINDOW_S = 1.0  # vehicle s: how far the sending time of the attitude used may be from the step


@dataclass
class TiltedVehicle(FakeVehicle):
    """A FakeVehicle whose ATTITUDE says roll = roll0 + roll_rate t, pitch = pitch0 + pitch_rate t
    (rad, t the message's vehicle time in s); position, velocity and yaw as the fake flies."""

    roll0: float = 0.0
    roll_rate: float = 0.0
    pitch0: float = 0.0
    pitch_rate: float = 0.0

    def attitude(self, t: float) -> tuple[float, float]:
        return self.roll0 + self.roll_rate * t, self.pitch0 + self.pitch_rate * t

    def _send(self, msg) -> None:
        if msg.get_type() == "ATTITUDE":
            msg.roll, msg.pitch = self.attitude(msg.time_boot_ms / 1000.0)
        super()._send(msg)

    def sent_at(self, roll: float, pitch: float) -> float:
        """The vehicle time at which this vehicle's ramps give (roll, pitch); AssertionError
        when no time gives both (the pair is not this vehicle's attitude)."""
        t = (roll - self.roll0) / self.roll_rate
        assert pitch == pytest.approx(self.attitude(t)[1], abs=2 * FLOAT32), (roll, pitch, self)
        return t


def own_and_leader() -> tuple[TiltedVehicle, TiltedVehicle]:
    """uav1 (system 1) rolls right and pitches up more and more; the leader (system 3) banks left
    with its nose down: no zero, sign change or swap of one gives the other."""
    own = TiltedVehicle(sysid=1, speed=SPEED, position_m=(-40.0, 20.0, -80.0), roll0=0.15,
                        roll_rate=0.02, pitch0=0.04, pitch_rate=0.01)  # fmt: skip
    leader = TiltedVehicle(sysid=3, speed=SPEED, position_m=(0.0, 0.0, -100.0), roll0=-0.3,
                           roll_rate=-0.01, pitch0=-0.06, pitch_rate=-0.005)  # fmt: skip
    return own, leader


@pytest.fixture()
def fed(monkeypatch: pytest.MonkeyPatch) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """Every (step time s, phi_hat, theta_hat) either middle loop was stepped with, in this
    process; the step time is the one the companion's controller stack was called with."""
    calls: list[tuple[float, np.ndarray, np.ndarray]] = []
    now = [float("nan")]
    stack_step = ControllerStack.step

    def step(self, tick, t, *args):
        now[0] = t
        return stack_step(self, tick, t, *args)

    monkeypatch.setattr(ControllerStack, "step", step)
    for loop in (MiddleLoop, TECSMiddleLoop):
        real = loop.step
        signature = inspect.signature(real)

        def spy(self, *args, _real=real, _signature=signature, **kwargs):
            given = _signature.bind(self, *args, **kwargs).arguments
            phi, theta = (np.array(given[k], dtype=float) for k in ("phi_hat", "theta_hat"))
            calls.append((now[0], phi, theta))
            return _real(self, *args, **kwargs)

        monkeypatch.setattr(loop, "step", spy)
    return calls


def companion(*args: str) -> tuple[int, str]:
    """``testbed companion ARGS`` in this process; (exit code, stderr)."""
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(["companion", *args, "--speed", str(SPEED), "--timeout", "5"])
    return code, err.getvalue()


def check_fed(t: float, phi: float, theta: float, vehicle: TiltedVehicle) -> None:
    """(phi, theta) at step time t is ``vehicle``'s attitude as it sent it within
    :data:`WINDOW_S` of t. Normally the newest ATTITUDE is under a control period old (the
    fakes send every 0.05 s of vehicle time, the loopback adds next to nothing) and may be a
    little newer than t (the step can wake late and read what came meanwhile); the window is
    wide for a loaded machine (the fakes' threads share the interpreter with the companion),
    yet an attitude that stopped updating leaves it within the 3 s flight."""
    sent = vehicle.sent_at(phi, theta)
    assert abs(sent - t) <= WINDOW_S, (t, sent, vehicle.sysid)


@pytest.mark.parametrize("middle_loop", ["paper", "tecs"])
def test_own_attitude_reaches_the_middle_loop_and_the_broadcast(fed, middle_loop) -> None:
    """One process for uav1 (paper_2019_rectangle): every middle-loop step gets uav1's own roll
    and pitch as its vehicle sent them last; the frames uav1's companion sends its neighbour
    uav2 carry them too (the yaw: the course of the fake's velocity)."""
    own, leader = own_and_leader()
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    peer.setblocking(False)
    try:
        with own, leader:
            code, err = companion(
                "paper_2019_rectangle", "--set", f"middle_loop={middle_loop}", "--agent", "uav1",
                "--vehicle", own.url, "--leader", leader.url, "--listen", "udpin:127.0.0.1:0",
                "--peer", f"uav2=udpout:127.0.0.1:{peer.getsockname()[1]}", "--duration", "3",
            )  # fmt: skip
        datagrams = []
        with contextlib.suppress(BlockingIOError):
            while True:
                datagrams.append(peer.recv(65535))
    finally:
        peer.close()
    assert code == 0, err
    assert len(fed) >= 20  # 3 s at 10 Hz, less what a loaded machine overran
    for t, phi, theta in fed:
        assert phi.shape == theta.shape == (2,)  # every follower's row; uav1 is row 0
        check_fed(t, float(phi[0]), float(theta[0]), own)
    codec = StateCodec(ORIGIN)
    samples = [s for d in datagrams for s in codec.decode(d) if s.sender == 1]
    assert len(samples) >= 20  # broadcast at the network rate, 10 Hz
    for s in samples:
        roll, pitch, yaw = (float(x) for x in s.euler_rad)
        check_fed(s.t_send_s, roll, pitch, own)
        assert yaw == pytest.approx(0.0, abs=FLOAT32)  # the fake flies north


def test_each_own_vehicle_gets_its_own_attitude(fed) -> None:
    """One process for the formation (x8_virtual_rectangle): row k of the middle loop's attitude
    is vehicle k's own, though both vehicles send at once."""
    one = TiltedVehicle(sysid=1, speed=SPEED, position_m=(-40.0, 20.0, -80.0), roll0=0.1,
                        roll_rate=0.03, pitch0=0.02, pitch_rate=0.01)  # fmt: skip
    two = TiltedVehicle(sysid=2, speed=SPEED, position_m=(-40.0, -20.0, -120.0), roll0=-0.2,
                        roll_rate=0.015, pitch0=0.15, pitch_rate=-0.02)  # fmt: skip
    with one, two:
        code, err = companion(
            "x8_virtual_rectangle", "--vehicle", f"uav1={one.url}", "--vehicle",
            f"uav2={two.url}", "--duration", "3",
        )  # fmt: skip
    assert code == 0, err
    assert len(fed) >= 20
    for t, phi, theta in fed:
        check_fed(t, float(phi[0]), float(theta[0]), one)
        check_fed(t, float(phi[1]), float(theta[1]), two)
